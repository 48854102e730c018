#!/usr/bin/env python3
"""Write golden episodes of the switch riddle from the DIAL code's own game.

    python3 tools/switch_golden.py --port DIR [--out tests/golden/switch_riddle.json]

DIR is a checkout of minqi/learning-to-communicate-pytorch (the PyTorch port of the DIAL code;
commit b9432fa05e104d6ba023623f70ab91b8bdeab274 made the committed file). Its
`switch/switch_game.py` is imported unmodified (it needs numpy and torch) and played on batches
of episodes with n = 2, 3, 4 prisoners: numpy draws who is in the room each day (the game's own
reset), and the prisoner in the room tells with probability 1/4 on each day (an action stream of
our own, numpy.random.default_rng). Each episode records, per day played until the game says
it ended: who is in the room, each prisoner's observation (`get_state`), which prisoners may
tell (`get_action_range`), whom each prisoner hears (`get_comm_limited`: the prisoner it hears,
or -1), the actions, the rewards and the terminal flag; and the episode's oracle
(`god_strategy_reward`). Prisoners are 0-indexed and actions are 0 (nothing) / 1 (tell) in the
file; the game's are 1-indexed.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

EPISODES = 16
TELL_PROBABILITY = 0.25


def episodes_of(port: Path, n: int, seed: int) -> list[dict]:
    import numpy as np
    import torch

    sys.path.insert(0, str(port))
    from switch.switch_game import SwitchGame
    from utils.dotdic import DotDic

    np.random.seed(seed)
    opt = DotDic(
        {
            "game_nagents": n,
            "game_action_space": 2,
            "game_comm_limited": True,
            "game_comm_bits": 1,
            "game_comm_sigma": 2,
            "bs": EPISODES,
        }
    )
    opt.game_action_space_total = opt.game_action_space + opt.game_comm_bits
    game = SwitchGame(opt)
    rng = np.random.default_rng(seed)
    days = opt.nsteps
    records = [
        {
            "n_agents": n,
            "in_room": [int(game.active_agent[b][d]) - 1 for d in range(days)],
            "oracle": float(game.god_strategy_reward(days)[b]),
            "steps": [],
        }
        for b in range(EPISODES)
    ]
    ended = [False] * EPISODES
    for day in range(days):
        state = game.get_state()
        hears = [game.get_comm_limited(day, a + 1) for a in range(n)]
        ranges = [game.get_action_range(day, a + 1)[0] for a in range(n)]
        actions = torch.ones(EPISODES, n, dtype=torch.long)
        for b in range(EPISODES):
            inside = int(game.active_agent[b][day]) - 1
            if rng.random() < TELL_PROBABILITY:
                actions[b][inside] = 2
        reward, terminal = game.step(actions)
        for b in range(EPISODES):
            if ended[b]:
                continue
            records[b]["steps"].append(
                {
                    "observations": [int(state[b][a]) for a in range(n)],
                    "may_tell": [int(ranges[a][b][1]) == 2 for a in range(n)],
                    "hears": [int(hears[a][b]) - 1 for a in range(n)],
                    "actions": [int(actions[b][a]) - 1 for a in range(n)],
                    "rewards": [float(reward[b][a]) for a in range(n)],
                    "terminal": bool(terminal[b]),
                }
            )
            ended[b] = bool(terminal[b])
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path("tests/golden/switch_riddle.json"))
    args = parser.parse_args()
    commit = subprocess.run(
        ["git", "-C", str(args.port), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip() or "b9432fa05e104d6ba023623f70ab91b8bdeab274 (not a git checkout)"
    episodes = []
    for n, seed in [(2, 1), (3, 2), (4, 3)]:
        episodes.extend(episodes_of(args.port, n, seed))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "source": "minqi/learning-to-communicate-pytorch switch/switch_game.py",
                "commit": commit,
                "tell_probability": TELL_PROBABILITY,
                "episodes": episodes,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {len(episodes)} episodes to {args.out}")


if __name__ == "__main__":
    main()
