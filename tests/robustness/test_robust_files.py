"""Hostile results directories: corrupt or foreign files, and a disk that fills up mid-run.

Facts tested: a file that is not a complete part file of its folder's config is never read
into ``bapp.results.load`` output nor counted as done by the resume bookkeeping, and it is
named in a warning (or an error with ``strict=True``); a write that fails mid-run leaves
every file written before it valid, reports one clear line, and a re-run resumes to exactly
the rows of an uninterrupted run.
"""

from __future__ import annotations

import errno
import os
import shutil
import warnings
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from bapp import cli, results
from bapp.run import runner
from bapp.model.config import MissionConfig

from conftest import fake_spec, fake_trial

FAKE = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False, chunk_trials=1)


def _mission(**kw) -> MissionConfig:
    base = {"experiment": "t", "rounds": 3, "path_length": 4, "grid": {"rows": 6, "cols": 6}}
    base.update(kw)
    return MissionConfig.from_dict(base)


def _dataset(root: Path, trials: int = 3, **kw) -> str:
    rep = runner.run(_mission(**kw), trials=trials, seed=0, results_dir=root, workers=1, options=FAKE)
    assert rep.ok
    return rep.config_hash


def _load_quiet(root, **kw) -> tuple[pd.DataFrame, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = results.load(root, **kw)
    return df, [str(w.message) for w in caught if issubclass(w.category, results.ForeignFileWarning)]


def _a_part(root: Path, h: str) -> Path:
    return results.part_files(root, h)[0]


# each maker puts one bad file into the folder of config h and returns it; trial 7 is never
# really computed, so a bad file claiming it must not make it count as done
def _truncated(root, h):
    good = _a_part(root, h).read_bytes()
    bad = root / h / f"part-{h}-t00007-t00007-1-trunc.parquet"
    bad.write_bytes(good[: len(good) // 2])
    return bad


def _truncated_tail(root, h):  # only the last bytes (the magic) missing
    good = _a_part(root, h).read_bytes()
    bad = root / h / f"part-{h}-t00007-t00007-1-tail.parquet"
    bad.write_bytes(good[:-3])
    return bad


def _empty(root, h):
    bad = root / h / f"part-{h}-t00007-t00007-1-empty.parquet"
    bad.write_bytes(b"")
    return bad


def _not_parquet(root, h):
    bad = root / h / f"part-{h}-t00007-t00007-1-text.parquet"
    bad.write_text("trial,entropy\n7,0.5\n")
    return bad


def _other_schema(root, h):
    bad = root / h / f"part-{h}-t00007-t00007-1-schema.parquet"
    pq.write_table(pa.table({"trial": [7], "x": [1.0]}), bad)
    return bad


def _wrong_types(root, h):  # every column there, but entropy stored as text
    df = pd.read_parquet(_a_part(root, h))
    df["trial"] = 7
    df["entropy"] = df["entropy"].astype(str)
    bad = root / h / f"part-{h}-t00007-t00007-1-types.parquet"
    df.to_parquet(bad)
    return bad


def _other_config(root, h):  # a valid part file of another config, copied into h's folder
    other = _dataset(root / "_elsewhere", trials=1, lethality=0.7)
    src = results.part_files(root / "_elsewhere", other)[0]
    bad = root / h / src.name.replace("t00000-t00000", "t00007-t00007")
    shutil.copy(src, bad)
    return bad


def _other_rows(root, h):  # h's folder, no metadata, but the rows say another config
    df = pd.read_parquet(_a_part(root, h))
    df["trial"], df["config_hash"] = 7, "0123456789abcdef"
    bad = root / h / f"part-{h}-t00007-t00007-1-rows.parquet"
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False).replace_schema_metadata(None), bad)
    return bad


def _lying_metadata(root, h):  # metadata claims trials the rows do not hold
    t = pq.read_table(_a_part(root, h))
    meta = results.file_metadata(_a_part(root, h))
    meta["trials"] = [0, 7]
    bad = root / h / f"part-{h}-t00000-t00007-1-lie.parquet"
    pq.write_table(t.replace_schema_metadata({results.METADATA_KEY: results.json.dumps(meta).encode()}), bad)
    return bad


def _visible_temp(root, h):
    bad = root / h / f"part-{h}-t00007-t00007-1-x.parquet.tmp"
    bad.write_bytes(_a_part(root, h).read_bytes())
    return bad


def _stray_text(root, h):
    bad = root / h / "notes.txt"
    bad.write_text("hello")
    return bad


def _stray_toplevel(root, h):
    bad = root / "stray.parquet"
    shutil.copy(_a_part(root, h), bad)
    return bad


MAKERS = [_truncated, _truncated_tail, _empty, _not_parquet, _other_schema, _wrong_types, _other_config,
          _other_rows, _lying_metadata, _visible_temp, _stray_text, _stray_toplevel]


@pytest.mark.parametrize("make", MAKERS, ids=[m.__name__.strip("_") for m in MAKERS])
def test_a_bad_file_is_named_and_never_mixed_in(tmp_path, make):
    root = tmp_path / "r"
    h = _dataset(root)
    clean, warned = _load_quiet(root)
    assert not warned and sorted(clean["trial"].unique()) == [0, 1, 2]
    bad = make(root, h)

    df, warned = _load_quiet(root)
    pd.testing.assert_frame_equal(df.drop(columns="path_cells"), clean.drop(columns="path_cells"))
    assert any(str(bad) in w for w in warned), warned
    df, warned = _load_quiet(root, config_hash=h)
    pd.testing.assert_frame_equal(df.drop(columns="path_cells"), clean.drop(columns="path_cells"))
    with pytest.raises(ValueError, match=str(bad).replace(".", r"\.")):
        results.load(root, strict=True)
    # resume bookkeeping: the bad file does not make trial 7 (or any other) count as done
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert results.done_trials(root, h) == {0, 1, 2}
        rep = runner.run(_mission(), trials=8, seed=0, results_dir=root, workers=1, options=FAKE)
    assert (rep.skipped, rep.completed) == (3, 5)
    df, _ = _load_quiet(root)
    assert sorted(df["trial"].unique()) == list(range(8)) and len(df) == 8 * 3


def test_the_command_line_names_a_bad_file_in_one_warning_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["+experiment=smoke", "trials=2", "workers=1", "runner.chunk_trials=1", "results_dir=r",
            f"runner.trial_fn={fake_spec(fake_trial)}"]
    assert cli.main(args) == 0
    h = results.load(tmp_path / "r")["config_hash"].iloc[0]
    bad = _truncated(tmp_path / "r", h)
    capsys.readouterr()
    assert cli.main([*args, "trials=3"]) == 0
    captured = capsys.readouterr()
    lines = [x for x in captured.err.splitlines() if str(bad) in x]
    assert len(lines) == 1 and lines[0].startswith("bapp-run: warning: skipping ") and "Traceback" not in captured.err
    assert "3 trials, 1 computed now, 2 already there" in captured.out


def test_hidden_temporary_files_are_neither_read_nor_reported(tmp_path):
    root = tmp_path / "r"
    h = _dataset(root)
    (root / h / f".part-{h}-t00007-t00007-1-abc.parquet.tmp").write_bytes(_a_part(root, h).read_bytes())
    df, warned = _load_quiet(root)
    assert not warned and sorted(df["trial"].unique()) == [0, 1, 2]  # an in-flight write of another job


# ---------------------------------------------------------------------- a full or unwritable disk
def _failing_after(n: int, exc: OSError, monkeypatch):
    """Make results.write_chunk fail (after writing part of its temporary file) from call n+1 on."""
    real_write = pq.write_table
    calls = {"n": 0}
    real_chunk = results.write_chunk

    def chunk(*a, **kw):
        calls["n"] += 1
        if calls["n"] <= n:
            return real_chunk(*a, **kw)

        def half_then_fail(table, where, **k):
            where.write(b"PAR1" + b"\0" * 100)  # a partial temporary file, then the disk is full
            raise exc

        monkeypatch.setattr(pq, "write_table", half_then_fail)
        try:
            return real_chunk(*a, **kw)
        finally:
            monkeypatch.setattr(pq, "write_table", real_write)

    monkeypatch.setattr(results, "write_chunk", chunk)
    return calls


@pytest.mark.parametrize("workers", [1, 2])
def test_a_full_disk_mid_run_keeps_what_was_written_and_resumes(tmp_path, monkeypatch, workers):
    ref = tmp_path / "ref"
    _dataset(ref, trials=6)
    root = tmp_path / "r"
    _failing_after(2, OSError(errno.ENOSPC, "No space left on device"), monkeypatch)
    with pytest.raises(OSError, match="No space left"):
        runner.run(_mission(), trials=6, seed=0, results_dir=root, workers=workers, options=FAKE)
    assert runner._POOL["pool"] is None  # the workers are gone
    monkeypatch.undo()
    # what was written before the failure is intact and loadable; the failed write left nothing
    h = results.part_files(root)[0].parent.name
    assert len(results.part_files(root, h)) == 2
    assert not list(root.rglob("*.tmp"))
    df = results.load(root, strict=True)
    assert df["trial"].nunique() == 2 and len(df) == 2 * 3
    # after the disk is freed, the same run resumes to exactly the uninterrupted rows
    rep = runner.run(_mission(), trials=6, seed=0, results_dir=root, workers=1, options=FAKE)
    assert (rep.skipped, rep.completed) == (2, 4)
    a, b = results.load(ref), results.load(root, strict=True)
    pd.testing.assert_frame_equal(a.drop(columns="path_cells"), b.drop(columns="path_cells"))


def test_a_full_disk_through_the_command_line_is_one_error_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["+experiment=smoke", "trials=4", "workers=1", "runner.chunk_trials=1", "results_dir=r",
            f"runner.trial_fn={fake_spec(fake_trial)}"]
    _failing_after(1, OSError(errno.ENOSPC, "No space left on device"), monkeypatch)
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "note:" not in x]
    assert len(lines) == 1 and "No space left on device" in lines[0] and "Traceback" not in err, err
    assert "the trials written so far are kept" in lines[0]
    monkeypatch.undo()
    monkeypatch.chdir(tmp_path)
    assert cli.main(args) == 0
    assert "4 trials, 3 computed now, 1 already there" in capsys.readouterr().out


