"""A simulated lap against a measured one, seed paper Tables 1-2 (``compare``: a
``Comparison``, ``table``: several side by side)."""
from __future__ import annotations

import textwrap
from dataclasses import dataclass

import numpy as np

from ..lap import format_time
from .laps import MeasuredLap, trapezoid


PAPER_FUEL_ENERGY_DENSITY = 9.6111  # kWh per litre (seed paper ref. [9])


# ---------------------------------------------------------------------- comparison
@dataclass(frozen=True)
class Row:
    """One line of a comparison table: the real and simulated values and the error in %."""

    name: str
    real: float | None
    sim: float | None
    unit: str
    fmt: str

    @property
    def error_pct(self) -> float | None:
        if self.real is None or self.sim is None or not self.real:
            return None
        return 100.0 * (self.sim - self.real) / self.real

    def text(self, value):
        if value is None:
            return "-"
        if self.fmt == "time":
            return format_time(value)
        return format(value, self.fmt)


@dataclass(frozen=True)
class Comparison:
    """A simulated lap against a measured one (``compare``), seed paper Tables 1-2.

    Speeds in km/h, times in s, energies in kWh, lengths in m. ``rms_speed_error`` [km/h] is
    the RMS of (sim - measured) speed over distance, at the measured samples' aligned places
    (``compare(alignment=...)``), else after scaling the measured distance to the simulated
    length (None without a measured trace); ``alignment``: the one used, or None."""

    sim_label: str
    real_label: str
    lap_time: Row
    predicted_time: Row
    avg_speed: Row
    top_speed: Row
    energy: Row | None
    rms_speed_error: float | None
    max_speed_error: float | None
    sim_length: float
    real_length: float | None
    avg_speed_kind: str
    alignment: object = None

    @property
    def rows(self):
        return [r for r in (self.lap_time, self.predicted_time, self.avg_speed, self.top_speed,
                            self.energy) if r is not None]

    @property
    def errors(self) -> dict:
        """{'lap_time': %, 'predicted_time': %, 'avg_speed': %, 'top_speed': %, 'energy': %}."""
        keys = ("lap_time", "predicted_time", "avg_speed", "top_speed", "energy")
        return {k: getattr(self, k).error_pct for k in keys if getattr(self, k) is not None}

    def as_dict(self) -> dict:
        out = {}
        for key in ("lap_time", "predicted_time", "avg_speed", "top_speed", "energy"):
            r = getattr(self, key)
            if r is not None:
                out[key] = {"real": r.real, "sim": r.sim, "unit": r.unit,
                            "error_pct": r.error_pct}
        out["rms_speed_error_kmh"] = self.rms_speed_error
        out["max_speed_error_kmh"] = self.max_speed_error
        out["sim_length_m"] = self.sim_length
        out["real_length_m"] = self.real_length
        if self.alignment is not None:
            out["alignment"] = self.alignment.as_dict()
        return out

    def to_dataframe(self):
        """The comparison as a pandas DataFrame (``olap.frames``), one row per figure
        (lap_time, predicted_time, avg_speed, top_speed, energy): real, sim, unit, error_pct;
        attrs: the labels, the RMS and largest speed errors [km/h], the lengths [m]."""
        from ..frames import frame

        keys = [k for k in ("lap_time", "predicted_time", "avg_speed", "top_speed", "energy")
                if getattr(self, k) is not None]
        rows = [getattr(self, k) for k in keys]
        return frame({"figure": keys, "real": [r.real for r in rows],
                      "sim": [r.sim for r in rows], "unit": [r.unit for r in rows],
                      "error_pct": [r.error_pct for r in rows]},
                     {"sim_label": self.sim_label, "real_label": self.real_label,
                      "rms_speed_error_kmh": self.rms_speed_error,
                      "max_speed_error_kmh": self.max_speed_error,
                      "sim_length_m": self.sim_length, "real_length_m": self.real_length},
                     index="figure")

    def to_text(self) -> str:
        """The comparison as a text table in the layout of the paper's Tables 1 and 2."""
        return table([self])

    def __str__(self):
        return self.to_text()


def table(comparisons) -> str:
    """Several comparisons against the same real lap as one text table: the real column, then
    each simulation with its error column (paper Tables 1-2 side by side)."""
    comps = list(comparisons)
    if not comps:
        return ""
    base = comps[0]
    head = ["", base.real_label]
    for c in comps:
        head += [c.sim_label, "Error (%)"]
    names = {"lap_time": "Lap time (min:sec)", "predicted_time": "Pred real trajec time ¹",
             "avg_speed": "Mean speed over distance (km/h) ²" if base.avg_speed_kind == "distance"
             else "Avg speed (km/h)",
             "top_speed": "Top speed (km/h)", "energy": "Energy cons (kWh)"}
    # the predicted real-trajectory time only says something when the lengths differ
    longer = [c for c in comps if c.predicted_time.sim is not None
              and abs(c.sim_length - c.real_length) > 0.5]
    lines = []
    for key, label in names.items():
        rows = [getattr(c, key) for c in comps]
        if all(r is None for r in rows) or (key == "predicted_time" and not longer):
            continue
        ref = next(r for r in rows if r is not None)
        line = [label, ref.text(ref.real) if key != "predicted_time" else "-"]
        for r in rows:
            if r is None:
                line += ["-", "-"]
            else:
                err = r.error_pct
                line += [r.text(r.sim), "-" if err is None else f"{err:.2f}"]
        lines.append(line)
    if any(c.rms_speed_error is not None for c in comps):
        line = ["RMS speed error (km/h)", "-"]
        for c in comps:
            line += ["-" if c.rms_speed_error is None else f"{c.rms_speed_error:.1f}", ""]
        lines.append(line)
    widths = [max(len(str(row[k])) for row in [head] + lines) for k in range(len(head))]
    out = ["  ".join(str(x).ljust(w) if k == 0 else str(x).rjust(w)
                     for k, (x, w) in enumerate(zip(row, widths))).rstrip()
           for row in [head] + lines]
    out.insert(1, "-" * max(len(x) for x in out))
    if longer:
        notes = "; ".join(f"{c.sim_label}: {c.sim_length:.0f} m simulated vs "
                          f"{c.real_length:.0f} m driven" for c in longer)
        foot = ("¹ Prediction for the real trajectory: the simulated lap time minus the time "
                "to travel the extra simulated distance at the simulation's average speed "
                f"({notes}).")
        out += textwrap.wrap(foot, 92, subsequent_indent="  ")
    if base.avg_speed_kind == "distance":
        out.append("² Mean of the speed over distance, as in the paper's tables; olap's "
                   "average speed is length / lap time.")
    return "\n".join(out)


