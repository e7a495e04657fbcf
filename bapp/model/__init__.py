"""The model: the world, the robots' beliefs, the planners and one trial's mission loop.

This layer owns everything a trial computes: the ground truth and how robots fail
(:mod:`~bapp.model.world`), the belief models a mission keeps (:mod:`~bapp.model.beliefs`),
the path search (:mod:`~bapp.model.search`), the planners and their registry
(:mod:`~bapp.model.planners`, :mod:`~bapp.model.registry`), teams and base relocation
(:mod:`~bapp.model.team`), the typed mission config (:mod:`~bapp.model.config`) and the trial
itself (:func:`bapp.model.mission.simulate`). It may import the kernels below it
(:mod:`bapp.entropy`, :mod:`bapp.belief`, :mod:`bapp.information`, :mod:`bapp.joint`) and
nothing above it: no Hydra, no processes, no files.
"""
