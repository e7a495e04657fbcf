"""`make bench`, the learning environments: steps per second and memory (docs/env.md).

    python -m benchmarks.bench_env [--tiny]

- one Gymnasium env, 10x10, T = 15 (the default config), on one core: moves per second, the
  belief updated once per path (the env's own work and Gymnasium's wrappers; the agent is the
  cheapest there is, the first allowed move);
- where one move's time goes (:func:`step_parts`), and the floor the interface sets;
- the same through ``gymnasium.make_vec`` with 2 processes (moves of both per second);
- the PettingZoo team env, 15 robots on 20x20 (fig5a's largest team): agent-moves per second;
- memory of one env: the resident set of a fresh process after importing bapp.env, what one
  trial's kernels add (numba; every bapp process that plans loads them), and the growth once
  an env is made and has run two episodes.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time


def _first_allowed(mask) -> int:
    return int(mask.argmax())


def single_env(steps: int, repeat: int = 3) -> float:
    import gymnasium as gym

    import bapp.env  # noqa: F401

    env = gym.make("bapp/HazardMapping-v0", overrides=[])
    # the first pass warms up (numba's cache, Python's)
    return statistics.median([_rate(env, steps, seed=r) for r in range(repeat + 1)][1:])


def _rate(env, steps: int, seed: int = 0) -> float:
    """Moves per second of ``env`` over ``steps`` moves from ``reset(seed=seed)``, the first
    allowed move each time (episodes that end are reset)."""
    obs, info = env.reset(seed=seed)
    t = time.perf_counter()
    for _ in range(steps):
        obs, rew, term, trunc, info = env.step(_first_allowed(info["action_mask"]))
        if term:
            obs, info = env.reset()
    return steps / (time.perf_counter() - t)


def step_parts(steps: int, repeat: int = 3) -> dict:
    """Where a move's time goes (µs, medians of ``repeat`` passes): building the observation
    (eleven new arrays, as Gymnasium's convention of an observation the caller may keep asks),
    the info dict with its action mask, the simulator (the move, and once per path the outcome
    and the belief update), and Gymnasium's wrappers around the env. The observation and the
    info alone cap the rate of any simulator behind this interface; with the work per path
    that the env shares with bapp-run (:func:`round_work_us_per_move`) they set its floor."""
    import gymnasium as gym

    import bapp.env  # noqa: F401

    env = gym.make("bapp/HazardMapping-v0", overrides=[])
    u = env.unwrapped
    _rate(env, 2000)  # warm up
    parts = {"obs": [], "info": [], "bare": [], "wrapped": []}
    for _ in range(repeat):
        parts["wrapped"].append(1e6 / _rate(env, steps))
        parts["bare"].append(1e6 / _rate(u, steps))
        u.reset(seed=0)
        for _ in range(5):  # mid-walk
            u.step(_first_allowed(u._info()["action_mask"]))
        for key, fn in (("obs", u._obs), ("info", u._info)):
            t = time.perf_counter()
            for _ in range(steps):
                fn()
            parts[key].append(1e6 * (time.perf_counter() - t) / steps)
    m = {k: statistics.median(v) for k, v in parts.items()}
    loop = round_work_us_per_move(u, steps, repeat)
    return {"observation_us": m["obs"], "info_us": m["info"],
            "simulator_us": max(m["bare"] - m["obs"] - m["info"], 0.0),
            "wrappers_us": max(m["wrapped"] - m["bare"], 0.0),
            "round_work_us": loop,
            "interface_cap_moves_per_s": 1e6 / (m["obs"] + m["info"]),
            "floor_moves_per_s": 1e6 / (m["obs"] + m["info"] + loop)}


def round_work_us_per_move(u, steps: int, repeat: int = 3) -> float:
    """The env's work per path, per move (µs): the round's start and its end (each robot's
    outcome drawn, the belief updated, entropy and scores, the records), the part of
    ``simulate``'s loop the env shares with bapp-run. Timed around the episode's ``begin`` and
    ``finish`` during ``steps`` moves of the env ``u``."""
    from bapp.env._mission import Episode

    spent = [0.0]
    originals = {name: getattr(Episode, name) for name in ("begin", "finish")}

    def timed(fn):
        def wrapper(self, *a, **kw):
            t = time.perf_counter()
            try:
                return fn(self, *a, **kw)
            finally:
                spent[0] += time.perf_counter() - t
        return wrapper

    out = []
    try:
        for name, fn in originals.items():
            setattr(Episode, name, timed(fn))
        for _ in range(repeat):
            spent[0] = 0.0
            _rate(u, steps)
            out.append(1e6 * spent[0] / steps)
    finally:
        for name, fn in originals.items():
            setattr(Episode, name, fn)
    return statistics.median(out)


def vec_env(steps: int, n: int = 2) -> float:
    import gymnasium as gym
    import numpy as np

    import bapp.env  # noqa: F401

    vec = gym.make_vec("bapp/HazardMapping-v0", num_envs=n, vectorization_mode="async", overrides=[])
    try:
        obs, info = vec.reset(seed=list(range(n)))
        for _ in range(200):
            obs, r, term, trunc, info = vec.step(np.argmax(info["action_mask"], axis=1))
        t = time.perf_counter()
        for _ in range(steps):
            obs, r, term, trunc, info = vec.step(np.argmax(info["action_mask"], axis=1))
        return steps * n / (time.perf_counter() - t)
    finally:
        vec.close()


def team_env(cycles: int, robots: int = 15, side: int = 20) -> float:
    import bapp.env

    env = bapp.env.parallel_env(["experiment=fig5a", f"team.explorers={robots}", f"grid.rows={side}",
                                 f"grid.cols={side}"])
    obs, infos = env.reset(seed=0)
    moved, t, warm = 0, None, 300
    for k in range(cycles + warm):
        if k == warm:
            moved, t = 0, time.perf_counter()
        if not env.agents:
            obs, infos = env.reset()
        acts = {a: _first_allowed(infos[a]["action_mask"]) for a in env.agents}
        moved += sum(1 for a in env.agents if infos[a]["action_mask"].any())
        obs, r, te, tr, infos = env.step(acts)
    return moved / (time.perf_counter() - t)


_MEMORY = """
import os, json
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
import gymnasium as gym, numpy as np, bapp.env
imports = rss()
from bapp.model.mission import simulate
from bapp.model.config import MissionConfig
simulate(MissionConfig.from_dict({"rounds": 2}), 0, 0)  # the kernels a trial loads (numba), as bapp-run's workers do
before = rss()
env = gym.make("bapp/HazardMapping-v0", overrides=[])
for s in range(2):
    obs, info = env.reset(seed=s)
    term = False
    while not term:
        obs, r, term, trunc, info = env.step(int(info["action_mask"].argmax()))
print(json.dumps({"after_imports_mb": imports, "kernels_mb": before - imports, "env_growth_mb": rss() - before}))
"""


def memory() -> dict:
    out = subprocess.run([sys.executable, "-c", _MEMORY], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_env(tiny: bool = False) -> dict:
    return {"single_env_steps_per_s": single_env(2000 if tiny else 30000, repeat=1 if tiny else 3),
            "make_vec_2_async_steps_per_s": vec_env(500 if tiny else 10000),
            "team_15_robots_20x20_agent_steps_per_s": team_env(50 if tiny else 2000),
            "single_env_move_parts": step_parts(1000 if tiny else 20000, repeat=1 if tiny else 3),
            "memory": memory()}


def env_rows(e: dict) -> list:
    m = e["memory"]
    parts = e.get("single_env_move_parts")  # absent from a bench.json written before the split
    split = [] if not parts else [
        ("env: one move's µs: observation / info and mask / simulator / Gymnasium's wrappers",
         f"{parts['observation_us']:.1f} / {parts['info_us']:.1f} / {parts['simulator_us']:.1f} / "
         f"{parts['wrappers_us']:.1f}", ""),
        ("env: of the simulator, the work per path shared with bapp-run (outcomes, belief update, scores), per move (µs)",
         f"{parts['round_work_us']:.1f}", ""),
        ("env: the floor: observation, info and that work allow at most (moves/s)",
         f"{parts['floor_moves_per_s']:,.0f}", "")]
    return [
        ("env: one Gymnasium env, 10x10, T=15, 1 core (moves/s)", f"{e['single_env_steps_per_s']:,.0f}", ">= 50,000"),
        *split,
        ("env: make_vec, 2 processes (moves/s, both)", f"{e['make_vec_2_async_steps_per_s']:,.0f}", ""),
        ("env: PettingZoo team, 15 robots, 20x20 (agent-moves/s)",
         f"{e['team_15_robots_20x20_agent_steps_per_s']:,.0f}", ">= 5,000"),
        ("env: resident set after importing bapp.env (MB)", f"{m['after_imports_mb']:.0f}", ""),
        ("env: + the kernels one trial loads (numba; any bapp process that plans) (MB)", f"{m['kernels_mb']:.0f}", ""),
        ("env: memory of one env beyond that, two episodes run (MB)", f"{m['env_growth_mb']:.1f}", "<= 50"),
    ]


if __name__ == "__main__":
    res = bench_env(tiny="--tiny" in sys.argv[1:])
    w = max(len(r[0]) for r in env_rows(res))
    for name, value, target in env_rows(res):
        print(f"{name:<{w}}  {value:>14}  {target}")
    print(json.dumps(res, indent=2))
