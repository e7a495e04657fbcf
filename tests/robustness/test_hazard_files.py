"""Hazard-map files (world.hazard=file): reading, checking, hostile files refused in one line
naming the key, and a run on a given map."""

from __future__ import annotations

import numpy as np
import pytest

from bapp import results
from bapp.run import store
from bapp.cli import main
from bapp.model.config import ConfigError
from bapp.run.io import load_hazard_map

MAP = np.array([[0, 1, 0, 0], [0, 0, 0, 1], [1, 0, 0, 0]])


def test_csv_and_npy_give_the_same_int8_map(tmp_path):
    csv = tmp_path / "m.csv"
    csv.write_text("# a 3x4 map\n" + "\n".join(",".join(map(str, r)) for r in MAP) + "\n")
    npy = tmp_path / "m.npy"
    np.save(npy, MAP.astype(bool))
    txt = tmp_path / "m.txt"
    txt.write_text("\n".join(" ".join(map(str, r)) for r in MAP))
    for path in (csv, npy, txt):
        got = load_hazard_map(path, 3, 4)
        assert got.dtype == np.int8 and np.array_equal(got, MAP), path


@pytest.mark.parametrize("content, rows, cols, match", [
    ("0,1\n1,0\n", 3, 4, r"shape \(2, 2\) != grid.rows x grid.cols = \(3, 4\)"),
    ("0,2\n1,0\n", 2, 2, r"cell \(0, 1\) is 2.*only 0 and 1"),
    ("0,0.5\n1,0\n", 2, 2, r"cell \(0, 1\) is 0.5"),
    ("0,x\n1,0\n", 2, 2, r"cannot be read"),
])
def test_bad_maps_are_refused_naming_the_key(tmp_path, content, rows, cols, match):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(ConfigError, match=r"^world\.file=.*" + match):
        load_hazard_map(p, rows, cols)
    with pytest.raises(ConfigError, match="no such file"):
        load_hazard_map(tmp_path / "missing.csv", rows, cols)


def test_a_run_on_a_map_file_uses_that_map(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    truth = np.zeros((6, 6), dtype=int)
    truth[0, :] = 1  # a hazardous top row; the base (3, 3) is safe
    np.savetxt(tmp_path / "map.csv", truth, fmt="%d", delimiter=",")
    args = ["+experiment=smoke", "world=file", "world.file=map.csv", "workers=1", "trials=1", "results_dir=r"]
    assert main(args) == 0, capsys.readouterr().err
    df = results.load(tmp_path / "r")
    assert len(df) == 4 and (df["rows"] == 6).all()
    manifest = store.read_manifest(tmp_path / "r", df["config_hash"].iloc[0])
    assert manifest["mission"]["world"]["hazard"] == "file" and len(manifest["hazard_map_sha256"]) == 64
    # a different map is a different config (its hash covers the map's content)
    truth[5, :] = 1
    np.savetxt(tmp_path / "map.csv", truth, fmt="%d", delimiter=",")
    assert main(args) == 0
    with pytest.warns(results.MixedConfigWarning, match="come from 2 configurations"):
        assert results.load(tmp_path / "r")["config_hash"].nunique() == 2
    # a map of the wrong shape is refused before any trial, in one line
    capsys.readouterr()
    assert main([*args, "grid.rows=5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "world.file='map.csv'" in err and "(6, 6) != grid.rows x grid.cols" in err


def _write(tmp_path, name, data):
    p = tmp_path / name
    (p.write_bytes if isinstance(data, bytes) else p.write_text)(data)
    return p


@pytest.mark.parametrize("name, data, match", [
    ("empty.csv", "", "the file is empty"),
    ("comments.csv", "# nothing but a comment\n", "cannot be read"),
    ("nan.csv", "0,nan\n0,0\n", r"cell \(0, 1\) is nan"),
    ("inf.csv", "0,inf\n0,0\n", r"cell \(0, 1\) is inf"),
    ("ragged.csv", "0,1,0\n0,0\n", "cannot be read"),
    ("binary.csv", b"\x00\x01\x02\xff", "cannot be read"),
    ("words.csv", "true,false\nfalse,false\n", "cannot be read"),
    ("truncated.npy", b"\x93NUMPY\x01\x00v\x00{'descr': '<f8',", "cannot be read"),
])
def test_a_bad_map_is_one_line_naming_the_key(tmp_path, name, data, match):
    p = _write(tmp_path, name, data)
    with _no_warnings():
        with pytest.raises(ConfigError, match=r"^world\.file=.*" + match) as info:
            load_hazard_map(p, 2, 2)
    assert "\n" not in str(info.value)


def test_objects_and_complex_npy_are_refused(tmp_path):
    np.save(tmp_path / "obj.npy", np.array([[None, 1], [0, 0]], dtype=object), allow_pickle=True)
    np.save(tmp_path / "c.npy", np.zeros((2, 2), dtype=complex))
    with pytest.raises(ConfigError, match="cannot be read"):
        load_hazard_map(tmp_path / "obj.npy", 2, 2)
    with pytest.raises(ConfigError, match="holds complex128 values"):
        load_hazard_map(tmp_path / "c.npy", 2, 2)


def test_not_a_regular_file(tmp_path):
    with pytest.raises(ConfigError, match="not a regular file"):
        load_hazard_map(tmp_path, 2, 2)
    with pytest.raises(ConfigError, match="not a regular file"):
        load_hazard_map("/dev/zero", 2, 2)  # would never end if read


def test_a_spreadsheet_csv_with_bom_and_crlf_is_read(tmp_path):
    p = _write(tmp_path, "excel.csv", b"\xef\xbb\xbf0,1\r\n0,0\r\n")
    assert load_hazard_map(p, 2, 2).tolist() == [[0, 1], [0, 0]]


class _no_warnings:
    """Nothing but the exception: numpy's own warnings must not leak as extra stderr lines."""

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings(record=True)
        self.caught = self._cm.__enter__()
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        self._cm.__exit__(*exc)
        assert not self.caught, [str(w.message) for w in self.caught]
        return False
