"""``bapp-decide``: run a preset's trials in batches until every claim's comparisons are decided.

    bapp-decide experiment=fig3
    bapp-decide experiment=atlas decide.max_trials=400
    bapp-decide experiment=fig5a workers=2 results_dir=outputs/results

It takes the overrides of ``bapp-run`` (launchers included). Each batch goes through the runner,
so trial i stays trial i and finished trials are reused: under Hydra's basic launcher through
:func:`bapp.run.runner.run` in this process, under any other (SLURM, Ray, joblib) through
``python -m bapp.cli -m ...`` with that launcher. Looks (:class:`bapp.verdicts.Schedule`): the
preset's trials (or ``decide.first_trials``), doubling up to ``decide.max_trials``. After each
look it recomputes every claim's comparisons with the engine's anytime-valid tests (tests by
betting, :mod:`bapp.verdicts`: their error rates hold at any look and under a later, larger
``decide.max_trials``), freezes those that are decided, and runs the next look only for the
configurations an undecided comparison needs, plus two kinds of decided ones: those of an
undecided claim whose comparisons are all decided (its within-δ ones run on), and, on the atlas,
those of a decided cell whose verdict the across-cell control (e-BH) does not keep yet. It stops
when nothing needs more trials or at the last look, and writes ``REPORT.md`` and
``verdicts.json`` to ``decide.out`` (default ``outputs/decide/<experiment>``). Run again, it
finds every trial on disk and computes nothing.

A comparison that no paired trial measures at a look (a level no trial reached) runs no more
trials; it stays undecided, marked not measurable.

Exit codes: 0 done, 1 trials failed or the report could not be written, 2 bad input (one line
naming the key), 130 / 143 interrupted by SIGINT / SIGTERM (finished trials are kept).
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

PROG = "bapp-decide"
#: experiment -> the claims bapp-decide decides on its rows
CLAIM_SETS = {
    "fig3": ("tid_fastest", "sig_safest", "bapp_beats_baselines"),
    "atlas": ("tid_fastest", "sig_safest", "bapp_beats_baselines"),
    "fig5a": ("scaling",),
    "atlas_fig5a": ("scaling",),
    "fig5b": ("budget",),
    "atlas_fig5b": ("budget",),
}
#: a claim added to the fig3 claims when the sweep holds the planner that names it (not the paper's)
EXTRA_CLAIMS = {"learned": "learned_beats"}


def claims_of(experiment: str, jobs) -> tuple:
    """The claims bapp-decide decides for ``experiment`` and its ``jobs``: the preset's own, and on
    fig3's trials ``learned_beats`` when ``planner=learned`` is swept (e.g.
    ``planner=random,std_itp,sig,tid,learned``)."""
    own = CLAIM_SETS[experiment]
    if own[0] in ("scaling", "budget"):
        return own
    planners = {j.resolved["planner"]["name"] for j in jobs}
    return own + tuple(c for p, c in EXTRA_CLAIMS.items() if p in planners)


#: the experiments whose cells' verdicts are controlled as one family by e-BH (atlas_fig5a's
#: speed-up band is read on the rows, not by a test, so it has no e-value)
FDR_EXPERIMENTS = ("atlas", "atlas_fig5b")
#: the experiments whose cells vary a setting (one verdict per claim and cell)
CELL_AXES = {
    "atlas": ("failure_model", "explorer_malfunction", "density", "prior", "lethality"),
    "atlas_fig5a": ("failure_model", "explorer_malfunction"),
    "atlas_fig5b": ("failure_model", "explorer_malfunction"),
}


class BadInput(Exception):
    """One line naming the key, the value and what is allowed."""


class ReportUnwritable(Exception):
    """REPORT.md or verdicts.json could not be written after a look (one line)."""


def _log(msg: str) -> None:
    print(f"[{PROG}] {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------- the plan
@dataclass
class Plan:
    argv: list
    experiment: str
    jobs: list  # bapp.run.sweep.Job, one per configuration
    schedule: object  # bapp.verdicts.Schedule
    margins: dict
    out: Path
    results_dir: Path
    local: bool = True  # Hydra's basic launcher: the runner is called in this process

    @property
    def max_trials(self) -> int:
        return self.schedule.looks[-1]


def plan(argv: list[str]) -> Plan:
    """Compose and validate everything before any trial; BadInput with one line otherwise."""
    from bapp import verdicts
    from bapp.run.sweep import Refused, canonical, compose_jobs

    argv = [a for a in canonical(list(argv)) if a not in ("-m", "--multirun")]
    exps = [a.split("=", 1)[1] for a in argv if a.startswith("experiment=")]
    if not exps:
        raise BadInput(f"experiment: missing; allowed: experiment=<one of {', '.join(CLAIM_SETS)}>")
    if exps[-1] not in CLAIM_SETS:
        raise BadInput(f"experiment={exps[-1]}: bapp-decide has no claims for it; allowed: {', '.join(CLAIM_SETS)}")
    try:
        sweep = compose_jobs(["-m", *argv], every=True)
    except Refused as exc:
        raise BadInput(str(exc)) from None
    from bapp.figures.data import runs_here

    jobs = sweep.jobs
    if not jobs:
        raise BadInput(f"{' '.join(argv)}: composes no job")
    _check_labels(exps[-1], jobs)
    resolved = jobs[0].resolved
    dec = resolved.get("decide", {}) or {}
    try:
        margins = verdicts.check_margins(resolved.get("report", {}).get("margins", {}) or {})
        first = dec.get("first_trials")
        first = jobs[0].trials if first is None else first
        schedule = verdicts.Schedule.doubling(first, dec.get("max_trials"))
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    out = Path(dec.get("out") or f"outputs/decide/{exps[-1]}").expanduser()
    from bapp.model.config import ConfigError
    from bapp.run.io import check_writable

    try:  # before any trial: a report that cannot be written would waste the whole run
        check_writable(out, create=True, key="decide.out")
    except ConfigError as exc:
        raise BadInput(str(exc)) from None
    return Plan(argv, exps[-1], jobs, schedule, margins, out, jobs[0].results_dir,
                local=runs_here(sweep))


#: what every cell of a claim set compares (by its first claim): the planners of the Fig. 3
#: claims, the team sizes of the Fig. 5 claims (report.claim_scaling, report.claim_budget)
_TEAMS = ("team.explorers", lambda j: j.resolved["team"]["explorers"], (3, 5, 7, 15))
NEEDED = {"tid_fastest": ("planner", lambda j: j.resolved["planner"]["name"], ("random", "sig", "std_itp", "tid")),
          "scaling": _TEAMS, "budget": _TEAMS}


def _check_labels(experiment: str, jobs) -> None:
    """Refuse, before any trial, a sweep narrowed so that a claim lacks one of its labels."""
    key, label_of, want = NEEDED[CLAIM_SETS[experiment][0]]
    have = {label_of(j) for j in jobs}
    missing = [w for w in want if w not in have]
    if missing:
        raise BadInput(f"{key}={','.join(map(str, sorted(have)))}: the claims of experiment={experiment} "
                       f"compare {key} {', '.join(map(str, want))} in every cell; allowed: a sweep over all of them "
                       f"(the preset's own; missing: {', '.join(map(str, missing))})")


# ---------------------------------------------------------------------- claims on the rows
@dataclass
class ClaimCell:
    """One claim in one cell: the claim function on that cell's rows, and how a comparison's
    labels map to configurations."""

    claim: str
    setting: dict
    evaluate: Callable  # df -> report.Claim
    hash_of: Callable  # (comparison key, label) -> config hash
    frozen: dict = field(default_factory=dict)  # comparison key -> sequential Comparison (decided: fixed)
    decided: dict = field(default_factory=dict)  # comparison key -> outcome once decided
    fixed: Optional[object] = None  # the claim at the first look (the fixed-trial rule)
    last: Optional[object] = None  # the claim at the latest look
    decision: Optional[object] = None  # the sequential decision
    requirements: list = field(default_factory=list)  # with the sequential comparisons
    # undecided comparisons that no paired trial measures at the latest look (a metric no trial
    # reached, such as rounds to 50 % entropy when no trial gets there): more trials of the same
    # settings are not run for them (they stay undecided, "not measurable")
    unmeasured: set = field(default_factory=set)
    ebh: bool = False  # the cell is one of a family controlled by e-BH (FDR_EXPERIMENTS)
    # across-cell control (the experiments of FDR_EXPERIMENTS): the e-values of the three
    # statements on every trial so far, unfrozen (holds, does not hold, no difference)
    running_e: tuple = (1.0, 1.0, 1.0)
    kept: bool = False  # e-BH kept the cell's verdict at some look: the cell stops there
    stop_e: Optional[tuple] = None  # running_e at that look (a stopping time: an e-value)
    settled_late: Optional[object] = None  # the decision the running tests reached for a stuck claim

    @property
    def family_e(self) -> tuple:
        """The cell's e-values in the across-cell family: frozen where it stopped, else the latest."""
        return self.stop_e if self.kept else self.running_e


