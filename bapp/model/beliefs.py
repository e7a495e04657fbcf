"""Belief models: what a mission believes about the map, behind one small protocol.

A belief model takes each round's path outcomes and gives the marginals P(hazard) per cell
that the planners read; the mission loop reads the same for every model. Two are built in:

- ``mean_field`` (docs/model.md §2, the paper's): each outcome updates the marginals of the
  path's cells one path after another, dropping the correlation a failure creates.
- ``joint`` (docs/model.md §11): the exact posterior over layouts (:class:`bapp.joint.JointBelief`);
  its marginals are enumerated or Gibbs-sampled after every round.

``belief.model=NAME`` selects the model the planners see; ``belief.track=NAME`` keeps a second
one beside it, fed the same outcomes, so both are scored on one trajectory without changing a
decision (``belief.track_joint=true`` is docs/model.md §11's spelling of that for the pair
mean_field / joint).

Writing a model (docs/extending.md, "Writing a belief model")::

    from bapp.model.beliefs import BeliefModel

    class Stubborn(BeliefModel):
        stochastic = False                      # draws nothing from its generator
        def __init__(self, prior, cfg, rng):
            self._b = prior.copy()
        def observe(self, paths, failed, lethality, malfunctions, failure_model):
            return np.empty(0, dtype=np.int64)  # flat cells whose marginal changed: none
        def marginals(self):
            return self._b

and declare it in the entry-point group ``bapp.beliefs`` of its package
(``stubborn = mypkg:Stubborn``), or call :func:`register_belief` in-process. Entry points are
resolved only when their name is selected, so a broken model breaks only the runs that ask
for it. Core library: no Hydra, no I/O.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence

import numpy as np

from bapp import belief as _belief

# ``cfg`` below is the mission's belief section (bapp.model.config.BeliefConfig), typed here as
# ``BeliefSection`` so that this module does not import the config module, which imports it.
BeliefSection = Any

# The score kernels (bapp.model.scores: numba) are imported where a mission starts, so that validating
# a config (which lists the models) does not load numba: the parent of a pool run never plans.

ENTRY_POINT_GROUP = "bapp.beliefs"
REFERENCE = "mean_field"  # the paper's model: its scores are the plain columns, it names no columns of its own


class BeliefModelError(ValueError):
    """An unknown or broken belief model; the message names it and what is allowed."""


class BeliefModel:
    """The protocol of a belief model (subclass it; the methods below are the contract).

    ``Model(prior, cfg, rng)``: ``prior`` is the (rows, cols) float64 map of initial P(hazard)
    (0 at the base), ``cfg`` the mission's :class:`bapp.model.config.BeliefConfig` (read-only), and
    ``rng`` the model's own ``numpy.random.Generator`` (or None when ``stochastic`` is False).
    """

    name = "belief"  # set by register_belief / the entry point's name
    stochastic = True  # the model draws random numbers from `rng`; False: it gets rng=None

    def __init__(self, prior: np.ndarray, cfg: BeliefSection, rng: Optional[np.random.Generator]):
        self.prior = prior

    def observe(self, paths: Sequence[np.ndarray], failed: Sequence[bool], lethality: np.ndarray,
                malfunctions: Sequence[float], failure_model: str) -> Optional[np.ndarray]:
        """Take one round's outcomes: per robot its path (flat cells row * cols + col, in path
        order, a repeated cell is a revisit; may be empty), whether it failed, and the gamma the
        model assumes for it; ``lethality`` is the (rows, cols) map of assumed lambda and
        ``failure_model`` the world's (docs/model.md §10).

        Returns the flat indices of the cells whose marginal may have changed (the map's
        scores are then updated from those only), or None when any may have.
        """
        raise NotImplementedError

    def marginals(self) -> np.ndarray:
        """The current (rows, cols) map of P(hazard). The mission does not modify it and does
        not keep it across :meth:`observe`; the model may update it in place."""
        raise NotImplementedError

    def diagnostics(self) -> dict:
        """The model's own row columns after the round (name -> a float, int or bool, kept as
        given), e.g. a Monte Carlo error or whether a sampler converged. Written in every row of
        a mission the model runs in; empty by default."""
        return {}

    def sample(self, n: int) -> np.ndarray:
        """n posterior layouts, a (n, rows, cols) bool array (the mutual_info objective needs
        them). Optional: models that cannot sample leave this out."""
        raise NotImplementedError(f"belief model {self.name} draws no posterior samples")

    @classmethod
    def samples(cls) -> bool:
        """Whether the model implements :meth:`sample`."""
        return cls.sample is not BeliefModel.sample


# ---------------------------------------------------------------------------- registry
_BUILTIN: dict[str, type] = {}  # in-process registrations, built-ins first
_LOADED: dict[str, type] = {}  # entry points resolved so far


def register_belief(name: str) -> Callable[[type], type]:
    """Class decorator: register a :class:`BeliefModel` subclass under ``name`` in this process."""

    def register(cls: type) -> type:
        if not (isinstance(cls, type) and issubclass(cls, BeliefModel)):
            raise TypeError(f"register_belief(name={name!r}): {cls!r} is not a subclass of bapp.model.beliefs.BeliefModel")
        old = _BUILTIN.get(name)
        if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
            raise TypeError(f"register_belief(name={name!r}): already registered by {old.__module__}.{old.__qualname__}")
        cls.name = name
        _BUILTIN[name] = cls
        return cls

    return register


def _entry_points() -> dict:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def belief_names() -> tuple[str, ...]:
    """Every model that can be selected: the registered ones, then those other packages declare
    in the entry-point group ``bapp.beliefs`` (read from their metadata, nothing imported)."""
    return tuple(dict.fromkeys([*_BUILTIN, *sorted(_entry_points())]))


def model_class(name: str, key: str = "belief.model") -> type:
    """The class of model ``name``, importing its entry point the first time it is asked for."""
    if isinstance(name, str) and name in _BUILTIN:
        return _BUILTIN[name]
    if isinstance(name, str) and name in _LOADED:
        return _LOADED[name]
    eps = _entry_points() if isinstance(name, str) else {}
    if name not in eps:
        raise BeliefModelError(f"{key}={name!r}: no such belief model; allowed: {', '.join(belief_names())}")
    ep = eps[name]
    where = f"{key}={name}: entry point {ep.name} = {ep.value} of group {ENTRY_POINT_GROUP}"
    try:
        cls = ep.load()
    except Exception as exc:  # noqa: BLE001 - a broken plug-in is named in one line, not a traceback
        raise BeliefModelError(f"{where}: cannot be imported ({type(exc).__name__}: {exc})") from None
    if not (isinstance(cls, type) and issubclass(cls, BeliefModel)):
        raise BeliefModelError(f"{where}: {cls!r} is not a subclass of bapp.model.beliefs.BeliefModel")
    cls.name = name
    _LOADED[name] = cls
    return cls


def make_belief(name: str, prior: np.ndarray, cfg: BeliefSection, rng: Optional[np.random.Generator]) -> BeliefModel:
    """Build model ``name`` on the (rows, cols) ``prior``; ``rng`` is dropped for models that draw nothing."""
    cls = model_class(name)
    prior = np.array(prior, dtype=np.float64, copy=True)
    prior.setflags(write=False)
    return cls(prior, cfg, rng if cls.stochastic else None)


# ---------------------------------------------------------------------------- built-in models
def mean_field_round(flat_b: np.ndarray, paths, failed, flat_lam: np.ndarray, malfunctions,
                     failure_model: str = "per_step") -> np.ndarray:
    """The mean-field update of a round's outcomes, applied one path after another to the flat
    belief ``flat_b`` in place (docs/model.md §2 and §7); returns the flat cells it changed.

    The arithmetic of :func:`bapp.belief.update`, path by path: a compiled kernel
    (:func:`bapp.model._round._round_kernel`, the same operations in the same order) takes the common
    paths, and :func:`_path_update` (numpy) the ones it declines. An empty path changes nothing.
    Raises :class:`bapp.belief.ImpossibleOutcome` when an outcome has probability zero.
    """
    from bapp.model._round import _round_kernel  # numba: not loaded with this module (the runner's parent imports it)

    paths = [np.asarray(c, dtype=np.int64).ravel() for c in paths]
    failed = np.array([bool(f) for f in failed], dtype=np.bool_)
    gammas = np.array([float(g) for g in malfunctions], dtype=np.float64)
    if not (len(paths) == failed.size == gammas.size):
        raise ValueError(f"mean_field_round: {len(paths)} paths, {failed.size} outcomes and "
                         f"{gammas.size} malfunctions; they must be as many")
    lam = np.ascontiguousarray(flat_lam, dtype=np.float64)
    offs = np.zeros(len(paths) + 1, dtype=np.int64)
    np.cumsum([c.size for c in paths], out=offs[1:])
    cells = np.concatenate(paths) if paths else np.empty(0, dtype=np.int64)
    if not (flat_b.dtype == np.float64 and flat_b.ndim == 1 and flat_b.flags.c_contiguous
            and flat_b.flags.writeable and lam.shape == flat_b.shape
            and (cells.size == 0 or (cells.min() >= 0 and cells.max() < flat_b.size))):
        # what the kernel cannot take (it indexes without bounds checks): numpy, which raises
        return _mean_field_round_numpy(flat_b, paths, failed, flat_lam, gammas, failure_model)
    touched = np.empty(cells.size, dtype=np.int64)
    per_path = failure_model == "per_path"
    j, w = 0, 0
    while True:
        j, w = _round_kernel(flat_b, lam, cells, offs, failed, gammas, per_path, j, touched, w)
        if j == len(paths):
            break
        uniq = _path_update(flat_b, paths[j], bool(failed[j]), lam, float(gammas[j]), failure_model)
        touched[w:w + uniq.size] = uniq
        w += uniq.size
        j += 1
    return np.unique(touched[:w])


def _path_update(flat_b, cells, f, flat_lam, g, failure_model) -> np.ndarray:
    """One path's update through :func:`bapp.belief.posteriors` (numpy): the reference the
    kernel follows, and the route of the paths it declines. Returns the path's distinct cells."""
    uniq, n = _belief.visit_counts(cells)
    _, log_S, post0, post1 = _belief.posteriors(flat_b[uniq], flat_lam[uniq], g, n.astype(np.float64),
                                                failure_model)
    post = post1 if f else post0
    if np.isnan(post).any():
        what = "failure" if f else "return"
        raise _belief.ImpossibleOutcome(
            f"a {what} has probability zero under this belief (P(return) = {np.exp(log_S):.3g})"
        )
    flat_b[uniq] = post
    return uniq


