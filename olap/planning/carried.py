"""A stint whose laps carry the powertrain's states: each lap's minimum-time OCP starts where
the last one ended (its SOC and temperatures, ``VehicleModel.with_state_start``), so that a
hot car derates lap after lap where its limits bind (issue 33). Every lap is its own OCP on
the one built NLP (the start values are bounds, not structure), warm-started from the lap
before; no lap looks ahead (a lap spends what its own limits allow).

``carried_stint(track, vehicle, laps=10, start={...})`` returns a ``CarriedStint``: the laps,
and per lap its time, its start and end states and whether a limit bound it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SolverError
from ..lap.states import is_counter, node_channel, node_value

BOUND_TOL = 1e-4  # a state within this of its bound (in its scale's units) binds it
# K: a lap's end leaves each coolant loop this far below its limit. A lap that ends with its
# loop at the limit leaves the next one nothing: the fast masses on the loop (inverters,
# C / hA ~ 4 s) hold heat that reaches it within seconds whatever the car does (mintime's car
# at Berlin, free line: a lap ending with its loop at 89.3 degC, its inverters 3 K above it,
# makes the next lap infeasible from both warm starts; with 3 K the stint goes on)
LOOP_RESERVE = 3.0


@dataclass(frozen=True)
class CarriedStint:
    """The laps of a carried stint and, per lap, ``rows``: (lap number, time [s], {state:
    start SI}, {state: end SI}, [the states whose limit bound at some node, and "<state>
    (reserve)" where a loop's end reserve bound])."""

    laps: tuple
    rows: tuple

    @property
    def times(self) -> np.ndarray:
        return np.array([r[1] for r in self.rows])

    def table(self) -> str:
        """A text table: lap, time, the final SOC, each temperature's peak (degC), binding."""
        states = self.laps[0].vehicle.powertrain_states()
        names = states.names
        head = "lap  time (s)  " + "  ".join(f"{_short(k):>10}" for k in names) + "  binding"
        lines = [head, "-" * len(head)]
        for lap, (k, t, _, end, binding) in zip(self.laps, self.rows):
            vals = []
            for name in names:
                ch = np.asarray(lap.channels[node_channel(name)], float)
                vals.append(f"{ch[-1]:10.4f}" if name == "soc" else f"{ch.max():10.1f}")
            lines.append(f"{k:>3}  {t:8.3f}  " + "  ".join(vals) + "  " +
                         (", ".join(_short(b) for b in binding) or "-"))
        return "\n".join(lines)


def _short(name):
    if name.endswith(" (reserve)"):
        return f"{name[2:-10]} end"
    return "SOC end" if name == "soc" else f"{name[2:]} max"


def carried_stint(track, vehicle, *, laps: int, line: str = "free", start: dict | None = None,
                  ipopt: dict | None = None, progress=None,
                  loop_reserve: float = LOOP_RESERVE, retry: bool = True,
                  regularisation: float = 1e-3, params=None,
                  deploy_caps=None) -> CarriedStint:
    """``laps`` minimum-time laps of ``vehicle`` (a car with powertrain states) on ``track``
    and ``line``, the first from ``start`` {state: SI value} (default the car's own start
    values), each next one from where the last ended (module docstring). A lap that fails is
    a SolverError naming it and the limit its start is nearest to (the stint cannot go on
    from it; the error's ``partial`` is the stint of the laps before it, ``lap_number`` the
    failed lap's). ``progress``: called with each lap's row as it is solved.
    ``loop_reserve`` [K]: every lap ends with each coolant loop at least this far below its
    limit (``LOOP_RESERVE``; 0: none). ``params(k)``: {NLP parameter: value} of lap k's car
    (0-based; a stint's grip decay), or None: the car as given. ``retry``,
    ``regularisation``: the OCP's. ``deploy_caps``: lap k's deploy energy [J] at most
    ``deploy_caps[k - 1]`` (the E_deploy counter's bound at the last node: a stint's allowance
    split, ``olap.planning.stint.allowance``), or None: the per-lap cap. Every lap is solved
    on one built NLP."""
    from ..ocp import LapOCP
    from ..ocp.lap_ocp import default_warm_start

    states = vehicle.powertrain_states()
    if states is None:
        raise SolverError(f"{vehicle.name}: a carried stint needs powertrain states (a "
                          f"battery with soc_start, a [vehicle.powertrain.thermal] table)")
    if isinstance(laps, bool) or not (isinstance(laps, int) and laps >= 1):
        raise SolverError(f"laps = {laps!r}: must be an integer >= 1")
    ends = None
    if states.thermal is not None and loop_reserve > 0:
        ends = {loop.state: loop.t_max - loop_reserve for loop in states.thermal.loops}

    def car_of(k, values):
        car = vehicle if params is None or not params(k) else vehicle.with_params(params(k))
        end = ends
        if deploy_caps is not None and k < len(deploy_caps):
            end = dict(ends or {}, E_deploy=float(deploy_caps[k]))
        return car.with_state_start(values, end=end)

    car = car_of(0, start or {})
    ocp = LapOCP(track, car, line=line, regularisation=regularisation)
    warm = default_warm_start(track, car, line)
    out, rows = [], []
    for k in range(1, laps + 1):
        lap = ocp.solve(car, warm_start=warm, ipopt=ipopt, retry=retry)
        if not lap.success and k > 1:  # from the car's own default start (a dynamic car's
            # quasi-static twin's lap from the same states) instead of the last lap's
            lap = ocp.solve(car, warm_start=default_warm_start(track, car, line), ipopt=ipopt,
                            retry=retry)
        if not lap.success:
            err = SolverError(f"lap {k} of the stint failed ({lap.status}); it starts at "
                              f"{nearest_limit(car.powertrain_states(), ends)}")
            err.partial = CarriedStint(laps=tuple(out), rows=tuple(rows))  # the laps before
            err.lap_number, err.lap = k, lap
            raise err
        end = {n: float(np.asarray(lap.channels[node_channel(n)])[-1]) for n in states.names}
        end = {n: (v if n == "soc" or is_counter(n) else v + 273.15) for n, v in end.items()}
        rows.append((k, lap.time, car.powertrain_states().start(), end,
                     binding_limits(lap, states, ends)))
        out.append(lap)
        if progress is not None:
            progress(rows[-1])
        car, warm = car_of(k, end), lap
    return CarriedStint(laps=tuple(out), rows=tuple(rows))


def binding_limits(lap, states, ends=None) -> list:
    """The states of ``lap`` whose limit binds at some node (within BOUND_TOL of its scale):
    the SOC window's either end, a temperature's limit, a hybrid counter's cap; and
    "<state> (reserve)" where a loop's end reserve ``ends`` {state: K} binds instead."""
    bounds, binding = states.bounds(), []
    for n in states.names:
        ch = np.asarray(lap.channels[node_channel(n)], float)
        lo, hi = (node_value(n, b) for b in bounds[n])
        tol = BOUND_TOL * states.scale(n)
        if is_counter(n):  # a hybrid's energy a lap, from 0: binding at its cap (or the
            # lap's own, a stint allowance's split: its end limit)
            hi = min(hi, dict(lap.vehicle.powertrain_states().end_limits).get(n, hi))
            if ch.max() >= hi - tol:
                binding.append(n)
        elif np.any(ch >= hi - tol) or np.any(ch <= lo + tol):
            binding.append(n)
        elif ends and n in ends and ch[-1] >= node_value(n, ends[n]) - tol:
            binding.append(f"{n} (reserve)")  # its end held below the limit
    return binding


def nearest_limit(states, ends=None) -> str:
    """Where a lap's start ``states`` (a ``PowertrainStates`` with its start values) is
    nearest a limit, in its scale's units: "T_coolant_drive 87.0 degC, 3.0 K below its limit
    90 degC (the loops' end reserve 87 degC)" or "soc 0.2000, at its window's floor 0.2"."""
    start, bounds = states.start(), states.bounds()
    best = None
    for n, (lo, hi) in bounds.items():
        if is_counter(n):
            continue
        for side, b in (("ceiling", hi), ("floor", lo)):
            if np.isfinite(b):
                gap = abs(b - start[n]) / states.scale(n)
                if best is None or gap < best[0]:
                    best = (gap, n, side, b)
    if best is None:
        return "no limit"
    _, n, side, b = best
    if n == "soc":
        return f"soc {start[n]:.4f}, {abs(b - start[n]):.4f} from its window's {side} {b:g}"
    text = f"{n} {start[n] - 273.15:.1f} degC, {b - start[n]:.1f} K below its limit " \
        f"{b - 273.15:g} degC"
    if ends and n in ends:
        text += f" (the loops' end reserve: {ends[n] - 273.15:g} degC)"
    return text


__all__ = ["BOUND_TOL", "CarriedStint", "LOOP_RESERVE", "binding_limits", "carried_stint",
           "nearest_limit"]
