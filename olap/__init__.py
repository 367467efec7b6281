"""olap: minimum-lap-time simulation and energy planning for race cars.

Point-mass car (seed paper: "Energy Consumption Estimation in Lap Time Simulation"), driven round a
discretised track by a quasi-steady-state simulation (``solve_qss``) or a minimum-time optimal
control problem (``solve_ocp``); ``energy`` post-processes any lap.
"""
from .errors import (InfeasibleError, OlapError, ProblemError, SolverError, TrackError,
                     VehicleError)
from .lap import Lap, format_time
from .track import Track
from .vehicle import Vehicle
from .qss import solve_qss
from .energy import Energy, energy
from .problem import Problem
from .measured import MeasuredLap, compare

__version__ = "0.1.0"


def __getattr__(name):
    # the OCP pulls in CasADi: imported on first use, so that QSS-only work starts fast
    if name in ("solve_ocp", "LapOCP"):
        from . import ocp

        return getattr(ocp, name)
    if name == "pareto":
        from .planning import pareto

        return pareto
    raise AttributeError(f"module 'olap' has no attribute '{name}'")


__all__ = ["Track", "Vehicle", "Lap", "Energy", "Problem", "solve_qss", "solve_ocp", "LapOCP",
           "energy", "format_time", "MeasuredLap", "compare", "pareto",
           "OlapError", "TrackError", "VehicleError", "ProblemError", "SolverError",
           "InfeasibleError", "__version__"]
