"""`make bench` rewrites the speed table of the user docs between its markers, and only there."""

from __future__ import annotations

from benchmarks._tables import END, START, replace_between_markers, speed_table

RESULTS = {
    "machine": {"cpus": 2, "processor": "x86_64", "python": "3.11.2"},
    "scoring_paths_per_s_T15": {"shannon": 4.9e6, "be_prior": 5.1e6, "speedup_vs_python": 120.4,
                                "max_abs_diff_vs_python": 2.1e-15},
    "plan_seconds_10x10_beam64": {"std_itp": 0.00052, "tid": 0.00366},
    "team_round_seconds_20x20_15_tid": 0.0531,
    "runner_default_experiment": {"workers_1": {"seconds": 28.3, "peak_worker_rss_mb": 200.0},
                                  "workers_2": {"seconds": 17.7, "peak_worker_rss_mb": 211.2},
                                  "speedup_2_vs_1": 1.61},
}


def test_the_table_shows_this_runs_numbers():
    t = speed_table(RESULTS)
    assert "| candidate scoring, Shannon, T = 15, one core | 4.9 M paths/s | ≥ 1 M |" in t
    assert "| one `tid` plan (7 α values) | 3.66 ms | ≤ 20 ms |" in t
    assert "28.3 s / 17.7 s" in t and "1.61×" in t and "211 MB" in t
    assert "2 CPUs" in t


def test_only_the_part_between_the_markers_is_replaced(tmp_path):
    page = tmp_path / "README.md"
    page.write_text(f"# title\n\nbefore\n{START}\nold table\n{END}\nafter\n")
    assert replace_between_markers(page, "NEW")
    assert page.read_text() == f"# title\n\nbefore\n{START}\nNEW\n{END}\nafter\n"
    plain = tmp_path / "other.md"
    plain.write_text("no markers here\n")
    assert not replace_between_markers(plain, "NEW") and plain.read_text() == "no markers here\n"
