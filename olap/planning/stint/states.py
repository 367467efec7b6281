"""The stint of a car with powertrain states (SOC, temperatures, a hybrid's per-lap counters):
its laps carry them, each lap's minimum-time OCP starting where the last one ended
(``olap.planning.carried``: one built NLP, the start values bounds; a hybrid's counters reset
to 0 every lap; each lap ends with its coolant loops a reserve below their limit), so that a
hot car derates lap after lap where a limit binds (issue 33, docs/stint.md).

``carried_plan`` is ``olap.stint``'s path for such a car: the result is a ``Stint`` like any
plan's, whose laps also hold their start and end states, each state's peak against its
limit and the limits that bound (``StintLap.states_start``, ``states_end``, ``peaks``,
``binding``). No store allowance is planned (``settings.carried_spec`` says why), but a
hybrid's stint deploy allowance (``deploy_energy_per_stint_mj``) is: its laps' deploy caps
are split by ``olap.planning.stint.allowance`` (each lap's ``budget`` its cap, ``marginal``
its -dT/dE of the cap); the grip decay applies as on any stint. SI inside (K, J), degC and kWh at the edges.
"""
from __future__ import annotations

import math
import time as _time

import numpy as np

from ...errors import InfeasibleError, ProblemError, SolverError
from ...lap.energy import energy
from ...lap.states import node_channel
from ..carried import LOOP_RESERVE, carried_stint
from .allowance import plan_allowance
from .output import Stint, StintLap, Strategy, coast_distance
from .settings import CELSIUS, GRIP_PARAMETERS, StintSpec


def grip_params(vehicle, decay):
    """``params(k)`` of a carried stint: every grip factor of ``vehicle`` (GRIP_PARAMETERS)
    times (1 - decay)^k, or None without decay."""
    if decay <= 0:
        return None
    names = [n for n in vehicle.parameter_names() if n.rsplit(".", 1)[-1] in GRIP_PARAMETERS]
    if not names:
        raise ProblemError(f"grip_decay: {vehicle.name} has no grip factors "
                           f"({', '.join(GRIP_PARAMETERS)}) to decay")
    base = {n: float(vehicle.get(n)) for n in names}
    return lambda k: {n: v * (1.0 - decay) ** k for n, v in base.items()}


def carried_plan(track, vehicle, spec: StintSpec, *, line="fixed", regularisation=1e-3,
                 ipopt=None, retry=True, progress=None) -> Stint:
    """The ``spec.laps`` laps of ``vehicle`` carrying its powertrain states from
    ``spec.start`` (module docstring). A lap that fails ends the plan there: ``success``
    False, status "lap_failed", the laps before it, and the message naming the lap and the
    limit its start is nearest to. ``progress(text)``: told each lap as it is solved."""
    t0 = _time.perf_counter()
    states = vehicle.powertrain_states()
    say = progress or (lambda text: None)
    reserve = LOOP_RESERVE if spec.loop_reserve is None else spec.loop_reserve
    start = dict(spec.start)
    shown = ", ".join(f"{k} {_edge(k, v)}" for k, v in start.items()) or "the car's own"
    counters = [n for n in states.names if n.startswith("E_")]
    carried = [n for n in states.names if n not in counters]
    say(f"carrying {', '.join(carried)} from lap to lap"
        + (f" ({', '.join(counters)} from 0 every lap)" if counters else "")
        + f"; start: {shown}"
        + (f"; every lap ends with its coolant loops {reserve:g} K below their limit"
           if states.thermal is not None and states.thermal.loops and reserve > 0 else ""))

    def told(row):
        k, t, _, end, binding = row
        say(f"  lap {k}: {t:.3f} s, end " + ", ".join(
            f"{n} {_edge(n, v)}" for n, v in end.items() if not n.startswith("E_"))
            + f"; binding: {', '.join(binding) or '-'}")

    status, message, failed, split = "ok", "", None, None
    kw = dict(laps=spec.laps, line=line, start=start, ipopt=ipopt, progress=told,
              loop_reserve=reserve, retry=retry, regularisation=regularisation,
              params=grip_params(vehicle, spec.grip_decay))
    allowance = stint_deploy_allowance(vehicle)
    try:
        if allowance is None:
            st = carried_stint(track, vehicle, **kw)
        else:
            split = _split(track, vehicle, kw, allowance, say)
            st = split.stint
    except SolverError as err:
        if not hasattr(err, "partial"):
            raise
        if allowance is not None:  # a split no round of laps can meet: never a result
            hint = vehicle.powertrain.failure_hint()
            raise InfeasibleError(f"{err}; the stint's deploy allowance "
                                  f"{allowance / 1e6:g} MJ cannot be planned"
                                  + (f": {hint}" if hint else "")) from None
        st, failed = err.partial, err
        status, message = "lap_failed", str(err)
    laps = tuple(_stint_lap(lap, row, states, spec.grip_decay, split, i)
                 for i, (lap, row) in enumerate(zip(st.laps, st.rows)))
    if failed is None:
        total = sum(x.time for x in laps)
        message = f"{len(laps)} laps carrying the states, {total:.3f} s" + \
            ("" if split is None else f"; {split.describe()}")
    plan = Strategy(name="plan", laps=laps, allowance=math.nan if split is None else
                    split.allowance, success=failed is None,
                    status=status, message=message)
    kind = {"ice": "fuel", "hybrid": "fuel", "electric": "battery"}.get(
        vehicle.powertrain.kind, "store")
    g = [m for m in (split.marginals if split else ()) if m > 0]
    return Stint(plan=plan, baselines={}, spec=spec, nu=float(np.mean(g)) if g else 0.0,
                 binding=bool(split and split.binding), history=(),
                 marginal_spread=split.spread if split else math.nan,
                 solves=len(laps) * (split.rounds if split else 1) + (failed is not None),
                 wall_time=_time.perf_counter() - t0, track_name=track.name,
                 vehicle_name=vehicle.name, store=kind, fuel_burn=False,
                 limits=tuple((n, float(lo), float(hi)) for n, (lo, hi)
                              in states.bounds().items()))