def test_a_results_dir_that_turns_read_only_mid_run(tmp_path, monkeypatch):
    """EACCES on the rename (as on a directory made read-only mid-run): the same guarantees."""
    root = tmp_path / "r"
    real_replace = os.replace
    calls = {"n": 0}

    def replace(src, dst):
        if str(dst).endswith(".parquet"):
            calls["n"] += 1
            if calls["n"] > 1:
                raise PermissionError(errno.EACCES, "Permission denied", str(dst))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(PermissionError):
        runner.run(_mission(), trials=4, seed=0, results_dir=root, workers=1, options=FAKE)
    monkeypatch.undo()
    assert results.load(root, strict=True)["trial"].nunique() == 1 and not list(root.rglob("*.tmp"))
    rep = runner.run(_mission(), trials=4, seed=0, results_dir=root, workers=1, options=FAKE)
    assert (rep.skipped, rep.completed) == (1, 3)


def test_a_really_read_only_results_dir(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("running as root: chmod does not stop root from writing (the EACCES test above "
                    "covers the same path)")
    root = tmp_path / "r"
    h = _dataset(root, trials=1)
    os.chmod(root / h, 0o500)
    try:
        with pytest.raises(OSError):
            runner.run(_mission(), trials=3, seed=0, results_dir=root, workers=1, options=FAKE)
        assert results.load(root, strict=True)["trial"].nunique() == 1
    finally:
        os.chmod(root / h, 0o700)
    rep = runner.run(_mission(), trials=3, seed=0, results_dir=root, workers=1, options=FAKE)
    assert (rep.skipped, rep.completed) == (1, 2)


def test_a_results_dir_full_of_other_files_gives_a_few_lines_not_a_flood(tmp_path):
    root = tmp_path / "r"
    h = _dataset(root, trials=1)
    for i in range(40):
        (root / h / f"junk{i}.txt").write_text("x")
    df, warned = _load_quiet(root)
    assert df["trial"].nunique() == 1
    assert len(warned) == results.MAX_STRAY_WARNINGS + 1 and "and 35 more files" in warned[-1]
