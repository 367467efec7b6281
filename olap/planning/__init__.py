"""Energy-constrained lap planning: minimum lap time under an energy budget and the minimum
energy needed to finish a lap (``olap.ocp.budget``, re-exported here), the lap-time / energy
front (``pareto``) and a QSS heuristic to compare with (``capped_power_lap``): ``front``; a
stint's or a race's per-lap budgets from one allowance: ``olap.planning.stint`` (``olap.stint``).

Budgets are store energy per lap [J] (fuel energy for ``ice``, battery energy for ``electric``,
wheel energy / efficiency for ``power``), as defined once in ``olap.lap.energy.store_energy``.
"""
from ..ocp.budget import MIN_ENERGY_TIME_FACTOR, minimum_energy, planner, solve_with_budget
from .front import MIN_POWER_FACTOR, Pareto, ParetoPoint, capped_power_lap, pareto

__all__ = ["MIN_ENERGY_TIME_FACTOR", "MIN_POWER_FACTOR", "Pareto", "ParetoPoint",
           "capped_power_lap", "minimum_energy", "pareto", "planner", "solve_with_budget"]
