"""The results dataset: schema, atomic chunk files, resume state, load() and summaries."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from bapp import results
from bapp.verdicts import stats
from bapp.model.config import MissionConfig

from conftest import fake_trial


def _records(trials, planner="sig", lethality=0.9, chash="h" * 16):
    cfg = MissionConfig.from_dict({"rounds": 3, "planner": {"name": planner}, "lethality": lethality,
                                   "grid": {"rows": 5, "cols": 5}, "path_length": 4})
    out = []
    for t in trials:
        out += [dict(r, config_hash=chash, bapp_version="x") for r in fake_trial(cfg, 0, t)]
    return out


def test_chunk_is_atomic_sorted_and_carries_metadata(tmp_path):
    recs = _records([2, 0])
    recs.reverse()  # completion order must not matter
    path = results.write_chunk(tmp_path, "h" * 16, recs, {"config_hash": "h" * 16, "config": {"a": 1}})
    assert path.parent == tmp_path / ("h" * 16)
    # no temporary file is left behind, and the name says which trials it holds
    assert [p.name for p in path.parent.iterdir()] == [path.name]
    assert "-t00000-t00002-" in path.name
    meta = results.file_metadata(path)
    assert meta["trials"] == [0, 2] and meta["config"] == {"a": 1}
    table = pq.read_table(path)
    keys = list(zip(*(table.column(c).to_pylist() for c in ("trial", "round", "robot"))))
    assert keys == sorted(keys) and len(keys) == 6
    typ = table.schema.field("path_cells").type
    assert pa.types.is_list(typ) and typ.value_type == pa.int32()


def test_two_writers_never_clobber(tmp_path):
    a = results.write_chunk(tmp_path, "h" * 16, _records([0]), {})
    b = results.write_chunk(tmp_path, "h" * 16, _records([0]), {})
    assert a != b and a.exists() and b.exists()
    # the same trial stored twice (concurrent identical runs) is read once
    assert len(results.load(tmp_path)) == 3


def test_done_trials_ignores_temporary_and_damaged_files(tmp_path):
    results.write_chunk(tmp_path, "h" * 16, _records([0, 1]), {})
    d = tmp_path / ("h" * 16)
    (d / ".part-hhhh-t00002-t00002-1-abc.parquet.tmp").write_bytes(b"half a file")
    (d / "part-hhhh-t00003-t00003-1-abc.parquet").write_bytes(b"not parquet")
    with pytest.warns(results.ForeignFileWarning, match=r"part-hhhh-t00003-t00003-1-abc.parquet: not a readable Parquet file"):
        assert results.done_trials(tmp_path, "h" * 16) == {0, 1}  # the damaged file is named, and skipped
    assert results.done_trials(tmp_path, "other") == set()
    # a fresh temporary file may belong to a concurrent writer: kept; an hour-old one is debris
    fresh = d / ".part-hhhh-t00004-t00004-1-new.parquet.tmp"
    fresh.write_bytes(b"")
    os.utime(d / ".part-hhhh-t00002-t00002-1-abc.parquet.tmp", (0, 0))
    assert results.remove_stale_temporaries(tmp_path, "h" * 16) == 1
    assert fresh.exists() and not (d / ".part-hhhh-t00002-t00002-1-abc.parquet.tmp").exists()


def test_load_dtypes_are_numbers_and_filters_work(tmp_path):
    results.write_chunk(tmp_path, "a" * 16, _records([0, 1], "sig", 0.7, "a" * 16), {})
    results.write_chunk(tmp_path, "b" * 16, _records([0], "tid", 0.9, "b" * 16), {})
    df = results.load(tmp_path)
    assert len(df) == 9
    for col in ("lethality", "entropy", "brier", "alpha", "gain", "malfunction"):
        assert df[col].dtype == np.float64, col
    for col in ("trial", "round", "robot", "rows", "cols", "path_length", "n_robots", "robots_lost", "seed"):
        assert df[col].dtype == np.int64, col
    assert df["failed"].dtype == bool and df["hifi_triggered"].dtype == bool
    assert not isinstance(df["planner"].dtype, pd.CategoricalDtype)
    assert list(df["path_cells"].iloc[0]) == list(_records([0], "sig", 0.7)[0]["path_cells"])

    assert set(results.load(tmp_path, planner="tid")["trial"]) == {0}
    assert len(results.load(tmp_path, config_hash="b" * 16)) == 3
    assert len(results.load(tmp_path, config_hash=["a" * 16, "b" * 16])) == 9
    assert len(results.load(tmp_path, planner=["sig", "tid"])) == 9
    # float filters tolerate sweep arithmetic (0.5 + 2 * 0.1 != 0.7 exactly)
    assert len(results.load(tmp_path, lethality=0.5 + 2 * 0.1)) == 6
    assert len(results.load(tmp_path, planner="sig", lethality=0.9)) == 0
    with pytest.raises(ValueError, match="unknown column 'nope'"):
        results.load(tmp_path, nope=1)


def test_load_with_a_cache_reads_only_new_part_files_and_gives_the_same_rows(tmp_path, monkeypatch):
    results.write_chunk(tmp_path, "a" * 16, _records([0, 1], "sig", 0.7, "a" * 16), {})
    cache: dict = {}
    first = results.load(tmp_path, cache=cache)
    pd.testing.assert_frame_equal(first, results.load(tmp_path))
    read = []
    real = results._read_part
    monkeypatch.setattr(results, "_read_part", lambda path, cols: read.append(path.name) or real(path, cols))
    pd.testing.assert_frame_equal(results.load(tmp_path, cache=cache), first)
    assert read == []  # nothing new: every file from the cache
    new = results.write_chunk(tmp_path, "a" * 16, _records([2], "sig", 0.7, "a" * 16), {})
    results.write_chunk(tmp_path, "b" * 16, _records([0], "tid", 0.9, "b" * 16), {})
    both = results.load(tmp_path, cache=cache, config_hash=["a" * 16, "b" * 16])
    assert sorted(read) == sorted([new.name, next((tmp_path / ("b" * 16)).glob("part-*")).name])
    monkeypatch.setattr(results, "_read_part", real)
    pd.testing.assert_frame_equal(both, results.load(tmp_path, config_hash=["a" * 16, "b" * 16]))
    assert set(both["trial"][both["config_hash"] == "a" * 16]) == {0, 1, 2}
    # a damaged file is remembered as damaged, and named again on every read
    (tmp_path / ("a" * 16) / "part-aaaa-t00009-t00009-1-x.parquet").write_bytes(b"not parquet")
    for _ in range(2):
        with pytest.warns(results.ForeignFileWarning, match="not a readable Parquet file"):
            assert len(results.load(tmp_path, cache=cache, config_hash="a" * 16)) == 9


def test_load_of_an_empty_dir_has_the_columns(tmp_path):
    df = results.load(tmp_path)
    assert df.empty and "entropy" in df.columns and df["entropy"].dtype == np.float64


def test_manifest_per_hash_and_index(tmp_path):
    results.write_manifest(tmp_path, "a" * 16, {"config": {"x": 1}}, {"planner": "sig"})
    results.write_manifest(tmp_path, "b" * 16, {"config": {"x": 2}}, {"planner": "tid"})
    results.write_manifest(tmp_path, "a" * 16, {"config": {"x": 1}}, {"trials_done": 3})
    assert results.read_manifest(tmp_path, "b" * 16)["config"] == {"x": 2}
    index = json.loads((tmp_path / "_manifests" / "manifest.json").read_text())
    assert index == {"a" * 16: {"planner": "sig", "trials_done": 3}, "b" * 16: {"planner": "tid"}}
    assert index == results.read_manifest(tmp_path)
    assert [h for h, _ in results.iter_configs(tmp_path)] == ["a" * 16, "b" * 16]
    assert not [p for p in tmp_path.rglob("*.tmp")]


def test_results_dir_is_a_plain_parquet_dataset(tmp_path):
    """Manifests and locks are hidden from Parquet readers: pandas reads exactly the rows."""
    results.write_chunk(tmp_path, "a" * 16, _records([0, 1], chash="a" * 16), {})
    results.write_manifest(tmp_path, "a" * 16, {"config": {}}, {})
    df = pd.read_parquet(tmp_path)
    assert len(df) == 6 and df["entropy"].dtype == np.float64


def test_summary_mean_and_student_t_ci():
    df = pd.DataFrame({
        "config_hash": ["a"] * 4, "trial": [0, 0, 1, 1], "round": [1, 2, 1, 2], "robot": [0] * 4,
        "planner": ["sig"] * 4, "entropy": [0.9, 0.5, 0.8, 0.7], "robots_lost": [1, 2, 0, 4],
    })
    s = results.summarize(df, by=["planner"]).iloc[0]
    # final rows are round 2: entropy {0.5, 0.7}, robots lost {2, 4}
    assert s["trials"] == 2
    assert s["entropy_mean"] == pytest.approx(0.6)
    assert s["entropy_ci95"] == pytest.approx(12.7062 * np.std([0.5, 0.7], ddof=1) / math.sqrt(2))
    assert s["robots_lost_mean"] == pytest.approx(3.0)
    # the summary uses the report's quantile: one value per df, not a table's neighbour
    assert results.t975 is stats.t975
    assert results.t975(35) == pytest.approx(2.0301, abs=5e-5)
    text = results.format_summary(results.summarize(df, by=["planner"]), ["planner"])
    assert "0.600 ± " in text and "3.000 ± " in text


def test_tune_objective_by_hand():
    import pandas as pd

    # two trials: entropy after rounds 1..2, robots lost, two robots per round
    rows = []
    for trial, ent, lost in ((0, (0.9, 0.7), (1, 2)), (1, (0.8, 0.8), (0, 1))):
        for rnd in (1, 2):
            for robot in (0, 1):
                rows.append({"config_hash": "h", "trial": trial, "round": rnd, "robot": robot,
                             "entropy": ent[rnd - 1], "robots_lost": lost[rnd - 1]})
    df = pd.DataFrame(rows)
    assert results.tune_objective(df, "entropy_auc") == pytest.approx(((0.9 + 0.7) / 2 + 0.8) / 2)
    assert results.tune_objective(df, "final_entropy") == pytest.approx((0.7 + 0.8) / 2)
    assert results.tune_objective(df, "robots_lost") == pytest.approx(1.5)
    # weighted: auc + 0.5 * lost / sent, per trial (4 robots sent in each), then averaged
    assert results.tune_objective(df, "weighted", 0.5) == pytest.approx(
        ((0.8 + 0.5 * 2 / 4) + (0.8 + 0.5 * 1 / 4)) / 2)
    assert math.isnan(results.tune_objective(df.iloc[:0], "entropy_auc"))
    with pytest.raises(ValueError, match="tune.objective='auc': must be one of"):
        results.tune_objective(df, "auc")


def test_alpha_decisive_reads_as_nullable_boolean_whatever_the_rows(tmp_path):
    a = [dict(r, alpha_decisive=None) for r in _records([0], "std_itp", 0.9, "a" * 16)]
    b = [dict(r, alpha_decisive=bool(r["round"] % 2)) for r in _records([0], "tid", 0.9, "b" * 16)]
    results.write_chunk(tmp_path, "a" * 16, a, {})
    results.write_chunk(tmp_path, "b" * 16, b, {})
    both, only_tid = results.load(tmp_path), results.load(tmp_path, planner="tid")
    assert both["alpha_decisive"].dtype == only_tid["alpha_decisive"].dtype == "boolean"
    assert both["alpha_decisive"].isna().sum() == len(a)
    assert only_tid["alpha_decisive"].tolist() == [bool(r % 2) for r in sorted(x["round"] for x in b)]
