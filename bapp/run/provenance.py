"""What made a result: the bapp version, the model version and the git state of the source.

Every part file and manifest of a results directory records :func:`provenance`; a resume
compares the stored model version with :data:`bapp.MODEL_VERSION` (see :mod:`bapp.run.runner`).
"""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path
from typing import Any, Optional

from bapp import MODEL_VERSION, __version__


@functools.lru_cache(maxsize=1)
def git_state() -> tuple[Optional[str], Optional[bool]]:
    """(commit, dirty) of the bapp source tree when it is a git checkout (editable installs).

    (None, None) for an installed wheel, even one installed in a venv inside some checkout:
    the package's own files must be tracked by git. ``dirty`` is true when tracked files
    differ from the commit. Cached: the source does not change under a running process.
    """
    here = Path(__file__).resolve().parents[1] / "__init__.py"  # the package bapp itself

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=here.parent, capture_output=True, text=True,
                              timeout=5, check=True).stdout.strip()

    try:
        git("ls-files", "--error-unmatch", here.name)
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit, dirty


def provenance() -> dict[str, Any]:
    """The keys every part file and manifest carries: bapp_version, model_version,
    git_commit, git_dirty."""
    commit, dirty = git_state()
    return {"bapp_version": __version__, "model_version": MODEL_VERSION,
            "git_commit": commit, "git_dirty": dirty}


def describe(meta: dict[str, Any]) -> str:
    """``model version 1 (bapp 0.1.0, commit 1a2b3c4d)`` for stored provenance metadata."""
    version = meta.get("model_version")
    what = f"model version {version}" if version is not None else "an unversioned model"
    bits = [f"bapp {meta['bapp_version']}"] if meta.get("bapp_version") else []
    commit = meta.get("git_commit")
    if commit:
        bits.append(f"commit {str(commit)[:8]}" + ("-dirty" if meta.get("git_dirty") else ""))
    return what + (f" ({', '.join(bits)})" if bits else "")
