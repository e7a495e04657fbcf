"""The exact joint posterior over hazard layouts.

The mean-field belief of :mod:`bapp.belief` keeps only per-cell marginals. :class:`JointBelief`
keeps every path outcome as a likelihood factor instead::

    P(X | O) ∝ prod_i p0_i^X_i (1 - p0_i)^(1 - X_i) * prod_k L_k(X)
    L_k(X) = S_k(X) if path k returned, 1 - S_k(X) if it failed

with ``S_k(X)`` the probability that path k returns given the layout X under the failure model
of the mission. Every failure model bapp knows makes ``log S_k`` linear in X::

    log S_k(X) = c_k + sum_{i in path k} [X_i la_ki + (1 - X_i) lb_ki]

(:data:`FAILURE_MODELS` maps a model name to the function giving ``la``, ``lb`` and ``c``), so a
factor is stored as those per-cell terms plus its outcome.

Cells with a prior of exactly 0 or 1 are constants; the other touched cells ("variables") fall
into connected components of the graph in which two cells are linked when some path holds both.
The posterior factorises over the components. :meth:`JointBelief.marginals` enumerates every
component of at most ``exact_max`` variables (all 2^k layouts, Gray-code order, in log space)
and runs a systematic-scan Gibbs sampler on the larger ones. The Gibbs marginal of a cell is the
Rao-Blackwellised average of its full conditional P(X_i = 1 | X_-i) over the kept sweeps, and
its Monte Carlo standard error comes from batch means (``stderr``).

Probabilities are P(hazard); logarithms are natural.

The package: the failure models and factors (:mod:`~bapp.joint.factors`), the numba kernels of
the enumeration and the sampler (:mod:`~bapp.joint.kernels`), the convergence diagnostics
(:mod:`~bapp.joint.diagnostics`) and :class:`JointBelief` itself (:mod:`~bapp.joint.posterior`).
The names below are importable from here.
"""

from __future__ import annotations

from bapp.belief import ImpossibleOutcome
from bapp.joint.diagnostics import RHAT_MAX, _batch_stderr, _Diagnostics, _final_summaries, _summaries, split_rhat
from bapp.joint.factors import FAILURE_MODELS, Factor, log_survival_terms
from bapp.joint.kernels import _enumerate, _gibbs, _gibbs_consts, _gibbs_core
from bapp.joint.posterior import ConvergenceWarning, JointBelief

__all__ = ["JointBelief", "FAILURE_MODELS", "log_survival_terms", "ImpossibleOutcome", "ConvergenceWarning",
           "RHAT_MAX", "split_rhat", "Factor",
           # what the tests and the bench reach for
           "_Diagnostics", "_batch_stderr", "_enumerate", "_final_summaries", "_gibbs",
           "_gibbs_consts", "_gibbs_core", "_summaries"]
