"""Ground truth of one trial and the execution of a path against it (docs/model.md §1).

The world is the hidden hazard layout ``truth`` (bool, rows x cols) and the per-cell
lethality map. Robots are of two kinds that differ only in their per-step malfunction rate.
A path fails at its first failing step; on a hazard cell a step fails with probability
lambda(c), on a safe cell with probability gamma. The trip back is not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bapp.model.config import MissionConfig

KINDS = ("explorer", "hifi")


@dataclass(frozen=True)
class World:
    truth: np.ndarray  # (rows, cols) bool, True = hazard
    lethality: np.ndarray  # (rows, cols) float, P(fail | step on a hazard)


def malfunction_of(kind: str, cfg: MissionConfig) -> float:
    if kind == "explorer":
        return cfg.robots.explorer_malfunction
    if kind == "hifi":
        return cfg.robots.hifi_malfunction
    raise ValueError(f"robot kind must be one of {', '.join(KINDS)}; got {kind!r}")


def hazard_layout(cfg: MissionConfig, rng: np.random.Generator, hazard_map=None) -> np.ndarray:
    """Draw (or take) the hazard layout; the initial base cell is always safe."""
    rows, cols = cfg.grid.rows, cfg.grid.cols
    base = cfg.base_cell
    w = cfg.world
    if w.hazard == "bernoulli":
        truth = rng.random((rows, cols)) < w.density
    elif w.hazard == "clusters":
        truth = np.zeros((rows, cols), dtype=bool)
        rr, cc = np.mgrid[0:rows, 0:cols]
        for _ in range(w.count):
            r0, c0 = rng.integers(rows), rng.integers(cols)
            truth |= (rr - r0) ** 2 + (cc - c0) ** 2 <= w.radius**2
    elif w.hazard == "file":
        if hazard_map is None:
            raise ValueError("world.hazard=file: a hazard_map array must be given")
        m = np.asarray(hazard_map)
        if m.shape != (rows, cols):
            raise ValueError(f"world.file: the map has shape {m.shape}, the grid is {(rows, cols)}")
        if not np.all((m == 0) | (m == 1)):
            raise ValueError("world.file: the map must hold only 0 (safe) and 1 (hazard)")
        truth = m.astype(bool)
        if truth[base]:
            raise ValueError(f"world.file: the map marks the base cell {base} as a hazard; the base must be safe")
        return truth
    else:
        raise ValueError(f"world.hazard={w.hazard!r}: must be one of bernoulli, clusters, file")
    truth[base] = False
    return truth


def lethality_map(cfg: MissionConfig, rng: np.random.Generator) -> np.ndarray:
    shape = (cfg.grid.rows, cfg.grid.cols)
    w = cfg.world
    if w.lethality_low is not None:
        return rng.uniform(w.lethality_low, w.lethality_high, size=shape)
    return np.full(shape, float(cfg.lethality))


def generate(cfg: MissionConfig, rng: np.random.Generator, hazard_map=None) -> World:
    truth = hazard_layout(cfg, rng, hazard_map)
    return World(truth=truth, lethality=lethality_map(cfg, rng))


def execute_round(world: World, paths, malfunctions, rng: np.random.Generator,
                  failure_model: str = "per_step") -> list[bool]:
    """``[execute(world, c, g, rng, failure_model) for c, g in zip(paths, malfunctions)]``, with
    one draw of the round's uniforms and one pass over its cells. A Generator makes its doubles
    one per 64-bit output, so one draw of the total is the robots' draws one after another."""
    paths = [np.asarray(c, dtype=np.int64) for c in paths]
    if not paths:
        return []
    per_path = failure_model == "per_path"
    n = np.array([c.size for c in paths], dtype=np.int64)  # steps of each robot
    drawn = n + (1 if per_path else 0)  # uniforms each robot takes
    u = rng.random(int(drawn.sum()))
    g = np.asarray(malfunctions, dtype=np.float64)
    cells = np.concatenate(paths)
    hazard = world.truth.ravel()[cells]
    p_fail = np.where(hazard, world.lethality.ravel()[cells], 0.0 if per_path else np.repeat(g, n))
    last = np.cumsum(drawn) - 1  # per_path: each robot's malfunction draw comes after its steps
    steps_u = np.delete(u, last) if per_path else u
    hits = np.concatenate([[0], np.cumsum(steps_u < p_fail)])
    ends = np.cumsum(n)
    failed = hits[ends] > hits[ends - n]  # a step of the robot failed
    if per_path:
        failed |= u[last] < g
    failed &= n > 0  # an empty path never fails (and still took its draws)
    return [bool(f) for f in failed]


def execute(world: World, cells: np.ndarray, malfunction: float, rng: np.random.Generator,
            failure_model: str = "per_step") -> bool:
    """Walk `cells` (flat indices); True if the robot fails somewhere on the path.

    ``per_step``: each step fails with the cell's lethality on a hazard, else with
    ``malfunction``. ``per_path``: each hazard step fails with its lethality, and the robot
    malfunctions at most once, with probability ``malfunction``, wherever it goes (docs/model.md §10).
    One uniform number is drawn per step whatever happens (plus one for the malfunction of
    ``per_path``), so a trial's random stream does not depend on where a robot failed.
    """
    cells = np.asarray(cells, dtype=np.int64)
    per_path = failure_model == "per_path"
    u = rng.random(cells.size + (1 if per_path else 0))
    if cells.size == 0:
        return False
    hazard = world.truth.ravel()[cells]
    if per_path:
        p_fail = np.where(hazard, world.lethality.ravel()[cells], 0.0)
        return bool(u[-1] < malfunction or np.any(u[:-1] < p_fail))
    p_fail = np.where(hazard, world.lethality.ravel()[cells], malfunction)
    return bool(np.any(u < p_fail))
