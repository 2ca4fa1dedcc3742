"""Simulation-error refinement of identified joints, and scoring a model against a record.

* :mod:`structure.refine.params` -- a law's parameters (and the test mass) as one scaled
  vector with bounds, and back;
* :mod:`structure.refine.segments` -- a record cut into segments, simulated from their own
  initial states with the compiled core;
* :mod:`structure.refine.fit` -- the least-squares fit of the simulated response
  (:func:`~structure.refine.fit.refine`), with its covariance;
* :mod:`structure.refine.stats` -- RMSE, NRMSE and the effective sample size of a residual;
* :mod:`structure.refine.score` -- a joint or a boom simulated against a record
  (:func:`~structure.refine.score.score`).
"""
