"""Running: from a composed config to trials on processes and rows on disk.

This layer turns the Hydra configs into typed configs (:mod:`~bapp.run.appconfig`), expands
sweeps (:mod:`~bapp.run.sweep`), hands trials to workers (:mod:`~bapp.run.runner`,
:mod:`~bapp.run.executors`, :mod:`~bapp.run.launchers`), writes and checks the Parquet parts
(:mod:`~bapp.run.store`), records provenance and turns failures into one-line errors
(:mod:`~bapp.run.errors`, :mod:`~bapp.run.interrupts`). It may import the model and the
kernels; it never imports reporting (figures, report) or the command line.
"""
