"""The dynamic two-track car (``[vehicle] model = "dynamic"``): the quasi-static two-track car
with sideslip, yaw rate and steering as states of the optimal lap, Magic-Formula tyres with the
friction ellipse, yaw inertia and steering limits. Model, file and assumptions: docs/dynamic.md.

* ``model``: ``DynamicVehicle``, ``MagicFormula``, ``Steering`` (data, parsing);
* ``rows``: the OCP interface (``DynamicRows``, a mixin of the car): states, controls, rows at
  each segment's midpoint, bounds, warm start.
"""
from .model import DynamicChassis, DynamicVehicle, MagicFormula, Steering
from .rows import BETA_MAX, STEER_REG, YAW_RATE_MAX

__all__ = ["BETA_MAX", "STEER_REG", "YAW_RATE_MAX", "DynamicChassis", "DynamicVehicle",
           "MagicFormula", "Steering"]
