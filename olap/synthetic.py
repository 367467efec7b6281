"""Synthetic data-logger files from a simulated lap: the measured laps of tests, and of fits to
a "hidden" car whose parameters the fit must find.

``synthetic_log(lap, path, fmt=...)`` drives ``lap`` (an ``olap.lap.Lap``: its time, speed,
accelerations and the position of its line, x and y, the racing line of a free-line OCP lap)
for one or more laps, samples it in time at ``rate_hz`` like a logger, adds the errors of a
logger's sensors and writes the file as the chosen logger exports it (``olap.measured`` reads
all three); ``synthetic_fastf1(lap)`` gives the telemetry FastF1 would hand for it (a
``fastf1.core.Telemetry``, for ``MeasuredLap.from_fastf1`` and ``Track.from_fastf1``):

* "aim": an AiM Race Studio CSV export (quoted metadata, ``Beacon Markers`` with the lap ends
  and the session end, channel and units rows, every field quoted, CRLF line ends): Time [s],
  GPS Speed [km/h], GPS Latitude, GPS Longitude [deg], Distance on GPS Speed [m], LatAcc,
  LonAcc [g];
* "motec": a MoTeC i2 CSV export (two key / value pairs a metadata line, ``Beacon Markers``
  space separated): Time, Distance, Ground Speed, G Force Lat, G Force Long, GPS Latitude, GPS
  Longitude, Lap Number (counted from 1 for the out-lap, as i2 does);
* "csv": a plain CSV with the units in the header, its distance a lap distance that resets at
  the line (so that a reader must split at the resets).

The car's kinematics between the lap's nodes are its own: constant acceleration over each
segment (v linear in time, distance quadratic), the path distance the lap's segment lengths
(the racing line's, on a free line), the position a periodic cubic spline of the line's nodes
over that distance, ay linear in time. With ``laps`` > 1 the log starts with an out-lap (the
last ``OUT_LAP_FRACTION`` of the lap) and ends with an in-lap (the first ``IN_LAP_FRACTION``),
and the laps differ: lap k is the lap slowed down in time by the factor 1 + lap_time_spread
|k - k_fast| / laps (same line, speeds / f, accelerations / f^2), lap k_fast = laps // 2 + 1
being the simulated lap itself, the fastest. The sensors' errors, independent per sample: speed +
N(0, speed_noise_kmh), each GPS coordinate (east, north) + N(0, gps_noise_m), the distance channel
x ``distance_scale`` (a wheel or GPS-speed odometer's calibration error). With ``start`` the
logger's beacon is that far along the lap's line from its s = 0 (every lap of the file runs from
beacon to beacon: a log to align, ``olap.calibration.alignment``); a log of the car driven the
other way round is one of its lap on ``olap.calibration.alignment.reversed_track``. Accelerations
are exact, in g (``olap.measured.UNITS``' g, olap's G), with olap's sign (ay > 0 in left turns).
Positions become WGS84 latitude / longitude through ``olap.track.local_to_wgs84`` about ``origin``,
the place of the lap's x = y = 0 (x east, y north).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .util.fileio import write_text_atomic
from .errors import OlapError
from .lap import format_time
from .measured import UNITS
from .track import local_to_wgs84

G = UNITS["ay"]["g"]  # m/s^2 per g: the reader's, so that a log reads back exactly

ESTORIL = (38.7506, -9.3942)  # deg: Autodromo do Estoril, the seed paper's circuit
OUT_LAP_FRACTION = 0.4  # of a lap: the out-lap's fragment (the end of a lap)
IN_LAP_FRACTION = 0.3  # of a lap: the in-lap's fragment (the start of a lap)
FORMATS = ("aim", "motec", "csv")


@dataclass(frozen=True)
class SyntheticLog:
    """What ``synthetic_log`` wrote: the file, its format and rate [Hz], the session times of
    the line crossings [s], the times of the complete laps [s] (lap 1, 2, ...), the number of
    the fastest (the simulated lap), the true length of the lap's line [m] (the distance
    channel has it x distance_scale) and the GPS origin (lat, lon) [deg]."""

    path: Path
    format: str
    rate_hz: float
    crossings: tuple
    lap_times: tuple
    fastest: int
    lap_length: float
    origin: tuple
    samples: int


def _lap_kinematics(lap):
    """Node path distances d [m] and periodic cubic splines x(d), y(d) of the lap's line."""
    from scipy.interpolate import CubicSpline

    t, v = np.asarray(lap.t, float), np.asarray(lap.v, float)
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[:-1] + v[1:]) * np.diff(t))])
    x, y = np.array(lap.x, float), np.array(lap.y, float)
    x[-1], y[-1] = x[0], y[0]
    return d, CubicSpline(d, x, bc_type="periodic"), CubicSpline(d, y, bc_type="periodic")