def _labels(key: str) -> tuple[Optional[float], str, str]:
    """(lambda or None, label b, label a) of a comparison key '[λ=x:]metric:b-a'."""
    parts = key.split(":")
    lam = float(parts[0][2:]) if parts[0].startswith("λ=") else None
    b, a = parts[-1].split("-")
    return lam, b, a


def claim_cells(experiment: str, df, jobs, margins: dict) -> list[ClaimCell]:
    """Every (claim, cell) of ``experiment``'s rows ``df`` (the columns of its cell axes attached)."""
    from bapp.figures import report

    fns = {"tid_fastest": report.claim_tid_fastest, "sig_safest": report.claim_sig_safest,
           "bapp_beats_baselines": report.claim_bapp_beats_baselines, "scaling": report.claim_scaling,
           "budget": report.claim_budget, "learned_beats": report.claim_learned_beats}
    axes = CELL_AXES.get(experiment, ())
    fig3 = CLAIM_SETS[experiment][0] != "scaling" and CLAIM_SETS[experiment][0] != "budget"
    out = []
    groups = [({}, df)] if not axes else [(dict(zip(axes, v if isinstance(v, tuple) else (v,))), g)
                                           for v, g in _groupby(df, list(axes))]
    for setting, cell in groups:
        if fig3:
            hashes = {(str(p), float(l)): str(h) for (p, l, h), _ in cell.groupby(["planner", "lethality", "config_hash"])}
            lams = tuple(sorted(float(x) for x in cell["lethality"].unique()))

            def hash_of(key, label, hashes=hashes):
                lam, _, _ = _labels(key)
                return hashes[(label, lam)]
        else:
            hashes = {str(int(n)): str(h) for (n, h), _ in cell.groupby(["n_robots", "config_hash"])}

            def hash_of(key, label, hashes=hashes):
                return hashes[label]
        for claim in claims_of(experiment, jobs):
            fn = fns[claim]
            if fig3:
                def evaluate(d, fn=fn, lams=lams, setting=setting):
                    return fn(_select(d, setting), lethalities=lams, experiment=experiment, margins=margins)
            else:
                def evaluate(d, fn=fn, setting=setting):
                    return fn(_select(d, setting), experiment=experiment, margins=margins)
            out.append(ClaimCell(claim, setting, evaluate, hash_of, ebh=experiment in FDR_EXPERIMENTS))
    return out