def _mean_field_round_numpy(flat_b, paths, failed, flat_lam, malfunctions, failure_model="per_step"):
    # every path through the numpy route: what the kernel must reproduce bit for bit (tests)
    touched = [_path_update(flat_b, np.asarray(c, dtype=np.int64), f, flat_lam, g, failure_model)
               for c, f, g in zip(paths, failed, malfunctions) if np.asarray(c).size]
    return np.unique(np.concatenate(touched)) if touched else np.empty(0, dtype=np.int64)


@register_belief("mean_field")
class MeanField(BeliefModel):
    """docs/model.md §2: per-cell marginals, each outcome applied to its path's cells in turn."""

    stochastic = False

    def __init__(self, prior, cfg=None, rng=None):
        self._b = np.array(prior, dtype=np.float64, copy=True)
        self._view = self._b.view()
        self._view.setflags(write=False)

    def observe(self, paths, failed, lethality, malfunctions, failure_model):
        lam = np.asarray(lethality, dtype=np.float64).ravel()
        return mean_field_round(self._b.ravel(), paths, failed, lam, malfunctions, failure_model)

    def marginals(self):
        return self._view


@register_belief("joint")
class Joint(BeliefModel):
    """docs/model.md §11: the exact joint posterior, through :class:`bapp.joint.JointBelief`'s public
    interface; its marginals are recomputed from every outcome after each round."""

    def __init__(self, prior, cfg, rng):
        from bapp.joint import JointBelief

        self._jb = JointBelief(prior, exact_max=cfg.exact_max, samples=cfg.samples, burn_in=cfg.burn_in,
                               thin=cfg.thin, chains=cfg.chains, tolerance=cfg.tolerance,
                               max_samples=cfg.max_samples)
        self._rng = rng
        self._cols = prior.shape[1]
        self._b = prior
        self._touched = np.zeros(prior.size, dtype=bool)

    def observe(self, paths, failed, lethality, malfunctions, failure_model):
        for cells, f, g in zip(paths, failed, malfunctions):
            if cells.size:
                rc = np.stack(np.divmod(np.asarray(cells, dtype=np.int64), self._cols), axis=1)
                self._jb.observe(rc, f, lethality, g, failure_model=failure_model)
                self._touched[cells] = True
        self._b = self._jb.marginals(self._rng)
        return np.flatnonzero(self._touched)  # untouched cells keep their prior exactly

    def marginals(self):
        return self._b

    def diagnostics(self):
        # mean Monte Carlo standard error of the marginals over the map, 0 when all were enumerated;
        # the largest split R-hat of the Gibbs chains (1.0 when all were enumerated) and whether
        # every sampled component met belief.tolerance and R-hat <= 1.01 (docs/model.md)
        return {"joint_stderr": float(np.mean(self._jb.stderr)), "joint_rhat": float(np.max(self._jb.rhat)),
                "joint_converged": bool(self._jb.converged)}

    def sample(self, n):
        return self._jb.sample(n, self._rng)

    @property
    def joint_belief(self):
        return self._jb


