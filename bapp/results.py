"""The results dataset: Parquet schema, atomic chunk writes, manifests, resume state, load().

Layout of ``results_dir`` (one Parquet dataset; any Parquet reader can read the part files)::

    results_dir/
      <config_hash>/
        part-<hash>-t00000-t00004-<pid>-<uuid>.parquet
      _manifests/
        manifest.json                index: config hash -> experiment, planner, trials, ...
        <config_hash>/manifest.json  full resolved config, bapp version, git commit, ...

Names starting with ``_`` or ``.`` are skipped by Parquet dataset readers, so
``pandas.read_parquet(results_dir)`` reads exactly the rows (use :func:`load` for sorted,
deduplicated, filtered rows).

Only the parent process writes. Each part file holds a set of *complete* trials (all rows of
each trial), is written under a hidden temporary name and moved into place with
``os.replace``, so a file either fully exists or does not: a trial is done exactly when a part
file holding it exists. Names carry the pid and a random suffix, so concurrent jobs never
clobber each other. The schema metadata of every part file (key ``bapp``) holds the config
hash, the provenance (bapp and model version, git commit and dirty flag, see
:mod:`bapp.run.provenance`) and the resolved config, as the manifest does.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import uuid
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from bapp.run.schema import REQUIRED, ROW_KEY, TUNE_OBJECTIVES, ForeignFileWarning
from bapp.verdicts.stats import t975, t_interval  # noqa: F401 - t975 is part of this module's interface (the report's too)  # noqa: F401 - also part of this module's interface

if TYPE_CHECKING:
    import pandas as pd

# pandas (0.4 s to import) is imported by the readers and summaries below, not here, so that
# a run can hand out its first trials before paying for it (bapp.run.runner.run imports it then).

#: Columns of every row (SPEC section 9 plus the extra keys of bapp.model.mission.simulate),
#: with their Parquet types. Keys a trial function adds beyond these are stored with an
#: inferred type.
COLUMNS: dict[str, pa.DataType] = {
    "config_hash": pa.string(),
    "experiment": pa.string(),
    "planner": pa.string(),
    "lethality": pa.float64(),
    "rows": pa.int64(),
    "cols": pa.int64(),
    "path_length": pa.int64(),
    "n_robots": pa.int64(),
    "trial": pa.int64(),
    "round": pa.int64(),
    "robot": pa.int64(),
    "kind": pa.string(),
    "alpha": pa.float64(),
    "hifi_triggered": pa.bool_(),
    "path_cells": pa.list_(pa.int32()),
    "path_len": pa.int64(),
    "failed": pa.bool_(),
    "entropy": pa.float64(),
    "robots_lost": pa.int64(),
    "brier": pa.float64(),
    "logloss": pa.float64(),
    "entropy_joint": pa.float64(),
    "brier_joint": pa.float64(),
    "logloss_joint": pa.float64(),
    "mf_gap": pa.float64(),
    "joint_stderr": pa.float64(),
    "joint_rhat": pa.float64(),
    "joint_converged": pa.bool_(),
    "seed": pa.int64(),
    "base_row": pa.int64(),
    "base_col": pa.int64(),
    "malfunction": pa.float64(),
    "gain": pa.float64(),
    "alpha_decisive": pa.bool_(),  # null for planners without an alpha sweep (SPEC section 12)
    "bapp_version": pa.string(),
    "model_version": pa.int64(),
}

#: bool columns that are null in some rows: read as pandas' nullable "boolean" dtype
NULLABLE_BOOL = ("alpha_decisive",)

METADATA_KEY = b"bapp"
PART_GLOB = "part-*.parquet"
MANIFEST = "manifest.json"
MANIFEST_DIR = "_manifests"


# ---------------------------------------------------------------------- writing
def records_to_table(records: Sequence[Mapping[str, Any]], metadata: Mapping[str, Any] | None = None) -> pa.Table:
    """Rows (dicts) -> a pyarrow Table with the :data:`COLUMNS` types, sorted by :data:`ROW_KEY`."""
    if not records:
        raise ValueError("no records to write")
    missing = [k for k in REQUIRED if k not in records[0]]
    if missing:
        raise ValueError(f"records lack the required columns {missing}")
    names = list(records[0].keys())
    order = sorted(
        range(len(records)),
        key=lambda i: tuple(records[i].get(k, "") for k in ROW_KEY),
    )
    rows = [records[i] for i in order]
    arrays, fields = [], []
    for name in names:
        values = [r.get(name) for r in rows]
        if name == "path_cells":
            values = [None if v is None else [int(x) for x in np.asarray(v).ravel()] for v in values]
        typ = COLUMNS.get(name)
        arr = pa.array(values, type=typ) if typ is not None else pa.array(_plain(values))
        arrays.append(arr)
        fields.append(pa.field(name, arr.type))
    schema = pa.schema(fields)
    if metadata is not None:
        schema = schema.with_metadata({METADATA_KEY: json.dumps(metadata, default=str).encode()})
    return pa.Table.from_arrays(arrays, schema=schema)


def _plain(values: list) -> list:
    """numpy scalars -> Python scalars so pyarrow infers a clean type."""
    return [v.item() if isinstance(v, np.generic) else v for v in values]


def write_chunk(results_dir: str | Path, config_hash: str, records: Sequence[Mapping[str, Any]],
                metadata: Mapping[str, Any]) -> Path:
    """Write complete trials atomically as one part file; return its path.

    ``metadata`` (JSON-able) goes into the Parquet schema metadata under ``bapp``, with the
    list of trials the file holds added as ``trials``.
    """
    trials = sorted({int(r["trial"]) for r in records})
    meta = dict(metadata)
    meta["trials"] = trials
    table = records_to_table(records, meta)
    d = Path(results_dir) / config_hash
    d.mkdir(parents=True, exist_ok=True)
    name = f"part-{config_hash}-t{trials[0]:05d}-t{trials[-1]:05d}-{os.getpid()}-{uuid.uuid4().hex[:8]}.parquet"
    final = d / name
    _write_then_replace(d / f".{name}.tmp", final, "wb", lambda fh: pq.write_table(table, fh, compression="zstd"))
    _fsync_dir(d)
    return final


def _write_then_replace(tmp: Path, final: Path, mode: str, write: Callable[[Any], None]) -> None:
    """Write through `write` into `tmp`, fsync, then rename onto `final`; never leave `tmp`."""
    try:
        with open(tmp, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _fsync_dir(d: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Write JSON under a temporary name in the same directory, then ``os.replace`` it."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    _write_then_replace(tmp, path, "w",
                        lambda fh: fh.write(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n"))


@contextlib.contextmanager
def _locked(results_dir: Path):
    """An exclusive advisory lock on results_dir (for the read-modify-write of the index)."""
    with open(results_dir / ".lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def write_manifest(results_dir: str | Path, config_hash: str, manifest: Mapping[str, Any],
                   summary: Mapping[str, Any] | None = None) -> None:
    """Write ``_manifests/<hash>/manifest.json`` and update the index entry, both atomically.

    A damaged index (not JSON, not an object of objects) or a damaged manifest of another
    config is named in one :class:`ForeignFileWarning` and rebuilt, complete, from the part
    files (:func:`rebuild_index`); so is an index that lacks a config whose part files exist.
    """
    root = Path(results_dir)
    d = root / MANIFEST_DIR / config_hash
    d.mkdir(parents=True, exist_ok=True)
    write_json_atomic(d / MANIFEST, dict(manifest))
    with _locked(root):
        index_path = root / MANIFEST_DIR / MANIFEST
        index, problem = _read_json_object(index_path, entries=True)
        if problem:
            warnings.warn(f"{index_path}: {problem}; rebuilt from the part files", ForeignFileWarning, stacklevel=2)
        index = index or {}
        for h, meta in _stored_metadata(root, skip=set(index) | {config_hash}).items():
            index[h] = _index_entry(root, h, meta)
        entry = dict(index.get(config_hash, {}))
        entry.update(summary or {})
        index[config_hash] = entry
        write_json_atomic(index_path, index)
        for h in _config_dirs(root):
            if h != config_hash:
                manifest_of(root, h, repair=True)


def _read_json_object(path: Path, entries: bool = False) -> tuple[dict[str, Any] | None, str | None]:
    """(the JSON object in ``path``, None), (None, None) when there is no file, or (None, what
    is wrong with it). ``entries``: every value must be an object too (the index)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None, None
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror or type(exc).__name__})"
    try:
        data = json.loads(text)
    except ValueError as exc:
        return None, f"damaged (not valid JSON: {_first(exc)})"
    if not isinstance(data, dict):
        return None, f"damaged (a JSON {type(data).__name__}, not an object)"
    if entries:
        bad = [k for k, v in data.items() if not isinstance(v, dict)]
        if bad:
            return None, f"damaged (the entry of {bad[0]} is not an object)"
    return data, None


