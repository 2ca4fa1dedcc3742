"""Uncertainty of boom predictions from the identified joints' covariance.

:mod:`~structure.uncertainty.params` (the uncertain parameters of a boom and setting them),
:mod:`~structure.uncertainty.draws` (seeded correlated draws),
:mod:`~structure.uncertainty.delta` (linear propagation, for states, link properties, modes),
:mod:`~structure.uncertainty.montecarlo` (sampling, for responses and anything nonlinear),
:mod:`~structure.uncertainty.outputs` (the analyses' outputs by name),
:mod:`~structure.uncertainty.result` (:class:`Propagation`).
"""

from structure.uncertainty.delta import delta_method
from structure.uncertainty.montecarlo import monte_carlo
from structure.uncertainty.params import BoomParameters, boom_parameters, with_parameters
from structure.uncertainty.result import Propagation

__all__ = ["BoomParameters", "Propagation", "boom_parameters", "delta_method", "monte_carlo",
           "with_parameters"]
