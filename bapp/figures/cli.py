"""``bapp-figures``: run what is missing, draw every figure, write REPORT.md.

    bapp-figures                      # full scale -> outputs/figures (results in outputs/results)
    bapp-figures --quick              # reduced scale -> outputs/figures-quick (own results dir)
    bapp-figures --no-run             # draw from the results on disk only
    bapp-figures --only fig3,fig4     # a subset of the registered figures (bapp.figures.registry)
    bapp-figures --only atlas         # the claims atlas: on demand only, never in the default set
    bapp-figures curves RESULTS_DIR   # entropy and robots-lost curves of any results folder

Only the rows of the config hashes the current code and presets compute are read
(``bapp.run.sweep.expected_hashes``), and of each only the requested number of trials, so stale
rows of an older version or of the quick scale never leak into a figure (``--all-rows``
reads everything).

Data are produced by the runner (``python -m bapp.cli -m experiment=<preset> ...``), which
computes only the trials not yet in the results directory; the figures are then drawn from
the Parquet rows alone (Fig. 4 is pure theory; Fig. 1 and the animation record one mission).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from bapp.figures.data import (MissingDataError, RunnerFailed, attach_config, companions, folder_summary, load,
                               run_experiment)
from bapp.figures.registry import Context, figures

#: the reduced scale of ``--quick`` (make figures-quick, under 3 minutes on 2 cores), per
#: experiment preset. It is a property of this command, not of the experiments: the presets
#: of conf/experiment/ stay the paper's scale, and ``bapp-run`` never sees these overrides.
QUICK = {
    "fig3": ["trials=3", "rounds=20"],
    "fig3_tuned": ["trials=3", "rounds=20"],  # the fig3 scale: its trials pair with fig3's
    "fig5a": ["trials=2", "rounds=8"],
    "fig5b": ["trials=2", "rounds=8"],
    "sensitivity": ["trials=2", "rounds=12", "world.density=0.1,0.3", "robots.explorer_malfunction=0.01,0.1"],
    "ablation_tid": ["trials=2", "rounds=20"],
    "ablation_sig": ["trials=2", "rounds=20"],
    # 5 trials: the fewest paired trials that can count as significant (MIN_SIGNIFICANT_N)
    "meanfield": ["trials=5", "rounds=20"],
    "fig5a_long": ["trials=2", "rounds=40"],
}


def _log(msg: str) -> None:
    print(f"[bapp-figures] {msg}", file=sys.stderr, flush=True)


def _argv(preset: str, results_dir, quick: bool, extra: list[str]) -> list[str]:
    """The runner's command line of the experiment ``preset`` (its sweep is in the preset)."""
    return ["-m", f"+experiment={preset}", f"results_dir={Path(results_dir).resolve()}",
            *(QUICK.get(preset, []) if quick else []), *extra]


def produce(presets, results_dir, quick: bool, extra: list[str], error_log=None) -> None:
    """Run the missing trials of each preset (:func:`bapp.figures.data.run_experiment`)."""
    for preset in presets:
        run_experiment(preset, results_dir, _argv(preset, results_dir, quick, extra)[3:], error_log=error_log)


