"""Figures, animation and reproduction report of bapp, drawn from the result rows only.

One module per figure (``fig1`` ... ``fig5``, ``sensitivity``, ``ablation``), the report
(``report``), the animation (``animate``) and the ``bapp-figures`` entry point (``cli``).
Nothing here imports the simulation except ``mission_view``, the one place through which
``fig1`` and ``animate`` record a real mission (``bapp.model.mission.simulate``); ``fig4`` is pure
math on ``bapp.information``. Planner labels and colours are data of ``bapp.model.registry``
(``style``), so drawing imports no planner (``tests/test_import_graph.py``).
"""
