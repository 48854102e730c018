#!/usr/bin/env python3
"""The grid's wall time at --jobs J from the committed runs' own wall times, by simulation.

Reads results/runs/EXPERIMENT/METHOD/seed-S/summary.json (wall_time_s of each single run),
groups each cell's seeds into processes of up to P (as `burn-comm reproduce --population P`
does) and puts them on J workers as `reproduce` runs them (each free worker takes the next
process in grid order), and in longest-first order for comparison. A population's process is
costed as the sum of its members' single-run times (1.0x: the flex speed-up measured on the
2-core CI machine is 1.0-1.5x, BENCHMARKS.md), so this bounds the scheduling, not the arithmetic.

    python3 tools/grid_makespan.py [--jobs 2] [--population 5] [--results results]
"""
import argparse
import glob
import heapq
import json
import os
from collections import defaultdict

# The presets' order (`burn-comm list`, `reproduce --experiments all`) and the five methods.
EXPERIMENTS = [
    "simple-matrix", "complex-matrix", "complex-matrix-symbols", "error-correction",
    "speaker-listener-dial", "speaker-listener-coma", "simple-reference-coma",
    "parallel-speaker-listener-coma",
]
METHODS = ["dru", "ste", "gs", "st-dru", "st-gs"]


def makespan(costs, jobs):
    workers = [0.0] * jobs
    for c in costs:
        heapq.heappush(workers, heapq.heappop(workers) + c)
    return max(workers)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--population", type=int, default=5)
    ap.add_argument("--results", default="results")
    args = ap.parse_args()
    times = defaultdict(list)
    for f in sorted(glob.glob(os.path.join(args.results, "runs/*/*/seed-*/summary.json"))):
        s = json.load(open(f))
        times[(s["experiment"], s["method"])].append(s["wall_time_s"])
    for label, exps in [("8 presets", EXPERIMENTS),
                        ("7 paper experiments", [e for e in EXPERIMENTS if e != "complex-matrix-symbols"])]:
        costs = []
        for e in exps:
            for m in METHODS:
                v = times[(e, m)]
                costs += [sum(v[i:i + args.population]) for i in range(0, len(v), args.population)]
        if not costs:
            continue
        total = sum(costs)
        print(f"{label}: {len(costs)} processes, {total:.0f} process-s; at --jobs {args.jobs}: "
              f"grid order {makespan(costs, args.jobs):.0f} s, longest first "
              f"{makespan(sorted(costs, reverse=True), args.jobs):.0f} s, "
              f"lower bound {max(total / args.jobs, max(costs)):.0f} s")


if __name__ == "__main__":
    main()
