"""Path generation over a region of the grid: beam search (forward search with belief
rollout) and the uniform random walk.

Cells are flat indices ``row * cols + col``. A region is a boolean mask of the cells a
robot may enter; the base cell is never enterable. A path starts next to the base; when no
region cell touches the base (a narrow sector) the robot is carried to the region's entry
cell (the region cell nearest the base, lowest index on ties), which becomes c_1.

The beam keeps at most ``beam_width`` partial paths per step. Two partial paths with the same
cells (as a multiset) and the same last cell have the same score and the same futures, so
only one of them is kept; ties in score are broken by random keys drawn from the planner's
generator; "equal" means within 1e-9 of the largest |score| of the step (see
:data:`TIE_REL`): far above the rounding of the objective (about 1e-15 relative for the closed
form, 1e-10 for the direct formula at the tiny survival probabilities of long paths) and
far below differences that matter.

The package, by what a reader looks for:

* :mod:`~bapp.model.search.grid`: :class:`Grid`, its neighbour table, the start and allowed
  cells of a region, the region masks of a team round (:func:`region_rows`) and the cells a
  path can reach from them;
* :mod:`~bapp.model.search.selection`: the kernels that pick the kept candidates of one beam
  step (ties, duplicates, heaps, the score brackets that prune);
* :mod:`~bapp.model.search.beam`: the beam kernels and their drivers (:func:`beam_search`,
  :func:`beam_setup`, the round batch ``_sweep_batch``, the duplicate hash keys);
* :mod:`~bapp.model.search.walk`: :func:`random_walk`;
* :mod:`~bapp.model.search.switches`: the switches (``CLOSED_FORM``, ``INCREMENTAL``,
  ``LAZY_KEYS``, ``PRUNE``) and the ``RESCORED`` counter, one object each, which every module
  reads: set ``search.INCREMENTAL[0]``, never rebind the name.

The names below are this package's interface; the planners, the mission, the bench and the
tests import them from here. A test that replaces a kernel the planners call through this
package (``monkeypatch.setattr(search, "_sweep_batch", ...)``) patches what they read, since
the planners look the name up here each time.
"""

from __future__ import annotations

from bapp.model.search.beam import (
    _HASH_KEYS,
    _NO_STREAM,
    _advance,
    _beam_inc,
    _beam_kernel,
    _beam_kernel_inc,
    _beam_work,
    _can_step,
    _choose,
    _hash_keys,
    _inc_scratch,
    _map_keys,
    _rescore,
    _step_arrays,
    _sweep_batch,
    beam_search,
    beam_setup,
)
from bapp.model.search.grid import (
    _REGIONS,
    Grid,
    _base_neighbours_into,
    _neighbour_table,
    _reach_cells,
    _start_cells_into,
    allowed_cells,
    known_starts,
    region_row_views,
    region_rows,
    start_cells,
)
from bapp.model.search.selection import (
    _RANK_MAX,
    _bracket,
    _by_score,
    _count_at_least,
    _floor_of_top,
    _keys_start,
    _keys_step,
    _prune,
    _repeats,
    _score_error,
    _select,
    _select_fast,
    _select_live,
    _select_scratch,
)
from bapp.model.search.switches import CLOSED_FORM, INCREMENTAL, LAZY_KEYS, PRUNE, RESCORED, TIE_REL
from bapp.model.search.walk import WALK_TRIES, random_walk

__all__ = [
    "CLOSED_FORM", "INCREMENTAL", "LAZY_KEYS", "PRUNE", "RESCORED", "TIE_REL", "WALK_TRIES",
    "Grid", "allowed_cells", "beam_search", "beam_setup", "known_starts", "random_walk",
    "region_row_views", "region_rows", "start_cells",
    # the kernels the planners, the bench and the tests call directly
    "_HASH_KEYS", "_NO_STREAM", "_RANK_MAX", "_REGIONS", "_advance", "_base_neighbours_into", "_beam_inc",
    "_beam_kernel", "_beam_kernel_inc", "_beam_work", "_bracket", "_by_score", "_can_step", "_choose",
    "_count_at_least", "_floor_of_top", "_hash_keys", "_inc_scratch", "_keys_start", "_keys_step", "_map_keys",
    "_neighbour_table", "_prune", "_reach_cells", "_repeats", "_rescore", "_score_error", "_select",
    "_select_fast", "_select_live", "_select_scratch", "_start_cells_into", "_step_arrays", "_sweep_batch",
]
