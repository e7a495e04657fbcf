"""`python -m bapp`: one trial of one mission, printed deployment by deployment.

A quick look at the model without Hydra; experiments are run with `bapp-run`.
"""

from __future__ import annotations

import sys

from bapp.model.config import ConfigError, MissionConfig

USAGE = """\
usage: python -m bapp [PLANNER] [KEY=VALUE ...]

One trial (seed 0) of the default mission of bapp.model.config.MissionConfig, printed deployment
by deployment. PLANNER is a registered planner (default sig); each KEY=VALUE changes a key
of the mission, dotted for nested keys, the value read as YAML:

  python -m bapp tid lethality=0.7
  python -m bapp sig grid.rows=12 grid.cols=12 rounds=5 planner.beam_width=16

Experiments (many trials, sweeps, results on disk) are run with bapp-run (bapp-run --help).
"""


def parse(args: list[str]) -> dict:
    """The mission mapping of the command line ``[PLANNER] [KEY=VALUE ...]``; ConfigError on
    anything else."""
    import yaml  # PyYAML, which Hydra's OmegaConf depends on

    data: dict = {"planner": {"name": "sig"}}
    for i, arg in enumerate(args):
        if "=" not in arg:
            if i == 0 and not arg.startswith("-"):
                data["planner"]["name"] = arg
                continue
            raise ConfigError(f"{arg!r}: not a KEY=VALUE override; allowed: [PLANNER] [KEY=VALUE ...] "
                              "(python -m bapp --help)")
        key, value = arg.split("=", 1)
        parts = key.split(".")
        if not all(parts):
            raise ConfigError(f"{arg!r}: not a KEY=VALUE override (the key {key!r} has an empty part)")
        try:
            parsed = yaml.safe_load(value) if value else ""
        except yaml.YAMLError as exc:
            raise ConfigError(f"{key}={value}: not a YAML value ({str(exc).splitlines()[0]})") from None
        node = data
        for j, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{key}={value}: {'.'.join(parts[:j + 1])} is not a section")
        node[parts[-1]] = parsed
    return data


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if any(a in ("-h", "--help") for a in args):
        print(USAGE, end="")
        return 0
    try:
        cfg = MissionConfig.from_dict(parse(args))
    except (ConfigError, TypeError) as err:
        print(f"python -m bapp: error: {err}", file=sys.stderr)
        return 2
    try:
        _print_trial(cfg)
    except BrokenPipeError:  # `python -m bapp | head`: the reader left
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def _print_trial(cfg: MissionConfig) -> None:
    from bapp.model.mission import simulate

    print(f"one trial: planner={cfg.planner.name}, {cfg.grid.rows}x{cfg.grid.cols}, lethality={cfg.lethality}, "
          f"T={cfg.path_length}, {cfg.rounds} deployments")
    print(f"{'dep':>4} {'kind':>8} {'alpha':>6} {'len':>4} {'outcome':>8} {'entropy':>8} {'lost':>5} {'brier':>6}")
    for r in simulate(cfg, seed=0, trial=0):
        print(f"{r['round']:>4} {r['kind']:>8} {r['alpha']:>6.2f} {r['path_len']:>4} "
              f"{'failed' if r['failed'] else 'returned':>8} {r['entropy']:>8.4f} {r['robots_lost']:>5} {r['brier']:>6.3f}")


if __name__ == "__main__":
    raise SystemExit(main())
