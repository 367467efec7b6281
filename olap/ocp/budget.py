"""The OCP under an energy budget: the minimum-time lap within a budget of store energy, with
an infeasible budget told apart from an unconverged solve, and the minimum-energy lap within a
time cap. ``olap.planning`` (the Pareto front) builds on these; ``olap.ocp.solve_ocp`` takes a
budget through them. Budgets are store energy per lap [J] through the car's loss chain
(``olap.ocp.chain_terms``; ``olap.lap.energy.store_energy`` for constant efficiencies)."""
from __future__ import annotations

import math

from ..lap.energy import KWH, energy
from ..errors import InfeasibleError, OlapError
from ..lap import Lap
from .lap_ocp import MAP_THREADS, LapOCP

MIN_ENERGY_TIME_FACTOR = 1.5  # lap-time cap of the minimum-energy problem, x the fastest lap


def planner(track, vehicle, line, regularisation, planning="budget", threads=None) -> LapOCP:
    """The planning OCP of ``planning`` ("budget" or "min_energy") on ``threads`` threads. A
    hybrid's is refused: its energy row counts the whole drive through the engine's chain (the
    machine's share is not yet separated from the fuel), so a budget would not mean what it
    says; its rules are its budget."""
    if vehicle.powertrain.kind == "hybrid":
        raise OlapError(f"{vehicle.name}: an energy budget or a minimum-energy lap of a hybrid "
                        f"is not built (its store would count the machine's drive as fuel); "
                        f"give its rules instead: [vehicle.powertrain.hybrid] "
                        f"deploy_energy_per_lap_mj, fuel_flow_max_kg_h, soc_net_per_lap")
    return LapOCP(track, vehicle, line=line, regularisation=regularisation, planning=planning,
                  threads=threads or MAP_THREADS)


def minimum_energy(track, vehicle, time_cap: float, *, line: str = "fixed",
                   warm_start: Lap | None = None, regularisation: float = 1e-3,
                   ipopt: dict | None = None) -> Lap:
    """The lap that needs the least store energy while finishing within ``time_cap`` [s]."""
    ocp = planner(track, vehicle, line, regularisation, "min_energy")
    return ocp.solve(vehicle, warm_start=warm_start, ipopt=ipopt, time_cap=time_cap)


def solve_with_budget(track, vehicle, budget: float, *, line: str = "fixed",
                      warm_start: Lap | None = None, regularisation: float = 1e-3,
                      ipopt: dict | None = None, retry: bool = True,
                      time_cap: float | None = None) -> Lap:
    """Minimum lap time with at most ``budget`` [J] of store energy per lap.

    If the budget cannot be met, the minimum-energy problem (lap time capped at ``time_cap``,
    default 1.5 x the unconstrained lap) is solved and ``InfeasibleError`` states its energy.
    """
    from ..qss import solve_qss

    if not (isinstance(budget, (int, float)) and math.isfinite(budget) and budget > 0):
        raise InfeasibleError(f"energy budget = {budget!r} J: must be a positive number")
    ocp = planner(track, vehicle, line, regularisation)
    warm = warm_start if warm_start is not None else solve_qss(track, vehicle)
    # first without the retry: an infeasible budget is told apart by the minimum-energy solve
    # below, which is cheaper than a second barrier strategy on a problem with no solution
    lap = ocp.solve(vehicle, warm_start=warm, ipopt=ipopt, retry=False, energy_budget=budget)
    if lap.success:
        return lap
    fastest = LapOCP(track, vehicle, line=line, regularisation=regularisation).solve(
        vehicle, warm_start=warm, ipopt=ipopt)
    if not fastest.success:  # no minimum time to cap the minimum-energy lap with
        if time_cap is None:
            return lap  # the budgeted solve's own failure, with IPOPT's status
        fastest = warm
    cap = time_cap or MIN_ENERGY_TIME_FACTOR * fastest.time
    low = minimum_energy(track, vehicle, cap, line=line, warm_start=fastest,
                         regularisation=regularisation, ipopt=ipopt)
    if low.success:
        e_min = energy(low, vehicle).store  # what a budget bounds (LapOCP meets it)
        if budget < e_min * (1 - 1e-6):
            raise InfeasibleError(
                f"energy budget {budget / KWH:.3f} kWh is below the {e_min / KWH:.3f} kWh the "
                f"car needs to finish the lap within {cap:.1f} s (the minimum-energy lap at "
                f"{MIN_ENERGY_TIME_FACTOR:g} x the fastest lap time {fastest.time:.2f} s)")
    if retry:  # a feasible budget that did not converge: the retry policy's second attempt
        lap = ocp.solve(vehicle, warm_start=low if low.success else warm, ipopt=ipopt,
                        retry=True, energy_budget=budget)
    return lap  # success=False with IPOPT's status if it still did not converge
