"""The results store: Parquet schema, atomic chunk writes, manifests, the index, resume state.

The write side of the results dataset, and the checks that decide which files belong to it:
what the runner and the sweep use to store trials and to know which are done. The reader a
user calls, :func:`bapp.results.load`, and the summaries printed after a run live in
:mod:`bapp.results`, one layer above; it reads the part files through :func:`part_files`,
:func:`_read_part_cached`, :func:`_warn_skip` and :func:`_report_strays` of this module, so a
file is judged by the same rules whether a run resumes or a user reads.

Layout of ``results_dir`` (one Parquet dataset; any Parquet reader can read the part files)::

    results_dir/
      <config_hash>/
        part-<hash>-t00000-t00004-<pid>-<uuid>.parquet
      _manifests/
        manifest.json                index: config hash -> experiment, planner, trials, ...
        <config_hash>/manifest.json  full resolved config, bapp version, git commit, ...

Names starting with ``_`` or ``.`` are skipped by Parquet dataset readers, so
``pandas.read_parquet(results_dir)`` reads exactly the rows (use :func:`bapp.results.load` for
sorted, deduplicated, filtered rows).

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
import os
import uuid
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from bapp.run.schema import REQUIRED, ROW_KEY, ForeignFileWarning

#: Columns of every row (docs/model.md §9 plus the extra keys of bapp.model.mission.simulate),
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
    "alpha_decisive": pa.bool_(),  # null for planners without an alpha sweep (docs/model.md §12)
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
