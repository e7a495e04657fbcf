"""`python -m bapp`: one single-robot trial with the default mission, printed per deployment.

A quick look at the model without Hydra; experiments are run with `bapp-run`.
"""

from __future__ import annotations

import sys

from .config import ConfigError, MissionConfig
from .mission import simulate


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    planner = args[0] if args else "sig"
    try:
        cfg = MissionConfig.from_dict({"planner": {"name": planner}})
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"one trial: planner={planner}, {cfg.grid.rows}x{cfg.grid.cols}, lethality={cfg.lethality}, "
          f"T={cfg.path_length}, {cfg.rounds} deployments")
    print(f"{'dep':>4} {'kind':>8} {'alpha':>6} {'len':>4} {'outcome':>8} {'entropy':>8} {'lost':>5} {'brier':>6}")
    for r in simulate(cfg, seed=0, trial=0):
        print(f"{r['round']:>4} {r['kind']:>8} {r['alpha']:>6.2f} {r['path_len']:>4} "
              f"{'failed' if r['failed'] else 'returned':>8} {r['entropy']:>8.4f} {r['robots_lost']:>5} {r['brier']:>6.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