# ---------------------------------------------------------------------------- a mission's beliefs
class MissionBeliefs:
    """The belief the planners see and the one tracked beside it, with their map scores.

    ``rngs``: the generators of the mission's belief streams; the first model of the pair that
    draws random numbers gets the first, the second one the next.

    Row columns (:meth:`columns`): ``entropy`` (normalised by the initial map's entropy),
    ``brier`` and ``logloss`` of the planners' belief, then, with a tracked model, for each
    model of the pair but mean_field (the paper's, whose scores the plain columns are when the
    planners see it) ``entropy_<name>``, ``brier_<name>``, ``logloss_<name>``, the gap
    mean |B_a - B_b| over the map (``mf_gap`` when mean_field is one of the two, else ``gap``),
    and last every model's own :meth:`BeliefModel.diagnostics`.
    """

    def __init__(self, model: str, track: Optional[str], prior: np.ndarray, truth: np.ndarray, cfg: BeliefSection,
                 rngs: Sequence[np.random.Generator]):
        from bapp.model.scores import MapScores, PairwiseSum

        names = [model] if track is None else [model, track]
        streams = iter(rngs)
        self.models = [make_belief(n, prior, cfg, next(streams) if model_class(n).stochastic else None) for n in names]
        self.scores = [MapScores(m.marginals(), truth) for m in self.models]
        h0 = self.scores[0].h0  # every model starts from the prior: one normalising entropy
        for s in self.scores[1:]:
            s.h0 = h0
        self._gap = PairwiseSum(self._gap_terms(np.arange(prior.size))) if track is not None else None
        self.gap_name = "mf_gap" if REFERENCE in names else "gap"

    @property
    def own(self) -> BeliefModel:
        return self.models[0]

    @property
    def belief(self) -> np.ndarray:
        """The planners' (rows, cols) marginals (do not keep across :meth:`observe`)."""
        return self.models[0].marginals()

    @property
    def entropy(self) -> float:
        return self.scores[0].entropy

    @property
    def cell_entropy(self) -> np.ndarray:
        """Per-cell Shannon entropy of the planners' belief, flat (read-only)."""
        return self.scores[0].cell_entropy

    def sample(self, n: int) -> np.ndarray:
        return self.models[0].sample(n)

    def _gap_terms(self, cells):
        a, b = (m.marginals().ravel()[cells] for m in self.models)
        return np.abs(a - b)

    def observe(self, paths, failed, lethality, malfunctions, failure_model) -> None:
        """Feed the round's outcomes to every model and bring the scores up to date."""
        changed = []
        for m, s in zip(self.models, self.scores):
            c = m.observe(paths, failed, lethality, malfunctions, failure_model)
            s.update(m.marginals(), c)
            changed.append(c)
        if self._gap is not None:
            cells = None if any(c is None for c in changed) else np.union1d(*changed)
            cells = np.arange(self._gap.values.size) if cells is None else cells
            self._gap.set(cells, self._gap_terms(cells))

    def columns(self) -> dict:
        s0 = self.scores[0]
        out = {"logloss": s0.logloss}
        if self._gap is not None:
            for m, s in zip(self.models, self.scores):
                if m.name != REFERENCE:
                    out.update({f"entropy_{m.name}": s.entropy, f"brier_{m.name}": s.brier,
                                f"logloss_{m.name}": s.logloss})
            out[self.gap_name] = self._gap.total / self._gap.values.size
        for m in self.models:
            extra = m.diagnostics()
            clash = (set(extra) & set(out)) | (set(extra) & {"entropy", "brier"})
            if clash:
                raise BeliefModelError(f"belief model {m.name}: diagnostics column {sorted(clash)[0]!r} "
                                       "is already a column of the row; allowed: a name of its own")
            out.update({k: v.item() if isinstance(v, np.generic) else v for k, v in extra.items()})
        return out
