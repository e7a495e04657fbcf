"""Synthetic data for the figure/report tests (no simulation involved)."""

from __future__ import annotations

import math
import zlib
from types import SimpleNamespace

import numpy as np
import pandas as pd

from bapp.entropy import prelec, shannon


def reference_gain(p, lam, gam, objective, alpha):
    """Closed-form one-cell gain of docs/model.md §4 (be_prior = Shannon formula on w(p))."""
    if objective == "be_prior":
        p = float(prelec(p, alpha))
    elif objective != "shannon":
        raise ValueError(objective)
    a, b = 1.0 - lam, 1.0 - gam
    s = p * a + (1 - p) * b
    p0 = p * a / s
    p1 = p * (1 - a) / (1 - s)
    return float(shannon(p) - s * shannon(p0) - (1 - s) * shannon(p1))


def entropy_curve(rounds, rate, rng, noise=0.01):
    """A decreasing normalised entropy curve exp(-rate * r) with a little noise, r = 1..rounds."""
    r = np.arange(1, rounds + 1)
    y = np.exp(-rate * r) + rng.normal(0.0, noise, size=rounds)
    return np.clip(np.minimum.accumulate(y), 0.0, 1.0)


def make_rows(experiment, *, trials, rounds, rate, loss_rate, n_robots=1, seed=0, **config):
    """Result rows of one config cell: n_robots rows per round, shared entropy / robots_lost."""
    rng = np.random.default_rng(seed)
    values = dict(config)
    values_h = dict(values, n_robots=n_robots)
    h = abs(zlib.crc32(repr((experiment, tuple(sorted((k, str(v)) for k, v in values_h.items())))).encode())) % 10**8
    rows = []
    for t in range(trials):
        ent = entropy_curve(rounds, rate * (1 + 0.05 * rng.standard_normal()), rng)
        lost = np.cumsum(rng.random(rounds) < loss_rate)
        for r in range(1, rounds + 1):
            for k in range(n_robots):
                rows.append(
                    dict(
                        config_hash=f"h{h:08d}",
                        experiment=experiment,
                        n_robots=n_robots,
                        trial=t,
                        round=r,
                        robot=k,
                        kind="explorer",
                        alpha=1.0,
                        hifi_triggered=False,
                        failed=bool(r <= lost[r - 1] and k == 0),
                        malfunction=0.1,
                        path_len=15,
                        entropy=float(ent[r - 1]),
                        robots_lost=int(lost[r - 1]),
                        brier=0.1,
                        seed=seed,
                        **values,
                    )
                )
    return rows


def fig3_frame(rates=None, losses=None, trials=6, rounds=30, seed=1):
    """Fig. 3 rows for the four planners at lambda 0.7 and 0.9."""
    rates = rates or {"random": 0.01, "std_itp": 0.02, "sig": 0.03, "tid": 0.05}
    losses = losses or {"random": 0.8, "std_itp": 0.6, "sig": 0.3, "tid": 0.5}
    rows = []
    for i, (planner, rate) in enumerate(rates.items()):
        for j, lam in enumerate((0.7, 0.9)):
            rows += make_rows(
                "fig3",
                trials=trials,
                rounds=rounds,
                rate=rate,
                loss_rate=losses[planner],
                seed=seed + 10 * i + j,
                planner=planner,
                lethality=lam,
                rows=10,
                cols=10,
                path_length=15,
            )
    return pd.DataFrame(rows)


def fig5_frame(trials=5, rounds=20, rates_a=None, rates_b=None):
    rates_a = rates_a or {3: 0.03, 5: 0.05, 7: 0.07, 15: 0.12}
    rates_b = rates_b or {15: 0.12, 7: 0.08, 5: 0.06, 3: 0.04}
    rows = []
    for n, rate in rates_a.items():
        rows += make_rows("fig5a", trials=trials, rounds=rounds, rate=rate, loss_rate=0.3, n_robots=n,
                          seed=n, planner="tid", lethality=0.9, rows=20, cols=20, path_length=15)
    for n, rate in rates_b.items():
        rows += make_rows("fig5b", trials=trials, rounds=rounds, rate=rate, loss_rate=0.3, n_robots=n,
                          seed=100 + n, planner="tid", lethality=0.9, rows=20, cols=20, path_length=15,
                          budget_energy=105)
    return pd.DataFrame(rows)


def fake_state(round_=3, rows=12, cols=12, seed=0):
    """An object shaped like the observer state of bapp.model.mission.simulate."""
    rng = np.random.default_rng(seed)
    base = (rows // 2, cols // 2)
    rr, cc = np.mgrid[0:rows, 0:cols]
    ang = np.arctan2(rr - base[0], cc - base[1]) % (2 * math.pi)
    sectors = (ang // (2 * math.pi / 3)).astype(int)
    sectors[base] = -1
    paths = [np.array([[base[0] + k, base[1] + 1 + (k % 2)] for k in range(1, 5)]),
             np.array([[base[0] - k, base[1]] for k in range(1, 5)]),
             np.array([[base[0], base[1] - k] for k in range(1, 5)])]
    belief = rng.random((rows, cols))
    belief[base] = 0.0
    return SimpleNamespace(
        round=round_,
        belief=belief,
        truth=rng.random((rows, cols)) < 0.2,
        base=base,
        sectors=sectors,
        paths=paths,
        failed=[False, True, False],
        kinds=["explorer", "explorer", "hifi"],
        alphas=[0.5, 1.0, 2.0],
        entropy=0.9 - 0.05 * round_,
    )
