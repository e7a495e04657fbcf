"""``bapp-figures``: run what is missing, draw every figure, write REPORT.md.

    bapp-figures                      # full scale -> outputs/figures (results in outputs/results)
    bapp-figures --quick              # reduced scale -> outputs/figures-quick (own results dir)
    bapp-figures --no-run             # draw from the results on disk only
    bapp-figures --only fig3,fig4     # a subset (fig1 fig3 fig4 fig5 sensitivity ablation animation)

Only the rows of the config hashes the current code and presets compute are read
(``bapp.sweep.expected_hashes``), and of each only the requested number of trials, so stale
rows of an older version or of the quick scale never leak into a figure (``--all-rows``
reads everything).

Data are produced by the runner (``python -m bapp.cli -m +experiment=<preset> ...``), which
computes only the trials not yet in the results directory; the figures are then drawn from
the Parquet rows alone (Fig. 4 is pure theory; Fig. 1 and the animation record one mission).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bapp.figures.data import MissingDataError, attach_config, load, run_experiment

ALL = ("fig1", "fig3", "fig4", "fig5", "sensitivity", "ablation", "animation")

#: runner invocations per experiment: a list of override lists (one runner call each)
FULL_RUNS = {
    "fig3": [[]],
    "fig5a": [[]],
    "fig5b": [[]],
    "sensitivity": [[]],
    "ablation": [
        ["planner=tid", "planner.alphas=[1.0],[0.25,0.5,0.75,1.0,1.5,2.0,3.0]", "team.hifi_pool=0,20",
         "planner.alpha_schedule=loss"],
        ["planner=sig", "planner.alpha_schedule=loss,fixed", "planner.alphas=[0.25,0.5,0.75,1.0,1.5,2.0,3.0]",
         "team.hifi_pool=20"],
    ],
}
#: the reduced scale of ``--quick`` (make figures-quick, under 3 minutes on 2 cores)
QUICK = {
    "fig3": ["trials=3", "rounds=20"],
    "fig5a": ["trials=2", "rounds=8"],
    "fig5b": ["trials=2", "rounds=8"],
    "sensitivity": ["trials=2", "rounds=12", "world.density=0.1,0.3", "robots.explorer_malfunction=0.01,0.1"],
    "ablation": ["trials=2", "rounds=20"],
}
NEEDS = {
    "fig3": ["fig3"],
    "fig5": ["fig5a", "fig5b"],
    "sensitivity": ["sensitivity"],
    "ablation": ["ablation"],
}
FIG1_QUICK = {"rounds": 3, "path_length": 8, "grid": {"rows": 14, "cols": 14}, "team": {"explorers": 5}}


def _log(msg: str) -> None:
    print(f"[bapp-figures] {msg}", file=sys.stderr, flush=True)


def _argvs(exp: str, quick: bool, extra: list[str]) -> list[list[str]]:
    """The runner overrides of each invocation that produces experiment ``exp``."""
    return [[*over, *(QUICK[exp] if quick else []), *extra] for over in FULL_RUNS[exp]]


def produce(experiments, results_dir, quick: bool, extra: list[str]) -> None:
    for exp in experiments:
        for over in _argvs(exp, quick, extra):
            run_experiment(exp, results_dir, over)


def expected(experiments, results_dir, quick: bool, extra: list[str]) -> dict:
    """config hash -> job info (trials, ...) of the current configs of these experiments.

    Through ``bapp.sweep.expected_hashes``: the figures then read exactly these configs' rows,
    never stale rows of an older code version or of another scale in the same folder.
    """
    from bapp.sweep import expected_hashes

    out: dict = {}
    for exp in experiments:
        for over in _argvs(exp, quick, extra):
            argv = ["-m", f"+experiment={exp}", f"results_dir={Path(results_dir).resolve()}", *over]
            try:
                out.update(expected_hashes(argv))
            except ValueError as exc:
                raise SystemExit(f"bapp-figures: the runner refuses {' '.join(argv)}: {exc}") from None
    return out


def load_expected(results_dir, jobs: dict):
    """The rows of exactly the expected config hashes and their first ``trials`` trials."""
    df = load(results_dir, config_hash=sorted(jobs))
    if df.empty:
        return df
    limit = df["config_hash"].map({h: j["trials"] for h, j in jobs.items()})
    df = df[df["trial"] < limit].reset_index(drop=True)
    done = df.groupby("config_hash")["trial"].nunique().to_dict()
    short = {h: (done.get(h, 0), j["trials"]) for h, j in jobs.items() if done.get(h, 0) < j["trials"]}
    for h, (d, want) in sorted(short.items()):
        j = jobs[h]
        _log(f"note: {j['experiment']} {j['planner']} lethality={j['lethality']:g} n={j['n_robots']} "
             f"({h}): {d} of {want} trials on disk")
    return df


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bapp-figures", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="reduced scale into outputs/figures-quick")
    ap.add_argument("--out", default=None, help="figure folder (default outputs/figures[-quick])")
    ap.add_argument("--results", default=None, help="results dir (default outputs/results, or <out>/results with --quick)")
    ap.add_argument("--no-run", action="store_true", help="do not call the runner; draw from what is on disk")
    ap.add_argument(
        "--all-rows", action="store_true",
        help="read every row under --results, not only the current configs' hashes "
        "(rows of other code versions or scales may then make a cell ambiguous)",
    )
    ap.add_argument("--only", default=",".join(ALL), help=f"comma list of {', '.join(ALL)}")
    ap.add_argument("--seed", type=int, default=0, help="seed of the Fig. 1 / animation mission")
    ap.add_argument("overrides", nargs="*", help="extra runner overrides (e.g. workers=2)")
    args = ap.parse_args(argv)

    out = Path(args.out or ("outputs/figures-quick" if args.quick else "outputs/figures"))
    results = Path(args.results or (out / "results" if args.quick else "outputs/results"))
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in only if s not in ALL]
    if unknown:
        ap.error(f"--only: unknown figure(s) {', '.join(unknown)}; allowed: {', '.join(ALL)}")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()

    exps = [e for name in only for e in NEEDS.get(name, [])]
    if exps and not args.no_run:
        produce(list(dict.fromkeys(exps)), results, args.quick, args.overrides)

    from bapp.figures import report

    df = None
    if exps:
        if args.all_rows:
            df = load(results)
        else:
            jobs = expected(list(dict.fromkeys(exps)), results, args.quick, args.overrides)
            df = load_expected(results, jobs)
        df = attach_config(df, results, ["density", "explorer_malfunction", "hifi_pool", "alpha_schedule",
                                         "alphas", "budget_energy", "team_relocate"])
    failures = []

    def step(name, fn):
        if name not in only:
            return None
        t = time.time()
        try:
            res = fn()
        except MissingDataError as exc:
            failures.append(f"{name}: {exc}")
            _log(f"{name}: MISSING DATA: {exc}")
            return None
        _log(f"{name}: done in {time.time() - t:.1f} s")
        return res

    from bapp.figures import ablation, fig3, fig4, fig5, sensitivity

    grid = None
    if "fig4" in only:
        _, grid = step("fig4", lambda: fig4.draw_fig4(out / "fig4.png"))
    step("fig3", lambda: fig3.draw_fig3(df, out / "fig3.png"))
    step("fig5", lambda: fig5.draw_fig5(df, out / "fig5.png"))
    sens = step("sensitivity", lambda: sensitivity.draw_sensitivity(df, out / "sensitivity.png"))
    abl = step("ablation", lambda: ablation.draw_ablation(df, out / "ablation.png"))

    def _fig1():
        from bapp.figures.fig1 import fig1_from_mission

        return fig1_from_mission(out / "fig1.png", seed=args.seed, overrides=FIG1_QUICK if args.quick else None)

    step("fig1", _fig1)

    def _anim():
        from bapp.figures import animate

        a = [f"--out={out / 'animation.gif'}", f"--seed={args.seed}"]
        if args.quick:
            a += ["--rounds=4", "grid.rows=14", "grid.cols=14", "team.explorers=5", "path_length=8"]
        return animate.main(a)

    step("animation", _anim)

    extra = []
    if sens is not None:
        extra += sensitivity.report_section(sens[1])
    if abl is not None:
        extra += ablation.report_section(df)
    if df is not None:
        extra += report.failure_context(df)
    if failures:
        extra += ["", "## Missing data", ""] + [f"- {f}" for f in failures]
    if df is not None or grid is not None:
        claims = report.paper_claims(df if "fig3" in only else None, grid, df if "fig5" in only else None)
        report.write_report(out / "REPORT.md", claims, extra)
        _log(f"wrote {out / 'REPORT.md'}")
    _log(f"all done in {time.time() - t0:.1f} s -> {out}")
    return 1 if failures else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
