"""Reading the results dataset: :func:`load`, the run summary, the tuning objective.

:func:`load` is the documented way to read the rows of a ``results_dir`` (a Parquet dataset,
laid out as :mod:`bapp.run.store` describes): sorted, de-duplicated, filtered, with one dtype
per column whatever the files hold. :func:`summarize` and :func:`format_reports` give the
final entropy and robots lost per configuration printed after ``bapp-run``;
:func:`tune_objective` the one number a Hydra sweeper (Optuna) minimises. Writing, manifests
and the checks of which files belong to the dataset are :mod:`bapp.run.store`'s; this module
reads through them, so a damaged or foreign file is skipped with the same words here as when
a run resumes.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np
import pyarrow as pa

from bapp.run.schema import ROW_KEY, TUNE_OBJECTIVES, ForeignFileWarning  # noqa: F401 - what load() warns with
from bapp.run.store import (COLUMNS, MANIFEST_DIR, NULLABLE_BOOL, _config_dirs, _read_part_cached, _report_strays,
                            _warn_skip, manifest_of, part_files, read_manifest)
from bapp.verdicts.stats import t975, t_interval  # noqa: F401 - t975 is part of this module's interface (the report's too)

if TYPE_CHECKING:
    import pandas as pd

# pandas (0.4 s to import) is imported by the readers and summaries below, not here, so that
# a run can hand out its first trials before paying for it (bapp.run.runner.run imports it then).

# ---------------------------------------------------------------------- reading
def load(results_dir: str | Path, columns: Sequence[str] | None = None, strict: bool = False,
         cache: dict | None = None, **filters: Any) -> pd.DataFrame:
    """All rows under ``results_dir`` as a pandas DataFrame, optionally filtered.

    ``filters`` are column=value pairs; a value may be a scalar or a list (any of). Float
    columns match with a tolerance of 1e-9, so ``lethality=0.7`` finds the rows of a
    ``range(0.5,1.0,0.1)`` sweep. Numbers come back as int64 / float64 / bool, strings as
    strings, ``path_cells`` as integer arrays. Rows are sorted by (config_hash, trial, round,
    robot), with duplicates (the same trial stored twice by concurrent identical runs) dropped.
    ``columns`` restricts the columns read (the filter and key columns are always read).
    ``cache`` (a dict the caller keeps between calls) holds what each part file gave, keyed by
    its path, inode, size and modification time: a part file is written once, under a new
    name, and never changed, so a later call reads only the files that are new since (the
    looks of bapp-decide read a growing dataset again and again). The rows are the same as
    without it.
    ``config_hash=`` (one hash or a list) reads only those configurations; without it, rows
    of one cell (the same :data:`SUMMARY_KEYS`) from several configurations raise a
    :class:`MixedConfigWarning` naming the hashes and the keys that differ.
    A file that is not a valid part file of its folder (truncated, empty, another schema,
    another config's rows, see :func:`check_part`) or a stray file in a config folder is
    skipped with a :class:`ForeignFileWarning` naming it; ``strict=True`` raises ValueError.

    >>> df = load("outputs/results", planner="sig", lethality=[0.7, 0.9])  # doctest: +SKIP
    """
    import pandas as pd

    if "config_hash" in filters:  # read only those configs' directories
        hashes = filters["config_hash"]
        hashes = list(hashes) if isinstance(hashes, (list, tuple, set)) else [hashes]
        files = [f for h in hashes for f in part_files(results_dir, str(h))]
    else:
        files = part_files(results_dir)
    read_cols = None
    if columns is not None:
        read_cols = list(dict.fromkeys([*columns, *filters, *ROW_KEY]))
    tables = []
    for path in files:
        t, problem = _read_part_cached(Path(path), read_cols, cache)
        if problem is not None:
            _warn_skip(path, problem, strict)
            continue
        tables.append(t.replace_schema_metadata(None))
    if "config_hash" in filters:
        for h in hashes:
            _report_strays(results_dir, str(h), strict)
    else:
        _report_strays(results_dir, None, strict)
    if not tables:
        df = pd.DataFrame({c: pd.Series(dtype=_pandas_dtype(COLUMNS[c])) for c in (read_cols or COLUMNS)
                           if c in COLUMNS})
    else:
        table = pa.concat_tables(tables, promote_options="default")
        df = table.to_pandas()
    for c in NULLABLE_BOOL:
        if c in df.columns:  # the same dtype whether or not the rows read hold a null
            df[c] = df[c].astype("boolean")
    for key, value in filters.items():
        if key not in df.columns:
            raise ValueError(f"load(): unknown column {key!r}; allowed: {', '.join(df.columns)}")
        df = df[_match(df[key], value)]
    df = df.drop_duplicates(subset=[c for c in ROW_KEY if c in df.columns])
    df = df.sort_values([c for c in ROW_KEY if c in df.columns], kind="stable").reset_index(drop=True)
    if "config_hash" not in filters:
        _warn_mixed(results_dir, df)
    return df


class MixedConfigWarning(UserWarning):
    """:func:`load` selected the rows of several configurations that its columns cannot tell
    apart (the same experiment, planner, lethality, grid, team and path length)."""


def _flat(config: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(config, dict):
        return {prefix[:-1]: config}
    out: dict[str, Any] = {}
    for k, v in config.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def _warn_mixed(results_dir, df) -> None:
    """Warn, naming the config hashes and the keys that differ, when rows of one cell (same
    :data:`SUMMARY_KEYS`) come from several configurations: averaging them mixes, e.g., runs
    of 10 and 100 rounds. Pass ``config_hash=`` to choose."""
    if df.empty or "config_hash" not in df.columns:
        return
    keys = [k for k in SUMMARY_KEYS if k in df.columns]
    cells = df.groupby(keys, sort=True)["config_hash"].unique() if keys else None
    if cells is None:
        return
    for cell, hashes in cells.items():
        if len(hashes) < 2:
            continue
        hashes = sorted(map(str, hashes))
        configs = {}
        for h in hashes:
            try:
                configs[h] = _flat(read_manifest(results_dir, h).get("config", {}))
            except (OSError, ValueError):
                configs[h] = {}
        names = sorted({k for c in configs.values() for k in c} - {"results_dir"})
        differ = [k for k in names if len({json.dumps(c.get(k), sort_keys=True, default=str)
                                           for c in configs.values()}) > 1]
        shown = ", ".join(f"{h} ({', '.join(f'{k}={configs[h].get(k)!r}' for k in differ[:4])})" for h in hashes)
        where = ", ".join(f"{k}={v!r}" for k, v in zip(keys, cell if isinstance(cell, tuple) else (cell,)))
        warnings.warn(f"load({str(results_dir)!r}): the rows of {where} come from {len(hashes)} configurations: "
                      f"{shown}; they differ in {', '.join(differ) or 'keys no manifest records'}; pass "
                      "config_hash=... to read one", MixedConfigWarning, stacklevel=3)


def _pandas_dtype(t: pa.DataType):
    if pa.types.is_integer(t):
        return "int64"
    if pa.types.is_floating(t):
        return "float64"
    if pa.types.is_boolean(t):
        return "bool"
    return "object"


def _match(col: pd.Series, value: Any) -> pd.Series:
    import pandas as pd

    values = list(value) if isinstance(value, (list, tuple, set, np.ndarray)) else [value]
    if pd.api.types.is_float_dtype(col):
        arr = col.to_numpy()
        mask = np.zeros(len(col), dtype=bool)
        for v in values:
            mask |= np.isclose(arr, float(v), rtol=0.0, atol=1e-9)
        return pd.Series(mask, index=col.index)
    return col.isin(values)


# ---------------------------------------------------------------------- summaries


def final_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The last row (last round, last robot) of every (config_hash, trial)."""
    if df.empty:
        return df
    last = df.sort_values(list(ROW_KEY), kind="stable").groupby(["config_hash", "trial"], sort=True).tail(1)
    return last.reset_index(drop=True)


def summarize(df: pd.DataFrame, by: Sequence[str] = ("planner",)) -> pd.DataFrame:
    """Final normalised entropy and final robots lost per group: mean, 95 % CI half-width, n.

    The CI is :func:`bapp.verdicts.stats.t_interval` over trials, ``t_{0.975, n-1} * sd / sqrt(n)``
    (NaN for one trial).
    """
    import pandas as pd

    last = final_rows(df)
    out = []
    for key, g in last.groupby(list(by), sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        row = dict(zip(by, key))
        n = len(g)
        row["trials"] = n
        for col in ("entropy", "robots_lost"):
            est = t_interval(g[col].to_numpy(dtype=float))
            row[f"{col}_mean"] = est.mean
            row[f"{col}_ci95"] = est.half_width
        out.append(row)
    return pd.DataFrame(out)


def format_summary(summary: pd.DataFrame, by: Sequence[str]) -> str:
    """A plain-text table of :func:`summarize` output."""
    def pm(m, h):
        return f"{m:.3f} ± {h:.3f}" if not math.isnan(h) else f"{m:.3f} ± n/a"

    header = [*by, "trials", "final entropy (95% CI)", "robots lost (95% CI)"]
    rows = [[_fmt(r[k]) for k in by] + [str(r["trials"]), pm(r["entropy_mean"], r["entropy_ci95"]),
            pm(r["robots_lost_mean"], r["robots_lost_ci95"])] for _, r in summary.iterrows()]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(line.rstrip() for line in lines)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def iter_configs(results_dir: str | Path) -> Iterable[tuple[str, dict[str, Any]]]:
    """(config_hash, manifest) of every config stored under ``results_dir``."""
    root = Path(results_dir)
    found = {d.name for d in (root / MANIFEST_DIR).iterdir() if d.is_dir()} if (root / MANIFEST_DIR).is_dir() else set()
    for h in sorted(found | set(_config_dirs(root))):  # a damaged or lost manifest: from the part files
        m = manifest_of(root, h)
        if m is not None:
            yield h, m


#: columns that may tell summary rows apart, in display order
SUMMARY_KEYS = ("experiment", "planner", "lethality", "rows", "cols", "n_robots", "path_length")


def format_reports(reports: Sequence[Any], stored_only: bool = False) -> str:
    """Where the results of some runs are, and final entropy / robots lost per config
    (mean ± 95 % CI), as printed after ``bapp-run``.

    ``reports`` are :class:`bapp.run.runner.RunReport`; ``stored_only``: they say only how many
    trials are stored (jobs that ran elsewhere). Only each run's own trials are summarised.
    """
    import pandas as pd

    lines, frames = [], []
    for r in reports:
        df = load(r.results_dir, config_hash=r.config_hash, columns=["entropy", "robots_lost", *SUMMARY_KEYS])
        frames.append(df[df["trial"] < r.trials])
    if len(reports) == 1:
        r = reports[0]
        counts = (f"{r.completed} of {r.trials} trials stored" if stored_only else
                  f"{r.trials} trials, {r.completed} computed now, {r.skipped} already there"
                  + (f", {len(r.failed)} failed" if r.failed else ""))
        lines.append(f"results: {r.results_dir}  (config {r.config_hash}: {counts})")
    if not frames:
        return "\n".join(lines)
    df = pd.concat(frames, ignore_index=True)
    if df.empty:
        return "\n".join([*lines, "no completed trials to summarise"])
    if len(reports) > 1:
        dirs = sorted({str(r.results_dir) for r in reports})
        lines.append(f"results of {len(reports)} jobs: {', '.join(dirs)}")
    by = ["planner", "lethality"] if len(reports) == 1 else \
        [k for k in SUMMARY_KEYS if k == "planner" or df[k].nunique() > 1]
    lines.append(format_summary(summarize(df, by=by), by))
    lines.extend(load_hints(reports, df))
    return "\n".join(lines)


def _plain_values(values) -> list:
    """Sorted distinct values as plain Python scalars (their repr is what a user types)."""
    out = sorted({v.item() if hasattr(v, "item") else v for v in values})
    return [round(v, 12) if isinstance(v, float) else v for v in out]


def load_hints(reports: Sequence[Any], df: "pd.DataFrame") -> list[str]:
    """The ``load with:`` lines printed after a run: one call per results folder that reads
    back exactly the planners and lethalities of these runs, and runs as pasted into a fresh
    Python (the import included; the filters are those of :func:`load`)."""
    lines = []
    for folder in dict.fromkeys(str(r.results_dir) for r in reports):
        hashes = [r.config_hash for r in reports if str(r.results_dir) == folder]
        rows = df[df["config_hash"].isin(hashes)] if "config_hash" in df.columns else df
        args = [repr(folder)]
        for key in ("planner", "lethality"):
            if key in rows.columns and len(rows):
                vals = _plain_values(rows[key])
                args.append(f"{key}={vals[0]!r}" if len(vals) == 1 else f"{key}={vals!r}")
        lines.append(f"load with: from bapp.results import load; df = load({', '.join(args)})")
    return lines


def tune_objective(df: pd.DataFrame, name: str, weight: float = 1.0) -> float:
    """One number summarising the trials in ``df`` (rows of one config), lower is better.

    * ``entropy_auc``: the normalised map entropy averaged over the rounds of a trial (the
      area under its entropy curve divided by the rounds), then over trials;
    * ``final_entropy``: the entropy after the last round, averaged over trials;
    * ``robots_lost``: the robots lost by the end of a trial, averaged over trials;
    * ``weighted``: ``entropy_auc + weight * (robots lost / robots deployed)``.

    NaN when ``df`` holds no rows (Optuna then records the trial as failed).
    """
    if name not in TUNE_OBJECTIVES:
        raise ValueError(f"tune.objective={name!r}: must be one of {', '.join(TUNE_OBJECTIVES)}")
    if df.empty:
        return math.nan
    rounds = df.groupby(["trial", "round"], sort=True).agg(entropy=("entropy", "first"),
                                                          lost=("robots_lost", "max"), sent=("robot", "size"))
    per_trial = rounds.groupby(level="trial").agg(auc=("entropy", "mean"), lost=("lost", "max"),
                                                  sent=("sent", "sum"))
    final = final_rows(df)["entropy"]
    values = {"entropy_auc": per_trial["auc"].mean(), "final_entropy": final.mean(),
              "robots_lost": per_trial["lost"].mean(),
              "weighted": (per_trial["auc"] + weight * per_trial["lost"] / per_trial["sent"]).mean()}
    return float(values[name])


def stored_objective(report: Any, name: str, weight: float = 1.0) -> float:
    """:func:`tune_objective` of the stored rows of one run (a :class:`bapp.run.runner.RunReport`),
    over the trials it asked for."""
    df = load(report.results_dir, config_hash=report.config_hash,
              columns=["entropy", "robots_lost", "round", "robot", "trial"])
    return tune_objective(df[df["trial"] < report.trials], name, weight)
