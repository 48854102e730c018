"""PyTorch reference of burn-comm's COMA-DIAL iteration on speaker listener, for side-by-side
speed figures (BENCHMARKS.md): the networks, batch, unit and optimizers of the
speaker-listener-coma preset, one thread.

    ~/.venv-torch/bin/python tools/torch_coma_dial_bench.py --episodes 256

One iteration, as `burn-comm bench` times ours (`burn_comm_train::coma_dial`): E episodes of 25
steps played with the units in training mode, the listener sampling from π_b = 0.9 π + 0.1/5
(π = softmax of its A-Net) and recording ln π(u), π and π(u)/π_b(u); the critic (global state,
the time left (T − t)/T → Q of 5 moves, [128, 128]) on every step's rows, its TD(0) target
y_t = r_t + γ Q⁻(s_{t+1}, u_{t+1}) from the target critic; the critic's step (Adam, lr 3e-3);
the counterfactual advantage A = Q(s, u) − Σ π Q(s, ·) of the critic before its step, divided
by its batch standard deviation, and the actor loss −mean(A · π/π_b · ln π(u)), whose gradient
flows through the listener's A-Net and the unit into the speaker's C-Net; the actor's step
(Adam) at α of the paper's learning-rate scaling from the smoothed critic loss (α_max = 1e-3,
η = [1, 10], smoothing 0.9); the target critic's soft update (0.01). Adam's ε = 1e-5 as Burn's.

Prints one Markdown row.
"""
import argparse

import torch

from torch_bench_common import EPISODE_LENGTH, METHODS, SpeakerListener, mlp, time_iterations, unit


def scaled_lr(loss, lr_max=1e-3, eta_min=1.0, eta_max=10.0):
    if loss > eta_max:
        return 0.0
    if loss < eta_min:
        return lr_max
    return lr_max * (1 - (loss - eta_min) / (eta_max - eta_min))


class ComaDial:
    def __init__(self, e, method, gen, epsilon=0.1, gamma=0.9):
        self.e, self.method, self.gen = e, method, gen
        self.epsilon, self.gamma = epsilon, gamma
        self.env = SpeakerListener(e, gen)
        self.cnet, self.anet = mlp([3, 64, 2]), mlp([8 + 2, 128, 128, 5])
        self.critic, self.target = mlp([3 + 8 + 1, 128, 128, 5]), mlp([3 + 8 + 1, 128, 128, 5])
        self.target.load_state_dict(self.critic.state_dict())
        self.target.requires_grad_(False)
        actor = list(self.cnet.parameters()) + list(self.anet.parameters())
        self.actor_optim = torch.optim.Adam(actor, lr=1e-3, eps=1e-5)
        self.critic_optim = torch.optim.Adam(self.critic.parameters(), lr=3e-3, eps=1e-5)
        self.smoothed = None

    def play(self):
        e = self.e
        speaker, listener = self.env.reset()
        heard = torch.zeros(e, 2)
        states, moves_all, rewards, log_pi, pis, ratios = [], [], [], [], [], []
        for t in range(EPISODE_LENGTH):
            sent = unit(self.cnet(speaker), self.method, True, 2.0, 1.0, self.gen)
            logits = self.anet(torch.cat([listener, heard], 1))
            log_p = torch.log_softmax(logits, 1)
            with torch.no_grad():
                pi = log_p.exp()
                behaviour = (1 - self.epsilon) * pi + self.epsilon / 5
                moves = torch.multinomial(behaviour, 1, generator=self.gen)[:, 0]
                ratios.append(pi.gather(1, moves[:, None])[:, 0] /
                              behaviour.gather(1, moves[:, None])[:, 0])
            time_left = torch.full((e, 1), (EPISODE_LENGTH - t) / EPISODE_LENGTH)
            states.append(torch.cat([speaker, listener, time_left], 1))
            log_pi.append(log_p.gather(1, moves[:, None])[:, 0])
            pis.append(pi)
            moves_all.append(moves)
            heard = sent
            (speaker, listener), reward = self.env.step(moves)
            rewards.append(reward)
        return states, moves_all, rewards, log_pi, pis, ratios

    def iteration(self):
        states, moves, rewards, log_pi, pis, ratios = self.play()
        x, u = torch.cat(states), torch.cat(moves)[:, None]
        q = self.critic(x)
        with torch.no_grad():
            q_next = self.target(x).gather(1, u)[:, 0].reshape(EPISODE_LENGTH, self.e)
            r = torch.stack(rewards)
            y = r.clone()
            y[:-1] += self.gamma * q_next[1:]
        critic_loss = (q.gather(1, u)[:, 0] - y.reshape(-1)).pow(2).mean()
        q = q.detach()
        advantage = q.gather(1, u)[:, 0] - (torch.cat(pis) * q).sum(1)
        centered = advantage - advantage.mean()
        advantage = advantage / (centered.pow(2).mean().sqrt() + 1e-8)
        actor_loss = -(advantage * torch.cat(ratios) * torch.cat(log_pi)).mean()
        self.critic_optim.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optim.step()
        loss = float(critic_loss.detach())
        self.smoothed = loss if self.smoothed is None else 0.9 * self.smoothed + 0.1 * loss
        alpha = scaled_lr(self.smoothed)
        self.actor_optim.zero_grad(set_to_none=True)
        actor_loss.backward()
        if alpha > 0:
            for g in self.actor_optim.param_groups:
                g["lr"] = alpha
            self.actor_optim.step()
        with torch.no_grad():
            for pt, ps in zip(self.target.parameters(), self.critic.parameters()):
                pt.mul_(0.99).add_(ps, alpha=0.01)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="st-dru", choices=METHODS)
    ap.add_argument("--episodes", type=int, default=32, help="E, episodes per iteration")
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    model = ComaDial(args.episodes, args.method, torch.Generator().manual_seed(args.seed))
    best, median = time_iterations(model.iteration, args.iterations, args.warmup, args.repeats)
    print(f"| speaker-listener-coma | {args.method} | E = {args.episodes} | torch "
          f"{torch.__version__}, {args.threads} thread(s) | best {best:.3f} ms | "
          f"median {median:.3f} ms |")


if __name__ == "__main__":
    main()
