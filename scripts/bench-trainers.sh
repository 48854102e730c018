#!/usr/bin/env bash
# Two `burn-comm` release binaries side by side: whole training iterations of a single run and of
# a population of 5 (`burn-comm bench --population 1,5`, flex) on simple matrix, complex matrix
# (E = 64, the presets' batch) and speaker listener COMA-DIAL (E = 32), in ROUNDS interleaved
# rounds (A then B in odd rounds, B then A in even ones), so that both see the machine in the
# same state and neither always runs second.
#
#   scripts/bench-trainers.sh BASELINE_BIN NEW_BIN [OUT_DIR]
#
# Knobs: ROUNDS (3), ITERATIONS (timed per cell; 200 for the matrix games, a tenth for speaker
# listener), WARMUP (20). Writes OUT_DIR/{a,b}-ROUND.txt (the bench tables) and prints the
# median over rounds of each cell's ms per iteration and member-iterations/s.
set -euo pipefail
a=${1:?the baseline burn-comm binary}
b=${2:?the new burn-comm binary}
out=${3:-$(mktemp -d)}
rounds=${ROUNDS:-3}
iterations=${ITERATIONS:-200}
warmup=${WARMUP:-20}
mkdir -p "$out"
cells=("simple-matrix 64 $iterations" "complex-matrix 64 $iterations"
  "speaker-listener-coma 32 $((iterations / 10))")
for round in $(seq 1 "$rounds"); do
  order="a b"
  [ $((round % 2)) = 0 ] && order="b a"
  for side in $order; do
    bin=$a
    [ "$side" = b ] && bin=$b
    : >"$out/$side-$round.txt"
    for cell in "${cells[@]}"; do
      read -r experiment episodes its <<<"$cell"
      "$bin" bench --experiments "$experiment" --episodes "$episodes" --devices flex \
        --population 1,5 --iterations "$its" --warmup "$warmup" | tail -n +3 >>"$out/$side-$round.txt"
    done
  done
done
python3 - "$out" "$rounds" <<'EOF'
import statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
def rows(side):
    cells = {}
    for r in range(1, rounds + 1):
        for line in open(f"{out}/{side}-{r}.txt"):
            f = line.split()
            if len(f) < 10:
                continue
            key = (f[0], f[2], f[3])
            cells.setdefault(key, []).append((float(f[4]), float(f[5])))
    return cells
a, b = rows("a"), rows("b")
print(f"median of {rounds} rounds; ms per iteration (single run = P 1's own column)")
print(f"{'experiment':<24} {'E':>4} {'P':>3} {'A single':>9} {'B single':>9} {'A pop.':>9} {'B pop.':>9}"
      f" {'B/A single':>10} {'B pop. vs A single':>18}")
for key in a:
    sa = statistics.median(x[0] for x in a[key]); sb = statistics.median(x[0] for x in b[key])
    pa = statistics.median(x[1] for x in a[key]); pb = statistics.median(x[1] for x in b[key])
    p = int(key[2])
    print(f"{key[0]:<24} {key[1]:>4} {p:>3} {sa:>9.3f} {sb:>9.3f} {pa:>9.3f} {pb:>9.3f}"
          f" {sa / sb:>9.2f}× {p * sa / pb:>17.2f}×")
EOF
echo "tables in $out"
