"""PyTorch reference of burn-comm's DIAL iteration, for side-by-side speed figures
(BENCHMARKS.md): the same networks, batch, unit and Adam as the presets, one thread.

    ~/.venv-torch/bin/python tools/torch_dial_bench.py --experiment complex-matrix --episodes 256
    ~/.venv-torch/bin/python tools/torch_dial_bench.py --units

One iteration, as `burn-comm bench` times ours (`burn_comm_train::dial`): E episodes played with
the units in training mode and ε-greedy actions (ε = 0.05), the TD loss mean (y − Q(o, m, u))²
(y = r in the one-step matrix games; y = r + γ max Q⁻ of the target network, which plays the
same episode without autodiff, in speaker listener), the backward pass through the A-Net, the
unit (and the bit-flip channel in error correction) into the senders' C-Net, Adam (lr 1e-3,
ε = 1e-5 as Burn's), per-parameter gradient clipping where the preset has it, and the target's
soft update θ⁻ ← 0.01 θ + 0.99 θ⁻. C-Net [64], A-Net [128, 128], σ_G = 2, τ = 1.

`--learn N` (matrix games) trains N iterations and prints the greedy team return instead: the
reference learns what ours learns. `--units` times every unit's forward + backward (from the sum of the output) with its noise
drawn, on 10⁶ values and on [32, 8], the median of `--reps` calls.

Prints one Markdown row per measurement.
"""
import argparse
import statistics
import time

import torch

from torch_bench_common import (
    EPISODE_LENGTH,
    MATRIX,
    METHODS,
    SpeakerListener,
    flip_one_bit,
    matrix_reset,
    mlp,
    one_hot_first_layer,
    time_iterations,
    unit,
)


class MatrixDial:
    """DIAL on the matrix game: every agent shares one C-Net and one A-Net (a role), which read
    the agent's number (one-hot, looked up) and the others' messages."""

    def __init__(self, name, e, method, gen):
        self.n, self.m, self.bits, self.p = MATRIX[name]
        self.e, self.method, self.gen = e, method, gen
        self.cnet = mlp([self.m, 64, self.bits])
        self.anet = mlp([self.m + (self.n - 1) * self.bits, 128, 128, 2])
        params = list(self.cnet.parameters()) + list(self.anet.parameters())
        self.optim = torch.optim.Adam(params, lr=1e-3, eps=1e-5)

    def q_values(self, e, train):
        """Q of E fresh episodes' N agents, `[E·N, 2]`, and the correct answers."""
        n, bits = self.n, self.bits
        vals, same = matrix_reset(e, n, self.m, self.gen)
        index = vals.reshape(e * n)
        logits = one_hot_first_layer(self.cnet, index)
        sent = unit(logits, self.method, train, 2.0, 1.0, self.gen).reshape(e, n, bits)
        # Receiver r hears every other agent, each message its own corrupted copy.
        heard = sent[:, None, :, :].expand(e, n, n, bits)
        if self.p > 0:
            heard = flip_one_bit(heard, self.p, self.gen)
        others = ~torch.eye(n, dtype=torch.bool)
        heard = heard[:, others].reshape(e * n, (n - 1) * bits)
        q = one_hot_first_layer(self.anet, index, heard)
        return q, (~same).long().repeat_interleave(n)

    def evaluate(self, e=1000):
        """The greedy team return (agents answering correctly) of E fresh episodes, units in
        evaluation mode; N is every agent right."""
        with torch.no_grad():
            q, correct = self.q_values(e, False)
            return float((q.argmax(1) == correct).float().sum() / e)

    def iteration(self):
        n, e = self.n, self.e
        q, correct = self.q_values(e, True)
        with torch.no_grad():
            greedy = q.argmax(1)
            explore = torch.rand(e * n, generator=self.gen) < 0.05
            actions = torch.where(explore, torch.randint(2, (e * n,), generator=self.gen), greedy)
        reward = (actions == correct).reshape(e, n).sum(1).float().repeat_interleave(n)
        loss = (q.gather(1, actions[:, None])[:, 0] - reward).pow(2).mean()
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        self.optim.step()


