"""The results of a stint's plan: its laps (``StintLap``), a strategy's laps and totals
(``Strategy``), the plan with its baselines (``Stint``: the lap table, the totals, stint.csv)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...lap.energy import KWH, lap_segments
from ...vehicle import G
from .settings import CELSIUS, StintSpec

COAST_FORCE = 0.005  # x m g: a segment with drive and brake force both below this coasts (IPOPT
#                      leaves forces at their zero bound at ~1e-8 m g; 0.5 % of the weight is
#                      ~50 N on a 1000 kg car, a tenth of its rolling resistance)


@dataclass(frozen=True)
class StintLap:
    """One lap of a stint: its number (1-based), kind ("free", "time", "speed_cap"), the car's
    mass [kg] and grip factor at its start, the budget it was solved with [J] (None: flat out
    or capped), the store energy it used [J] (fuel litres for an ICE), its time [s], the
    marginal value g = -dT/dE [s/J] from the budget's multiplier (0 flat out, None capped), the
    mass credit c p_(k+1) [s/J], the lift-and-coast distance [m], the energy regenerated into
    the store [J], and the solved ``lap``."""

    number: int
    kind: str
    mass: float
    grip: float
    budget: float | None
    energy: float
    fuel_litres: float | None
    time: float
    marginal: float | None
    credit: float
    coast: float
    regen: float
    lap: object
    # a carried stint's lap (a car with powertrain states): {state: SI} at its start and its
    # end, {state: (min, max) SI over its nodes}, and the limits that bound ("<loop>
    # (reserve)": a coolant loop's end reserve)
    states_start: dict | None = None
    states_end: dict | None = None
    peaks: dict | None = None
    binding: tuple = ()

    @property
    def success(self) -> bool:
        return bool(self.lap.success)

    @property
    def status(self) -> str:
        return self.lap.status

    @property
    def marginal_kwh(self):
        """g [s/kWh] (None on a capped lap)."""
        return None if self.marginal is None else self.marginal * KWH + 0.0


@dataclass(frozen=True)
class Strategy:
    """The laps of one strategy, with its totals and status: ``success`` only when every lap
    converged and the stint stays within the allowance."""

    name: str
    laps: tuple
    allowance: float
    success: bool
    status: str
    message: str

    @property
    def total_time(self) -> float:
        return float(sum(x.time for x in self.laps)) if self.laps else math.nan

    @property
    def total_energy(self) -> float:
        return float(sum(x.energy for x in self.laps))

    @property
    def total_fuel(self):
        litres = [x.fuel_litres for x in self.laps]
        return None if not litres or None in litres else float(sum(litres))


@dataclass(frozen=True)
class Stint:
    """A planned stint: the ``plan`` (a Strategy), the ``baselines`` ("equal", "flat_out"),
    the common multiplier ``nu`` [s/J] (0 when the allowance does not bind), the fixed-point
    ``history`` (the largest mass change per iteration [kg], one tuple per planning round), the
    spread of the exact marginal values (relative, ``_Planner.marginal_spread``), the number of
    OCP solves and the wall time [s]; a carried stint's (a car with powertrain states:
    ``olap.planning.stint.states``) has no baselines, no allowance and its states'
    ``limits``."""

    plan: Strategy
    baselines: dict
    spec: StintSpec
    nu: float
    binding: bool
    history: tuple
    marginal_spread: float
    solves: int
    wall_time: float
    track_name: str = ""
    vehicle_name: str = ""
    store: str = "store"
    fuel_burn: bool = False
    # a carried stint (a car with powertrain states): ((state, lo, hi) SI, ...), its limits
    limits: tuple = ()

    @property
    def success(self) -> bool:
        return self.plan.success

    @property
    def status(self) -> str:
        return self.plan.status

    @property
    def message(self) -> str:
        return self.plan.message

    @property
    def laps(self) -> tuple:
        return self.plan.laps

    @property
    def total_time(self) -> float:
        return self.plan.total_time

    @property
    def total_energy(self) -> float:
        return self.plan.total_energy

    # ------------------------------------------------------------------ text
    def table(self) -> str:
        """The lap-by-lap table (a carried stint's: ``states_table``)."""
        if self.limits:
            return self.states_table()
        fuel = self.store == "fuel"
        head = (f"{'lap':>4} {'kind':<9}{'mass kg':>9}{'grip %':>8}{'budget kWh':>11}"
                f"{'used kWh':>10}" + (f"{'fuel L':>8}" if fuel else "") +
                f"{'time s':>9}{'s/kWh':>7}" + (f"{'credit':>7}" if self.fuel_burn else "") +
                f"{'coast m':>8}{'regen kWh':>10}  status")
        lines = [head]
        for x in self.laps:
            budget = "flat out" if x.kind == "free" and x.budget is None else \
                ("-" if x.budget is None else f"{x.budget / KWH:.4f}")
            spk = "-" if x.marginal is None else f"{x.marginal * KWH + 0.0:.3f}"
            line = (f"{x.number:>4} {x.kind:<9}{x.mass:>9.2f}{100 * x.grip:>8.2f}{budget:>11}"
                    f"{x.energy / KWH:>10.4f}" +
                    (f"{x.fuel_litres:>8.3f}" if fuel else "") +
                    f"{x.time:>9.3f}{spk:>7}" +
                    (f"{x.credit * KWH:>7.3f}" if self.fuel_burn else "") +
                    f"{x.coast:>8.0f}{x.regen / KWH:>10.4f}  {x.status}")
            lines.append(line)
        return "\n".join(lines)

    def states_table(self) -> str:
        """A carried stint's table: lap, time, store energy (and fuel), SOC at the start and
        the end, each temperature's peak (degC) and each hybrid counter's end (MJ) under a
        column named with its limit, the limits that bound."""
        soc = [n for n, _, _ in self.limits if n == "soc"]
        temps = [(n, hi - CELSIUS) for n, _, hi in self.limits if n.startswith("T_")]
        counters = [(n, hi / 1e6) for n, _, hi in self.limits if n.startswith("E_")]
        fuel = any(x.fuel_litres is not None for x in self.laps)
        split = any(x.budget is not None for x in self.laps)  # a stint deploy allowance's
        cols = temps + counters
        head = f"{'lap':>4}{'time s':>9}{'used kWh':>10}" + (f"{'fuel L':>8}" if fuel else "") \
            + (f"{'cap MJ':>8}{'s/MJ':>7}" if split else "") + ("".join(f"{h:>10}" for h in ("SOC start", "SOC end")) if soc else "") + \
            "".join(f"{_label(n) + ' ' + format(v, 'g'):>{_width(n, v)}}" for n, v in cols) \
            + "  binding"
        lines = [("peak temperatures in degC" if temps else "") + (", " if temps and counters
                                                                  else "")
                 + ("energies a lap in MJ" if counters else "")
                 + ", each column named with its limit"] if cols else []
        lines.append(head)
        for x in self.laps:
            line = f"{x.number:>4}{x.time:>9.3f}{x.energy / KWH:>10.4f}"
            if fuel:
                line += f"{x.fuel_litres:>8.3f}" if x.fuel_litres is not None else f"{'':>8}"
            if split:  # the lap's deploy cap and its marginal -dT/dE of it
                line += f"{x.budget / 1e6:>8.3f}{x.marginal * 1e6 + 0.0:>7.3f}"
            if soc:
                line += f"{x.states_start['soc']:>10.4f}{x.states_end['soc']:>10.4f}"
            line += "".join(f"{x.peaks[n][1] - CELSIUS:>{_width(n, v)}.1f}" for n, v in temps)
            line += "".join(f"{x.states_end[n] / 1e6:>{_width(n, v)}.3f}" for n, v in counters)
            lines.append(line + "  " + (", ".join(_short(b) for b in x.binding) or "-"))
        return "\n".join(lines)

    def to_dataframe(self, strategy: str = "plan"):
        """A strategy's laps as a pandas DataFrame indexed by lap (``olap.frames``): "plan"
        (default) or a baseline ("equal", "flat_out"). Columns: kind, mass_kg, grip_factor,
        budget_kWh (NaN: flat out or capped), energy_kWh, fuel_litres, lap_time_s, s_per_kWh,
        mass_credit_s_per_kWh, coast_m, regen_kWh, success, status (a carried stint's also
        its states' columns of stint.csv: soc_start, ..., binding); attrs: the strategy, its
        totals, the allowance (NaN: none) and the common multiplier."""
        from ...errors import ProblemError
        from ...frames import frame

        st = self.plan if strategy == "plan" else self.baselines.get(strategy)
        if st is None:
            raise ProblemError(f"stint strategy {strategy!r}: allowed: "
                               f"{', '.join(['plan', *self.baselines])}")

        laps = st.laps
        states = {c: [get(x) if c == "binding" else float(get(x)) for x in laps]
                  for c, get in _state_columns(self.limits)}
        allowance = math.nan if self.spec.allowance is None else self.spec.allowance / KWH
        return frame({
            "lap": [x.number for x in laps], "kind": [x.kind for x in laps],
            "mass_kg": [x.mass for x in laps], "grip_factor": [x.grip for x in laps],
            "budget_kWh": [math.nan if x.budget is None else x.budget / KWH for x in laps],
            "energy_kWh": [x.energy / KWH for x in laps],
            "fuel_litres": [math.nan if x.fuel_litres is None else x.fuel_litres
                            for x in laps],
            "lap_time_s": [x.time for x in laps],
            "s_per_kWh": [math.nan if x.marginal is None else x.marginal * KWH + 0.0
                          for x in laps],
            "mass_credit_s_per_kWh": [x.credit * KWH for x in laps],
            "coast_m": [x.coast for x in laps], "regen_kWh": [x.regen / KWH for x in laps],
            **states,
            "success": [bool(x.success) for x in laps], "status": [x.status for x in laps]},
            {"strategy": strategy_label(strategy), "success": bool(st.success),
             "status": st.status, "total_time_s": st.total_time,
             "total_energy_kWh": st.total_energy / KWH,
             "allowance_kWh": allowance, "nu_s_per_kWh": self.nu * KWH,
             "binding": bool(self.binding), "track": self.track_name,
             "vehicle": self.vehicle_name}, index="lap")

    def totals(self) -> str:
        """Totals of the plan against the baselines (a carried stint: its total, its start
        and what binds)."""
        if self.limits:
            n = len(self.laps)
            bound = sorted({_short(b) for x in self.laps for b in x.binding})
            start = ", ".join(f"{k} {v:g}" if k == "soc" else f"{k} {v - CELSIUS:g} degC"
                              for k, v in self.spec.start) or "the car's own"
            text = (f"{n} laps carrying the powertrain states in {self.total_time:.3f} s, "
                    f"{self.total_energy / KWH:.3f} kWh ({self.store}); start: {start}; ")
            text += (self.message.split("; ", 1)[1] if "; deployed" in self.message else
                     "no allowance: each lap the fastest its limits allow")
            slow = [x for x in self.laps if x.time > self.laps[0].time + 1e-2]
            text += f"\nbinding: {', '.join(bound)}" if bound else "\nno limit binds"
            if slow:
                text += (f"; derated from lap {slow[0].number} (up to "
                         f"{max(x.time for x in slow) - self.laps[0].time:.3f} s slower than "
                         f"lap 1)")
            return text + ("" if self.success else f"\n{self.status}: {self.message}")
        fuel = self.store == "fuel"
        lines = [f"{'strategy':<22}{'total time s':>14}{'vs plan s':>11}{'energy kWh':>12}"
                 + (f"{'fuel L':>9}" if fuel else "") + "  status"]
        t0 = self.plan.total_time
        for name, st in [("plan", self.plan), *self.baselines.items()]:
            t = st.total_time if st.success else math.nan
            dt = "" if not math.isfinite(t) else f"{t - t0 + 0.0:+.3f}".replace("-0.000",
                                                                                 "+0.000")
            tt = "-" if not math.isfinite(t) else f"{t:.3f}"
            litres = st.total_fuel
            lines.append(f"{strategy_label(name):<22}{tt:>14}{dt:>11}{st.total_energy / KWH:>12.3f}"
                         + (f"{litres:>9.2f}" if fuel and litres is not None else
                            (f"{'':>9}" if fuel else ""))
                         + f"  {st.status}" + ("" if st.success else f": {st.message}"))
        lines.append(f"allowance {self.spec.allowance / KWH:.3f} kWh"
                     + (f" ({self.spec.allowance / KWH / self._kwh_per_litre():.2f} L)"
                        if fuel else "")
                     + (f"; marginal value {self.nu * KWH:.3f} s/kWh on every free lap"
                        + (" (own + mass credit)" if self.fuel_burn else "")
                        if self.binding else "; the allowance does not bind: every lap flat out"))
        return "\n".join(lines)

    def _kwh_per_litre(self):
        return self.laps[0].lap.vehicle.powertrain.fuel_energy_density

    def csv_text(self) -> str:
        """stint.csv: one row per lap of the plan, SI units and kWh / litres / s per kWh; a
        carried stint's also each state's start, end, peak and limit (``_state_columns``)."""
        cols = ["lap", "kind", "mass_kg", "grip_factor", "budget_kWh", "energy_kWh",
                "fuel_litres", "lap_time_s", "s_per_kWh", "mass_credit_s_per_kWh",
                "coast_m", "regen_kWh", "equal_lap_time_s", "equal_energy_kWh",
                "flat_out_lap_time_s", "flat_out_energy_kWh", "success", "status"]
        extra = _state_columns(self.limits)
        cols[-2:-2] = [c for c, _ in extra]
        rows = [",".join(cols)]
        base = {n: {x.number: x for x in st.laps} for n, st in self.baselines.items()}

        def num(v, fmt=".6f"):
            return "" if v is None or not math.isfinite(v) else format(v, fmt)

        for x in self.laps:
            eq = base.get("equal", {}).get(x.number)
            fo = base.get("flat_out", {}).get(x.number)
            rows.append(",".join([
                str(x.number), x.kind, num(x.mass, ".4f"), num(x.grip, ".6f"),
                num(None if x.budget is None else x.budget / KWH),
                num(x.energy / KWH), num(x.fuel_litres),
                num(x.time, ".4f"), num(None if x.marginal is None else x.marginal * KWH),
                num(x.credit * KWH), num(x.coast, ".1f"), num(x.regen / KWH),
                num(eq.time if eq else None, ".4f"), num(eq.energy / KWH if eq else None),
                num(fo.time if fo else None, ".4f"), num(fo.energy / KWH if fo else None),
                *[get(x) for _, get in extra], str(bool(x.success)).lower(), x.status]))
        return "\n".join(rows) + "\n"


def _state_columns(limits) -> list:
    """[(column, lap -> text)] of a carried stint's states in stint.csv: soc_start, soc_end,
    soc_min, soc_window_min, soc_window_max; per temperature T_<x>_start_degC, _end_degC,
    _peak_degC, _limit_degC; per hybrid counter E_<x>_end_J, _cap_J; then binding (the
    limits that bound, ";" between)."""
    cols = []

    def add(name, fn, fmt=".6f"):
        cols.append((name, lambda x: format(fn(x), fmt)))

    for n, lo, hi in limits:
        if n == "soc":
            add("soc_start", lambda x: x.states_start["soc"])
            add("soc_end", lambda x: x.states_end["soc"])
            add("soc_min", lambda x: x.peaks["soc"][0])
            add("soc_window_min", lambda x, v=lo: v)
            add("soc_window_max", lambda x, v=hi: v)
        elif n.startswith("E_"):
            add(f"{n}_end_J", lambda x, n=n: x.states_end[n], ".1f")
            add(f"{n}_cap_J", lambda x, v=hi, n=n: x.budget if n == "E_deploy" and x.budget
                is not None else v, ".1f")  # a stint allowance's split: the lap's own cap
        else:
            add(f"{n}_start_degC", lambda x, n=n: x.states_start[n] - CELSIUS, ".3f")
            add(f"{n}_end_degC", lambda x, n=n: x.states_end[n] - CELSIUS, ".3f")
            add(f"{n}_peak_degC", lambda x, n=n: x.peaks[n][1] - CELSIUS, ".3f")
            add(f"{n}_limit_degC", lambda x, v=hi: v - CELSIUS, ".3f")
    if limits:
        cols.append(("binding", lambda x: ";".join(x.binding)))
    return cols


def _label(name) -> str:
    """A state's short name in a table: "T_coolant_drive" -> "coolant_drive", "E_deploy" ->
    "deploy"."""
    return name[2:] if name.startswith(("T_", "E_")) else name


def _width(name, limit) -> int:
    return max(9, len(_label(name) + " " + format(limit, "g")) + 2)


def _short(name) -> str:
    """A binding limit in a table: "T_machine" -> "machine max", "soc" -> "SOC window",
    "T_coolant_drive (reserve)" -> "coolant_drive end", "E_deploy" -> "deploy cap"."""
    if name.endswith(" (reserve)"):
        return f"{_label(name[:-10])} end"
    if name == "soc":
        return "SOC window"
    return f"{name[2:]} cap" if name.startswith("E_") else f"{_label(name)} max"


def strategy_label(name) -> str:
    """The text of a strategy's key: "plan", "equal energy", "flat out until empty"."""
    return {"plan": "plan", "equal": "equal energy", "flat_out": "flat out until empty"}.get(
        name, name)


def coast_distance(lap) -> float:
    """Lift-and-coast distance [m]: the length of the segments where the drive and the brake
    force are both below COAST_FORCE x m g (an OCP lap's force variables fd_N, fb_N; a QSS
    lap's drive and brake)."""
    fd = np.asarray(lap.channels.get("fd_N", lap.drive), float)[:-1]
    fb = np.asarray(lap.channels.get("fb_N", lap.brake), float)[:-1]
    length = lap_segments(lap)[2]
    thr = COAST_FORCE * lap.vehicle.mass * G
    return float(np.sum(length[(fd < thr) & (fb < thr)]))
