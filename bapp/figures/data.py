"""Reading result rows for the figures: loading, cell selection, per-trial curves, runner calls.

The figures never import the simulation: they read the Parquet rows written by the runner
(one row per robot deployment, SPEC section 9) and, when a cell is missing, ask the runner
for it through a subprocess (``python -m bapp.cli -m +experiment=...``), which only
computes the trials that are not on disk yet.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd


class MissingDataError(LookupError):
    """A figure needs an experiment cell (or a column) that the results do not hold."""


def load(results_dir, **filters) -> pd.DataFrame:
    """All result rows under ``results_dir`` (filters: column=value or column=[values])."""
    path = Path(results_dir)
    if not path.exists():
        raise MissingDataError(f"results_dir={str(path)!r} does not exist; run the experiments first")
    try:
        from bapp.results import load as _load  # the runner's loader (schema, dtypes)
    except ImportError:  # pragma: no cover - before the runner lands
        _load = None
    if _load is not None:
        return _load(path, **filters)
    df = pd.read_parquet(path)
    for key, value in filters.items():
        values = value if isinstance(value, (list, tuple, set)) else [value]
        df = df[df[key].isin(list(values))]
    return df.reset_index(drop=True)


def require_columns(df: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise MissingDataError(
            f"{what}: the results lack column(s) {', '.join(missing)}; "
            f"present: {', '.join(map(str, df.columns))}"
        )


def _describe(values: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in values.items())


def _match(series: pd.Series, value) -> pd.Series:
    if isinstance(value, float) or (pd.api.types.is_float_dtype(series) and not isinstance(value, str)):
        return np.isclose(series.astype(float), float(value), rtol=0, atol=1e-9)
    return series == value


def select_cell(df: pd.DataFrame, what: str, **values) -> pd.DataFrame:
    """Rows of the one experiment cell with these column values; a clear error if absent.

    ``what`` names the figure asking. If the values match rows of several config hashes,
    the cell is ambiguous and that is an error too (name the differing hashes).
    """
    require_columns(df, list(values) + ["config_hash"], what)
    mask = pd.Series(True, index=df.index)
    for key, value in values.items():
        mask &= _match(df[key], value)
    cell = df[mask]
    if cell.empty:
        present = []
        for key in values:
            uniq = sorted(map(str, pd.unique(df[key])))
            present.append(f"{key} in {{{', '.join(uniq)}}}")
        raise MissingDataError(
            f"{what}: no results for the cell {_describe(values)}; "
            f"the results hold {'; '.join(present) if present else 'nothing'}"
        )
    hashes = sorted(pd.unique(cell["config_hash"]).tolist())
    if len(hashes) > 1:
        raise MissingDataError(
            f"{what}: the cell {_describe(values)} matches {len(hashes)} configurations "
            f"({', '.join(map(str, hashes))}); add a column value to tell them apart"
        )
    return cell


ROUND_COLUMNS = ("trial", "round", "entropy", "robots_lost")


def per_round(cell: pd.DataFrame, what: str) -> pd.DataFrame:
    """One row per (trial, round): entropy and robots_lost after that round's updates."""
    require_columns(cell, ROUND_COLUMNS, what)
    g = cell.groupby(["trial", "round"], sort=True)
    out = g.agg(entropy=("entropy", "first"), robots_lost=("robots_lost", "first"))
    return out.reset_index()


def curve_matrix(cell: pd.DataFrame, column: str, what: str, start: float | None) -> tuple[np.ndarray, np.ndarray, list]:
    """(x, M, trials): M[i, j] = ``column`` of trial i after round x[j].

    ``start`` (1.0 for entropy, 0 for robots lost) is prepended at round 0, since the initial
    state gets no row. Rounds a trial does not have are NaN.
    """
    rounds = per_round(cell, what)
    wide = rounds.pivot(index="trial", columns="round", values=column).sort_index()
    x = wide.columns.to_numpy(dtype=float)
    m = wide.to_numpy(dtype=float)
    if start is not None:
        x = np.concatenate([[0.0], x])
        m = np.concatenate([np.full((m.shape[0], 1), float(start)), m], axis=1)
    return x, m, wide.index.tolist()


def per_trial(cell: pd.DataFrame, what: str) -> pd.DataFrame:
    """Per-trial summaries used by the report.

    Columns: ``trial``, ``final_entropy`` (after the last round), ``auc_entropy`` (mean
    normalised entropy over rounds 0..R, the initial 1.0 included: lower = faster),
    ``rounds_to_half`` (first round where entropy <= 0.5, interpolated; NaN if never),
    ``robots_lost`` (cumulative after the last round), ``rounds`` (rounds on disk).
    """
    from bapp.figures.stats import first_crossing

    x, m, trials = curve_matrix(cell, "entropy", what, start=1.0)
    _, lost, _ = curve_matrix(cell, "robots_lost", what, start=0.0)
    rows = []
    for i, t in enumerate(trials):
        ok = np.isfinite(m[i])
        xi, yi = x[ok], m[i][ok]
        li = lost[i][np.isfinite(lost[i])]
        rows.append(
            {
                "trial": int(t),
                "final_entropy": float(yi[-1]),
                "auc_entropy": float(yi.mean()),
                "rounds_to_half": first_crossing(xi, yi, 0.5),
                "robots_lost": float(li[-1]),
                "rounds": int(ok.sum() - 1),
            }
        )
    return pd.DataFrame(rows)


def cell_config(cell: pd.DataFrame, keys: Sequence[str]) -> dict:
    """The config hash and the values of ``keys`` (those present) of one cell."""
    out = {"config_hash": str(cell["config_hash"].iloc[0])}
    for k in keys:
        if k in cell.columns:
            v = cell[k].iloc[0]
            out[k] = v.item() if hasattr(v, "item") else v
    out["trials"] = int(cell["trial"].nunique()) if "trial" in cell.columns else 0
    return out


# ------------------------------------------------------------------ producing data
def run_experiment(experiment: str, results_dir, overrides: Sequence[str] = (), *, quiet: bool = False) -> None:
    """Ask the runner for the experiment preset (resumable: only missing trials are computed)."""
    cmd = [
        sys.executable,
        "-m",
        "bapp.cli",
        "-m",
        f"+experiment={experiment}",
        f"results_dir={Path(results_dir).resolve()}",
        *overrides,
    ]
    print("[bapp-figures] running:", " ".join(cmd[2:]), file=sys.stderr, flush=True)
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL if quiet else None)
    if proc.returncode != 0:
        raise RuntimeError(f"the runner failed (exit {proc.returncode}) on: {' '.join(cmd[2:])}")