def _prior_labels(df):
    """``df`` with its ``prior`` column as the atlas labels it (:func:`bapp.figures.atlas._prior_label`),
    computed once per distinct value: a look of the atlas selects 216 cells from millions of rows."""
    import numpy as np
    import pandas as pd

    if "prior" not in df.columns or pd.api.types.infer_dtype(df["prior"], skipna=False) == "string":
        return df
    from bapp.figures.atlas import _prior_label

    codes, uniques = pd.factorize(df["prior"], use_na_sentinel=True)
    labels = np.array([_prior_label(u) for u in uniques] + [_prior_label(None)], dtype=object)
    return df.assign(prior=labels[codes])  # code -1 (a missing value): the last label


def _groupby(df, axes):
    return _prior_labels(df).groupby(axes, sort=True)


def _select(df, setting: dict):
    if not setting:
        return df
    d = _prior_labels(df) if "prior" in setting else df
    m = None
    for k, v in setting.items():
        mk = d[k] == v
        m = mk if m is None else m & mk
    return d[m]


# ---------------------------------------------------------------------- one look
def update(cell: ClaimCell, claim) -> None:
    """Fold the claim measured at this look into the cell's state: a decided comparison stays as
    it was at the look that decided it (its tests stop there, so its wealth is an e-value); the
    others are the engine's anytime-valid comparisons on every trial so far."""
    from bapp import verdicts

    reqs = []
    for r in claim.requirements:
        comps = [cell.frozen[c.key] if c.key in cell.decided else c for c in r.comparisons]
        reqs.append(verdicts.Requirement(r.label, tuple(comps), r.mode))
    decision = verdicts.decide(reqs)
    cell.unmeasured = {c.key for r in claim.requirements for c in r.comparisons
                       if c.n == 0 and c.key not in cell.decided}
    for r in reqs:
        for c in r.comparisons:
            cell.frozen[c.key] = c
            if c.key not in cell.decided and c.n > 0 and decision.settled.get(c.key) != verdicts.UNDECIDED:
                cell.decided[c.key] = decision.settled[c.key]
    cell.requirements = reqs
    running = verdicts.decide(claim.requirements)  # every comparison on every trial so far
    if verdicts.verdict_word(decision.verdict) == verdicts.UNDECIDED_CLAIM:
        # every anytime p-value only falls as trials come, so the running ones may decide the
        # claim where the frozen ones could not (a stuck claim's comparisons run on, see
        # needed); the first verdict found this way is kept
        if cell.settled_late is None and verdicts.is_decided(running.verdict):
            cell.settled_late = running
        decision = cell.settled_late or decision
    cell.decision = decision
    cell.last = claim
    cell.running_e = (running.e_holds, running.e_fails, running.e_nodiff)


