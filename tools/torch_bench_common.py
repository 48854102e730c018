"""What tools/torch_dial_bench.py and tools/torch_coma_dial_bench.py share: the paper's
environments batched in PyTorch (the matrix games, error correction, speaker listener), the five
binary units with their noise, the networks, and the timing loop.

Written from burn-comm's own specification (burn-comm-envs/src/matrix.rs, docs/mpe.md,
burn-comm/src/discretizer.rs), so that one PyTorch iteration does the work of one of ours: the
same networks (C-Net, A-Net, critic: Linear + ReLU), the same batch, the same unit, the same
optimizer. It is a speed reference, not a bit-for-bit twin (its random streams are PyTorch's).
"""
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

# The presets' environments: (N agents, M values, bits, p of a corrupted message, k flips).
MATRIX = {
    "simple-matrix": (3, 4, 2, 0.0),
    "complex-matrix": (5, 256, 8, 0.0),
    "error-correction": (10, 2, 3, 0.5),
}
METHODS = ("ste", "dru", "gs", "st-dru", "st-gs")
LOGISTIC_EPS = 1e-7


# ---- the units: x → message bits, train or eval (burn-comm/src/discretizer.rs) ----
def heaviside(z):
    return (z > 0).to(z.dtype)


def straight_through(hard, soft):
    return hard.detach() + (soft - soft.detach())


def logistic_like(x, gen):
    u = torch.rand(x.shape, generator=gen).clamp(LOGISTIC_EPS, 1 - LOGISTIC_EPS)
    return u.log() - (1 - u).log()


def unit(x, method, train, noise_std, temperature, gen, gs_eval_noise=True):
    """DRU σ(x + n), STE H(x) (gradient 1), GS σ((x + L)/τ), ST-DRU H(x + n) with σ'(x + n),
    ST-GS H(x + L) with σ'((x + L)/τ)/τ; evaluation H(x), or H(x + L) for GS / ST-GS."""
    if not train:
        if method in ("gs", "st-gs") and gs_eval_noise:
            return heaviside(x + logistic_like(x, gen))
        return heaviside(x)
    if method == "ste":
        return straight_through(heaviside(x), x)
    if method in ("dru", "st-dru"):
        z = x + torch.randn(x.shape, generator=gen) * noise_std
        soft = torch.sigmoid(z)
        return soft if method == "dru" else straight_through(heaviside(z), soft)
    z = x + logistic_like(x, gen)
    soft = torch.sigmoid(z / temperature)
    return soft if method == "gs" else straight_through(heaviside(z), soft)


# ---- networks ----
def mlp(sizes):
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def one_hot_first_layer(net, index, rest=None):
    """The MLP on [one_hot(index), rest] with the one-hot part as a row lookup of the first
    layer's weights (as burn-comm's `Mlp::forward_one_hot`), then the other layers."""
    first = net[0]
    m = index.shape[0]
    width = first.in_features - (0 if rest is None else rest.shape[1])
    h = F.embedding(index, first.weight[:, :width].t()) + first.bias
    if rest is not None:
        h = h + rest @ first.weight[:, width:].t()
    for layer in list(net)[1:]:
        h = layer(h)
    assert h.shape[0] == m
    return h


# ---- the matrix game (burn-comm-envs/src/matrix.rs): half the episodes all-same ----
def matrix_reset(e, n, m, gen):
    """[E, N] values: with probability ½ one value for all, else uniform over the assignments
    that are not all equal (redrawn until they differ)."""
    same = torch.rand(e, generator=gen) < 0.5
    vals = torch.randint(m, (e, n), generator=gen)
    vals = torch.where(same[:, None], vals[:, :1].expand(e, n), vals)
    while True:
        bad = ~same & (vals == vals[:, :1]).all(dim=1)
        if not bool(bad.any()):
            return vals, same
        vals[bad] = torch.randint(m, (int(bad.sum()), n), generator=gen)


def flip_one_bit(msg, p, gen):
    """Each message (last dimension: its bits) corrupted with probability p: one bit, chosen
    uniformly, flipped as m → 1 − m (differentiable, ∂m'/∂m = −1 there)."""
    lead, bits = msg.shape[:-1], msg.shape[-1]
    corrupt = (torch.rand(lead, generator=gen) < p).to(msg.dtype)
    where = F.one_hot(torch.randint(bits, lead, generator=gen), bits).to(msg.dtype)
    mask = where * corrupt[..., None]
    return msg + mask * (1 - 2 * msg)


# ---- speaker listener (docs/mpe.md): 25 steps, dt 0.1, damping 0.25, force 5 ----
LANDMARK_COLOURS = torch.tensor([[0.65, 0.15, 0.15], [0.15, 0.65, 0.15], [0.15, 0.15, 0.65]])
MOVES = torch.tensor([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
EPISODE_LENGTH = 25


class SpeakerListener:
    """E episodes at once: the speaker sees its goal's colour (3), the listener its velocity
    and the three landmarks' offsets (8); reward −‖listener − L_g‖² for both."""

    def __init__(self, e, gen):
        self.e, self.gen = e, gen

    def reset(self):
        e, g = self.e, self.gen
        self.goal = torch.randint(3, (e,), generator=g)
        self.speaker = torch.rand(e, 2, generator=g) * 2 - 1
        self.pos = torch.rand(e, 2, generator=g) * 2 - 1
        self.vel = torch.zeros(e, 2)
        self.landmarks = torch.rand(e, 3, 2, generator=g) * 2 - 1
        return self.observe()

    def observe(self):
        speaker = LANDMARK_COLOURS[self.goal]
        offsets = (self.landmarks - self.pos[:, None, :]).reshape(self.e, 6)
        return speaker, torch.cat([self.vel, offsets], 1)

    def step(self, moves):
        self.pos = self.pos + self.vel * 0.1
        self.vel = self.vel * 0.75 + MOVES[moves] * 0.5
        d = self.pos - self.landmarks[torch.arange(self.e), self.goal]
        reward = -(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        return self.observe(), reward


# ---- timing ----
def time_iterations(step, iterations, warmup, repeats):
    """ms per iteration of `step()`: `warmup` untimed calls, then `repeats` rounds of
    `iterations` timed calls; the best and the median round."""
    for _ in range(warmup):
        step()
    rounds = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(iterations):
            step()
        rounds.append((time.perf_counter() - t) / iterations * 1e3)
    return min(rounds), statistics.median(rounds)
