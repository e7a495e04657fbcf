"""Exported policies: what a robot's decision looks like to a learned policy, and the numpy
forward pass that reads a policy file (no training stack at run time).

The policy sees a window of (2 R + 1)^2 cells around the robot, R = :data:`RADIUS`, in five
channels, then four numbers:

- ``reach``: the cells the robot may still enter with the steps it has left (in its sector,
  not the base, not visited unless revisits are allowed, within Chebyshev distance of the
  steps left);
- the belief, its Shannon entropy (bits) and the assumed lethality, each on those cells only;
- the cells this path has visited;
- steps left / T, robots lost / robot pool, the robot's assumed malfunction rate, and 1.

Only cells a path can still reach carry map values, so the features are the same on the whole
map (the environments) and on the window of the map a plan request holds (the planner).

A policy file is an ``.npz`` of the layers ``w0, b0, w1, b1, ...`` (tanh between them, logits
out) and ``meta``, a JSON string: format, features, n_features, n_actions, allow_stay,
model_version, and how it was trained. :func:`load_policy` refuses a file of another feature
layout, action set or model version in one line naming the file.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "bapp-policy"
FEATURES = "window5-v1"  # the layout below; change the name whenever the layout changes
RADIUS = 5
CHANNELS = 5
N_SCALARS = 4
LN2 = math.log(2.0)


def n_features() -> int:
    return CHANNELS * (2 * RADIUS + 1) ** 2 + N_SCALARS


_OFFSETS: dict = {}


def _offsets():
    o = _OFFSETS.get(RADIUS)
    if o is None:
        d = np.arange(-RADIUS, RADIUS + 1)
        dr, dc = np.meshgrid(d, d, indexing="ij")
        o = _OFFSETS[RADIUS] = (dr.ravel(), dc.ravel(), np.maximum(np.abs(dr), np.abs(dc)).ravel())
    return o


def features(belief: np.ndarray, lethality: np.ndarray, allowed: np.ndarray, visited: np.ndarray, pos: int,
             cols: int, steps_left: int, T: int, lost: int, total: int, malfunction: float,
             revisit: bool) -> np.ndarray:
    """The policy's input (float32, :func:`n_features`) for a robot at flat cell ``pos`` of a
    grid ``cols`` wide; the maps are flat over that grid."""
    n = allowed.shape[0]
    rows = n // cols
    dr, dc, dist = _offsets()
    r, c = divmod(int(pos), cols)
    rr, cc = r + dr, c + dc
    inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
    cell = np.where(inside, rr * cols + cc, 0)
    reach = inside & allowed[cell] & (dist <= steps_left)
    if not revisit:
        reach &= ~visited[cell]
    p = np.where(reach, belief[cell], 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(p * np.log(np.where(p > 0, p, 1.0)) + (1 - p) * np.log(np.where(p < 1, 1 - p, 1.0))) / LN2
    out = np.empty(n_features(), dtype=np.float32)
    k = dr.size
    out[0:k] = reach
    out[k:2 * k] = p
    out[2 * k:3 * k] = np.where(reach, h, 0.0)
    out[3 * k:4 * k] = np.where(reach, lethality[cell], 0.0)
    out[4 * k:5 * k] = inside & visited[cell]
    out[5 * k:] = (steps_left / max(T, 1), lost / max(total, 1), malfunction, 1.0)
    return out


class PolicyError(ValueError):
    """A policy file that cannot be used: one line naming the file."""


@dataclass(frozen=True)
class Policy:
    layers: tuple  # ((w, b), ...), w of shape (in, out)
    meta: dict
    path: str

    @property
    def n_actions(self) -> int:
        return int(self.meta["n_actions"])

    def logits(self, x: np.ndarray) -> np.ndarray:
        h = np.asarray(x, dtype=np.float64)
        last = len(self.layers) - 1
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < last:
                h = np.tanh(h)
        return h

    def act(self, x: np.ndarray, mask: np.ndarray) -> int:
        """The allowed action of highest logit (the lowest index among equals)."""
        z = self.logits(x)
        z = np.where(np.asarray(mask) > 0, z, -np.inf)
        return int(np.argmax(z))


def save_policy(path, layers, meta: dict) -> Path:
    """Write a policy file (the layers as (w, b) pairs, w of shape (in, out))."""
    from bapp import MODEL_VERSION

    path = Path(path)
    meta = {"format": FORMAT, "features": FEATURES, "n_features": n_features(), "model_version": MODEL_VERSION,
            **meta}
    arrays = {"meta": np.array(json.dumps(meta, sort_keys=True))}
    for i, (w, b) in enumerate(layers):
        arrays[f"w{i}"] = np.asarray(w, dtype=np.float32)
        arrays[f"b{i}"] = np.asarray(b, dtype=np.float32)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)
    return path


def load_policy(path, n_actions: int | None = None, key: str | None = None) -> Policy:
    """Read and check a policy file; :class:`PolicyError` (one line naming it) when it cannot be used.
    ``key``: how the message names the file (default ``planner.policy=<path>``)."""
    from bapp import MODEL_VERSION

    p = Path(path)
    where = key or f"planner.policy={str(path)!r}"
    if not p.is_file():
        raise PolicyError(f"{where}: no such file; allowed: a policy file written by bapp-train (.npz), or '' for "
                          "the shipped one")
    if not zipfile.is_zipfile(p):
        raise PolicyError(f"{where}: not a policy file (not an .npz archive; a corrupt or foreign file)")
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        raise PolicyError(f"{where}: not a readable policy file ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else 'corrupt'})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyError(f"{where}: not a bapp policy file (format {meta.get('format') if isinstance(meta, dict) else None!r})")
    if meta.get("features") != FEATURES or meta.get("n_features") != n_features():
        raise PolicyError(f"{where}: made for the observation layout {meta.get('features')!r} "
                          f"({meta.get('n_features')} inputs); this bapp reads {FEATURES!r} ({n_features()} inputs); "
                          "train it again with bapp-train")
    if meta.get("model_version") != MODEL_VERSION:
        raise PolicyError(f"{where}: trained on model version {meta.get('model_version')!r}; this bapp is model "
                          f"version {MODEL_VERSION!r}; train it again with bapp-train")
    if n_actions is not None and meta.get("n_actions") != n_actions:
        raise PolicyError(f"{where}: chooses among {meta.get('n_actions')} moves; this grid has {n_actions} "
                          f"(grid.allow_stay={'true' if n_actions == 9 else 'false'}); allowed: a policy trained "
                          "with the same grid.allow_stay")
    layers, i = [], 0
    while f"w{i}" in data:
        layers.append((data[f"w{i}"].astype(np.float64), data[f"b{i}"].astype(np.float64)))
        i += 1
    try:
        dims = [n_features()] + [w.shape[1] for w, _ in layers]
        ok = bool(layers) and all(w.ndim == 2 and w.shape[0] == d and b.shape == (w.shape[1],)
                                  for (w, b), d in zip(layers, dims)) and dims[-1] == meta.get("n_actions")
        ok = ok and all(np.all(np.isfinite(w)) and np.all(np.isfinite(b)) for w, b in layers)
    except (AttributeError, IndexError):
        ok = False
    if not ok:
        raise PolicyError(f"{where}: its layers do not chain from {n_features()} inputs to {meta.get('n_actions')} "
                          "finite logits (a corrupt or hand-edited file)")
    return Policy(tuple(layers), meta, str(p))
