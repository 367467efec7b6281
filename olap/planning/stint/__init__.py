"""Energy planning over a stint or a race: per-lap budgets from one allowance
(``olap.stint``, ``docs/stint.md``).

* ``settings``: the stint's settings (``StintSpec``, ``CappedLap``), from Python, a problem
  file's [stint] table or the command line;
* ``planner``: the plan (``stint``, ``plan``): the capped laps, the anchors' Pareto curves, the
  allocation, the exact laps and the baselines;
* ``output``: the results (``Stint``, ``Strategy``, ``StintLap``) and their tables;
* ``states``: the stint of a car with powertrain states, its laps carrying them
  (``carried_plan``, through ``olap.planning.carried``).

``olap.plots.stint_figure`` draws a plan; ``olap.plots.write_stint`` writes its files.
"""
from .output import COAST_FORCE, Stint, StintLap, Strategy, coast_distance, strategy_label
from .planner import DEFAULT_ANCHORS, plan, speed_cap_profile, stint
from .settings import (CAPPED_KEYS, DEFAULT_FUEL_DENSITY, STINT_KEYS, CappedLap, StintSpec,
                       allowance_of, capped_from_table, make_spec, parse_capped_option,
                       parse_grip_decay, parse_laps, settings_from, table_settings)

__all__ = ["CAPPED_KEYS", "COAST_FORCE", "CappedLap", "DEFAULT_ANCHORS", "DEFAULT_FUEL_DENSITY",
           "STINT_KEYS", "Stint", "StintLap", "StintSpec", "Strategy", "allowance_of",
           "capped_from_table", "coast_distance", "make_spec", "parse_capped_option",
           "parse_grip_decay", "parse_laps", "plan", "settings_from", "speed_cap_profile",
           "stint", "strategy_label", "table_settings"]
