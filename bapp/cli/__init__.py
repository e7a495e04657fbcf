"""The command line: ``bapp-run`` (:mod:`bapp.cli.run`) and its Ctrl-C-safe console wrapper
(:mod:`bapp.cli._entry`).

The top layer: it may import every other part of bapp, and nothing imports it. This package
itself stays light (no Hydra): ``python -m bapp.cli`` spawns worker processes that import it.
"""

from __future__ import annotations

from typing import Optional


def main(argv: Optional[list[str]] = None) -> int:
    """``bapp-run`` with the arguments ``argv`` (default: the command line); the exit code."""
    from bapp.cli.run import main as run_main

    return run_main(argv)
