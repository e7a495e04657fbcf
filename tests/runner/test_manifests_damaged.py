"""Damaged manifests and mixed model versions (issue 21, item 6).

Facts tested: garbage in ``_manifests/manifest.json`` or in a config's manifest is named in
one warning, and the index is rebuilt complete from the part files (every config, not only
the one that ran); readers get a rebuilt manifest instead of a silent gap; bapp-figures
words its warnings as bapp-run does, one line each, stray files included; the model-version
check reads the rows' model_version column as well as the file metadata.
"""

from __future__ import annotations

import json
import warnings

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import bapp
from bapp import results
from bapp.run import store
from bapp.run import runner
from bapp.cli import main
from bapp.model.config import ConfigError, MissionConfig
from bapp.run.schema import ForeignFileWarning

from conftest import fake_spec, fake_trial

OPTS = runner.RunnerOptions(trial_fn=fake_spec(fake_trial), progress=False)


def _run(root, lethality, trials=2):
    m = MissionConfig.from_dict({"experiment": "man", "lethality": lethality, "rounds": 2, "grid": {"rows": 4, "cols": 4}})
    return runner.run(m, trials=trials, seed=0, results_dir=root, workers=1, options=OPTS)


def _three_configs(root):
    return [_run(root, lam).config_hash for lam in (0.5, 0.7, 0.9)]


@pytest.mark.parametrize("garbage", ["{not json", "[1, 2]", '{"abc": 3}', ""], ids=["text", "list", "bad-entry", "empty"])
def test_a_damaged_index_is_named_once_and_rebuilt_complete(tmp_path, garbage):
    hashes = _three_configs(tmp_path)
    index = tmp_path / store.MANIFEST_DIR / store.MANIFEST
    good = json.loads(index.read_text())
    index.write_text(garbage)
    with pytest.warns(ForeignFileWarning) as caught:
        _run(tmp_path, 0.9, trials=3)  # one config runs; the index must hold all three again
    named = [w for w in caught if "manifest.json" in str(w.message)]
    assert len(named) == 1 and "rebuilt from the part files" in str(named[0].message)
    rebuilt = json.loads(index.read_text())
    assert sorted(rebuilt) == sorted(hashes)
    for h in hashes[:2]:  # the configs that did not run: as the runner wrote them
        for k in ("experiment", "planner", "lethality", "model_version", "trials_done", "trials_requested"):
            assert rebuilt[h][k] == good[h][k], (h, k)
    assert rebuilt[hashes[2]]["trials_done"] == 3


def test_a_lost_index_is_rebuilt_too(tmp_path):
    hashes = _three_configs(tmp_path)
    (tmp_path / store.MANIFEST_DIR / store.MANIFEST).unlink()
    assert sorted(store.read_manifest(tmp_path)) == sorted(hashes)  # a reader: in memory
    _run(tmp_path, 0.5)
    assert sorted(json.loads((tmp_path / store.MANIFEST_DIR / store.MANIFEST).read_text())) == sorted(hashes)


def test_a_damaged_config_manifest_is_named_and_rebuilt(tmp_path):
    hashes = _three_configs(tmp_path)
    path = tmp_path / store.MANIFEST_DIR / hashes[0] / store.MANIFEST
    good = json.loads(path.read_text())
    path.write_text("\x00garbage")
    with pytest.warns(ForeignFileWarning, match=f"{hashes[0]}/manifest.json: damaged"):
        m = store.read_manifest(tmp_path, hashes[0])  # what the figures read
    assert m["mission"] == good["mission"] and m["config_hash"] == hashes[0]
    assert m["model_version"] == bapp.MODEL_VERSION
    with pytest.warns(ForeignFileWarning, match=f"{hashes[0]}/manifest.json: damaged"):
        assert {h for h, _ in results.iter_configs(tmp_path)} == set(hashes)  # still damaged on disk
    with pytest.warns(ForeignFileWarning, match=f"{hashes[0]}/manifest.json: damaged"):
        _run(tmp_path, 0.9, trials=3)  # another config's run repairs it on disk
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert json.loads(path.read_text())["mission"] == good["mission"]


def test_bapp_run_names_a_damaged_index_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["+experiment=smoke", "planner=random", "trials=1", "workers=1", "results_dir=r", f"runner.trial_fn={fake_spec(fake_trial)}"]
    assert main(args) == 0
    (tmp_path / "r" / store.MANIFEST_DIR / store.MANIFEST).write_text("{{{")
    capsys.readouterr()
    assert main([*args, "trials=2"]) == 0
    warn = [x for x in capsys.readouterr().err.splitlines() if "warning" in x]
    assert len(warn) == 1 and warn[0].startswith("bapp-run: warning: ") and "manifest.json: damaged" in warn[0]


def _rewrite_column(path, version):
    table = pq.read_table(path)
    i = table.schema.get_field_index("model_version")
    table = table.set_column(i, pa.field("model_version", pa.int64()), pa.array([version] * len(table), pa.int64()))
    pq.write_table(table, path)  # keeps the schema metadata (the file still claims the current version)


def test_the_model_version_check_reads_the_column_as_well_as_the_metadata(tmp_path):
    h = _run(tmp_path, 0.7).config_hash
    (part,) = store.part_files(tmp_path, h)
    _rewrite_column(part, bapp.MODEL_VERSION - 1)
    assert store.file_metadata(part)["model_version"] == bapp.MODEL_VERSION
    versions = {p["model_version"] for p in store.stored_provenance(tmp_path, h)}
    assert versions == {bapp.MODEL_VERSION, bapp.MODEL_VERSION - 1}
    with pytest.raises(ConfigError, match=f"config {h} already holds rows of"):
        _run(tmp_path, 0.7, trials=3)
    m = MissionConfig.from_dict({"experiment": "man", "lethality": 0.7, "rounds": 2, "grid": {"rows": 4, "cols": 4}})
    runner.run(m, trials=3, seed=0, results_dir=tmp_path, workers=1, options=OPTS,
               results_options=runner.ResultsOptions(reuse="any"))  # the documented way to accept them


def test_figures_no_run_words_warnings_like_bapp_run_and_names_stray_files(tmp_path, capsys, monkeypatch):
    from bapp.figures import cli as fcli

    monkeypatch.chdir(tmp_path)
    res = tmp_path / "res"
    _three_configs(res)
    (res / "notes.txt").write_text("x")
    h = store.part_files(res)[0].parent.name
    (res / h / "stray.csv").write_text("x")
    (res / store.MANIFEST_DIR / h / store.MANIFEST).write_text("garbage")
    capsys.readouterr()
    fcli.main(["--no-run", "--only", "fig3", "--results", str(res), "--out", str(tmp_path / "fig"), "--all-rows"])
    err = capsys.readouterr().err.splitlines()
    warn = [x for x in err if "warning" in x.lower()]
    assert warn and all(x.startswith("bapp-figures: warning: ") for x in warn), err
    assert any("notes.txt" in x for x in warn) and any("stray.csv" in x for x in warn), warn
    assert not any(x.lstrip().startswith("warnings.warn") or "Warning:" in x for x in err), err
