"""What a fit is fitted to: the residual kinds (``TARGETS``: the measured traces and
figures), their default standard deviations (``SIGMA``) and units, and the measured side of the
residuals (``measured_data``: the trace's samples, the figures, the corner minima)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ProblemError


KWH = 3.6e6
TRACE = ("speed", "ax", "ay")
FIGURES = ("time", "top_speed", "min_speeds", "energy")
TARGETS = TRACE + FIGURES
SIGMA = {"speed": 1.0 / 3.6, "ax": 0.5, "ay": 0.5, "time": 0.05, "top_speed": 1.0 / 3.6,
         "min_speeds": 1.0 / 3.6, "energy": None}  # energy: ENERGY_SIGMA of the measured value
ENERGY_SIGMA = 0.02
UNITS = {"speed": "km/h", "ax": "m/s2", "ay": "m/s2", "time": "s", "top_speed": "km/h",
         "min_speeds": "km/h", "energy": "kWh"}
SHOW = {"speed": 3.6, "ax": 1.0, "ay": 1.0, "time": 1.0, "top_speed": 3.6, "min_speeds": 3.6,
        "energy": 1.0 / KWH}  # SI -> the unit shown


MIN_PROMINENCE = 15.0 / 3.6  # m/s: a corner minimum of the measured speed trace stands out by this


# ============================================================================ targets
@dataclass(frozen=True)
class FitData:
    """What the residuals are taken against: the measured trace (distance fraction u in [0, 1)
    of each sample, its values) and the figures (SI)."""

    u: np.ndarray | None
    trace: dict
    figures: dict
    corners: tuple  # (u0, u1, u_min) of each measured corner minimum's window
    length: float | None
    speed: np.ndarray | None = None  # the measured speed trace (for min_speeds, alignment)


def measured_data(measured, vehicle, targets):
    """The ``FitData`` of ``measured`` for ``targets``: its trace's samples (their distance
    fraction u and values), its figures (SI; an energy from fuel litres through the car's
    fuel energy density) and its corner windows (``min_speeds``)."""
    has_trace = getattr(measured, "has_trace", False)
    trace, figures, u, corners = {}, {}, None, ()
    length = None
    if has_trace:
        s = np.asarray(measured.s, float)
        length = float(measured.length)
        u = (s - s[0]) / length
        for kind in TRACE:
            if kind in targets:
                arr = getattr(measured, "v" if kind == "speed" else kind, None)
                if arr is None:
                    raise ProblemError(f"fit: target '{kind}' but the measured lap has no "
                                       f"{kind} channel")
                trace[kind] = np.asarray(arr, float)
    if "time" in targets:
        figures["time"] = float(measured.time)
    if "top_speed" in targets:
        figures["top_speed"] = float(measured.top_speed)
    if "energy" in targets:
        e = measured.energy_kwh
        if e is None and measured.fuel_litres is not None:
            density = getattr(vehicle.powertrain, "fuel_energy_density", None)
            if density is None:
                raise ProblemError("fit: the measured lap gives fuel litres but the car has no "
                                   "fuel_energy_density (an electric car: give energy_kwh)")
            e = measured.fuel_litres * density
        if e is None:
            raise ProblemError("fit: target 'energy' but the measured lap has no energy or fuel "
                               "figure (fuel_litres= / energy_kwh=, or a fuel/energy column)")
        figures["energy"] = float(e) * KWH
    if "min_speeds" in targets:
        if not has_trace:
            raise ProblemError("fit: target 'min_speeds' needs a measured speed trace")
        corners = _corner_windows(u, np.asarray(measured.v, float))
        if not corners:
            raise ProblemError("fit: target 'min_speeds': no corner minimum stands out by "
                               f"{MIN_PROMINENCE * 3.6:.0f} km/h in the measured trace")
    speed = np.asarray(measured.v, float) if has_trace else None
    return FitData(u=u, trace=trace, figures=figures, corners=corners, length=length,
                 speed=speed)


def _corner_windows(u, v):
    """(u_lo, u_hi, u_min) windows around each local minimum of the measured speed that is at
    least MIN_PROMINENCE below the maxima on both sides (scipy.signal.find_peaks on -v)."""
    from scipy.signal import find_peaks

    idx, props = find_peaks(-v, prominence=MIN_PROMINENCE)
    out = []
    for i, lb, rb in zip(idx, props["left_bases"], props["right_bases"]):
        out.append((float(u[lb]), float(u[rb]), float(u[i])))
    return tuple(out)


def resolve_targets(measured, targets):
    """The residual kinds of a fit: ``targets`` (a list or a comma-separated text) checked against
    what ``measured`` has, or the default (speed and time for a trace, the figures given)."""
    has_trace = getattr(measured, "has_trace", False)
    if targets is None:
        if has_trace:
            targets = ("speed", "time")
        else:
            targets = tuple(k for k, ok in (
                ("time", True), ("top_speed", measured.figures.get("top_speed") is not None
                                 if measured.figures else False),
                ("energy", measured.energy_kwh is not None or measured.fuel_litres is not None))
                if ok)
    if isinstance(targets, str):
        targets = tuple(t.strip() for t in targets.split(",") if t.strip())
    targets = tuple(targets)
    for t in targets:
        if t not in TARGETS:
            from ..errors import did_you_mean

            raise ProblemError(f"fit: target '{t}'{did_you_mean(t, TARGETS)}; allowed: "
                               f"{', '.join(TARGETS)}")
        if t in TRACE and not has_trace:
            raise ProblemError(f"fit: target '{t}' needs a measured trace; this lap has summary "
                               f"figures only (targets for it: time, top_speed, energy)")
    if not targets:
        raise ProblemError("fit: nothing to fit to (no targets)")
    return tuple(dict.fromkeys(targets))


def sigmas(sigma, data):
    """kind -> the standard deviation of each residual kind of ``data`` (SI): ``sigma`` given,
    else ``SIGMA`` (an energy's: ENERGY_SIGMA of the measured value)."""
    out = {}
    sigma = dict(sigma or {})
    for k in sigma:
        if k not in TARGETS:
            raise ProblemError(f"fit: sigma for '{k}': allowed: {', '.join(TARGETS)}")
    for k in list(data.trace) + list(data.figures) + (["min_speeds"] if data.corners else []):
        val = sigma.get(k, SIGMA[k])
        if val is None:  # energy: a fraction of the measured value
            val = ENERGY_SIGMA * abs(data.figures["energy"])
        val = float(val)
        if not val > 0:
            raise ProblemError(f"fit: sigma of '{k}' = {val!r}: must be > 0 (SI units)")
        out[k] = val
    return out
