#!/usr/bin/env python3
"""The sequence sender's training step in PyTorch with EGG's own wrappers, one thread: the
reference for `examples/sequence_bench.rs` (BENCHMARKS.md's side by side).

    python3 tools/egg_sequence_bench.py --egg DIR [--rounds 5] [--steps 20]

DIR is a checkout of facebookresearch/EGG (commit 54eb11c6b4ba3d3171811378f7ad7a117fa93a97 was
measured). Its `gs_wrappers.py` and `reinforce_wrappers.py` are imported unmodified (without
`egg/core/__init__.py`, whose callbacks need wandb and rich). The step is the Rust example's: a
batch of 1 024 inputs of 20 features, a GRU sender (hidden 128, embeddings 16; its first hidden
state a linear map of the input) of up to 4 symbols from 8, a GRU receiver (hidden 128) whose
output after each symbol reconstructs the input (squared error), one Adam step (lr 1e-3) on
both. GS and ST-GS: `RnnSenderGS` (straight_through False / True, temperature 1),
`RnnReceiverGS`, `SenderReceiverRnnGS` (its expectation over the stopping step). REINFORCE:
`RnnSenderReinforce`, `RnnReceiverDeterministic`, `SenderReceiverRnnReinforce` (a mean
baseline, sender entropy 0.1). EGG appends an end symbol to every message (max_len + 1 steps);
the Rust sender does not (its messages end after max_len without one). Prints ms per step,
the median of the rounds, each the mean of its steps; round 0 warms up.
"""
from __future__ import annotations

import argparse
import importlib
import statistics
import sys
import time
import types
from pathlib import Path

BATCH, FEATURES, VOCAB, MAX_LEN, HIDDEN, EMBEDDING = 1024, 20, 8, 4, 128, 16


def egg_core(egg: Path):
    """egg.core's wrapper modules without its __init__."""
    for name, path in [("egg", egg / "egg"), ("egg.core", egg / "egg" / "core")]:
        package = types.ModuleType(name)
        package.__path__ = [str(path)]
        sys.modules[name] = package
    gs = importlib.import_module("egg.core.gs_wrappers")
    reinforce = importlib.import_module("egg.core.reinforce_wrappers")
    return gs, reinforce


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--egg", type=Path, required=True)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    import torch
    import torch.nn as nn

    torch.set_num_threads(1)
    torch.manual_seed(0)
    gs, rf = egg_core(args.egg)

    class Encoder(nn.Module):
        def __init__(self):
            super().__init__()
            self.fc = nn.Linear(FEATURES, HIDDEN)

        def forward(self, x, _aux_input=None):
            return self.fc(x)

    class Decoder(nn.Module):
        def __init__(self):
            super().__init__()
            self.fc = nn.Linear(HIDDEN, FEATURES)

        def forward(self, x, _input=None, _aux_input=None):
            return self.fc(x)

    def loss(sender_input, _message, _receiver_input, receiver_output, _labels, _aux_input):
        return (sender_input - receiver_output).pow(2.0).mean(dim=1), {}

    def gs_game(straight_through: bool):
        sender = gs.RnnSenderGS(
            Encoder(), VOCAB, EMBEDDING, HIDDEN, MAX_LEN, 1.0, cell="gru",
            straight_through=straight_through,
        )
        receiver = gs.RnnReceiverGS(Decoder(), VOCAB, EMBEDDING, HIDDEN, cell="gru")
        return gs.SenderReceiverRnnGS(sender, receiver, loss)

    def reinforce_game():
        sender = rf.RnnSenderReinforce(Encoder(), VOCAB, EMBEDDING, HIDDEN, MAX_LEN, cell="gru")
        receiver = rf.RnnReceiverDeterministic(Decoder(), VOCAB, EMBEDDING, HIDDEN, cell="gru")
        return rf.SenderReceiverRnnReinforce(
            sender, receiver, loss, sender_entropy_coeff=0.1, receiver_entropy_coeff=0.0
        )

    x = torch.randn(BATCH, FEATURES)
    games = {"GS": gs_game(False), "ST-GS": gs_game(True), "REINFORCE": reinforce_game()}
    optims = {k: torch.optim.Adam(g.parameters(), lr=1e-3) for k, g in games.items()}
    times = {k: [] for k in games}
    for round_ in range(args.rounds + 1):
        for name, game in games.items():
            game.train()
            start = time.perf_counter()
            for _ in range(args.steps):
                optims[name].zero_grad()
                step_loss, _ = game(x, None)
                step_loss.backward()
                optims[name].step()
            if round_ > 0:
                times[name].append((time.perf_counter() - start) * 1e3 / args.steps)
    print(f"| estimator | EGG (PyTorch {torch.__version__}, 1 thread), ms per step |")
    print("|---|---|")
    for name, t in times.items():
        print(f"| {name} | {statistics.median(t):.2f} |")


if __name__ == "__main__":
    main()
