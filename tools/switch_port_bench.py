#!/usr/bin/env python3
"""Time the DIAL code's own training iteration on the switch riddle, for BENCHMARKS.md.

    python3 tools/switch_port_bench.py --port DIR [--rounds 5] [--iterations 20]

DIR is a checkout of minqi/learning-to-communicate-pytorch (the PyTorch port of the DIAL code;
BENCHMARKS.md names the commit measured). Its modules are imported unmodified (they need numpy
and torch) and run with its `config/switch_{3,4}_dial.json`: one iteration is what its training
loop does per episode batch, `Arena.run_episode(agents, train_mode=True)` (32 episodes of up to
4n − 6 days, the target network playing along) and `learn_from_episode` (the loss, backward,
clipping, RMSprop). PyTorch runs on one thread (`torch.set_num_threads(1)`), as burn-comm's
side does on one core. Prints, per n and round, the median ms per iteration over `--iterations`
iterations after 3 untimed ones.

Compare: `cargo run --release --example switch_riddle -- bench --experiments
switch-riddle-3,switch-riddle-4 --episodes 32 --devices flex --population 1,5`, in the same
sitting, rounds interleaved.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path


def iteration_ms(port: Path, n: int, iterations: int) -> float:
    import numpy as np
    import torch

    sys.path.insert(0, str(port))
    from arena import Arena
    from main import create_agents, create_game, init_opt
    from utils.dotdic import DotDic

    np.random.seed(0)
    torch.manual_seed(0)
    config = json.loads((port / "config" / f"switch_{n}_dial.json").read_text())
    opt = init_opt(DotDic(config))
    game = create_game(opt)
    agents = create_agents(opt, game)
    arena = Arena(opt, game)
    for agent in agents[1:]:
        agent.reset()

    def one() -> None:
        episode = arena.run_episode(agents, train_mode=True)
        agents[1].learn_from_episode(episode)  # parameter sharing: one network learns

    for _ in range(3):
        one()
    times = []
    for _ in range(iterations):
        start = time.perf_counter()
        one()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=Path, required=True)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--iterations", type=int, default=20)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, 1 thread")
    for r in range(args.rounds):
        for n in (3, 4):
            ms = iteration_ms(args.port, n, args.iterations)
            print(f"round {r + 1}: switch riddle n = {n}: {ms:.1f} ms per iteration (32 episodes)")


if __name__ == "__main__":
    main()