class SpeakerListenerDial:
    """DIAL on speaker listener: the speaker's C-Net (goal colour → bits), the listener's A-Net
    (observation + the message of the previous step → Q of 5 moves), a target network."""

    def __init__(self, e, method, gen, clip=10.0):
        self.e, self.method, self.gen, self.clip = e, method, gen, clip
        self.env = SpeakerListener(e, gen)
        self.cnet, self.anet = mlp([3, 64, 2]), mlp([8 + 2, 128, 128, 5])
        self.target = [mlp([3, 64, 2]), mlp([8 + 2, 128, 128, 5])]
        for t, s in zip(self.target, (self.cnet, self.anet)):
            t.load_state_dict(s.state_dict())
            t.requires_grad_(False)
        self.params = list(self.cnet.parameters()) + list(self.anet.parameters())
        self.optim = torch.optim.Adam(self.params, lr=1e-3, eps=1e-5)

    def iteration(self, gamma=0.9):
        e = self.e
        speaker, listener = self.env.reset()
        heard = torch.zeros(e, 2)
        heard_target = torch.zeros(e, 2)
        q_taken, rewards, target_max = [], [], []
        for _ in range(EPISODE_LENGTH):
            sent = unit(self.cnet(speaker), self.method, True, 2.0, 1.0, self.gen)
            q = self.anet(torch.cat([listener, heard], 1))
            with torch.no_grad():
                sent_target = unit(self.target[0](speaker), self.method, True, 2.0, 1.0, self.gen)
                q_target = self.target[1](torch.cat([listener, heard_target], 1))
                target_max.append(q_target.max(1).values)
                greedy = q.argmax(1)
                explore = torch.rand(e, generator=self.gen) < 0.05
                moves = torch.where(explore, torch.randint(5, (e,), generator=self.gen), greedy)
            heard, heard_target = sent, sent_target
            (speaker, listener), reward = self.env.step(moves)
            q_taken.append(q.gather(1, moves[:, None])[:, 0])
            rewards.append(reward)
        y = [r + gamma * m for r, m in zip(rewards[:-1], target_max[1:])] + [rewards[-1]]
        loss = (torch.cat(q_taken) - torch.cat(y)).pow(2).mean()
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        for p in self.params:  # Burn's clipping: each parameter's gradient by its own norm
            torch.nn.utils.clip_grad_norm_([p], self.clip)
        self.optim.step()
        with torch.no_grad():
            for t, s in zip(self.target, (self.cnet, self.anet)):
                for pt, ps in zip(t.parameters(), s.parameters()):
                    pt.mul_(0.99).add_(ps, alpha=0.01)


def bench_units(reps):
    gen = torch.Generator().manual_seed(0)
    print("| unit | shape | ms (median) |\n|---|---|---|")
    for shape in ((1_000_000, 1), (32, 8)):
        for method in METHODS:
            x = torch.randn(shape, generator=gen)

            def once():
                xt = x.clone().requires_grad_(True)
                unit(xt, method, True, 2.0, 1.0, gen).sum().backward()

            for _ in range(max(1, reps // 10)):
                once()
            ts = []
            for _ in range(reps):
                t = time.perf_counter()
                once()
                ts.append(time.perf_counter() - t)
            print(f"| {method} | {list(shape)} | {statistics.median(ts) * 1e3:.4f} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", default="simple-matrix",
                    choices=[*MATRIX, "speaker-listener-dial"])
    ap.add_argument("--method", default="st-dru", choices=METHODS)
    ap.add_argument("--episodes", type=int, default=64, help="E, episodes per iteration")
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--units", action="store_true", help="time the units instead")
    ap.add_argument("--reps", type=int, default=50, help="calls per unit with --units")
    ap.add_argument("--learn", type=int, default=0, metavar="N",
                    help="matrix games: train N iterations, then print the greedy team return")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    if args.units:
        bench_units(args.reps)
        return
    gen = torch.Generator().manual_seed(args.seed)
    if args.experiment == "speaker-listener-dial":
        model = SpeakerListenerDial(args.episodes, args.method, gen)
    else:
        model = MatrixDial(args.experiment, args.episodes, args.method, gen)
    if args.learn and args.experiment == "speaker-listener-dial":
        ap.error("--learn takes a matrix game")
    if args.learn:
        for _ in range(args.learn):
            model.iteration()
        print(f"| {args.experiment} | {args.method} | {args.learn} iterations | greedy team "
              f"return {model.evaluate():.3f} of {model.n} |")
        return
    best, median = time_iterations(model.iteration, args.iterations, args.warmup, args.repeats)
    print(f"| {args.experiment} | {args.method} | E = {args.episodes} | torch {torch.__version__}, "
          f"{args.threads} thread(s) | best {best:.3f} ms | median {median:.3f} ms |")


if __name__ == "__main__":
    main()
