#!/usr/bin/env bash
# The cluster route of README.md ("On a cluster") on a real SLURM: a single-node cluster on this
# machine (Debian's slurm-wlm and munge), the README's own commands, and checks of what they
# left behind.
#
#   scripts/slurm-test.sh [BURN_COMM]     # default: $CARGO_TARGET_DIR/debug/burn-comm
#
# 1. Installs slurm-wlm and munge where they are missing (apt; root), writes a minimal
#    slurm.conf for this host (no cgroups, no accounting), starts munged, slurmctld and slurmd,
#    and waits until the node is idle.
# 2. A quick grid as single runs: `reproduce --budget quick --emit-jobs`, then the README's
#    `sbatch --array` line, one array task per run.
# 3. The same grid as populations (`--population 2`: one array task per cell population).
# 4. Waits for both arrays (bounded), checks every task COMPLETED, that `reproduce` now finds
#    every planned run finished, that `report` writes a table with every cell, and that each
#    population member's returns equal its single run's.
# 5. Pre-emption: one longer run, cancelled with `scancel` after its first checkpoint, then the
#    README's way back: `reproduce --emit-jobs` again (the run now resumes) and `sbatch` again;
#    its metrics.csv must equal an uninterrupted run's in every column but the wall time.
#
# Everything happens in a fresh directory under /tmp; the daemons are stopped on exit. Prints
# each array's tasks and states and the wall time of each step.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bin=${1:-${CARGO_TARGET_DIR:-$here/target}/debug/burn-comm}
[ -x "$bin" ] || { echo "slurm-test: no burn-comm binary at $bin (build it first)" >&2; exit 2; }
bin=$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")
start=$SECONDS
step() { echo "::: slurm: $1 (t = $((SECONDS - start)) s)"; }
fail() { echo "slurm-test: FAILED: $1" >&2; exit 1; }

step "install slurm-wlm and munge"
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null 2>&1 || {
    apt-get update -qq
    apt-get install -y --no-install-recommends slurm-wlm munge >/dev/null
  }
fi

step "a single-node cluster"
host=$(hostname -s)
cpus=$(nproc)
mem=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024))
conf=$(mktemp -d)
spool=$(mktemp -d)
mkdir -p "$spool/ctld" "$spool/d" /run/munge
chown munge:munge /run/munge
[ -s /etc/munge/munge.key ] || { mungekey --create --keyfile /etc/munge/munge.key 2>/dev/null ||
  dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null; }
chown munge:munge /etc/munge/munge.key
chmod 0400 /etc/munge/munge.key
cat >"$conf/slurm.conf" <<CONF
ClusterName=burn-comm-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$spool/ctld
SlurmdSpoolDir=$spool/d
SlurmctldPidFile=$spool/slurmctld.pid
SlurmdPidFile=$spool/slurmd.pid
SlurmctldLogFile=$spool/slurmctld.log
SlurmdLogFile=$spool/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MinJobAge=3600
MpiDefault=none
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$conf/slurm.conf
stop_cluster() {
  scontrol shutdown >/dev/null 2>&1 || true
  sleep 1
  pkill -f "slurmd -f $SLURM_CONF" 2>/dev/null || true
  pkill -f "slurmctld -f $SLURM_CONF" 2>/dev/null || true
  [ -n "${munged_started:-}" ] && pkill -x munged 2>/dev/null || true
  rm -rf "$spool" "$conf"
}
trap stop_cluster EXIT
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  runuser -u munge -- /usr/sbin/munged
  munged_started=1
fi
munge -n | unmunge >/dev/null || fail "munge does not authenticate"
/usr/sbin/slurmctld -f "$SLURM_CONF"
/usr/sbin/slurmd -f "$SLURM_CONF"
for _ in $(seq 60); do
  [ "$(sinfo -h -o %T 2>/dev/null)" = idle ] && break
  sleep 1
