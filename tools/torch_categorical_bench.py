"""PyTorch's categorical Gumbel-Softmax, timed as `cargo bench -p burn-comm --bench units` times
ours: forward + backward (from the sum of the output) on [rows, K] logits, the noise drawn by
the op, median of `--reps` calls after a warm-up, `--threads` threads.

    ~/.venv-torch/bin/python tools/torch_categorical_bench.py --rows 131072 --k 8 --threads 1

Prints one Markdown row per variant: F.gumbel_softmax(hard=True) (our ST-GS),
F.gumbel_softmax(hard=False) (our GS), and softmax(x + N(0, σ²)) with its one-hot straight-through
(our DRU / ST-DRU, written with the detach trick).
"""
import argparse
import time

import torch
import torch.nn.functional as F


def median_ms(f, reps):
    for _ in range(max(1, reps // 10)):
        f()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    ts.sort()
    return ts[len(ts) // 2] * 1e3


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rows", type=int, default=131072)
    p.add_argument("--k", type=int, default=8)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--reps", type=int, default=30)
    p.add_argument("--sigma", type=float, default=2.0)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    x0 = torch.randn(a.rows, a.k) * 2.0

    def run(op):
        def f():
            x = x0.clone().requires_grad_(True)
            op(x).sum().backward()
            return x.grad
        return f

    def st_dru(x):
        soft = torch.softmax(x + a.sigma * torch.randn_like(x), dim=-1)
        hard = F.one_hot(soft.argmax(-1), a.k).to(soft.dtype)
        return hard + (soft - soft.detach())

    rows = [
        ("st-gs: F.gumbel_softmax(hard=True)", lambda x: F.gumbel_softmax(x, tau=1.0, hard=True)),
        ("gs: F.gumbel_softmax(hard=False)", lambda x: F.gumbel_softmax(x, tau=1.0, hard=False)),
        ("dru: softmax(x + n)", lambda x: torch.softmax(x + a.sigma * torch.randn_like(x), -1)),
        ("st-dru: one-hot + softmax(x + n) detach trick", st_dru),
    ]
    print(f"torch {torch.__version__}, {a.threads} thread(s), [{a.rows}, {a.k}], noise drawn by the op")
    print("| variant | forward + backward |")
    print("|---|---|")
    for name, op in rows:
        print(f"| {name} | {median_ms(run(op), a.reps):.2f} ms |")


if __name__ == "__main__":
    main()