def _state(lap, d_nodes, tau, t_start=0.0):
    """Path distance [m] since the beacon, speed [m/s], ax, ay [m/s^2] of the lap at the times
    tau [s] since the beacon (0 <= tau <= lap.time), the beacon passed at the lap's own time
    t_start: constant acceleration over each segment."""
    tau = np.asarray(tau, float)
    if t_start:
        T, L = float(lap.time), float(d_nodes[-1])
        d_beacon = _state(lap, d_nodes, np.array([t_start]))[0][0]
        dist, speed, a, ay = _state(lap, d_nodes, np.mod(tau + t_start, T))
        dist = np.mod(dist - d_beacon, L)
        dist = np.where((tau >= T - 1e-9) & (dist < 0.5 * L), dist + L, dist)  # the lap's end
        return dist, speed, a, ay
    t, v = np.asarray(lap.t, float), np.asarray(lap.v, float)
    i = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2)
    h = t[i + 1] - t[i]
    a = (v[i + 1] - v[i]) / h
    dt = tau - t[i]
    speed = v[i] + a * dt
    dist = d_nodes[i] + v[i] * dt + 0.5 * a * dt * dt
    ay = np.interp(tau, t, np.asarray(lap.ay, float))
    return dist, speed, a, ay


def _check_options(who, checks):
    """An OlapError naming the first of ``checks`` ((key, value, test, rule)) that is not a
    finite number passing its test."""
    for key, val, ok, rule in checks:
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) \
                or not ok(val):
            raise OlapError(f"{who}: {key} = {val!r}: must be {rule}")


