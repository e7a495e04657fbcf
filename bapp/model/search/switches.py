"""The switches of the path search, and its one counter.

Each switch is a one-element list (the counter a small array) that the drivers read each time
they plan, so a test or the bench flips it in place, ``search.INCREMENTAL[0] = False``, and every
module of :mod:`bapp.model.search` sees the change. Never rebind them
(``monkeypatch.setattr(search, "INCREMENTAL", [False])`` would change the package's name only,
not the object the drivers read); set the element.
"""

from __future__ import annotations


import numpy as np




# True: self-avoiding Shannon-form scores use the closed form of information._finish_sa;
# False: the direct formula. Both agree to ~1e-15; the switch exists so tests can check that
# the fast path changes no decision.
CLOSED_FORM = [True]
# True: self-avoiding Shannon-form beams score each candidate from its parent's running state
# (bapp.information._series_gain, O(1) in the path length) and select with _select_fast; False:
# the full-path kernel _beam_kernel, the reference the tests and the bench compare with. The
# two choose the same paths: the series is within _score_error of the closed form, and a step
# whose tie grouping depends on a difference smaller than that (a candidate within the error of
# the edge of its tie group) is scored again with the closed form, the reference's own scores,
# before it selects. Without that guard, rounding moved one tie in 13,997 fig3 deployments.
INCREMENTAL = [True]
# steps the incremental beam has selected, those it scored again with the closed form, the
# candidates it made, and those it scored (the rest were pruned by their brackets, see PRUNE):
# a diagnostic for the bench (threads planning at once may lose a count)
RESCORED = np.zeros(4, dtype=np.int64)
# True: beam_search makes its tie-break keys in the kernel from a PCG64 generator's stream
# (bapp.model.pcg) instead of drawing the whole block; False: it draws the block (the same keys, the
# same stream afterwards; the switch exists so tests and the bench can compare the two)
LAZY_KEYS = [True]
# True: a step of the incremental beam that makes more candidates than it keeps scores them in
# two passes: a bracket of each from its series' first eight terms, then the series only for
# those whose bracket reaches the tie group of the last one kept (_bracket, _prune; the same
# selection). False: every candidate's series at once (the tests compare the two).
PRUNE = [True]
TIE_REL = 1e-9  # scores within 1e-9 of the step's largest |score| count as ties
