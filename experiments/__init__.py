"""The top layers of rotsim: runs that combine the simulator (:mod:`rotsim`) and the estimators
(:mod:`estimators`), and the command line over them. Nothing in :mod:`rotsim` or
:mod:`estimators` imports this package, and nothing imports :mod:`experiments.cli`.

- Orchestration, what the ``rotsim`` command runs: :mod:`experiments.table3` (the paper's
  Table 3 from synthetic Table 2 scenes), :mod:`experiments.sweep` (parameter sweeps, local or
  on Dask), :mod:`experiments.metrics` (matching estimates to the truth and the paper's
  statistics) and :mod:`experiments.cli` (the command line itself).
- Calibration, the scripts that write the frozen data in ``rotsim/data/*.json`` the simulator
  and the estimators read: :mod:`experiments.beam_fit` (``beam_fit.json``, the beam fitted to
  the real AWR1843 map), :mod:`experiments.floor_fit` (``floor_fit.json``, the noise-like
  floor) and :mod:`experiments.glint_table` (``glint_table.json`` and
  ``glint_depth_table.json``, the glint's quantile tables).
- Probes, runnable studies behind the documented measurements (``python -m experiments.X``):
  :mod:`experiments.coherent` (what the profiles' phase could detect),
  :mod:`experiments.edges` (targets at the sweep's edges), :mod:`experiments.glint` (how far
  glint moves the fit), :mod:`experiments.leakage_phase` (the echo's beat with the leakage's
  side lobe) and :mod:`experiments.realism` (a simulated case a beside the real figure).
"""
