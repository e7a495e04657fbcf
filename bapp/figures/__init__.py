"""Figures, animation and reproduction report of bapp, drawn from the result rows only.

One module per figure (``fig1`` ... ``fig5``, ``sensitivity``, ``ablation``), the report
(``report``), the animation (``animate``) and the ``bapp-figures`` entry point (``cli``).
Nothing here imports the simulation except ``fig1`` / ``animate``, which record a real
mission through ``bapp.mission.simulate``, and ``fig4``, which is pure math on
``bapp.information``.
"""