def synthetic_log(lap, path, *, fmt: str = "aim", rate_hz: float = 15.0, laps: int = 1,
                  speed_noise_kmh: float = 1.0, gps_noise_m: float = 1.5,
                  distance_scale: float = 1.005, seed: int = 0, origin=ESTORIL,
                  lap_time_spread: float = 0.01, venue: str | None = None,
                  vehicle: str | None = None, start: float = 0.0) -> SyntheticLog:
    """Write a logger file of ``laps`` laps of the simulated ``lap`` to ``path`` (see the
    module docstring): fmt "aim" | "motec" | "csv", sampled at ``rate_hz`` [Hz], speed noise
    [km/h], GPS noise [m per axis], distance scale, RNG ``seed``, GPS ``origin`` (lat, lon)
    [deg] of the lap's x = y = 0; ``start`` [m]: the logger's beacon, that far along the lap's
    line from its s = 0 (its laps run from beacon to beacon; a log to align). laps = 1 writes
    one lap from line to line (a last sample at the lap's end); more add an out- and an in-lap
    and slow the laps but one by up to ``lap_time_spread``. Returns a ``SyntheticLog``. OlapError for a lap that cannot be
    logged (an open sprint, no positions) or a bad option."""
    if fmt not in FORMATS:
        raise OlapError(f"synthetic_log: fmt = {fmt!r}; allowed: {', '.join(FORMATS)}")
    _check_options("synthetic_log", (
        ("rate_hz", rate_hz, lambda x: x > 0, "> 0 Hz"),
        ("speed_noise_kmh", speed_noise_kmh, lambda x: x >= 0, ">= 0 km/h"),
        ("gps_noise_m", gps_noise_m, lambda x: x >= 0, ">= 0 m"),
        ("distance_scale", distance_scale, lambda x: x > 0, "> 0"),
        ("lap_time_spread", lap_time_spread, lambda x: 0 <= x < 1, "in [0, 1)"),
        ("start", start, lambda x: x >= 0, ">= 0 m")))
    if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
        raise OlapError(f"synthetic_log: laps = {laps!r}: must be an integer >= 1")
    if not lap.closed:
        raise OlapError("synthetic_log: the lap is an open sprint; a logger file of laps needs "
                        "a closed lap")
    if lap.x is None or not np.all(np.isfinite(lap.x)) or not np.all(np.isfinite(lap.y)):
        raise OlapError("synthetic_log: the lap has no positions (x, y) to give the GPS trace")
    if not (math.isfinite(lap.time) and lap.time > 0):
        raise OlapError(f"synthetic_log: the lap's time is {lap.time!r}; a logged lap needs a "
                        f"finite lap time")
    T = float(lap.time)
    d_nodes, fx, fy = _lap_kinematics(lap)
    L = float(d_nodes[-1])
    if start >= L:
        raise OlapError(f"synthetic_log: start = {start!r} m: must be below the lap's line "
                        f"length, {L:.1f} m")
    t_start = float(np.interp(start, d_nodes, np.asarray(lap.t, float)))
    d_beacon = float(_state(lap, d_nodes, np.array([t_start]))[0][0])  # = start, to ~1 mm
    # pieces: (lap-local start, end [s], slow-down factor, lap number in the file)
    k_fast = laps // 2 + 1
    factor = [1.0 + lap_time_spread * abs(k - k_fast) / laps for k in range(1, laps + 1)]
    pieces = [(0.0, T, factor[k - 1], k) for k in range(1, laps + 1)]
    if laps > 1:
        pieces = [(T * (1 - OUT_LAP_FRACTION), T, factor[0], 0)] + pieces + \
                 [(0.0, T * IN_LAP_FRACTION, factor[-1], laps + 1)]
    durations = np.array([(b - a) * f for a, b, f, _ in pieces])
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    total = float(starts[-1])
    ts = np.arange(0.0, total, 1.0 / rate_hz)
    if laps == 1 or total - ts[-1] < 1e-9:
        ts = np.concatenate([ts[ts < total - 1e-9], [total]])
    p = np.clip(np.searchsorted(starts, ts, side="right") - 1, 0, len(pieces) - 1)
    a0 = np.array([pc[0] for pc in pieces])
    f = np.array([pc[2] for pc in pieces])
    tau = np.minimum(a0[p] + (ts - starts[p]) / f[p], np.array([pc[1] for pc in pieces])[p])
    dist, speed, ax, ay = _state(lap, d_nodes, tau, t_start)
    speed, ax, ay = speed / f[p], ax / f[p] ** 2, ay / f[p] ** 2
    d0 = _state(lap, d_nodes, a0, t_start)[0]
    piece_len = np.array([_state(lap, d_nodes, np.array([b]), t_start)[0][0]
                          for _, b, _, _ in pieces]) - d0
    offset = np.concatenate([[0.0], np.cumsum(piece_len)])
    session = offset[p] + dist - d0[p]  # distance driven since the log started [m]
    x, y = fx(np.mod(dist + d_beacon, L)), fy(np.mod(dist + d_beacon, L))
    rng = np.random.default_rng(seed)
    speed = np.maximum(speed + rng.normal(0.0, speed_noise_kmh / 3.6, len(ts)), 0.0)
    x = x + rng.normal(0.0, gps_noise_m, len(ts))
    y = y + rng.normal(0.0, gps_noise_m, len(ts))
    lat, lon = local_to_wgs84(x, y, origin)
    crossings = tuple(float(c) for c in starts[1:-1]) if laps > 1 else ()
    lap_times = tuple(float(T * fk) for fk in factor)
    data = {"t": ts, "v_kmh": speed * 3.6, "lat": lat, "lon": lon,
            "dist": session * distance_scale, "ax_g": ax / G, "ay_g": ay / G,
            "lap": np.array([pc[3] for pc in pieces])[p] + 1,
            "lapdist": (dist if laps == 1 else np.where(p == 0, dist, session - offset[p]))
            * distance_scale}
    meta = dict(venue=venue or getattr(getattr(lap, "track", None), "name", "track"),
                vehicle=vehicle or getattr(getattr(lap, "vehicle", None), "name", "car"),
                comment=(f"synthetic (olap.synthetic_log): seed {seed}, {rate_hz:g} Hz, speed "
                         f"noise {speed_noise_kmh:g} km/h, GPS noise {gps_noise_m:g} m, "
                         f"distance x{distance_scale:g}"),
                duration=total, crossings=crossings, rate=rate_hz,
                lap_times=[float(d) for d in durations])
    text = {"aim": _aim_text, "motec": _motec_text, "csv": _csv_text}[fmt](data, meta)
    write_text_atomic(path, text)
    return SyntheticLog(path=Path(path), format=fmt, rate_hz=float(rate_hz), crossings=crossings,
                        lap_times=lap_times, fastest=k_fast, lap_length=L,
                        origin=(float(origin[0]), float(origin[1])), samples=len(ts))