def stuck(cell: ClaimCell) -> bool:
    """The claim is undecided although every comparison it needs is decided (a comparison no
    trial measures makes the claim read missing data instead): only its comparisons' tests,
    read on more trials (not their frozen outcomes), can decide it. For example one "equivalent
    within δ" advantage among "better" ones, whose Bonferroni over the claim's advantages asks
    for a smaller p-value than the comparison's own."""
    from bapp import verdicts

    keys = [c.key for r in cell.requirements for c in r.comparisons]
    return (cell.decision is not None and verdicts.verdict_word(cell.decision.verdict) == verdicts.UNDECIDED_CLAIM
            and all(k in cell.decided for k in keys))


def decided(cell: ClaimCell) -> bool:
    from bapp import verdicts

    return cell.decision is not None and verdicts.is_decided(cell.decision.verdict)


def across_cells(cells: list[ClaimCell]):
    """e-BH over the cells' family e-values (:func:`bapp.verdicts.ebh_verdicts`)."""
    from bapp import verdicts

    return verdicts.ebh_verdicts([c.decision for c in cells], e=[c.family_e for c in cells])


def keep(cells: list[ClaimCell]) -> int:
    """Stop the decided cells whose verdict e-BH keeps at this look (their e-values freeze here);
    the number newly kept. A decided cell that e-BH does not keep yet runs on: its tests' wealth
    keeps growing when its verdict is right, and the wealth at the look where it is kept, or at
    the last look, is still an e-value (a stopping time of the trials of every cell)."""
    r = across_cells(cells)
    new = 0
    for c, v in zip(cells, r.verdicts):
        if not c.kept and decided(c) and v == c.decision.verdict:
            c.kept, c.stop_e, new = True, c.running_e, new + 1
    return new


def needed(cells: list[ClaimCell]) -> set[str]:
    """Config hashes an undecided comparison needs (one that some paired trial measures: with none
    at this look, the metric is out of reach of these settings, and more trials would only repeat
    that at a far larger cost)."""
    from bapp import verdicts

    out = set()
    for cell in cells:
        # a decided cell that e-BH has not kept yet needs all of its comparisons' trials
        runs_on = cell.ebh and decided(cell) and not cell.kept
        # a stuck claim (see stuck) needs those of its comparisons within δ
        blocked = {k for k, o in cell.decided.items() if verdicts.within(o)} if stuck(cell) else set()
        for r in cell.requirements:
            for c in r.comparisons:
                if (runs_on or c.key not in cell.decided or c.key in blocked) and c.key not in cell.unmeasured:
                    _, b, a = _labels(c.key)
                    out |= {cell.hash_of(c.key, b), cell.hash_of(c.key, a)}
    return out


def undecided_count(cells) -> tuple[int, int, int]:
    """(undecided, all, not measurable) comparisons."""
    total = sum(len(r.comparisons) for c in cells for r in c.requirements)
    return total - sum(len(c.decided) for c in cells), total, sum(len(c.unmeasured) for c in cells)


# ---------------------------------------------------------------------- running trials
def _groups(jobs) -> list[list[str]]:
    """Override lines covering exactly ``jobs``: configurations that differ in one key are
    merged into one command (``key=v1,v2``), repeatedly, so a full product is one command."""
    groups = [{x.split("=", 1)[0]: x.split("=", 1)[1] for x in j.lines if not x.startswith("trials=")}
              for j in jobs]
    changed = True
    while changed and len(groups) > 1:
        changed = False
        for k in sorted({k for g in groups for k in g}):
            merged: dict = {}
            for g in groups:
                rest = tuple(sorted((a, v) for a, v in g.items() if a != k))
                merged.setdefault(rest, []).append(g.get(k))
            plain = all(None not in v and not any(c in x for x in v for c in "[]{}'\"") for v in merged.values())
            if len(merged) < len(groups) and plain:
                # values sorted, so that groups merged on one key compare equal on the next
                groups = [dict(rest, **{k: ",".join(sorted(set(",".join(v).split(","))))}) for rest, v in merged.items()]
                changed = True
    return [[f"{k}={v}" for k, v in g.items()] for g in groups]


def run_trials(jobs, n: int, results_dir, local: bool = True, error_log=None) -> int:
    """Ask the runner for trials 0..n-1 of ``jobs`` (those not on disk); its exit code.

    ``local`` (:func:`bapp.figures.data.runs_here`: Hydra's basic launcher, whose jobs would run
    in this process anyway): :func:`bapp.figures.data.run_jobs` runs them here, on one pool of
    workers kept across the jobs and the looks (288 jobs a look on the atlas). Other launchers
    (SLURM, Ray, joblib) get ``bapp-run -m`` with the look's overrides."""
    from bapp.figures.data import run_jobs, run_runner
    from bapp.run.store import done_trials

    todo = [j for j in jobs if len({t for t in done_trials(j.results_dir, j.config_hash) if t < n}) < n]
    if not todo:
        return 0
    if local:
        return run_jobs(todo, n, error_log, log=_log)
    for lines in _groups(todo):
        cmd = [sys.executable, "-m", "bapp.cli", "-m", *lines, f"trials={n}"]
        _log("running: " + " ".join(cmd[3:]))
        proc = run_runner(cmd)
        if proc.returncode in (130, 143, -2, -15):  # SIGINT / SIGTERM: the runner was interrupted
            _log(f"interrupted (the runner's exit {proc.returncode}); finished trials are kept; "
                 "run the same command again to resume")
            return 130 if proc.returncode in (130, -2) else 143
        if proc.returncode != 0:
            _log(f"the runner failed (exit {proc.returncode}); finished trials are kept; run the same command again")
            return proc.returncode
    return 0


