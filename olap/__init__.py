"""olap: minimum-lap-time simulation and energy planning for race cars.

A car (``Vehicle``: the seed paper's point mass; ``TwoTrackVehicle``: quasi-static load
transfer; both through one interface, ``olap.model.VehicleModel``) is driven round a discretised
``Track`` by a quasi-steady-state simulation (``solve_qss``) or a minimum-time optimal control
problem (``solve_ocp``, ``LapOCP``); ``energy`` post-processes any lap. The analyses
(``pareto``, ``sweep``, ``gradients``, ``fit``: a car calibrated to a measured lap) and the
solvers share one convention:
``f(track, vehicle, *, options)``; a ``Problem`` (a problem file) has them as methods.

Results that are tables have ``to_dataframe()`` (pandas, optional: ``olap.frames``);
``read_lap`` and ``read_sweep`` read olap's lap and sweep files into DataFrames.

Everything is imported on first use, so ``import olap`` (and ``from olap import *``) stays fast
and does not load CasADi (the OCP imports it when it builds an NLP).
"""
from .errors import (InfeasibleError, OlapError, OlapWarning, ProblemError, SolverError,
                     TrackError, VehicleError)

__version__ = "0.1.0"

_LAZY = {
    "Track": ("track", "Track"),
    "Vehicle": ("vehicle", "Vehicle"),
    "TwoTrackVehicle": ("vehicle.two_track", "TwoTrackVehicle"),
    "DynamicVehicle": ("vehicle.dynamic", "DynamicVehicle"),
    "load_vehicle": ("vehicle", "load_vehicle"),
    "Lap": ("lap", "Lap"),
    "format_time": ("lap", "format_time"),
    "Energy": ("lap.energy", "Energy"),
    "energy": ("lap.energy", "energy"),
    "solve_qss": ("qss", "solve_qss"),
    "solve_ocp": ("ocp", "solve_ocp"),
    "LapOCP": ("ocp", "LapOCP"),
    "Problem": ("problem", "Problem"),
    "MeasuredLap": ("measured", "MeasuredLap"),
    "compare": ("measured", "compare"),
    "pareto": ("planning", "pareto"),
    "stint": ("planning.stint", "stint"),
    "sweep": ("sweeps", "sweep"),
    "gradients": ("ocp.gradients", "gradients"),
    "check_mesh": ("mesh", "check_mesh"),
    "fit": ("calibration", "fit"),
    "align": ("calibration.alignment", "align"),
    "FitResult": ("calibration", "FitResult"),
    "read_sweep": ("sweeps", "read_sweep"),
    "read_lap": ("lap.frames", "read_lap"),
}


_MODULES = ("calibration", "cli", "errors", "frames", "lap", "measured", "mesh", "model", "ocp",
            "planning", "plots", "problem", "progress", "qss", "report", "sweeps",
            "synthetic", "track", "tracks", "util", "vehicle")


def __getattr__(name):
    import importlib

    if name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
    elif name in _MODULES:  # olap.plots etc. without importing them first
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'olap' has no attribute '{name}'")
    globals()[name] = value  # once
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [*_LAZY, "OlapError", "TrackError", "VehicleError", "ProblemError", "SolverError",
           "InfeasibleError", "OlapWarning", "__version__"]