def _config_dirs(root: Path) -> list[str]:
    """Config hashes that have a folder of part files under ``root``."""
    return sorted(d.name for d in root.iterdir() if d.is_dir() and not d.name.startswith(("_", "."))
                  and any(d.glob(PART_GLOB))) if root.is_dir() else []


def _stored_metadata(root: Path, skip: set[str] = frozenset()) -> dict[str, dict[str, Any]]:
    """config hash -> the bapp metadata of its first valid part file, for every config folder
    not in ``skip``."""
    out = {}
    for h in _config_dirs(root):
        if h in skip:
            continue
        for path in part_files(root, h):
            if check_part(path)[1] is None:
                meta = file_metadata(path)
                meta.pop("trials", None)
                out[h] = meta
                break
    return out


def _index_entry(root: Path, config_hash: str, meta: Mapping[str, Any]) -> dict[str, Any]:
    """The index entry of a config, from its part files' metadata (as bapp.run.runner writes it)."""
    mission = meta.get("mission") or {}
    planner = mission.get("planner")
    entry = {"experiment": mission.get("experiment"),
             "planner": planner.get("name") if isinstance(planner, dict) else planner,
             "lethality": mission.get("lethality"),
             **{k: meta.get(k) for k in PROVENANCE_KEYS},
             "trials_done": len(done_trials(root, config_hash))}
    requested, _ = _read_json_object(root / MANIFEST_DIR / config_hash / MANIFEST)
    if requested and "trials_requested" in requested:
        entry["trials_requested"] = requested["trials_requested"]
    return entry