def _summary(lap, vehicle, avg_speed, fuel_energy_density):
    """(time, length, avg, top, energy_kwh, s, v) of a simulated Lap or a MeasuredLap."""
    if isinstance(lap, MeasuredLap):
        e = lap.energy_kwh
        if e is None and lap.fuel_litres is not None:
            e = lap.fuel_litres * fuel_energy_density
        avg = lap.distance_mean_speed if avg_speed == "distance" else lap.avg_speed
        return lap.time, lap.length, avg, lap.top_speed, e, lap.s, lap.v
    from ..lap.energy import energy

    veh = vehicle or lap.vehicle
    e = energy(lap, veh).store_kwh if veh is not None else None
    if avg_speed == "distance":
        avg = float(trapezoid(lap.v, lap.s) / lap.length)
    else:
        avg = lap.avg_speed
    return lap.time, lap.distance, avg, lap.top_speed, e, np.asarray(lap.s), np.asarray(lap.v)


def compare(sim_lap, measured, vehicle=None, avg_speed="time", sim_label=None,
            real_label=None, fuel_energy_density=None, alignment=None) -> Comparison:
    """Compare a simulated lap (a ``Lap``, or a ``MeasuredLap.from_figures`` of another
    simulator's published result) with a measured one; see :class:`Comparison`.

    vehicle: for the simulated lap's energy (default the lap's own; its fuel or battery energy,
    ``Energy.store_kwh``, like the paper's 19.51 / 22.98 kWh). avg_speed: "time" (length / time) or
    "distance" (mean of the speed over distance, as the paper's tables). A measured fuel figure is
    turned into kWh with ``fuel_energy_density`` [kWh/L] (default: the vehicle's
    ``powertrain.fuel_energy_density``, else the paper's 9.6111). ``alignment``: an
    ``olap.calibration.alignment.Alignment`` of the measured trace to ``sim_lap``
    (``olap.calibration.alignment.align``: the log's start offset, direction and distance scale):
    the speed difference is taken at each measured sample's aligned place; without it, the measured
    distance is scaled to the simulated length from the same start.
    """
    if avg_speed not in ("time", "distance"):
        raise ValueError(f"avg_speed = {avg_speed!r}: allowed: 'time', 'distance'")
    veh = vehicle or getattr(sim_lap, "vehicle", None)
    if fuel_energy_density is None:
        fuel_energy_density = getattr(getattr(veh, "powertrain", None), "fuel_energy_density",
                                      PAPER_FUEL_ENERGY_DENSITY)
    ts, ls, avs, tops, es, ss, vs = _summary(sim_lap, veh, avg_speed, fuel_energy_density)
    tr, lr, avr, topr, er, sr, vr = _summary(measured, veh, avg_speed, fuel_energy_density)
    if ls is not None and lr is not None and avs:
        pred = ts - (ls - lr) / avs
    else:
        pred = None
    rms = mx = None
    if alignment is not None and sr is not None and ss is not None:
        from ..calibration.alignment import path_distance

        path = path_distance(sim_lap)
        diff = np.interp(alignment.positions(measured, float(path[-1])), path, vs) - vr
        w = np.gradient(sr)
        rms = float(np.sqrt(np.sum(w * diff * diff) / np.sum(w))) * 3.6
        mx = float(np.max(np.abs(diff))) * 3.6
    elif ss is not None and sr is not None:
        sm = sr * (ss[-1] / sr[-1])
        diff = vs - np.interp(ss, sm, vr)
        # mean over distance (node spacing may vary on a measured grid)
        w = np.gradient(ss)
        rms = float(np.sqrt(np.sum(w * diff * diff) / np.sum(w))) * 3.6
        mx = float(np.max(np.abs(diff))) * 3.6
    def kmh(x):
        return None if x is None else x * 3.6

    return Comparison(
        sim_label=sim_label or _label(sim_lap),
        real_label=real_label or getattr(measured, "name", "real") or "real",
        lap_time=Row("lap_time", tr, ts, "s", "time"),
        predicted_time=Row("predicted_time", tr, pred, "s", "time"),
        avg_speed=Row("avg_speed", kmh(avr), kmh(avs), "km/h", ".1f"),
        top_speed=Row("top_speed", kmh(topr), kmh(tops), "km/h", ".1f"),
        energy=None if er is None else Row("energy", er, es, "kWh", ".2f"),
        rms_speed_error=rms, max_speed_error=mx, sim_length=ls, real_length=lr,
        avg_speed_kind=avg_speed, alignment=alignment)


def _label(lap):
    """A comparison's name of a lap: a measured lap's name, a simulated lap's ``Lap.label``."""
    if isinstance(lap, MeasuredLap):
        return lap.name
    return f"olap {lap.label}"
