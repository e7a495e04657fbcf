"""The figure registry: each figure declares the data it needs and how it is drawn.

    @register_figure("fig3", presets=("fig3",))
    def _fig3(ctx: Context):
        return draw_fig3(ctx.df, ctx.out / "fig3.png")

``presets`` are experiment presets of ``conf/experiment/`` whose rows the figure reads
(``bapp-figures`` runs their missing trials first); ``columns`` are config keys it selects
on that the rows do not carry (:data:`bapp.figures.data.CONFIG_COLUMNS`, filled from the
manifests); ``section`` turns what ``draw`` returned into lines of REPORT.md; ``on_demand``
figures (the claims atlas: long presets) are drawn only when ``--only`` names them. ``bapp-figures``
draws the registered figures in the order they registered, and the report's claims read
the results of the figures they name (see :func:`bapp.figures.report_md.paper_claims`).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

#: the modules that register bapp's figures, in drawing order (a new figure adds its module)
MODULES = ("fig4", "fig3", "fig5", "sensitivity", "ablation", "meanfield", "tuned", "fig1", "animate", "atlas")


@dataclass
class Context:
    """What a figure is drawn from: the output folder, the result rows and the run options."""

    out: Path
    df: Any = None  # the rows of every needed preset (pandas.DataFrame), or None
    quick: bool = False
    seed: int = 0
    margins: Any = None  # the practical margins (report.margins of conf/, overrides applied)


@dataclass(frozen=True)
class FigureSpec:
    name: str
    draw: Callable[[Context], Any]
    presets: tuple = ()
    columns: tuple = ()
    section: Optional[Callable[[Any, Context], list]] = None
    on_demand: bool = False  # left out of a plain ``bapp-figures``; drawn when ``--only`` names it


_FIGURES: dict[str, FigureSpec] = {}


def register_figure(name: str, *, presets=(), columns=(), section=None, on_demand: bool = False):
    """Decorator: register ``draw(ctx)`` as the figure ``name``."""

    def register(draw):
        _FIGURES[name] = FigureSpec(name, draw, tuple(presets), tuple(columns), section, bool(on_demand))
        return draw

    return register


def figures() -> list[FigureSpec]:
    """Every registered figure, in drawing order."""
    for m in MODULES:
        importlib.import_module(f"bapp.figures.{m}")
    return list(_FIGURES.values())
