"""Reporting: the paper's figures, the animation, REPORT.md, the decided verdicts and the atlas.

This layer owns everything drawn or written from the result rows: one module per figure
(``fig1`` ... ``fig5``, ``sensitivity``, ``ablation``, ``meanfield``, ``tuned``), the figure
registry and the data each figure needs (``registry``, ``data``), the reproduction report and
its claims (``report``), the decided verdicts of ``bapp-decide`` (``decide``), the claims atlas
(``atlas``), the animation (``animate``) and the ``bapp-figures`` entry point (``cli``). It may
import the results reader (:mod:`bapp.results`), the running layer (:mod:`bapp.run`: to run
the missing trials and read the store), the verdict engine (:mod:`bapp.verdicts`) and the
kernels; of the model, only its configs and its registry's data (labels, colours), so that
drawing imports no planner, and the simulation only through ``mission_view``, the one place
through which ``fig1`` and ``animate`` record a real mission (``tests/test_import_graph.py``
checks both). It never imports the command line (:mod:`bapp.cli`).
"""