def synthetic_fastf1(lap, *, rate_hz: float = 7.5, speed_noise_kmh: float = 1.0,
                     gps_noise_m: float = 1.5, seed: int = 0, session_start: float = 1800.0):
    """The telemetry FastF1 would hand for the simulated ``lap`` (one lap, line to line, as
    ``fastf1.core.Lap.get_telemetry`` cuts it): a ``fastf1.core.Telemetry`` when FastF1 is
    installed, else a pandas DataFrame of the same columns. Sampled at ``rate_hz`` [Hz] (FastF1
    merges ~4 Hz car data and ~4 Hz positions), the car's own kinematics (as ``synthetic_log``):
    Time (a timedelta from 0 to the lap time), SessionTime (+ ``session_start`` [s]), Speed
    [km/h, whole numbers as FastF1's, after + N(0, speed_noise_kmh)], RPM, nGear, Throttle
    (100 where the car drives, else 0; every 25th sample 104, FastF1's "no data"), Brake (a
    flag), DRS (0), X, Y, Z (the lap's line and the track's height, + N(0, gps_noise_m) in X and
    Y, in whole 1/10 m as FastF1's) and Distance (FastF1's ``add_distance``: the rectangle rule,
    see ``olap.measured.fastf1``)."""
    from .frames import pandas

    _check_options("synthetic_fastf1", (
        ("rate_hz", rate_hz, lambda x: x > 0, "> 0 Hz"),
        ("speed_noise_kmh", speed_noise_kmh, lambda x: x >= 0, ">= 0 km/h"),
        ("gps_noise_m", gps_noise_m, lambda x: x >= 0, ">= 0 m")))
    if lap.x is None or not np.all(np.isfinite(lap.x)):
        raise OlapError("synthetic_fastf1: the lap has no positions (x, y)")
    pd = pandas("synthetic_fastf1")
    T = float(lap.time)
    d_nodes, fx, fy = _lap_kinematics(lap)
    t = np.append(np.arange(0.0, T - 0.5 / rate_hz, 1.0 / rate_hz), T)
    dist, speed, _ax, _ay = _state(lap, d_nodes, t)
    rng = np.random.default_rng(seed)
    kmh = np.round(np.maximum(speed * 3.6 + rng.normal(0.0, speed_noise_kmh, len(t)), 0.0))
    s_c = np.interp(t, lap.t, lap.s)
    z = np.interp(s_c, lap.track.s, lap.track.z) if getattr(lap, "track", None) is not None \
        else np.zeros(len(t))
    x = fx(np.mod(dist, d_nodes[-1])) + rng.normal(0.0, gps_noise_m, len(t))
    y = fy(np.mod(dist, d_nodes[-1])) + rng.normal(0.0, gps_noise_m, len(t))
    drive = np.interp(t, lap.t, lap.drive) > 0
    throttle = np.where(drive, 100.0, 0.0)
    throttle[::25] = 104.0
    gear = np.interp(t, lap.t, np.nan_to_num(np.asarray(lap.gear, float)))
    data = {"Date": pd.Timestamp("2026-01-05 14:00:00") + pd.to_timedelta(t + session_start,
                                                                          unit="s"),
            "SessionTime": pd.to_timedelta(t + session_start, unit="s"),
            "Time": pd.to_timedelta(t, unit="s"),
            "RPM": np.round(np.interp(t, lap.t, np.nan_to_num(np.asarray(lap.rpm, float)))),
            "Speed": kmh, "nGear": np.round(gear).astype(int), "Throttle": throttle,
            "Brake": np.interp(t, lap.t, lap.brake) > 0, "DRS": np.zeros(len(t), int),
            "Source": ["interpolation"] * len(t),
            "X": np.round(x * 10.0), "Y": np.round(y * 10.0), "Z": np.round(z * 10.0)}
    try:
        from fastf1.core import Telemetry
    except ImportError:
        tel = pd.DataFrame(data)
        step = kmh / 3.6 * np.diff(t, prepend=t[0])  # FastF1's integrate_distance
        tel["Distance"] = np.cumsum(step)
        return tel
    return Telemetry(data).add_distance()