def stint_deploy_allowance(vehicle):
    """A hybrid's stint deploy allowance [J] (``deploy_energy_per_stint_mj``), or None."""
    rules = getattr(vehicle.powertrain, "rules", None)
    allowance = getattr(rules, "deploy_energy_per_stint", math.inf)
    return float(allowance) if math.isfinite(allowance) else None


def _split(track, vehicle, kw, allowance, say):
    """The allowance's split over the laps (``plan_allowance``): each round a carried stint
    with per-lap deploy caps, said before it is solved."""
    rounds = []

    def run(caps):
        rounds.append(caps)
        say(f"round {len(rounds)}: deploy caps " + ", ".join(f"{c / 1e6:.3f}" for c in caps)
            + " MJ")
        return carried_stint(track, vehicle, deploy_caps=caps, **kw)

    return plan_allowance(run, track, kw["laps"], allowance,
                          vehicle.powertrain.rules.deploy_energy_per_lap)


def _stint_lap(lap, row, states, decay, split=None, i=0) -> StintLap:
    k, t, start, end, binding = row
    car = lap.vehicle
    e = energy(lap, car)
    peaks = {}
    for n in states.names:
        ch = np.asarray(lap.channels[node_channel(n)], float)
        lo = float(ch.min())
        hi = float(ch.max())
        peaks[n] = (lo, hi) if n == "soc" else \
            (hi, hi) if n.startswith("E_") else (lo + CELSIUS, hi + CELSIUS)
    return StintLap(number=k, kind="free", mass=float(car.mass), grip=(1.0 - decay) ** (k - 1),
                    budget=None if split is None else split.caps[i], energy=e.store,
                    fuel_litres=e.fuel_litres, time=t,
                    marginal=None if split is None else split.marginals[i], credit=0.0, coast=coast_distance(lap), regen=e.regen,
                    lap=lap, states_start=dict(start), states_end=dict(end), peaks=peaks,
                    binding=tuple(binding))


def _edge(name, value) -> str:
    """A state's value at the edge: SOC as it is, a temperature in degC, a counter in MJ."""
    if name == "soc":
        return f"{value:.4f}"
    if name.startswith("E_"):
        return f"{value / 1e6:.3f} MJ"
    return f"{value - CELSIUS:.1f} degC"


__all__ = ["carried_plan", "grip_params", "stint_deploy_allowance"]