def manifest_of(results_dir: str | Path, config_hash: str, repair: bool = False) -> dict[str, Any] | None:
    """The manifest of one config; when it is missing or damaged, one :class:`ForeignFileWarning`
    naming it (if damaged) and the manifest rebuilt from the config's part files (written back
    when ``repair``). None when neither is readable."""
    root = Path(results_dir)
    path = root / MANIFEST_DIR / config_hash / MANIFEST
    data, problem = _read_json_object(path)
    if data is not None:
        return data
    meta = _stored_metadata(root).get(config_hash) if (root / config_hash).is_dir() else None
    if problem:
        warnings.warn(f"{path}: {problem}; " + ("rebuilt from the part files" if meta else
                                                "no valid part file to rebuild it from"),
                      ForeignFileWarning, stacklevel=2)
    if meta is None:
        return None
    rebuilt = {**meta, "rebuilt_from_part_files": True}
    if repair:
        with contextlib.suppress(OSError):
            path.parent.mkdir(parents=True, exist_ok=True)
            write_json_atomic(path, rebuilt)
    return rebuilt


def read_manifest(results_dir: str | Path, config_hash: str | None = None) -> dict[str, Any]:
    """The manifest of one config hash, or the top-level index when ``config_hash`` is None.

    A damaged or incomplete one is named in a :class:`ForeignFileWarning` and rebuilt (in
    memory) from the part files; FileNotFoundError when there is nothing to read at all."""
    root = Path(results_dir)
    if config_hash is not None:
        m = manifest_of(root, config_hash)
        if m is None:
            raise FileNotFoundError(f"{root / MANIFEST_DIR / config_hash / MANIFEST}: no manifest and no valid part file")
        return m
    path = root / MANIFEST_DIR / MANIFEST
    index, problem = _read_json_object(path, entries=True)
    if problem:
        warnings.warn(f"{path}: {problem}; rebuilt from the part files", ForeignFileWarning, stacklevel=2)
    if index is None and not problem and not _config_dirs(root):
        raise FileNotFoundError(f"{path}: no index and no part files")
    index = index or {}
    for h, meta in _stored_metadata(root, skip=set(index)).items():
        index[h] = _index_entry(root, h, meta)
    return index


# ---------------------------------------------------------------------- resume state
def part_files(results_dir: str | Path, config_hash: str | None = None) -> list[Path]:
    """Every complete part file (temporary files are hidden and never match)."""
    root = Path(results_dir)
    pattern = f"{config_hash}/{PART_GLOB}" if config_hash else f"*/{PART_GLOB}"
    return sorted(root.glob(pattern))


