"""Reading input files for the experiment layer (the simulation core never touches files).

Currently one input: the ground-truth hazard map of ``world.hazard=file`` (SPEC section 1),
a CSV or ``.npy`` file of 0/1 shaped ``grid.rows x grid.cols``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from .config import ConfigError


def load_hazard_map(path: str | Path, rows: int, cols: int, key: str = "world.file") -> np.ndarray:
    """Read a 0/1 hazard map and check it against the grid.

    Parameters
    ----------
    path : a ``.npy`` file (any integer, bool or float dtype holding only 0 and 1) or a text
        file of comma- or whitespace-separated 0/1 values, one grid row per line (``#`` starts
        a comment). Relative paths are relative to the current working directory.
    rows, cols : the grid shape the map must have (``grid.rows``, ``grid.cols``).
    key : the config key named in error messages.

    Returns
    -------
    numpy.ndarray of dtype ``int8``, shape ``(rows, cols)``, values in {0, 1}
    (1 = hazard), a fresh array.

    Raises
    ------
    ConfigError : the file is missing or unreadable, not 0/1, or has the wrong shape; the
        message names the key, the value and what is allowed.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise ConfigError(f"{key}={str(path)!r}: no such file; allowed: a CSV or .npy 0/1 map")
    try:
        if p.suffix.lower() == ".npy":
            arr = np.load(p, allow_pickle=False)
        else:
            text = p.read_text()
            delimiter = "," if "," in text else None
            arr = np.loadtxt(p, delimiter=delimiter, comments="#", ndmin=2)
    except Exception as exc:  # noqa: BLE001 - any reader failure becomes one clear line
        raise ConfigError(
            f"{key}={str(path)!r}: cannot be read as a CSV or .npy 0/1 map ({type(exc).__name__}: {exc})"
        ) from None
    arr = np.asarray(arr)
    if arr.dtype.kind not in "biuf":
        raise ConfigError(f"{key}={str(path)!r}: holds {arr.dtype} values; allowed: only 0 and 1")
    if arr.ndim != 2 or arr.shape != (rows, cols):
        raise ConfigError(
            f"{key}={str(path)!r}: map shape {tuple(arr.shape)} != grid.rows x grid.cols = ({rows}, {cols})"
        )
    bad = ~np.isin(arr, (0, 1))
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ConfigError(
            f"{key}={str(path)!r}: cell ({r}, {c}) is {arr[r, c].item():g}; allowed: only 0 and 1"
        )
    return arr.astype(np.int8)


def array_digest(arr: np.ndarray) -> str:
    """SHA-256 of an array's shape, dtype-independent 0/1 content (for config hashes)."""
    a = np.ascontiguousarray(np.asarray(arr, dtype=np.int8))
    h = hashlib.sha256(repr(a.shape).encode())
    h.update(a.tobytes())
    return h.hexdigest()
