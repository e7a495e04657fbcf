"""Entropy and robots-lost curves of any results folder: one line per configuration.

The paper's figures read the configurations of their presets; these curves read whatever a
folder holds (your own ``bapp-run`` sweep, a preset, or a mix), optionally filtered:

    bapp-figures curves outputs/results                          # every configuration
    bapp-figures curves outputs/results planner=sig,tid lethality=0.9 --out plots

    >>> from bapp.figures.curves import plot_curves                          # doctest: +SKIP
    >>> fig = plot_curves("outputs/results", filters={"lethality": 0.9})    # doctest: +SKIP
    >>> fig.savefig("curves.png")                                          # doctest: +SKIP

Left panel: the normalised map entropy after each round (1 before the first round); right
panel: the robots lost so far. Each line is the mean over a configuration's trials with its
95 % t band (no band with one trial). A line is labelled by the keys that tell the plotted
configurations apart (the planner always), read from the rows and, when the rows cannot tell
two configurations apart, from their manifests.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import pandas as pd

from bapp.figures import style
from bapp.figures.data import (CONFIG_COLUMNS, MissingDataError, _match, attach_config, curve_matrix,
                               folder_summary, load)

#: the columns that may label a line, in the order a label lists them (one value per configuration)
LABEL_KEYS = ("experiment", "planner", "lethality", "rows", "cols", "n_robots", "path_length")
#: the round-level columns the two panels draw, their y labels and their value before round 1
PANELS = (("entropy", "normalised map entropy", 1.0), ("robots_lost", "robots lost so far", 0.0))


def load_curves(source, filters: Optional[Mapping[str, Any]] = None) -> tuple[pd.DataFrame, Optional[Path]]:
    """The rows to plot and the folder they came from (None for a DataFrame given).

    ``filters`` map a result column (``planner``, ``lethality``, ``rows``, ...) or a config
    column of :data:`bapp.figures.data.CONFIG_COLUMNS` (``density``, ...) to a value or a list
    of values (any of). Raises :class:`MissingDataError` for a missing folder, an unknown
    filter key or no rows left, in one line.
    """
    filters = dict(filters or {})
    folder = None
    config_keys = [k for k in filters if k in CONFIG_COLUMNS]
    if isinstance(source, pd.DataFrame):
        df = source
    else:
        folder = Path(source)
        if folder.exists() and not folder.is_dir():
            raise MissingDataError(f"results_dir={str(folder)!r}: not a folder; allowed: a results folder "
                                   "written by bapp-run")
        row_filters = {k: v for k, v in filters.items() if k not in CONFIG_COLUMNS}
        try:
            df = load(folder, columns=["entropy", "robots_lost", *LABEL_KEYS], **row_filters)
        except ValueError as exc:  # an unknown filter column: the reader names the allowed ones
            raise MissingDataError(f"{' '.join(str(exc).split())}; or one of {', '.join(CONFIG_COLUMNS)}") from None
        if df.empty and row_filters:
            raise MissingDataError(f"results_dir={str(folder)!r}: no result rows match {_describe(row_filters)}; "
                                   f"the folder holds {folder_summary(folder)}")
        if df.empty:
            raise MissingDataError(f"results_dir={str(folder)!r}: no result rows; run bapp-run with "
                                   f"results_dir={folder} first")
        df = attach_config(df, folder, config_keys)
    for k in [k for k in filters if k not in df.columns]:
        raise MissingDataError(f"{k}: not a column of these rows; allowed: {', '.join(map(str, df.columns))}")
    for k, v in filters.items():  # the reader filtered its own columns already; a DataFrame is filtered here
        values = list(v) if isinstance(v, (list, tuple, set)) else [v]
        mask = np.zeros(len(df), dtype=bool)
        for one in values:
            mask |= np.asarray(_match(df[k], one), dtype=bool)
        df = df[mask]
    for need in ("config_hash", "trial", "round", "entropy", "robots_lost"):
        if need not in df.columns:
            raise MissingDataError(f"the rows lack the column {need}; present: {', '.join(map(str, df.columns))}")
    if df.empty:
        where = f"; the folder holds {folder_summary(folder)}" if folder is not None else ""
        raise MissingDataError(f"no result rows match {_describe(filters)}{where}" if filters
                               else "no result rows to plot")
    return df.reset_index(drop=True), folder


def _describe(filters: Mapping[str, Any]) -> str:
    return " ".join(f"{k}={v}" for k, v in filters.items())


def _plain(v):
    v = v.item() if hasattr(v, "item") else v
    return f"{v:g}" if isinstance(v, float) else str(v)


def line_labels(df: pd.DataFrame, by: Optional[Sequence[str]] = None, folder: Optional[Path] = None) -> dict[str, str]:
    """config hash -> the label of its line, in drawing order (bapp's planners first).

    ``by``: the columns a label names; default, the planner and every :data:`LABEL_KEYS`
    column whose value differs between the configurations. Configurations the label cannot
    tell apart get the config keys they differ in (from their manifests in ``folder``), or
    their hash.
    """
    first = df.groupby("config_hash", sort=True).first()
    if by is None:
        by = [k for k in LABEL_KEYS if k in first.columns and (k == "planner" or first[k].nunique() > 1)]
    missing = [k for k in by if k not in first.columns]
    if missing:
        raise MissingDataError(f"by={','.join(by)}: {', '.join(missing)} not a column of these rows; allowed: "
                               f"{', '.join(c for c in first.columns if c not in ('trial', 'round', 'robot'))}")
    labels = {h: ", ".join(f"{k}={_plain(row[k])}" if k != "planner" else str(row[k]) for k in by) or h
              for h, row in first.iterrows()}
    groups: dict[str, list[str]] = {}
    for h, label in labels.items():
        groups.setdefault(label, []).append(h)
    for label, hashes in groups.items():
        if len(hashes) > 1:
            extra = _differing(hashes, folder)
            for h in hashes:
                labels[h] = f"{label}, {extra[h]}" if label else extra[h]
    order = {p: i for i, p in enumerate(style.ordered(first["planner"].astype(str)))} if "planner" in first else {}
    keyed = sorted(labels, key=lambda h: (order.get(str(first.loc[h, "planner"]), 0) if order else 0, labels[h]))
    return {h: labels[h] for h in keyed}


def _differing(hashes: Sequence[str], folder: Optional[Path]) -> dict[str, str]:
    """hash -> ``key=value, ...`` of the config keys (at most 3) these configurations differ in;
    the hash itself where no manifest says."""
    from bapp.results import _flat
    from bapp.run.store import read_manifest

    configs = {}
    for h in hashes:
        try:
            configs[h] = _flat(read_manifest(folder, h).get("config", {})) if folder is not None else {}
        except (OSError, ValueError):
            configs[h] = {}
    names = sorted({k for c in configs.values() for k in c} - {"results_dir", "experiment"})
    differ = [k for k in names if len({json.dumps(c.get(k), sort_keys=True, default=str) for c in configs.values()}) > 1]
    if not differ or any(not c for c in configs.values()):
        return {h: h for h in hashes}
    return {h: ", ".join(f"{k}={configs[h].get(k)}" for k in differ[:3]) for h in hashes}


def plot_curves(source, by: Optional[Sequence[str]] = None, *, filters: Optional[Mapping[str, Any]] = None,
                out=None, title: Optional[str] = None):
    """Draw the entropy-vs-rounds and robots-lost-vs-rounds curves of a results folder.

    ``source``: a results folder (``results_dir`` of ``bapp-run``) or a DataFrame of its rows
    (``bapp.results.load``). ``by``: the columns that label a line (default: those that differ,
    see :func:`line_labels`); there is one line per configuration (config hash) whatever
    ``by`` is. ``filters``: column=value(s), see :func:`load_curves`. ``out``: also save the
    figure there as PNG and PDF (:func:`bapp.figures.style.save`; the suffix is ignored).

    Returns the matplotlib Figure (two panels; each line's ``gid`` is its config hash).
    Raises :class:`bapp.figures.data.MissingDataError` (one line) when there is nothing to plot.
    """
    df, folder = load_curves(source, filters)
    labels = line_labels(df, by, folder)
    planners = df.groupby("config_hash")["planner"].first().astype(str) if "planner" in df.columns else None
    own_colours = planners is not None and planners.nunique() == len(labels)  # one line per planner
    cycle = [f"C{i % 10}" for i in range(len(labels))]
    fig, axes = style.new_figure(1, 2, (10.0, 4.2))
    for i, (h, label) in enumerate(labels.items()):
        cell = df[df["config_hash"] == h]
        colour = style.planner_color(planners[h]) if own_colours else cycle[i]
        n = int(cell["trial"].nunique())
        for ax, (column, _, start) in zip(axes[0], PANELS):
            x, m, _ = curve_matrix(cell, column, f"curves of {label}", start=start)
            line = style.band(ax, x, m, color=colour, label=f"{label} (n={n})")
            line.set_gid(h)
    from matplotlib.ticker import MaxNLocator

    for ax, (_, ylabel, _) in zip(axes[0], PANELS):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("round")
        ax.set_ylabel(ylabel)
    axes[0, 0].set_ylim(0, 1.05)
    axes[0, 1].set_ylim(bottom=0)
    axes[0, 0].legend(loc="upper right", fontsize=7)
    n_conf = len(labels)
    fig.suptitle(title or (f"{n_conf} configuration{'s' if n_conf != 1 else ''}"
                           + (f" of {folder}" if folder is not None else "") + ": mean and 95 % t band over trials"),
                 fontsize=9)
    fig.tight_layout()
    if out is not None:
        style.save(fig, out)  # closes the figure; its artists can still be read
    return fig


def parse_filters(items: Sequence[str]) -> dict[str, Any]:
    """``key=value`` strings of the command line -> filters: ``a,b`` is a list (any of), a
    number is a number, true/false a bool. ValueError (one line) on anything else."""
    out: dict[str, Any] = {}
    for item in items:
        key, eq, raw = item.partition("=")
        if not eq or not key or not raw:
            raise ValueError(f"{item}: not a filter; allowed: column=value or column=a,b (e.g. planner=sig,tid "
                             "lethality=0.9)")
        values = [_scalar(v) for v in raw.split(",") if v != ""]
        out[key] = values if len(values) > 1 else values[0]
    return out


def _scalar(text: str):
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main(argv: Sequence[str]) -> int:
    """``bapp-figures curves RESULTS_DIR [--out DIR] [--by KEYS] [column=value ...]``."""
    import sys

    from bapp.run.errors import OneLineArgumentParser

    ap = OneLineArgumentParser(prog="bapp-figures curves", description=__doc__.split("\n\n")[0],
                               epilog="Filters: column=value or column=a,b (planner, lethality, experiment, rows, "
                               "cols, n_robots, path_length, config_hash, density, ...).")
    ap.add_argument("results_dir", nargs="?", help="a results folder written by bapp-run (its results_dir)")
    ap.add_argument("--out", default="outputs/figures", help="folder of curves.png and curves.pdf (default outputs/figures)")
    ap.add_argument("--name", default="curves", help="file name without suffix (default curves)")
    ap.add_argument("--by", default=None, help="comma list of the columns that label a line (default: those that differ)")
    ap.add_argument("--title", default=None, help="the figure's title")
    ap.add_argument("filters", nargs="*", help="column=value(s) the rows must match, e.g. planner=sig,tid lethality=0.9")
    args = ap.parse_intermixed_args(list(argv))
    if args.results_dir is None:
        ap.error("RESULTS_DIR: missing; allowed: a results folder written by bapp-run (its results_dir), "
                 "e.g. bapp-figures curves outputs/results")
    if "=" in args.results_dir:  # a filter first: argparse took it for the folder
        ap.error(f"{args.results_dir}: the results folder comes first; allowed: bapp-figures curves RESULTS_DIR "
                 "[column=value ...]")
    try:
        filters = parse_filters(args.filters)
        by = [k.strip() for k in args.by.split(",") if k.strip()] if args.by else None
        fig = plot_curves(args.results_dir, by, filters=filters, title=args.title)
    except (MissingDataError, ValueError) as exc:
        print(f"bapp-figures: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    try:
        paths = style.save(fig, Path(args.out) / args.name)
    except OSError as exc:
        print(f"bapp-figures: error: --out={args.out}: cannot write the figure ({type(exc).__name__}: "
              f"{' '.join(str(exc).split())})", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0
