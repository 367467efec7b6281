"""``solve_ocp``: the minimum-time lap in one call, with or without an energy budget."""
from __future__ import annotations

from ..errors import SolverError
from ..lap import Lap
from ..model import VehicleModel
from .budget import solve_with_budget
from .lap_ocp import LapOCP


def solve_ocp(track, vehicle: VehicleModel, *, line: str = "fixed", warm_start: Lap | None = None,
              regularisation: float = 1e-3, ipopt: dict | None = None, retry: bool = True,
              max_iter: int | None = None, tol: float | None = None,
              print_level: int | None = None, energy_budget: float | None = None,
              **unknown) -> Lap:
    """Minimum-time lap of ``vehicle`` on ``track`` (see the ``olap.ocp`` docstring).

    line: "fixed" (centre line) or "free" (racing line inside the track width, with the car's
    half width as margin). warm_start: a Lap to start from (default: the lap the car declares,
    ``olap.ocp.lap_ocp.default_warm_start``: its QSS lap; a dynamic car's quasi-static twin's
    optimal lap).
    energy_budget: store energy allowed per lap [J] (fuel for ICE, battery for electric).
    The Lap carries IPOPT's return status and iteration count; an unconverged solve has
    ``success=False``. A budget below what finishing the lap needs raises ``InfeasibleError``
    stating the minimum (``olap.ocp.budget.solve_with_budget``).
    """
    if unknown:
        raise SolverError(f"solve_ocp: unknown option(s) {', '.join(sorted(unknown))}; allowed: "
                          f"line, warm_start, regularisation, ipopt, retry, max_iter, tol, "
                          f"print_level, energy_budget")
    opts = dict(ipopt or {})
    for key, val in (("max_iter", max_iter), ("tol", tol), ("print_level", print_level)):
        if val is not None:
            opts[key] = val
    if energy_budget is not None:
        return solve_with_budget(track, vehicle, energy_budget, line=line,
                                 warm_start=warm_start, regularisation=regularisation,
                                 ipopt=opts, retry=retry)
    ocp = LapOCP(track, vehicle, line=line, regularisation=regularisation)
    return ocp.solve(vehicle, warm_start=warm_start, ipopt=opts, retry=retry)