def remove_stale_temporaries(results_dir: str | Path, config_hash: str, max_age: float = 3600.0) -> int:
    """Delete temporary part files a killed run left behind (older than ``max_age`` seconds).

    A concurrent writer's temporary file lives for milliseconds, so the age limit keeps this
    safe to call while other jobs write. Returns the number of files removed.
    """
    import time

    removed = 0
    for tmp in (Path(results_dir) / config_hash).glob(".part-*.tmp"):
        with contextlib.suppress(OSError):
            if time.time() - tmp.stat().st_mtime > max_age:
                tmp.unlink()
                removed += 1
    return removed


def file_metadata(path: str | Path) -> dict[str, Any]:
    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(METADATA_KEY)
    return json.loads(raw) if raw else {}


PROVENANCE_KEYS = ("bapp_version", "model_version", "git_commit", "git_dirty")


def stored_provenance(results_dir: str | Path, config_hash: str) -> list[dict[str, Any]]:
    """The provenance keys of every valid part file of one config (see :func:`check_part`).

    A file written before bapp recorded model versions gives ``model_version: None``; an
    invalid file is left out, as everywhere (:func:`done_trials` names it). The rows'
    ``model_version`` column is read too: a file whose rows carry another version than its
    metadata gives one more entry per such version, so neither can slip past a check.
    """
    out = []
    for path in part_files(results_dir, config_hash):
        if check_part(path)[1] is None:
            meta = file_metadata(path)
            entry = {k: meta.get(k) for k in PROVENANCE_KEYS}
            out.append(entry)
            for v in _column_versions(path):
                if v != entry["model_version"]:
                    out.append({**entry, "model_version": v})
    return out


def _column_versions(path: Path) -> list[Any]:
    """The distinct values of a part file's ``model_version`` column (none without it)."""
    try:
        if "model_version" not in pq.read_schema(path).names:
            return []
        col = pq.read_table(path, columns=["model_version"]).column("model_version")
        return sorted({None if v is None else int(v) for v in col.to_pylist()}, key=lambda v: (v is None, v or 0))
    except Exception:  # noqa: BLE001 - unreadable: check_part has named the file
        return []


def _warn_skip(path: Path, reason: str, strict: bool) -> None:
    msg = f"skipping {path}: {reason}"
    if strict:
        raise ValueError(f"bapp.results: {msg}")
    warnings.warn(msg, ForeignFileWarning, stacklevel=3)


def check_part(path: str | Path) -> tuple[set[int], str | None]:
    """Validate one part file against its folder; return (trials it holds, problem or None).

    A valid part file is a readable Parquet file whose schema has the :data:`ROW_KEY`
    columns, every known column with its :data:`COLUMNS` type, whose
    ``config_hash`` column (and metadata, when present) names the folder it sits in, and
    whose ``trials`` metadata, when present, lists exactly the trials of its rows. A
    truncated, empty, foreign-schema or misplaced file gets a problem string instead.
    """
    table, problem = _read_part(Path(path), ["config_hash", "trial"])
    if problem:
        return set(), problem
    return {int(x) for x in table.column("trial").to_pylist()}, None


def _read_part(path: Path, columns: Sequence[str] | None) -> tuple[pa.Table | None, str | None]:
    """(table of ``columns`` present in the file, None) or (None, problem); see check_part."""
    folder = path.parent.name
    try:
        schema = pq.read_schema(path)
    except Exception as exc:  # noqa: BLE001 - truncated, empty, not Parquet at all
        return None, f"not a readable Parquet file ({type(exc).__name__}: {_first(exc)})"
    missing = [c for c in ROW_KEY if c not in schema.names]  # a row's identity; other columns may be
    if missing:                                                 # left out by hand-made datasets
        return None, f"not a bapp part file (lacks the columns {', '.join(missing)})"
    wrong = [f"{f.name} is {f.type}, not {COLUMNS[f.name]}" for f in schema
             if f.name in COLUMNS and not _compatible(f.type, COLUMNS[f.name])]
    if wrong:
        return None, f"not a bapp part file ({'; '.join(wrong)})"
    try:
        meta = json.loads((schema.metadata or {}).get(METADATA_KEY, b"{}"))
    except ValueError:
        return None, "its bapp metadata is not valid JSON"
    if not isinstance(meta, dict):
        return None, "its bapp metadata is not a JSON object"
    if meta.get("config_hash") not in (None, folder):
        return None, f"it holds config {meta['config_hash']}, not {folder} (the folder it is in)"
    cols = None if columns is None else list(dict.fromkeys(c for c in [*columns, "config_hash", "trial"]
                                                           if c in schema.names))
    try:
        table = pq.read_table(path, columns=cols)
        hashes = set(table.column("config_hash").to_pylist())
        trials = {int(x) for x in table.column("trial").to_pylist()}
    except Exception as exc:  # noqa: BLE001 - a damaged data page
        return None, f"its rows cannot be read ({type(exc).__name__}: {_first(exc)})"
    for i, f in enumerate(table.schema):  # e.g. pandas' large_string: read as bapp's own type
        if f.name in COLUMNS and not f.type.equals(COLUMNS[f.name]):
            try:
                table = table.set_column(i, f.name, table.column(i).cast(COLUMNS[f.name]))
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                return None, f"column {f.name} cannot be read as {COLUMNS[f.name]} ({_first(exc)})"
    if hashes != {folder}:
        return None, f"its rows belong to config(s) {', '.join(sorted(map(str, hashes)))}, not {folder}"
    listed = meta.get("trials")
    if listed is not None and {int(x) for x in listed} != trials:
        return None, f"its metadata lists trials {sorted(listed)} but its rows hold {sorted(trials)}"
    return table, None