done
[ "$(sinfo -h -o %T)" = idle ] || { cat "$spool"/*.log >&2; fail "the node did not come up idle"; }
sinfo

work=$(mktemp -d /tmp/burn-comm-slurm.XXXXXX)
cd "$work"
export PATH="$(dirname "$bin"):$PATH"

# Waits (at most $2 s) until array job $1 has no task left pending or running, then prints its
# tasks' states and fails unless every one COMPLETED.
wait_array() {
  local id=$1 limit=$2 t0=$SECONDS
  while squeue -h -j "$id" -t PENDING,RUNNING,CONFIGURING,COMPLETING -o %i | grep -q .; do
    [ $((SECONDS - t0)) -lt "$limit" ] || { scancel "$id"; fail "job $id still running after $limit s"; }
    sleep 1
  done
  echo "job $id: $(squeue -h -j "$id" -t all -o '%i %T' | sort -V | tr '\n' ' ')($((SECONDS - t0)) s)"
  if squeue -h -j "$id" -t all -o %T | grep -vqx COMPLETED; then
    tail -n 20 slurm-"$id"_*.out >&2 || true
    fail "a task of job $id did not complete"
  fi
}

grid=(--experiments simple-matrix,error-correction --methods st-dru,ste --seeds 2 --budget quick)

step "the grid as single runs: reproduce --emit-jobs, sbatch --array"
burn-comm reproduce "${grid[@]}" --out single --emit-jobs single.txt
sbatch --parsable --array=1-$(wc -l <single.txt) --cpus-per-task=1 \
  --wrap 'sed -n "${SLURM_ARRAY_TASK_ID}p" single.txt | sh' >single.id

step "the grid as populations: reproduce --population 2 --emit-jobs, sbatch --array"
burn-comm reproduce "${grid[@]}" --population 2 --out population --emit-jobs population.txt
grep -q -- '--seeds 0,1' population.txt || fail "no population line in population.txt"
sbatch --parsable --array=1-$(wc -l <population.txt) --cpus-per-task=1 \
  --wrap 'sed -n "${SLURM_ARRAY_TASK_ID}p" population.txt | sh' >population.id

step "waiting for both arrays"
wait_array "$(cat single.id)" 900
wait_array "$(cat population.id)" 900
for out in single population; do
  burn-comm reproduce "${grid[@]}" --out $out | tee $out.check
  grep -q "8 of 8 runs already finished" $out.check || fail "$out: not every planned run finished"
  burn-comm report $out >/dev/null
  for exp in "Simple Matrix" "Error Correction"; do
    row=$(grep -m1 "^| $exp (DIAL) |" $out/TABLE.md) || fail "$out/TABLE.md has no row for $exp"
    cells=$(grep -o '(n = 2)' <<<"$row" | wc -l)
    [ "$cells" -eq 2 ] || fail "$out/TABLE.md: $exp has $cells of the 2 cells: $row"
  done
done
# The columns of metrics.csv $1 named by the regular expression $2 (whole names), in file order.
columns() {
  awk -F, -v want="^($2)\$" 'NR == 1 { for (i = 1; i <= NF; i++) if ($i ~ want) keep[i] = 1 }
    { row = ""; for (i = 1; i <= NF; i++) if (i in keep) row = row $i ","; print row }' "$1"
}
# Returns bit for bit (the columns that are means over a member's rows may differ in the last
# digits: tests/population.rs).
returns='iteration|env_steps|eval_return_mean|eval_return_std|eval_return_agent_sum'
for m in single/runs/*/*/seed-*/metrics.csv; do
  p=population/${m#single/}
  cmp -s <(columns "$m" "$returns") <(columns "$p" "$returns") ||
    fail "$p: the returns differ from its single run's"
done
echo "8 single runs and 8 population members (4 processes) finished; returns equal"

step "pre-emption: scancel after a checkpoint, reproduce --emit-jobs again, sbatch again"
long=(--experiments speaker-listener-coma --methods st-dru --seeds 1 --budget quick
  --set checkpoint_every=50)
burn-comm reproduce "${long[@]}" --out preempted --emit-jobs preempted.txt
run=preempted/runs/speaker-listener-coma/st-dru/seed-0
id=$(sbatch --parsable --array=1-1 --wrap 'sed -n "${SLURM_ARRAY_TASK_ID}p" preempted.txt | sh')
t0=$SECONDS
checkpoint() { sed -n 's/^iter-0*\([0-9][0-9]*\)$/\1/p' $run/checkpoints/latest 2>/dev/null; }
until [ "$(checkpoint)" ] && [ "$(checkpoint)" -ge 100 ]; do
  [ $((SECONDS - t0)) -lt 300 ] || fail "no checkpoint at iteration 100 after 300 s"
  sleep 0.2
done
scancel "$id"
while squeue -h -j "$id" -t PENDING,RUNNING,COMPLETING -o %i | grep -q .; do sleep 0.5; done
echo "job $id: $(squeue -h -j "$id" -t all -o '%i %T' | tr '\n' ' ')at $(cat $run/checkpoints/latest)"
[ ! -f $run/summary.json ] || fail "the cancelled run had already finished: nothing was tested"
burn-comm reproduce "${long[@]}" --out preempted --emit-jobs resumed.txt
grep -q -- "--resume" resumed.txt || fail "the cancelled run is not resumed: $(cat resumed.txt)"
id=$(sbatch --parsable --array=1-1 --wrap 'sed -n "${SLURM_ARRAY_TASK_ID}p" resumed.txt | sh')
wait_array "$id" 900
burn-comm reproduce "${long[@]}" --out uninterrupted --jobs 1 >/dev/null 2>&1
ref=uninterrupted/runs/speaker-listener-coma/st-dru/seed-0
# Every column but the wall time.
all_but_time=$(head -n 1 $ref/metrics.csv | tr , '\n' | grep -vx wall_time_s | paste -sd '|')
cmp <(columns $run/metrics.csv "$all_but_time") <(columns $ref/metrics.csv "$all_but_time") ||
  fail "the resumed run's metrics differ from an uninterrupted run's"
echo "resumed run: $(($(wc -l <$run/metrics.csv) - 1)) metrics rows equal to an uninterrupted run's"

step "done"
rm -rf "$work"
