"""Hostile hazard-map files (world.file): each refused in one line naming the key, or read."""

from __future__ import annotations

import numpy as np
import pytest

from bapp.config import ConfigError
from bapp.io import load_hazard_map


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