def _q(cells) -> str:
    return ",".join(f'"{c}"' for c in cells)


def _aim_text(d, m) -> str:
    ends = list(m["crossings"]) + [m["duration"]]
    lines = [_q(["Format", "AiM CSV File"]), _q(["Venue", m["venue"]]),
             _q(["Vehicle", m["vehicle"]]), _q(["Racer", "olap synthetic_log"]),
             _q(["Championship", ""]), _q(["Comment", m["comment"]]),
             _q(["Date", "Monday, January 5, 2026"]), _q(["Time", "10:00 AM"]),
             _q(["Sample Rate", f"{m['rate']:g}"]), _q(["Duration", f"{m['duration']:.3f}"]),
             _q(["Segment", "Session"]),
             _q(["Beacon Markers"] + [f"{e:.3f}" for e in ends]),
             _q(["Segment Times"] + [format_time(x) for x in m["lap_times"]]), "",
             _q(["Time", "GPS Speed", "GPS Latitude", "GPS Longitude", "Distance on GPS Speed",
                 "LatAcc", "LonAcc"]),
             _q(["s", "km/h", "deg", "deg", "m", "g", "g"]), ""]
    cols = zip(d["t"], d["v_kmh"], d["lat"], d["lon"], d["dist"], d["ay_g"], d["ax_g"])
    lines += [f'"{t:.3f}","{v:.3f}","{la:.7f}","{lo:.7f}","{s:.2f}","{ay:.4f}","{ax:.4f}"'
              for t, v, la, lo, s, ay, ax in cols]
    return "\r\n".join(lines) + "\r\n"


def _motec_text(d, m) -> str:
    dur = f"{m['duration']:.3f}"
    marks = " ".join(f"{c:.3f}" for c in m["crossings"])
    lines = ['"Format","MoTeC CSV File",,,"Workbook","olap"',
             f'"Venue","{m["venue"]}",,,"Worksheet","synthetic"',
             f'"Vehicle","{m["vehicle"]}",,,"Vehicle Desc",""',
             '"Driver","olap synthetic_log",,,"Engine ID",""',
             '"Device","olap"',
             f'"Comment","{m["comment"]}",,,"Session","1"',
             '"Log Date","05/01/2026",,,"Origin Time","0.000","s"',
             '"Log Time","10:00:00",,,"Start Time","0.000","s"',
             f'"Sample Rate","{m["rate"]:g}","Hz",,"End Time","{dur}","s"',
             f'"Duration","{dur}","s",,"Start Distance","0","m"',
             f'"Range","entire outing",,,"End Distance","{d["dist"][-1]:.0f}","m"',
             f'"Beacon Markers","{marks}"', "", "",
             _q(["Time", "Distance", "Ground Speed", "G Force Lat", "G Force Long",
                 "GPS Latitude", "GPS Longitude", "Lap Number"]),
             _q(["s", "m", "km/h", "G", "G", "deg", "deg", ""]), "", ""]
    cols = zip(d["t"], d["dist"], d["v_kmh"], d["ay_g"], d["ax_g"], d["lat"], d["lon"],
               d["lap"])
    lines += [f'"{t:.3f}","{s:.2f}","{v:.3f}","{ay:.4f}","{ax:.4f}","{la:.7f}","{lo:.7f}",'
              f'"{int(n)}"' for t, s, v, ay, ax, la, lo, n in cols]
    return "\r\n".join(lines) + "\r\n"


def _csv_text(d, m) -> str:
    lines = ["time [s],distance [m],speed [km/h],ax [g],ay [g],lat [deg],lon [deg]"]
    cols = zip(d["t"], d["lapdist"], d["v_kmh"], d["ax_g"], d["ay_g"], d["lat"], d["lon"])
    lines += [f"{t:.3f},{s:.2f},{v:.3f},{ax:.4f},{ay:.4f},{la:.7f},{lo:.7f}"
              for t, s, v, ax, ay, la, lo in cols]
    return "\n".join(lines) + "\n"


__all__ = ["synthetic_log", "synthetic_fastf1", "SyntheticLog", "ESTORIL", "FORMATS"]
