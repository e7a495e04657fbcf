"""The short speed table that `make bench` writes into the README and docs/performance.md.

The table sits between the markers ``<!-- bench:start -->`` and ``<!-- bench:end -->``; only
that part of each file is replaced, so the rest of the page stays as written.
"""

from __future__ import annotations

from pathlib import Path

START, END = "<!-- bench:start -->", "<!-- bench:end -->"


def speed_table(results: dict) -> str:
    """A markdown table of the headline numbers of one full `make bench` run."""
    s = results["scoring_paths_per_s_T15"]
    p = results["plan_seconds_10x10_beam64"]
    r = results["runner_default_experiment"]
    keys = [k for k in r if k.startswith("workers")]
    rows = [
        ("candidate scoring, Shannon, T = 15, one core", f"{s['shannon'] / 1e6:.1f} M paths/s", "≥ 1 M"),
        ("candidate scoring, `be_prior`", f"{s['be_prior'] / 1e6:.1f} M paths/s", "≥ 1 M"),
        ("speed-up over the plain-Python formula", f"{s['speedup_vs_python']:.0f}×", "≥ 100×"),
        ("largest difference from the plain-Python formula", f"{s['max_abs_diff_vs_python']:.1e} nats", "≤ 1e-12"),
        ("one `std_itp` plan, 10×10, beam 64", f"{p['std_itp'] * 1e3:.2f} ms", "≤ 3 ms"),
        ("one `tid` plan (7 α values)", f"{p['tid'] * 1e3:.2f} ms", "≤ 20 ms"),
        ("one fig5 round, 15 `tid` robots, 20×20", f"{results['team_round_seconds_20x20_15_tid']:.3f} s", "≤ 0.3 s"),
    ]
    if len(keys) >= 2:
        rows.append(("default experiment, 50 trials, 1 / 2 workers",
                     f"{r[keys[0]]['seconds']:.1f} s / {r[keys[1]]['seconds']:.1f} s", ""))
        rows.append(("2 workers vs 1 worker", f"{r['speedup_2_vs_1']:.2f}×", "≥ 1.8×"))
        rows.append(("peak memory of one worker", f"{r[keys[1]]['peak_worker_rss_mb']:.0f} MB", "≤ 300 MB"))
    lines = ["| measure | value | target |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
    m = results.get("machine", {})
    lines += ["", f"Measured by `make bench` on {m.get('cpus', '?')} CPUs ({m.get('processor', 'unknown processor')}, "
              f"Python {m.get('python', '?')}); ratios are medians of alternating pairs."]
    return "\n".join(lines)


def replace_between_markers(path: Path, table: str) -> bool:
    """Put ``table`` between the markers of ``path``; False (file untouched) when it has none."""
    text = path.read_text()
    i, j = text.find(START), text.find(END)
    if i < 0 or j < i:
        return False
    path.write_text(text[: i + len(START)] + "\n" + table + "\n" + text[j:])
    return True
