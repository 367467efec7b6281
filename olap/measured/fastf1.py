"""FastF1 laps as measured laps (``MeasuredLap.from_fastf1``): FastF1's channels and units mapped
to olap's roles (see ``olap.track.fastf1`` for what FastF1 gives).

=============  ============================  ==============================================
FastF1         olap                          how
=============  ============================  ==============================================
Speed          speed [m/s]                   km/h / 3.6
Time           time [s]                      a timedelta from the lap's start
               (SessionTime without it)
Distance       distance [m]                  only with ``distance=True``: by default the
                                             speed integrated in time (trapezoidal rule)
Throttle       throttle [fraction]           0-100 % / 100; above 100 (104: "no data") or
                                             below 0 missing (interpolated over)
Brake          channel ``brake`` [0 / 1]     a flag (True: braking)
nGear, RPM     channels ``gear``, ``rpm``    as given
DRS            channel ``drs``               FastF1's status code, as given
X, Y, Z        channels ``x_m``, ``y_m``,    1/10 m x 0.1 (the car's position; Z the
               ``z_m`` [m]                   height)
=============  ============================  ==============================================

FastF1's ``Distance`` (``add_distance``) is the speed integrated by the rectangle rule, each
sample's speed over the interval before it: it runs ahead by half a sample's distance (4-5 m at
250 km/h and 8 Hz), by an amount that varies with the speed, which a fit to the speed trace
reads as a misplaced lap (measured on ``olap.synthetic.synthetic_fastf1``'s 7.5 Hz lap of
tests/test_fastf1.py's hidden car: cda -1.8 %, longitudinal grip +2.1 %, power -1.3 %; from the
trapezoidal rule -0.24 %, -0.5 %, -0.14 %). So olap integrates the speed
itself, as it does for any log with a time and no distance.

The lap is then read like any log (``olap.measured.frames.frame_log``: the same checks; one lap,
line to line, as FastF1's ``get_telemetry`` cuts it). Its name: "<Driver> lap <LapNumber>
(FastF1)" for a ``Lap``, whose fields (Driver, Team, LapNumber, LapTime [s], Compound,
TyreLife, Stint) are the lap's ``log.metadata``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ProblemError
from ..track.fastf1 import POSITION_UNIT, seconds, telemetry_of
from .loggers import ParsedLog

THROTTLE_NO_DATA = 100.0  # %: FastF1's throttle above this (104) is "no data"
CHANNELS = {"nGear": ("gear", 1.0), "RPM": ("rpm", 1.0), "Brake": ("brake", 1.0),
            "DRS": ("drs", 1.0), "X": ("x_m", POSITION_UNIT), "Y": ("y_m", POSITION_UNIT),
            "Z": ("z_m", POSITION_UNIT)}


def fastf1_log(obj, name=None, distance=False):
    """(ParsedLog, channels over the log, the lap's name) of a FastF1 Lap or Telemetry (module
    docstring). ProblemError for one without Speed and Time."""
    from ..errors import TrackError

    try:
        tel, fields = telemetry_of(obj)
    except TrackError as exc:
        raise ProblemError(str(exc)) from None
    if name is None:
        who = " ".join(str(fields[k]) for k in ("Driver",) if k in fields)
        num = f" lap {fields['LapNumber']:g}" if isinstance(fields.get("LapNumber"),
                                                            (int, float)) else ""
        name = f"{who}{num} (FastF1)".strip() if fields else "FastF1 lap"
    where = name
    have = set(map(str, tel.columns))
    time_col = "Time" if "Time" in have else "SessionTime" if "SessionTime" in have else None
    if "Speed" not in have or time_col is None:
        need = [c for c, ok in (("Speed", "Speed" in have), ("Time", time_col)) if not ok]
        raise ProblemError(f"{where}: no {', '.join(need)} column; a FastF1 lap's telemetry "
                           f"has Speed [km/h] and Time (lap.get_telemetry() or "
                           f"lap.get_car_data()); the frame has: {', '.join(sorted(have))}")
    cols = {"time": seconds(tel[time_col]), "speed": np.asarray(tel["Speed"], float) / 3.6}
    names = {"time": time_col, "speed": "Speed"}
    units = {"time": "s", "speed": "km/h"}
    if distance and "Distance" in have:
        cols["distance"], names["distance"], units["distance"] = \
            np.asarray(tel["Distance"], float), "Distance", "m"
    if "Throttle" in have:
        thr = np.asarray(tel["Throttle"], float)
        cols["throttle"] = np.where((thr > THROTTLE_NO_DATA) | (thr < 0), np.nan, thr) / 100.0
        names["throttle"], units["throttle"] = "Throttle", "%"
    for role in ("time", "speed", "distance"):
        if role in cols:
            bad = np.nonzero(~np.isfinite(cols[role]))[0]
            if len(bad):
                raise ProblemError(f"{where}, row {bad[0]}, column '{names[role]}': missing "
                                   f"{role} value; allowed: finite numbers")
    extra = {}
    for col, (key, factor) in CHANNELS.items():
        if col in have:
            extra[key] = np.asarray(tel[col], float) * factor
    log = ParsedLog(path=Path(where), format="fastf1", metadata=dict(fields), beacons=[],
                    cols=cols, rows=np.arange(len(cols["speed"])), names=names, units=units)
    return log, extra, name


__all__ = ["CHANNELS", "THROTTLE_NO_DATA", "fastf1_log"]