def load_rows(results_dir, jobs, n_of: dict, experiment: str, cache: dict | None = None):
    """The rows of ``jobs``, each config's first ``n_of[hash]`` trials, with the cell axes
    (``prior`` as the atlas labels it). ``cache``: see :func:`bapp.results.load`."""
    from bapp.figures.data import attach_config, load

    df = load(results_dir, cache=cache, config_hash=sorted(n_of))
    if df.empty:
        return df
    df = df[df["trial"] < df["config_hash"].map(n_of)].reset_index(drop=True)
    cols = [c for c in CELL_AXES.get(experiment, ()) if c not in ("lethality",)]
    return _prior_labels(attach_config(df, results_dir, cols))


# ---------------------------------------------------------------------- the command
#: the on-disk format of verdicts.json: 2 = anytime-valid tests by betting (1: t-tests with alpha
#: spending, whose files are not reused). A change of the engine's code within a format is caught
#: by :func:`fingerprint` (finished reports) and :func:`engine_id` (the calibration shown)
FORMAT = 2
#: the verdict engine's own modules (paths under the package; see :func:`engine_id`)
ENGINE_CODE = ("verdicts/__init__.py", "verdicts/stats.py")
#: the modules whose code turns rows into verdicts: a finished report is reused only when none
#: of them changed since it was written (see :func:`fingerprint`)
VERDICT_CODE = ENGINE_CODE + ("figures/decide.py", "figures/report.py", "figures/report_md.py",
                              "figures/stats.py", "figures/data.py", "figures/atlas.py")


def _code_hash(rels):
    """A sha256 over the source of the package files ``rels`` (paths under ``bapp/``)."""
    import hashlib

    import bapp

    root = Path(bapp.__file__).parent
    h = hashlib.sha256()
    for rel in rels:
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes())
    return h


def fingerprint(p: Plan) -> str:
    """What a finished report depends on besides the rows: the configurations (their hashes carry
    the model version and every mission key), the looks, the format, the margins,
    and the code of :data:`VERDICT_CODE`. Trials 0..n-1 of a configuration are the same rows
    whenever they are computed, so with this unchanged and the trials on disk the looks would
    decide the same again."""
    h = _code_hash(VERDICT_CODE)
    h.update(json.dumps({"experiment": p.experiment, "configs": sorted(j.config_hash for j in p.jobs),
                         "looks": list(p.schedule.looks), "format": FORMAT,
                         "margins": {k: float(v) for k, v in p.margins.items()}},
                        sort_keys=True).encode())
    return h.hexdigest()


