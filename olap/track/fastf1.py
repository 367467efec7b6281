"""FastF1 laps (https://docs.fastf1.dev): their telemetry, and the line the car drove as a track
(``Track.from_fastf1``).

FastF1 hands a lap's telemetry as ``fastf1.core.Telemetry``, a pandas DataFrame: ``Time`` (a
timedelta from the lap's start), ``SessionTime``, ``Speed`` [km/h], ``RPM``, ``nGear``,
``Throttle`` [0-100 %; 104 is "no data"], ``Brake`` (a flag), ``DRS`` (a status code),
``Distance`` [m] (``add_distance()``), and the car's position ``X``, ``Y``, ``Z`` in 1/10 m (the
timing feed's; Z is the height). A ``fastf1.core.Lap`` (one row of ``session.laps``, e.g.
``laps.pick_fastest()``) gives it by ``get_telemetry()`` (FastF1 needs the session loaded with
telemetry; olap downloads nothing). FastF1 itself is not imported: any DataFrame with those
columns will do.

``track_from_fastf1``: the positions in metres go through the steps of ``Track.from_gps`` (2-4:
the lap's period from the trace's ends, the periodic jerk-penalised smoothing in time, an
interpolating spline resampled at ``ds``), the height Z smoothed alike: the grade of the track
is the driven line's (``Track.grade``; a flat trace gives a level track). Like a GPS track, it
is the line a car drove: ``track.info["gps"]`` says what was done (``"from": "FastF1 X, Y, Z"``),
laps on it are on the "GPS line" and ``olap.fit`` drives it as given.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import TrackError
from .gps import DEFAULT_GPS_NOISE, GPS_MIN_POINTS, gps_smooth, lap_period

POSITION_UNIT = 0.1  # m: FastF1's X, Y, Z are in 1/10 m
# m/s^2: the acceleration noise the smoothing may leave (``Track.from_gps``' accel_noise), higher
# than a logger's GPS default (1.5): an F1 car's 4-5 g corners at 7.5 Hz are cut at that one.
# Measured (the notebook's F1-like point mass, Estoril, synthetic_fastf1 at 7.5 Hz with 1.5 m
# noise, 3 seeds): QSS lap on the rebuilt line against the exact one -4.3/-3.5 % (1.5 m/s^2),
# -1.2 to +0.1 % (3.5), -0.5 to +0.9 % (4.0), +0.4 to +1.7 % (4.5); with 1.0 m noise +0.7 to
# +1.3 % at 4.0
FASTF1_ACCEL_NOISE = 4.0
LAP_FIELDS = ("Driver", "Team", "LapNumber", "LapTime", "Compound", "TyreLife", "Stint")


def telemetry_of(obj, where: str = "FastF1 lap"):
    """(telemetry DataFrame, the lap's fields {Driver, Team, LapNumber, LapTime [s], ...}) of a
    FastF1 ``Lap`` (``get_telemetry()``) or ``Telemetry`` (or any DataFrame of its columns).
    TrackError (an ``OlapError``) for anything else, or a lap whose telemetry is not loaded."""
    if hasattr(obj, "get_telemetry") and not hasattr(obj, "columns"):  # a Lap: a Series
        try:
            tel = obj.get_telemetry()
        except Exception as exc:  # FastF1's DataNotLoadedError, a lap without data
            raise TrackError(f"{where}: FastF1 could not give this lap's telemetry ({exc}); "
                             f"load the session with it: session.load(telemetry=True)") \
                from None
        fields = {}
        for key in LAP_FIELDS:
            try:
                val = obj[key]
            except (KeyError, IndexError):
                continue
            if hasattr(val, "total_seconds"):
                val = val.total_seconds()
            fields[key] = val.item() if hasattr(val, "item") else val
        return tel, {k: v for k, v in fields.items()
                     if not (isinstance(v, float) and math.isnan(v))}
    if hasattr(obj, "columns") and "LapTime" in obj.columns and "Speed" not in obj.columns:
        raise TrackError(f"{where}: this is a table of laps (fastf1.core.Laps); give one lap, "
                         f"e.g. laps.pick_fastest(), or its get_telemetry()")
    if hasattr(obj, "columns"):
        return obj, {}
    raise TrackError(f"{where}: a FastF1 Lap or Telemetry expected (a DataFrame with Speed, "
                     f"Time, X, Y, ...), got {type(obj).__name__}")


def seconds(col) -> np.ndarray:
    """A time column in seconds: timedeltas (FastF1's Time), or numbers [s]."""
    arr = np.asarray(col.to_numpy() if hasattr(col, "to_numpy") else col)
    if arr.dtype.kind == "m":
        return np.where(np.isnat(arr), np.nan, arr / np.timedelta64(1, "s")).astype(float)
    return arr.astype(float)


def positions(tel, where: str = "FastF1 lap"):
    """(t [s from the first sample], x, y, z [m]) of a FastF1 telemetry's samples with a
    position (X, Y, Z in 1/10 m; Z absent: 0)."""
    missing = [c for c in ("X", "Y") if c not in tel.columns]
    if missing or not ("Time" in tel.columns or "SessionTime" in tel.columns):
        need = missing + ([] if "Time" in tel.columns or "SessionTime" in tel.columns
                          else ["Time"])
        raise TrackError(f"{where}: no {', '.join(need)} column; the driven line needs the "
                         f"car's position (FastF1: lap.get_telemetry() or lap.get_pos_data())")
    t = seconds(tel["Time" if "Time" in tel.columns else "SessionTime"])
    x = np.asarray(tel["X"], float) * POSITION_UNIT
    y = np.asarray(tel["Y"], float) * POSITION_UNIT
    z = np.asarray(tel["Z"], float) * POSITION_UNIT if "Z" in tel.columns else np.zeros_like(x)
    ok = np.isfinite(t) & np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    t, x, y, z = t[ok], x[ok], y[ok], z[ok]
    if len(t) < GPS_MIN_POINTS:
        raise TrackError(f"{where}: {len(t)} samples with a position; a lap's trace needs at "
                         f"least {GPS_MIN_POINTS}")
    keep = np.concatenate([[True], np.diff(t) > 0])  # merged channels repeat a time stamp
    if np.any(np.diff(t[keep]) < 0):
        raise TrackError(f"{where}: Time goes back; a lap's telemetry runs forward in time")
    t, x, y, z = t[keep], x[keep], y[keep], z[keep]
    return t - t[0], x, y, z


def track_from_fastf1(cls, lap, *, width=12.0, ds, smoothing=DEFAULT_GPS_NOISE,
                      accel_noise=FASTF1_ACCEL_NOISE, period=None, name=None, source="",
                      allow_crossing=None):
    """The closed track ``cls`` (``Track``) of the line a FastF1 lap drove (module docstring);
    ``lap``: a FastF1 Lap or Telemetry, or {"t", "x", "y", "z"} arrays [s, m] (a rebuild at
    another ds). width [m]: the track's full width (FastF1 has none; default 12 m); smoothing
    [m], accel_noise [m/s^2]: as ``Track.from_gps`` (accel_noise default
    ``FASTF1_ACCEL_NOISE``, for an F1 car's corners); period: the lap time [s] (default: a
    Lap's LapTime, else from the trace's ends)."""
    from dataclasses import replace

    if isinstance(lap, dict):
        t, x, y, z = (np.asarray(lap[k], float) for k in ("t", "x", "y", "z"))
        fields = {}
    else:
        tel, fields = telemetry_of(lap, source or name or "FastF1 lap")
        t, x, y, z = positions(tel, source or name or "FastF1 lap")
    if name is None:
        name = " ".join(str(fields[k]) for k in ("Driver", "LapNumber") if k in fields) \
            or "FastF1 lap"
        name = f"{name} (FastF1)" if fields else name
    where = source or name
    for key, val in (("smoothing", smoothing), ("accel_noise", accel_noise)):
        if isinstance(val, bool) or not (isinstance(val, (int, float)) and math.isfinite(val)
                                         and val > 0):
            raise TrackError(f"{where}: {key} = {val!r}: must be a number > 0 "
                             f"({'m' if key == 'smoothing' else 'm/s^2'} RMS)")
    if isinstance(width, bool) or not (isinstance(width, (int, float)) and math.isfinite(width)
                                       and width > 0):
        raise TrackError(f"{where}: width = {width!r}: must be > 0 m")
    if period is None and "LapTime" in fields:
        period = max(float(fields["LapTime"]), float(t[-1]))
    period, gap, how = lap_period(t, x, y, period, smoothing, where)
    tg, X, Y, fit = gps_smooth(t, x, y, period, smoothing, accel_noise)
    _, Z, _, _ = gps_smooth(t, z, np.zeros_like(z), period, smoothing, accel_noise)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(X), np.diff(Y)))])
    keep = np.concatenate([[True], np.diff(np.floor(arc / 0.05)) > 0])
    half = np.full(int(keep.sum()), 0.5 * float(width))
    flat = float(np.ptp(z)) == 0.0
    tr = cls.from_points(X[keep], Y[keep], half, half, None if flat else Z[keep], ds=ds,
                         smoothing=0.0, closed=True, name=name, source=source,
                         allow_crossing=allow_crossing)
    info = {"from": "FastF1 X, Y, Z", "samples": int(len(t)), "period_s": period, "period_from": how,
            "closure_gap_m": gap, "sample_interval_s": fit["dt"],
            "cutoff_rad_s": fit["omega_c"], "noise_m": float(smoothing),
            "accel_noise_mps2": float(accel_noise), "residual_m": fit["residual"],
            "height_range_m": float(np.ptp(Z)), "lap": fields}
    recipe = dict(lap={"t": t, "x": x, "y": y, "z": z}, width=width, smoothing=smoothing,
                  accel_noise=accel_noise, period=period, allow_crossing=allow_crossing)
    return replace(tr, smoothing=f"FastF1 {smoothing:g} m", info={**tr.info, "gps": info},
                   _recipe=("from_fastf1", recipe, tr.s))


__all__ = ["FASTF1_ACCEL_NOISE", "LAP_FIELDS", "POSITION_UNIT", "positions", "seconds", "telemetry_of",
           "track_from_fastf1"]