def _read_part_cached(path: Path, columns: Sequence[str] | None, cache: dict | None):
    """:func:`_read_part`, remembered in ``cache`` (None: no cache) under the file's identity."""
    if cache is None:
        return _read_part(path, columns)
    try:
        st = path.stat()
    except OSError:
        return _read_part(path, columns)  # gone since it was listed: let the reader say so
    key = (str(path), st.st_ino, st.st_size, st.st_mtime_ns, None if columns is None else tuple(columns))
    if key not in cache:
        cache[key] = _read_part(path, columns)
    return cache[key]


def _kind(t: pa.DataType) -> str:
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        return "string"
    if pa.types.is_integer(t):
        return "integer"
    if pa.types.is_floating(t):
        return "float"
    if pa.types.is_boolean(t):
        return "bool"
    if pa.types.is_list(t) or pa.types.is_large_list(t):
        return f"list<{_kind(t.value_type)}>"
    return str(t)


def _compatible(actual: pa.DataType, expected: pa.DataType) -> bool:
    """Same kind of value (string / large_string, int32 / int64, ...): read as bapp's type.
    An all-null column (pandas writes those as ``null``) is compatible with anything."""
    return pa.types.is_null(actual) or _kind(actual) == _kind(expected)


def _first(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else ""


def stray_files(results_dir: str | Path, config_hash: str | None = None) -> list[Path]:
    """Visible files that are not part files: in the folder of ``config_hash``, or (None) in
    every config folder and at the top of ``results_dir``. Hidden names (``.``, ``_``) are
    the dataset's own (temporary files, manifests, the lock) and are not listed."""
    root = Path(results_dir)
    if not root.is_dir():
        return []
    if config_hash is not None:
        dirs = [root / config_hash]
        out: list[Path] = []
    else:
        dirs = [d for d in sorted(root.iterdir()) if d.is_dir() and not d.name.startswith(("_", "."))]
        out = [f for f in sorted(root.iterdir()) if not f.is_dir() and not f.name.startswith(("_", "."))]
    for d in dirs:
        if d.is_dir():
            out += [f for f in sorted(d.iterdir()) if not f.name.startswith((".", "_"))
                    and not (f.is_file() and f.match(PART_GLOB))]
    return out


MAX_STRAY_WARNINGS = 5


def _report_strays(results_dir, config_hash, strict: bool) -> None:
    """Name the first few stray files; a results_dir pointed at some other tree (``.``,
    ``$HOME``) gives one summary line for the rest, not thousands of lines."""
    strays = stray_files(results_dir, config_hash)
    for f in strays[:MAX_STRAY_WARNINGS]:
        _warn_skip(f, "not a part file (part-*.parquet) of this dataset; ignored", strict)
    if len(strays) > MAX_STRAY_WARNINGS:
        _warn_skip(Path(results_dir), f"and {len(strays) - MAX_STRAY_WARNINGS} more files that are not "
                   "part files of this dataset; is results_dir the right directory?", strict)


def report_strays(results_dir: str | Path) -> None:
    """Name (ForeignFileWarning) the first few files under ``results_dir`` that are not part of
    the dataset: at its top and in every config folder."""
    _report_strays(results_dir, None, False)


def done_trials(results_dir: str | Path, config_hash: str, strict: bool = False) -> set[int]:
    """Trials of ``config_hash`` already stored in ``results_dir`` (complete by construction).

    A file that fails :func:`check_part` is as good as absent (its trials are recomputed) and
    is reported with a :class:`ForeignFileWarning` naming it (``strict``: a ValueError).
    """
    done: set[int] = set()
    for path in part_files(results_dir, config_hash):
        trials, problem = check_part(path)
        if problem:
            _warn_skip(path, problem, strict)  # the same words as load(): shown once by bapp-run
            continue
        done.update(trials)
    _report_strays(results_dir, config_hash, strict)
    return done


# ---------------------------------------------------------------------- reading
def load(results_dir: str | Path, columns: Sequence[str] | None = None, strict: bool = False,
         cache: dict | None = None, **filters: Any) -> pd.DataFrame:
    """All rows under ``results_dir`` as a pandas DataFrame, optionally filtered.

    ``filters`` are column=value pairs; a value may be a scalar or a list (any of). Float
    columns match with a tolerance of 1e-9, so ``lethality=0.7`` finds the rows of a
    ``range(0.5,1.0,0.1)`` sweep. Numbers come back as int64 / float64 / bool, strings as
    strings, ``path_cells`` as integer arrays. Rows are sorted by (config_hash, trial, round,
    robot), with duplicates (the same trial stored twice by concurrent identical runs) dropped.
    ``columns`` restricts the columns read (the filter and key columns are always read).
    ``cache`` (a dict the caller keeps between calls) holds what each part file gave, keyed by
    its path, inode, size and modification time: a part file is written once, under a new
    name, and never changed, so a later call reads only the files that are new since (the
    looks of bapp-decide read a growing dataset again and again). The rows are the same as
    without it.
    ``config_hash=`` (one hash or a list) reads only those configurations; without it, rows
    of one cell (the same :data:`SUMMARY_KEYS`) from several configurations raise a
    :class:`MixedConfigWarning` naming the hashes and the keys that differ.
    A file that is not a valid part file of its folder (truncated, empty, another schema,
    another config's rows, see :func:`check_part`) or a stray file in a config folder is
    skipped with a :class:`ForeignFileWarning` naming it; ``strict=True`` raises ValueError.

    >>> df = load("outputs/results", planner="sig", lethality=[0.7, 0.9])  # doctest: +SKIP
    """
    import pandas as pd

    if "config_hash" in filters:  # read only those configs' directories
        hashes = filters["config_hash"]
        hashes = list(hashes) if isinstance(hashes, (list, tuple, set)) else [hashes]
        files = [f for h in hashes for f in part_files(results_dir, str(h))]
    else:
        files = part_files(results_dir)
    read_cols = None
    if columns is not None:
        read_cols = list(dict.fromkeys([*columns, *filters, *ROW_KEY]))
    tables = []
    for path in files:
        t, problem = _read_part_cached(Path(path), read_cols, cache)
        if problem is not None:
            _warn_skip(path, problem, strict)
            continue
        tables.append(t.replace_schema_metadata(None))
    if "config_hash" in filters:
        for h in hashes:
            _report_strays(results_dir, str(h), strict)
    else:
        _report_strays(results_dir, None, strict)
    if not tables:
        df = pd.DataFrame({c: pd.Series(dtype=_pandas_dtype(COLUMNS[c])) for c in (read_cols or COLUMNS)
                           if c in COLUMNS})
    else:
        table = pa.concat_tables(tables, promote_options="default")
        df = table.to_pandas()
    for c in NULLABLE_BOOL:
        if c in df.columns:  # the same dtype whether or not the rows read hold a null
            df[c] = df[c].astype("boolean")
    for key, value in filters.items():
        if key not in df.columns:
            raise ValueError(f"load(): unknown column {key!r}; allowed: {', '.join(df.columns)}")
        df = df[_match(df[key], value)]
    df = df.drop_duplicates(subset=[c for c in ROW_KEY if c in df.columns])
    df = df.sort_values([c for c in ROW_KEY if c in df.columns], kind="stable").reset_index(drop=True)
    if "config_hash" not in filters:
        _warn_mixed(results_dir, df)
    return df


class MixedConfigWarning(UserWarning):
    """:func:`load` selected the rows of several configurations that its columns cannot tell
    apart (the same experiment, planner, lethality, grid, team and path length)."""


def _flat(config: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(config, dict):
        return {prefix[:-1]: config}
    out: dict[str, Any] = {}
    for k, v in config.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def _warn_mixed(results_dir, df) -> None:
    """Warn, naming the config hashes and the keys that differ, when rows of one cell (same
    :data:`SUMMARY_KEYS`) come from several configurations: averaging them mixes, e.g., runs
    of 10 and 100 rounds. Pass ``config_hash=`` to choose."""
    if df.empty or "config_hash" not in df.columns:
        return
    keys = [k for k in SUMMARY_KEYS if k in df.columns]
    cells = df.groupby(keys, sort=True)["config_hash"].unique() if keys else None
    if cells is None:
        return
    for cell, hashes in cells.items():
        if len(hashes) < 2:
            continue
        hashes = sorted(map(str, hashes))
        configs = {}
        for h in hashes:
            try:
                configs[h] = _flat(read_manifest(results_dir, h).get("config", {}))
            except (OSError, ValueError):
                configs[h] = {}
        names = sorted({k for c in configs.values() for k in c} - {"results_dir"})
        differ = [k for k in names if len({json.dumps(c.get(k), sort_keys=True, default=str)
                                           for c in configs.values()}) > 1]
        shown = ", ".join(f"{h} ({', '.join(f'{k}={configs[h].get(k)!r}' for k in differ[:4])})" for h in hashes)
        where = ", ".join(f"{k}={v!r}" for k, v in zip(keys, cell if isinstance(cell, tuple) else (cell,)))
        warnings.warn(f"load({str(results_dir)!r}): the rows of {where} come from {len(hashes)} configurations: "
                      f"{shown}; they differ in {', '.join(differ) or 'keys no manifest records'}; pass "
                      "config_hash=... to read one", MixedConfigWarning, stacklevel=3)


def _pandas_dtype(t: pa.DataType):
    if pa.types.is_integer(t):
        return "int64"
    if pa.types.is_floating(t):
        return "float64"
    if pa.types.is_boolean(t):
        return "bool"
    return "object"


def _match(col: pd.Series, value: Any) -> pd.Series:
    import pandas as pd

    values = list(value) if isinstance(value, (list, tuple, set, np.ndarray)) else [value]
    if pd.api.types.is_float_dtype(col):
        arr = col.to_numpy()
        mask = np.zeros(len(col), dtype=bool)
        for v in values:
            mask |= np.isclose(arr, float(v), rtol=0.0, atol=1e-9)
        return pd.Series(mask, index=col.index)
    return col.isin(values)


# ---------------------------------------------------------------------- summaries


def final_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The last row (last round, last robot) of every (config_hash, trial)."""
    if df.empty:
        return df
    last = df.sort_values(list(ROW_KEY), kind="stable").groupby(["config_hash", "trial"], sort=True).tail(1)
    return last.reset_index(drop=True)


def summarize(df: pd.DataFrame, by: Sequence[str] = ("planner",)) -> pd.DataFrame:
    """Final normalised entropy and final robots lost per group: mean, 95 % CI half-width, n.

    The CI is :func:`bapp.verdicts.stats.t_interval` over trials, ``t_{0.975, n-1} * sd / sqrt(n)``
    (NaN for one trial).
    """
    import pandas as pd

    last = final_rows(df)
    out = []
    for key, g in last.groupby(list(by), sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        row = dict(zip(by, key))
        n = len(g)
        row["trials"] = n
        for col in ("entropy", "robots_lost"):
            est = t_interval(g[col].to_numpy(dtype=float))
            row[f"{col}_mean"] = est.mean
            row[f"{col}_ci95"] = est.half_width
        out.append(row)
    return pd.DataFrame(out)


def format_summary(summary: pd.DataFrame, by: Sequence[str]) -> str:
    """A plain-text table of :func:`summarize` output."""
    def pm(m, h):
        return f"{m:.3f} ± {h:.3f}" if not math.isnan(h) else f"{m:.3f} ± n/a"

    header = [*by, "trials", "final entropy (95% CI)", "robots lost (95% CI)"]
    rows = [[_fmt(r[k]) for k in by] + [str(r["trials"]), pm(r["entropy_mean"], r["entropy_ci95"]),
            pm(r["robots_lost_mean"], r["robots_lost_ci95"])] for _, r in summary.iterrows()]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(line.rstrip() for line in lines)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def iter_configs(results_dir: str | Path) -> Iterable[tuple[str, dict[str, Any]]]:
    """(config_hash, manifest) of every config stored under ``results_dir``."""
    root = Path(results_dir)
    found = {d.name for d in (root / MANIFEST_DIR).iterdir() if d.is_dir()} if (root / MANIFEST_DIR).is_dir() else set()
    for h in sorted(found | set(_config_dirs(root))):  # a damaged or lost manifest: from the part files
        m = manifest_of(root, h)
        if m is not None:
            yield h, m


#: columns that may tell summary rows apart, in display order
SUMMARY_KEYS = ("experiment", "planner", "lethality", "rows", "cols", "n_robots", "path_length")


def format_reports(reports: Sequence[Any], stored_only: bool = False) -> str:
    """Where the results of some runs are, and final entropy / robots lost per config
    (mean ± 95 % CI), as printed after ``bapp-run``.

    ``reports`` are :class:`bapp.run.runner.RunReport`; ``stored_only``: they say only how many
    trials are stored (jobs that ran elsewhere). Only each run's own trials are summarised.
    """
    import pandas as pd

    lines, frames = [], []
    for r in reports:
        df = load(r.results_dir, config_hash=r.config_hash, columns=["entropy", "robots_lost", *SUMMARY_KEYS])
        frames.append(df[df["trial"] < r.trials])
    if len(reports) == 1:
        r = reports[0]
        counts = (f"{r.completed} of {r.trials} trials stored" if stored_only else
                  f"{r.trials} trials, {r.completed} computed now, {r.skipped} already there"
                  + (f", {len(r.failed)} failed" if r.failed else ""))
        lines.append(f"results: {r.results_dir}  (config {r.config_hash}: {counts})")
    if not frames:
        return "\n".join(lines)
    df = pd.concat(frames, ignore_index=True)
    if df.empty:
        return "\n".join([*lines, "no completed trials to summarise"])
    if len(reports) > 1:
        dirs = sorted({str(r.results_dir) for r in reports})
        lines.append(f"results of {len(reports)} jobs: {', '.join(dirs)}")
    by = ["planner", "lethality"] if len(reports) == 1 else \
        [k for k in SUMMARY_KEYS if k == "planner" or df[k].nunique() > 1]
    lines.append(format_summary(summarize(df, by=by), by))
    lines.append(f"load with: bapp.results.load({str(reports[0].results_dir)!r}, planner=..., lethality=...)")
    return "\n".join(lines)


def tune_objective(df: pd.DataFrame, name: str, weight: float = 1.0) -> float:
    """One number summarising the trials in ``df`` (rows of one config), lower is better.

    * ``entropy_auc``: the normalised map entropy averaged over the rounds of a trial (the
      area under its entropy curve divided by the rounds), then over trials;
    * ``final_entropy``: the entropy after the last round, averaged over trials;
    * ``robots_lost``: the robots lost by the end of a trial, averaged over trials;
    * ``weighted``: ``entropy_auc + weight * (robots lost / robots deployed)``.

    NaN when ``df`` holds no rows (Optuna then records the trial as failed).
    """
    if name not in TUNE_OBJECTIVES:
        raise ValueError(f"tune.objective={name!r}: must be one of {', '.join(TUNE_OBJECTIVES)}")
    if df.empty:
        return math.nan
    rounds = df.groupby(["trial", "round"], sort=True).agg(entropy=("entropy", "first"),
                                                          lost=("robots_lost", "max"), sent=("robot", "size"))
    per_trial = rounds.groupby(level="trial").agg(auc=("entropy", "mean"), lost=("lost", "max"),
                                                  sent=("sent", "sum"))
    final = final_rows(df)["entropy"]
    values = {"entropy_auc": per_trial["auc"].mean(), "final_entropy": final.mean(),
              "robots_lost": per_trial["lost"].mean(),
              "weighted": (per_trial["auc"] + weight * per_trial["lost"] / per_trial["sent"]).mean()}
    return float(values[name])


def stored_objective(report: Any, name: str, weight: float = 1.0) -> float:
    """:func:`tune_objective` of the stored rows of one run (a :class:`bapp.run.runner.RunReport`),
    over the trials it asked for."""
    df = load(report.results_dir, config_hash=report.config_hash,
              columns=["entropy", "robots_lost", "round", "robot", "trial"])
    return tune_objective(df[df["trial"] < report.trials], name, weight)