def expected(presets, results_dir, quick: bool, extra: list[str]) -> dict:
    """config hash -> job info (trials, ...) of the current configs of these presets.

    Through ``bapp.run.sweep.expected_hashes``: the figures then read exactly these configs' rows,
    never stale rows of an older code version or of another scale in the same folder.
    """
    from bapp.run.sweep import expected_hashes

    out: dict = {}
    for preset in presets:
        argv = _argv(preset, results_dir, quick, extra)
        try:
            out.update(expected_hashes(argv))
        except ValueError as exc:
            print(f"bapp-figures: error: the runner refuses {' '.join(argv)}: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
    return out


def load_expected(results_dir, jobs: dict):
    """The rows of exactly the expected config hashes and their first ``trials`` trials, and
    those of every other registered planner run in the same cells (a plug-in's, see
    :func:`bapp.figures.data.companions`)."""
    more, notes = companions(results_dir, jobs)
    for note in notes:
        _log(f"note: {note}")
    jobs = {**jobs, **more}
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


#: how to produce the trials of an on-demand figure
ON_DEMAND_COMMANDS = {"atlas": "make atlas", "fig5_long": "bapp-figures --only fig5_long"}


def on_disk(spec, results_dir, quick: bool, extra: list[str]) -> tuple[bool, str]:
    """Are all trials of an on-demand figure's presets on disk? And a line saying what is missing."""
    from bapp.results import iter_configs
    from bapp.run.store import done_trials

    cmd = (f"bapp-figures --quick --only {spec.name}" if quick
           else ON_DEMAND_COMMANDS.get(spec.name, f"bapp-figures --only {spec.name}"))
    tail = f"; `{cmd}` runs them, and the next `bapp-figures` then includes it"
    # composing every job of a large preset takes a while: first a cheap look for any of its rows
    stored = {m.get("config", {}).get("experiment") for _, m in iter_configs(results_dir)}
    if not stored & set(spec.presets):
        return False, f"`{spec.name}` (presets {', '.join(spec.presets)}): no trials on disk" + tail
    jobs = expected(spec.presets, results_dir, quick, extra)
    done = sum(len(done_trials(results_dir, h)) >= j["trials"] for h, j in jobs.items())
    return done == len(jobs), (f"`{spec.name}` (presets {', '.join(spec.presets)}): {done} of {len(jobs)} "
                               "configurations complete on disk" + tail)


def check_overrides(extra: list[str], preset: str | None, results_dir, quick: bool) -> str | None:
    """The runner's one-line refusal of the extra overrides (a misspelt key, a value out of
    range), or None: composed with ``preset`` as the figures will compose it (the same command
    line, so inside :func:`bapp.run.sweep.composed_once` it is composed once), or on their own
    when no chosen figure reads a preset. Checked before anything else: ``--no-run`` on a
    missing folder, or a figure that reads no preset, would otherwise never look at them."""
    if not extra:
        return None
    from bapp.run.sweep import Refused, compose_jobs

    argv = _argv(preset, results_dir, quick, extra) if preset else ["-m", *extra]
    try:
        compose_jobs(argv, every=True, check_dirs=False)
    except Refused as exc:
        return f"experiment={preset}: {exc}" if preset else str(exc)
    return None


def _number(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def main(argv=None) -> int:
    """bapp-figures: a damaged or foreign file under --results is one named warning line each,
    worded as bapp-run words it."""
    from bapp.run import interrupts, runner
    from bapp.run.errors import one_line_warnings
    from bapp.run.sweep import composed_once

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["curves"]:  # the curves of any results folder (bapp.figures.curves): no preset, no run
        from bapp.figures.curves import main as curves_main

        with one_line_warnings("bapp-figures"):
            return curves_main(argv[1:])
    handlers = interrupts.terminate_raises()  # SIGTERM (a scheduler's stop) is handled like Ctrl-C
    try:
        # one composition per preset: it runs the jobs, then reads exactly their config hashes
        with one_line_warnings("bapp-figures"), composed_once():
            return _main(argv)
    except KeyboardInterrupt as exc:
        interrupts.stay_deaf()
        print("bapp-figures: interrupted; finished trials are kept; run the same command again to resume",
              file=sys.stderr)
        return interrupts.exit_code(exc)
    finally:
        runner.shutdown_pool(terminate=True)  # the workers kept across the presets' jobs are idle now
        interrupts.restore(handlers)


def _main(argv=None) -> int:
    from bapp.run.errors import OneLineArgumentParser

    ap = OneLineArgumentParser(prog="bapp-figures", description=__doc__.split("\n\n")[0],
                               epilog="bapp-figures curves RESULTS_DIR [--out DIR] [column=value ...] draws the "
                               "entropy and robots-lost curves of any results folder, one line per configuration "
                               "(bapp-figures curves --help).")
    ap.add_argument("--quick", action="store_true", help="reduced scale into outputs/figures-quick")
    ap.add_argument("--out", default=None, help="figure folder (default outputs/figures[-quick])")
    ap.add_argument("--results", default=None, help="results dir (default outputs/results, or <out>/results with --quick)")
    ap.add_argument("--no-run", action="store_true", help="do not call the runner; draw from what is on disk")
    ap.add_argument(
        "--all-rows", action="store_true",
        help="read every row under --results, not only the current configs' hashes "
        "(rows of other code versions or scales may then make a cell ambiguous)",
    )
    specs = figures()
    names = [f.name for f in specs]
    default = [f.name for f in specs if not f.on_demand]
    ap.add_argument("--only", default=None,
                    help=f"comma list of {', '.join(names)} (default: all but {', '.join(sorted(set(names) - set(default)))}, "
                    "which join when their trials are all on disk)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the Fig. 1 / animation mission")
    ap.add_argument("overrides", nargs="*", help="extra runner overrides (e.g. workers=2)")
    args = ap.parse_intermixed_args(argv)

    out = Path(args.out or ("outputs/figures-quick" if args.quick else "outputs/figures"))
    results = Path(args.results or (out / "results" if args.quick else "outputs/results"))
    only = [s.strip() for s in (args.only or ",".join(default)).split(",") if s.strip()]
    unknown = [s for s in only if s not in names]
    if unknown:
        ap.error(f"--only: unknown figure(s) {', '.join(unknown)}; allowed: {', '.join(names)}")
    first = next((p for f in specs if f.name in only for p in f.presets), None)
    problem = check_overrides(args.overrides, first, results, args.quick)
    if problem:
        print(f"bapp-figures: error: {problem}", file=sys.stderr)
        return 2
    try:  # report.margins of conf/, with report.margins.<metric>=<value> among the overrides on top
        from bapp.figures.report_md import conf_margins

        margins = conf_margins({o.split("=", 1)[0][len("report.margins."):]: _number(o.split("=", 1)[1])
                                for o in args.overrides if o.startswith("report.margins.") and "=" in o})
    except ValueError as exc:
        print(f"bapp-figures: error: {exc}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()

    on_demand_notes = []
    if args.only is None:  # the default set: an on-demand figure joins when its trials are all on disk
        for f in specs:
            if f.on_demand:
                complete, note = on_disk(f, results, args.quick, args.overrides)
                if complete:
                    only.append(f.name)
                else:
                    on_demand_notes.append(note)
    chosen = [f for f in specs if f.name in only]
    ran = [f for f in chosen if not f.on_demand or args.only is not None]
    presets = list(dict.fromkeys(p for f in chosen for p in f.presets))
    if presets and not args.no_run:
        try:
            produce(list(dict.fromkeys(p for f in ran for p in f.presets)), results, args.quick, args.overrides,
                    error_log=out / "failed-trials.log")
        except RunnerFailed as exc:  # the runner printed why; nothing is drawn from a half-run sweep
            print(f"bapp-figures: error: {exc}", file=sys.stderr)
            return exc.code

    from bapp.figures import context, report, report_md

    df = None
    if presets:
        if not results.is_dir():  # only reachable with --no-run: the runner would have made it
            print(f"bapp-figures: error: --results {str(results)!r} does not exist; run the experiments "
                  "first (bapp-figures without --no-run does)", file=sys.stderr)
            return 1
        df = load(results) if args.all_rows else load_expected(results, expected(presets, results, args.quick, args.overrides))
        from bapp.run.store import report_strays

        report_strays(results)  # files under --results that are not part of the dataset
        from bapp.figures.data import CONFIG_COLUMNS

        shown = [c for c in report.CONFIG_KEYS if c in CONFIG_COLUMNS]  # the report's config tables
        df = attach_config(df, results, list(dict.fromkeys([*(c for f in chosen for c in f.columns), *shown])))
    ctx = Context(out=out, df=df, quick=args.quick, seed=args.seed, margins=margins)
    failures, drawn = [], {}
    for f in chosen:
        t = time.time()
        try:
            drawn[f.name] = f.draw(ctx)
        except MissingDataError as exc:
            if df is not None and f.presets and "no results for the cell" in str(exc):
                exc = MissingDataError(f"{exc}; the folder {results} holds {folder_summary(results)}")
            failures.append(f"{f.name}: {exc}")
            _log(f"{f.name}: MISSING DATA: {exc}")
            continue
        _log(f"{f.name}: done in {time.time() - t:.1f} s")

    extra = [line for f in chosen if f.section is not None and f.name in drawn for line in f.section(drawn[f.name], ctx)]
    if df is not None:
        extra += context.failure_context(df)
        extra += context.modulation_context(df)
        from bapp.figures.decide import calibration_lines, _calibration

        extra += ["", "## How often these verdicts are wrong", ""] + calibration_lines(_calibration())
    if on_demand_notes:
        extra += ["", "## Not in this report", ""] + [f"- {n}" for n in on_demand_notes]
    if failures:
        extra += ["", "## Missing data", ""] + [f"- {f}" for f in failures]
    grid = drawn.get("fig4")
    if df is not None or grid is not None:
        # only on-demand figures chosen (the atlas): their sections, not the paper claims as missing data
        paper = any(n in only for n in ("fig3", "fig4", "fig5", "fig5_long"))
        claims = report_md.paper_claims(df if "fig3" in only else None, grid, df if "fig5" in only else None,
                                     df if "fig5_long" in only else None, margins=margins) if paper else []
        if paper:
            extra = context.changes_section(claims, df) + extra
        report_md.write_report(out / "REPORT.md", claims, extra, margins=margins)
        _log(f"wrote {out / 'REPORT.md'}")
    _log(f"all done in {time.time() - t0:.1f} s -> {out}")
    return 1 if failures else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