def finished(p: Plan) -> Optional[dict]:
    """The complete verdicts document in ``p.out`` when it still holds: the same
    :func:`fingerprint`, and every configuration's trials it used still on disk; else None."""
    from bapp.run.store import done_trials

    try:
        doc = json.loads((p.out / "verdicts.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if isinstance(doc, dict) and doc.get("format") != FORMAT:
        _log(f"{p.out / 'verdicts.json'}: written by an older verdict engine (t-tests with alpha spending), "
             "not reused; the verdicts are recomputed from the trials on disk")
        return None
    if not isinstance(doc, dict) or doc.get("complete") is not True or doc.get("fingerprint") != fingerprint(p):
        return None
    n_of = doc.get("trials_of")
    if not isinstance(n_of, dict) or set(n_of) != {j.config_hash for j in p.jobs}:
        return None
    for h, n in n_of.items():
        if not isinstance(n, int) or not set(range(n)) <= done_trials(p.results_dir, h):
            return None
    return doc


def decide_all(p: Plan, run: Optional[Callable] = None, log: Callable = _log) -> dict:
    """Run the looks of ``p``; returns the verdicts document (also written to disk).

    ``run(jobs, n, results_dir)`` computes the missing trials 0..n-1 of ``jobs`` and returns an
    exit code; default :func:`run_trials` (in this process under the basic launcher)."""
    from functools import partial

    if run is None:
        run = partial(run_trials, local=p.local, error_log=p.out / "failed-trials.log")
    prev = finished(p)
    if prev is not None:  # the same command again: nothing to run, nothing to recompute
        log(f"already decided: {p.out / 'verdicts.json'} holds every look of these configurations "
            f"({prev['trials_total']} trials on disk); nothing to compute")
        write(p, prev, None)  # REPORT.md again, with the calibration as it is now
        return prev
    t0 = time.time()
    jobs = {j.config_hash: j for j in p.jobs}
    n_of = {h: 0 for h in jobs}
    active = set(jobs)
    cells: Optional[list[ClaimCell]] = None
    looks_done = 0
    cache: dict = {}  # the part files read at an earlier look (they never change): read once
    for k, n in enumerate(p.schedule.looks):
        code = run([jobs[h] for h in sorted(active)], n, p.results_dir)
        if code:
            raise SystemExit(code)
        for h in active:
            n_of[h] = n
        df = load_rows(p.results_dir, p.jobs, n_of, p.experiment, cache)
        if cells is None:
            cells = claim_cells(p.experiment, df, p.jobs, p.margins)
        for cell in cells:
            claim = cell.evaluate(df)
            if k == 0:
                cell.fixed = claim
            update(cell, claim)
        looks_done = k + 1
        kept = keep(cells) if p.experiment in FDR_EXPERIMENTS else 0
        left, total, unmeasured = undecided_count(cells)
        active = needed(cells)
        log(f"look {k + 1}/{len(p.schedule.looks)} at {n} trials: {left} of {total} comparisons still undecided"
            + (f" ({unmeasured} not measurable: no paired trial has the metric)" if unmeasured else "")
            + (f"; {sum(c.kept for c in cells)} of {len(cells)} cells kept by e-BH (+{kept})"
               if p.experiment in FDR_EXPERIMENTS else "")
            + (f"; {n_stuck} undecided claim(s) with every comparison decided run on"
               if (n_stuck := sum(stuck(c) for c in cells)) else "") + "; "
            + (f"{len(active)} of {len(jobs)} configurations continue" if k + 1 < len(p.schedule.looks) or not active
               else f"the last look: {len(active)} of {len(jobs)} configurations would go on "
                    f"with a larger decide.max_trials, which extends this run")
            + f" ({time.time() - t0:.0f} s)")
        done = not active or k + 1 == len(p.schedule.looks)
        doc = document(p, cells, n_of, looks_done, time.time() - t0, complete=done)
        write(p, doc, cells, quiet=not done)  # after every look: an interrupted run still says where it got
        if done:
            break
    return doc


def _f(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def document(p: Plan, cells, n_of, looks_done, seconds, complete: bool = True) -> dict:
    from bapp import verdicts

    fdr = None
    if p.experiment in FDR_EXPERIMENTS:
        fdr = across_cells(cells)
    entries = []
    for i, c in enumerate(cells):
        hashes = sorted({c.hash_of(x.key, lab) for r in c.requirements for x in r.comparisons
                         for lab in _labels(x.key)[1:]})
        comps = []
        for r in c.requirements:
            for x in r.comparisons:
                lo, hi = x.ci
                comps.append({"key": x.key, "metric": x.metric, "n": x.n, "estimate": _f(x.mean),
                              "confidence_sequence95": [_f(lo), _f(hi)], "margin": _f(x.margin),
                              "bound": _f(x.bound), "p_better": _f(x.p_better), "p_worse": _f(x.p_worse),
                              "p_equivalent": _f(x.p_equiv),
                              "outcome": c.decided.get(x.key, verdicts.MISSING if x.n == 0 else verdicts.UNDECIDED),
                              "measurable": x.key not in c.unmeasured})
        verdict = c.decision.verdict
        if c.claim == "scaling":  # the speed-up band is read on the last look's rows (report.claim_scaling)
            verdict = _scaling_verdict(c)
        entries.append({
            "claim": c.claim, "setting": {k: _plain(v) for k, v in c.setting.items()},
            "verdict": verdict, "verdict_fixed": c.fixed.verdict,
            "verdict_adjusted": fdr.verdicts[i] if fdr is not None else None,
            "trials": {h: n_of[h] for h in hashes}, "comparisons": comps,
        })
    return {"format": FORMAT, "experiment": p.experiment, "looks": list(p.schedule.looks),
            "margins": dict(verdicts.DEFAULT_MARGINS, **p.margins), "guarantee": verdicts.GUARANTEE,
            "looks_run": looks_done, "complete": complete, "seconds": round(seconds, 1),
            "trials_total": int(sum(n_of.values())), "configurations": len(n_of),
            "trials_of": {h: int(n) for h, n in sorted(n_of.items())}, "fingerprint": fingerprint(p),
            "fdr_bound": fdr.bound_text if fdr is not None else None,
            "entries": entries}


def _scaling_verdict(c: ClaimCell) -> str:
    from bapp import verdicts

    if verdicts.verdict_word(c.decision.verdict) in (verdicts.FAILS, verdicts.NO_DIFFERENCE, verdicts.MISSING):
        return c.decision.verdict
    v = c.last.verdict
    return v if v in (verdicts.HOLDS, verdicts.FAILS) else verdicts.UNDECIDED_CLAIM


def _plain(v):
    return v.item() if hasattr(v, "item") else v


def write(p: Plan, doc: dict, cells, quiet: bool = False) -> None:
    from bapp.run.store import write_json_atomic

    text = render(doc)
    try:
        p.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(p.out / "verdicts.json", doc)
        (p.out / "REPORT.md").write_text(text, encoding="utf-8")
    except OSError as exc:  # checked writable before the first trial; the disk filled up or the folder went away
        raise ReportUnwritable(f"decide.out={str(p.out)!r}: cannot write the report ({exc.strerror or type(exc).__name__}); "
                               "finished trials are kept; run the same command again") from None
    if not quiet:
        _log(f"wrote {p.out / 'REPORT.md'} and {p.out / 'verdicts.json'}")


def render(doc: dict, calibration: Optional[dict] = None) -> str:
    """The decided report of one experiment."""
    from bapp import verdicts
    from bapp.figures.report import TITLES, _table
    from bapp.figures.report_md import margins_text
    from bapp.figures.atlas import TEAM_TITLES

    titles = {k: TEAM_TITLES.get(k, TITLES[k]) for k in TITLES if "{" not in TITLES[k] or k in TEAM_TITLES}
    added = [p for p, c in EXTRA_CLAIMS.items() if any(e["claim"] == c for e in doc["entries"])]
    lines = [f"# Decided verdicts: {doc['experiment']}" + "".join(f", with planner={p}" for p in added), "",
             "Generated by `bapp-decide`; a separate, labelled report: the paper presets and `make figures` "
             "keep their 25 trials. Each comparison ran until it was better, worse or equivalent within δ, "
             f"or until {doc['looks'][-1]} trials per configuration; looks at {', '.join(map(str, doc['looks']))} "
             "trials. The comparisons are sequential tests by betting on the paired differences in their "
             "known range (docs/verdicts.md), valid at every look and under a later, larger "
             "`decide.max_trials`. Margins δ (`report.margins`): " + margins_text(doc["margins"]) + ".", "",
             "Guarantee: " + doc.get("guarantee", "") + ".", "",
             ("" if doc.get("complete", True) else f"**In progress (or interrupted): {doc['looks_run']} of "
              f"{len(doc['looks'])} looks run; undecided comparisons may still be decided by the next looks.** ")
             + f"Looks run: {doc['looks_run']}; trials computed or reused: {doc['trials_total']} over "
             f"{doc['configurations']} configurations; time {doc['seconds']:.0f} s.", ""]
    cal = calibration if calibration is not None else _calibration()
    adj = doc.get("fdr_bound") is not None
    head = ["claim", "cell", "verdict at the first look (the report's fixed rule)", "decided verdict"]
    head += ["after e-BH across cells"] if adj else []
    head += ["trials per configuration"]
    rows = []
    for e in doc["entries"]:
        cell = setting_text(e["setting"], doc["experiment"]) or "paper setting"
        tr = sorted(set(e["trials"].values()))
        row = [titles.get(e["claim"], e["claim"]), cell, e["verdict_fixed"], f"**{e['verdict']}**"]
        row += [str(e["verdict_adjusted"])] if adj else []
        row += ["–".join(map(str, (tr[0], tr[-1]))) if len(tr) > 1 else str(tr[0])]
        rows.append(row)
    lines += ["## Verdicts", ""] + _table(rows, head)
    blind = [c["key"] for e in doc["entries"] for c in e["comparisons"] if not c.get("measurable", True)]
    if blind:
        lines += ["", f"Not measurable: {len(blind)} comparison(s) ({', '.join(sorted(set(blind))[:6])}"
                  + (", …" if len(set(blind)) > 6 else "") + ") had no paired trial with the metric at the "
                  "trials run, so no further trials were run for them; they read missing data."]
    if adj:
        decided = sum(verdicts.is_decided(str(e["verdict_adjusted"])) for e in doc["entries"])
        lines += ["", f"Decided cells after e-BH: {decided} of {len(doc['entries'])}. {doc['fdr_bound']}."]
    if len(doc["entries"]) <= 8:
        lines += [""] + [f"- {verdict_sentence(e, titles.get(e['claim'], e['claim']), doc)}" for e in doc["entries"]]
        for e in doc["entries"]:
            lines += ["", f"### {titles.get(e['claim'], e['claim'])}: **{e['verdict']}**", ""]
            crow = []
            for c in e["comparisons"]:
                lo, hi = c["confidence_sequence95"]
                crow.append([c["key"], _g(c["estimate"]) + f" [{_g(lo)}, {_g(hi)}]",
                             f"±{_g(c['margin'])} (range ±{_g(c['bound'])})", str(c["n"]),
                             f"{_g(c['p_better'])} / {_g(c['p_worse'])} / {_g(c['p_equivalent'])}",
                             c["outcome"] if c.get("measurable", True) else f"{c['outcome']}: not measurable"])
            lines += _table(crow, ["comparison (advantage of the claimed winner)", "estimate [95 % confidence sequence]",
                                   "margin δ (range)", "paired trials",
                                   "anytime p: better / worse / equivalent", "outcome"])
    lines += ["", "## How often these verdicts are wrong", ""] + calibration_lines(cal)
    return "\n".join(lines).rstrip() + "\n"


def setting_text(setting: dict, experiment: str) -> str:
    """A cell's setting as the report writes it: the experiment's cell axes in their own order
    (verdicts.json stores the setting with sorted keys), any other key after them."""
    axes = CELL_AXES.get(experiment, ())
    keys = [k for k in axes if k in setting] + sorted(k for k in setting if k not in axes)
    return ", ".join(f"{k} = {setting[k]}" for k in keys)


def verdict_sentence(entry: dict, title: str, doc: dict) -> str:
    """One claim's decided verdict in one sentence (:func:`bapp.figures.report_md.claim_sentence`)."""
    from bapp.figures.report_md import claim_sentence

    tr = sorted(set(entry["trials"].values()))
    trials = str(tr[0]) if len(tr) == 1 else f"{tr[0]}–{tr[-1]}"
    cell = setting_text(entry["setting"], doc["experiment"])
    return claim_sentence(f"{title} ({cell})" if cell else title, entry["verdict"],
                          f"{trials} paired trials per configuration",
                          [(c["metric"], c["margin"], c["n"]) for c in entry["comparisons"]],
                          doc.get("guarantee", ""), where="at the trials run")


def _g(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


CALIBRATION_FILE = Path("outputs/calibration/verdicts.json")


def engine_id() -> str:
    """A short hash of the verdict engine's code (bapp.verdicts): a calibration measured one
    engine, and is shown beside the verdicts of that engine only."""
    return _code_hash(ENGINE_CODE).hexdigest()[:16]


def _calibration() -> Optional[dict]:
    try:
        doc = json.loads(CALIBRATION_FILE.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == FORMAT else None


def calibration_lines(cal: Optional[dict]) -> list[str]:
    if cal and cal.get("engine") != engine_id():
        return [f"Not shown: {CALIBRATION_FILE} measured another version of the verdict engine (bapp.verdicts); "
                "`make calibrate` measures this one and rewrites it."]
    if not cal:
        return ["Not measured here: `make calibrate` (benchmarks/calibration.py) measures the false-verdict "
                "rates on null families built from bapp's own paired differences and synthetic ones, and writes "
                f"{CALIBRATION_FILE}, which this section reads."]
    from bapp.figures.report import _table

    lines = [f"`make calibrate`: {cal['reps']} runs per family and rule; a rule fails a row when its count of "
             f"false verdicts exceeds the pass threshold (set so that a true rate of 1.5 x nominal fails with "
             f"probability >= 0.95). Overall: **{'pass' if cal['passed'] else 'FAIL'}**.", ""]
    rows = [[r["family"], r["rule"], r["error"], f"{r['count']} of {r['reps']}",
             f"{100 * r['rate']:.2f} % [{100 * r['low']:.2f}, {100 * r['high']:.2f}]",
             f"{100 * r['nominal']:.1f} %", "pass" if r["passed"] else "FAIL"] for r in cal["rows"]]
    lines += _table(rows, ["family", "rule", "false verdict", "count", "rate [95 % CI]", "nominal", ""])
    for f in cal.get("across_cells", []):
        lines += ["", f"Across cells, as `bapp-decide` runs the atlas (a decided cell runs on until e-BH keeps it), "
                  f"{f['cells']} cells, {f['family']}, {f['reps']} runs: a false discovery rate of "
                  f"{100 * f['fdr']:.2f} % (± {100 * f['se']:.2f}) against q = {100 * f['q']:g} %, with "
                  f"{100 * f['kept_share']:.0f} % of cells kept: **{'pass' if f['passed'] else 'FAIL'}**."]
    return lines


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0
    from bapp.figures.data import MissingDataError  # pandas: not for --help
    try:
        p = plan(argv)
    except BadInput as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    from bapp.run import interrupts, runner

    handlers = interrupts.terminate_raises()  # SIGTERM (a scheduler's stop) is handled like Ctrl-C
    try:
        decide_all(p)
    except SystemExit as exc:
        return int(exc.code or 1)
    except KeyboardInterrupt as exc:
        interrupts.stay_deaf()
        print(f"{PROG}: interrupted; finished trials are kept; run the same command again to resume", file=sys.stderr)
        return interrupts.exit_code(exc)
    except MissingDataError as exc:  # rows a claim needs are not on disk after the runner returned
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except ReportUnwritable as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        runner.shutdown_pool(terminate=True)  # the workers kept across the looks are idle now
        interrupts.restore(handlers)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
