#!/usr/bin/env python3
"""Write MPE golden traces from the real mpe2 package (schema: burn-comm-envs/docs/trace-schema.md, version 1).

    python3 tools/mpe_golden.py [--out burn-comm-envs/tests/golden] [--episodes 10]

Creates (once) a virtual environment in tools/.venv-mpe with mpe2 1.1.1 and pettingzoo 1.27.0,
re-runs itself inside it, and writes one JSON file per episode:
  simple_speaker_listener_v4/seed_<seed>.json   (mpe2, upstream)
  simple_reference_v3/seed_<seed>.json          (mpe2, upstream)
  parallel_speaker_listener/seed_<seed>.json    (our scenario on the unmodified mpe2 core)

Actions are uniform random (move and comm parts drawn separately) from
numpy.random.default_rng(action_seed). Observations are the float64 values of
scenario.observation(); the script asserts that their float32 cast equals what the PettingZoo
parallel API returned. Floats are written with repr(), which round-trips exactly.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
VENV = HERE / ".venv-mpe"
PINS = ["mpe2==1.1.1", "pettingzoo==1.27.0"]


def ensure_venv() -> None:
    """Re-exec inside a venv that has the pinned packages."""
    try:
        import mpe2  # noqa: F401
        import pettingzoo  # noqa: F401
        from importlib.metadata import version

        if version("mpe2") == "1.1.1" and version("pettingzoo") == "1.27.0":
            return
    except ImportError:
        pass
    if os.environ.get("MPE_GOLDEN_IN_VENV"):
        sys.exit("the venv at %s lacks %s" % (VENV, " ".join(PINS)))
    python = VENV / "bin" / "python"
    if not python.exists():
        subprocess.check_call([sys.executable, "-m", "venv", str(VENV)])
        subprocess.check_call([str(python), "-m", "pip", "install", "-q", *PINS])
    env = dict(os.environ, MPE_GOLDEN_IN_VENV="1")
    os.execve(str(python), [str(python), __file__, *sys.argv[1:]], env)


ensure_venv()

import numpy as np  # noqa: E402
from importlib.metadata import version  # noqa: E402
from mpe2 import simple_reference_v3, simple_speaker_listener_v4  # noqa: E402
from mpe2._mpe_utils.core import Landmark  # noqa: E402
from mpe2._mpe_utils.scenario import BaseScenario  # noqa: E402
from mpe2._mpe_utils.simple_env import SimpleEnv, make_env  # noqa: E402
from mpe2.simple_speaker_listener.simple_speaker_listener import (  # noqa: E402
    ExtendedAgent,
    ExtendedWorld,
)
from pettingzoo.utils.conversions import parallel_wrapper_fn  # noqa: E402


# ---------------------------------------------------------------------------
# The parallel speaker listener (burn-comm-envs/docs/mpe.md, "Parallel speaker listener"): one speaker, N listeners, shared goal,
# reward -sum_k ||listener_k - landmark_g||^2, on the unmodified mpe2 core and SimpleEnv.
# ---------------------------------------------------------------------------
class ParallelSpeakerListenerScenario(BaseScenario):
    def __init__(self, num_listeners: int = 2) -> None:
        self.num_listeners = num_listeners

    def make_world(self) -> ExtendedWorld:
        world = ExtendedWorld()
        world.dim_c = 3
        world.collaborative = True
        world.agents = [ExtendedAgent() for _ in range(1 + self.num_listeners)]
        for i, agent in enumerate(world.agents):
            agent.name = "speaker_0" if i == 0 else "listener_%d" % (i - 1)
            agent.collide = False
            agent.size = 0.075
        world.agents[0].movable = False
        for agent in world.agents[1:]:
            agent.silent = True
        world.landmarks = [Landmark() for _ in range(3)]
        for i, landmark in enumerate(world.landmarks):
            landmark.name = "landmark %d" % i
            landmark.collide = False
            landmark.movable = False
            landmark.size = 0.04
        return world

    def reset_world(self, world, np_random) -> None:
        for agent in world.agents:
            agent.goal_a = None
            agent.goal_b = None
        speaker = world.agents[0]
        speaker.goal_a = world.agents[1]
        speaker.goal_b = world.landmarks[int(np_random.integers(len(world.landmarks)))]
        for agent in world.agents:
            agent.color = np.array([0.25, 0.25, 0.25])
        world.landmarks[0].color = np.array([0.65, 0.15, 0.15])
        world.landmarks[1].color = np.array([0.15, 0.65, 0.15])
        world.landmarks[2].color = np.array([0.15, 0.15, 0.65])
        for listener in world.agents[1:]:
            listener.color = speaker.goal_b.color + np.array([0.45, 0.45, 0.45])
        for agent in world.agents:
            agent.state.p_pos = np_random.uniform(-1, +1, world.dim_p)
            agent.state.p_vel = np.zeros(world.dim_p)
            agent.state.c = np.zeros(world.dim_c)
        for landmark in world.landmarks:
            landmark.state.p_pos = np_random.uniform(-1, +1, world.dim_p)
            landmark.state.p_vel = np.zeros(world.dim_p)

    def reward(self, agent, world) -> float:
        goal = world.agents[0].goal_b.state.p_pos
        total = 0.0
        for listener in world.agents[1:]:
            total += np.sum(np.square(listener.state.p_pos - goal))
        return -total

    def observation(self, agent, world) -> np.ndarray:
        if not agent.movable:
            return np.concatenate([agent.goal_b.color])
        entity_pos = [lm.state.p_pos - agent.state.p_pos for lm in world.landmarks]
        return np.concatenate([agent.state.p_vel] + entity_pos + [world.agents[0].state.c])


class ParallelSpeakerListenerEnv(SimpleEnv):
    def __init__(self, max_cycles=25, continuous_actions=False, num_listeners=2, render_mode=None):
        scenario = ParallelSpeakerListenerScenario(num_listeners)
        SimpleEnv.__init__(
            self,
            scenario=scenario,
            world=scenario.make_world(),
            render_mode=render_mode,
            max_cycles=max_cycles,
            continuous_actions=continuous_actions,
        )
        self.metadata["name"] = "parallel_speaker_listener"


parallel_speaker_listener = parallel_wrapper_fn(make_env(ParallelSpeakerListenerEnv))


# ---------------------------------------------------------------------------
# Trace writing
# ---------------------------------------------------------------------------
SCENARIOS = {
    "simple_speaker_listener_v4": (simple_speaker_listener_v4.parallel_env, True, 1000),
    "simple_reference_v3": (simple_reference_v3.parallel_env, True, 2000),
    "parallel_speaker_listener": (parallel_speaker_listener, False, 3000),
}


def floats(a) -> list[float]:
    return [float(v) for v in np.asarray(a, dtype=np.float64).ravel()]


def obs_layout(name: str, agent, world) -> dict:
    segs = []
    start = 0

    def seg(n: str, size: int) -> None:
        nonlocal start
        segs.append({"name": n, "start": start, "end": start + size})
        start += size

    if not agent.movable:
        seg("goal_color", 3)
        physical, comm = [0, 3], [3, 3]
    else:
        seg("self_vel", 2)
        for i in range(3):
            seg("landmark_%d_rel_pos" % i, 2)
        if not agent.silent:
            seg("goal_color", 3)
        physical_end = start
        if agent.silent:
            seg("speaker_0_comm", world.dim_c)
        else:
            other = [a for a in world.agents if a is not agent][0]
            seg("%s_comm" % other.name, world.dim_c)
        physical, comm = [0, physical_end], [physical_end, start]
    return {"size": start, "physical": physical, "comm": comm, "segments": segs}


def entity_state(world, with_comm: bool = True) -> dict:
    agents = []
    for a in world.agents:
        d = {"name": a.name, "pos": floats(a.state.p_pos), "vel": floats(a.state.p_vel)}
        if with_comm:
            d["comm"] = floats(a.state.c)
        agents.append(d)
    landmarks = [
        {"name": lm.name, "pos": floats(lm.state.p_pos), "vel": floats(lm.state.p_vel)}
        for lm in world.landmarks
    ]
    return {"agents": agents, "landmarks": landmarks}


def goals_and_targets(world) -> tuple[dict, dict]:
    goals, targets = {}, {}
    for agent in world.agents:
        if agent._goal_a is None:
            continue
        a_idx = world.agents.index(agent.goal_a)
        b_idx = world.landmarks.index(agent.goal_b)
        goals[agent.name] = {
            "goal_a": agent.goal_a.name,
            "goal_a_index": a_idx,
            "goal_b_landmark_index": b_idx,
        }
    # The movable agent j is rewarded for reaching goals[i].goal_b where goals[i].goal_a = j;
    # in the parallel speaker listener every listener shares the speaker's goal.
    for agent in world.agents:
        if not agent.movable:
            continue
        for other in world.agents:
            if other._goal_a is agent or (
                other._goal_a is not None and not other.movable and agent.silent
            ):
                targets[agent.name] = world.landmarks.index(other.goal_b)
    return goals, targets


def random_action(rng, agent, world) -> dict:
    move = int(rng.integers(5)) if agent.movable else None
    comm = int(rng.integers(world.dim_c)) if not agent.silent else None
    if move is not None and comm is not None:
        discrete = comm * 5 + move
    else:
        discrete = move if move is not None else comm
    return {"discrete": discrete, "move": move, "comm": comm}


def record(scenario: str, seed: int, num_listeners: int = 2) -> dict:
    make, upstream, _ = SCENARIOS[scenario]
    env = make(num_listeners=num_listeners) if scenario == "parallel_speaker_listener" else make()
    api_obs = env.reset(seed=seed)[0]
    raw = env.aec_env.unwrapped
    world, scen = raw.world, raw.scenario
    names = [a.name for a in world.agents]

    def observe() -> dict:
        out = {}
        for a in world.agents:
            o = np.asarray(scen.observation(a, world), dtype=np.float64)
            out[a.name] = o
        return out

    def check(obs64: dict, api: dict) -> None:
        for name in names:
            assert np.array_equal(obs64[name].astype(np.float32), api[name]), (scenario, seed, name)

    obs0 = observe()
    check(obs0, api_obs)
    goals, targets = goals_and_targets(world)
    static = {
        "agents": [
            {
                "name": a.name,
                "movable": bool(a.movable),
                "silent": bool(a.silent),
                "collide": bool(a.collide),
                "size": float(a.size),
                "mass": float(a.mass),
                "accel": a.accel,
                "max_speed": a.max_speed,
            }
            for a in world.agents
        ],
        "landmarks": [
            {"name": lm.name, "movable": bool(lm.movable), "collide": bool(lm.collide), "size": float(lm.size)}
            for lm in world.landmarks
        ],
    }
    trace = {
        "schema_version": 1,
        "scenario": scenario,
        "upstream": upstream,
        "seed": seed,
        "action_seed": 7_000_000 + seed,
        "generator": {
            "mpe2": version("mpe2"),
            "pettingzoo": version("pettingzoo"),
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "config": {
            "max_cycles": raw.max_cycles,
            "continuous_actions": False,
            "local_ratio": raw.local_ratio,
            "dim_c": world.dim_c,
            "dim_p": world.dim_p,
            "dt": world.dt,
            "damping": world.damping,
            "contact_force": world.contact_force,
            "contact_margin": world.contact_margin,
            "sensitivity": 5.0,
            "num_listeners": num_listeners if scenario == "parallel_speaker_listener" else None,
        },
        "agent_order": names,
        "landmark_order": [lm.name for lm in world.landmarks],
        "action_space_n": {n: int(env.action_space(n).n) for n in names},
        "obs_layout": {a.name: obs_layout(a.name, a, world) for a in world.agents},
        "initial_state": {
            **entity_state(world),
            "goals": goals,
            "target_landmark": targets,
            "colors": {
                "agents": {a.name: floats(a.color) for a in world.agents},
                "landmarks": [floats(lm.color) for lm in world.landmarks],
            },
            "static": static,
        },
        "initial_obs": {n: floats(o) for n, o in obs0.items()},
        "steps": [],
    }
    rng = np.random.default_rng(trace["action_seed"])
    for t in range(1, raw.max_cycles + 1):
        actions = {a.name: random_action(rng, a, world) for a in world.agents}
        api_obs, rewards, terms, truncs, _ = env.step({n: actions[n]["discrete"] for n in names})
        obs = observe()
        check(obs, api_obs)
        trace["steps"].append(
            {
                "t": t,
                "actions": actions,
                "obs": {n: floats(o) for n, o in obs.items()},
                "rewards": {n: float(rewards[n]) for n in names},
                "terminations": {n: bool(terms[n]) for n in names},
                "truncations": {n: bool(truncs[n]) for n in names},
                "state": entity_state(world),
            }
        )
    assert all(trace["steps"][-1]["truncations"].values())
    return trace


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="burn-comm-envs/tests/golden")
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    for scenario, (_, _, base_seed) in SCENARIOS.items():
        folder = Path(args.out) / scenario
        folder.mkdir(parents=True, exist_ok=True)
        for seed in range(base_seed, base_seed + args.episodes):
            path = folder / ("seed_%d.json" % seed)
            path.write_text(json.dumps(record(scenario, seed), indent=1) + "\n")
        print("wrote %d episodes to %s" % (args.episodes, folder))


if __name__ == "__main__":
    main()
