"""Measured laps from and to pandas DataFrames (``MeasuredLap.from_dataframe``,
``MeasuredLap.from_fastf1``, ``MeasuredLap.to_dataframe``).

``frame_log(df, columns, units, name)`` reads a DataFrame a user has loaded (any logger's export)
into the same ``ParsedLog`` a logger file gives (``olap.measured.loggers``), so that it goes
through the same validation, lap splitting and alignment by distance: columns found by name
(``COLUMN_NAMES``) or mapped (``columns``), units from ``units``, else the column name ("Speed
[km/h]", "v_kmh"), else ``DEFAULT_UNITS`` (speed in km/h). A time column of timedeltas (pandas'
``timedelta64``: FastF1's ``Time``) or of timestamps (``datetime64``: seconds from the first) is
in seconds whatever ``units`` says. Every other column of numbers or booleans is kept as a
channel of the lap (``MeasuredLap.channels``, by its own name), on the lap's samples.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ProblemError
from ..frames import frame, is_dataframe
from .loggers import UNITS, ParsedLog, column_unit, role_index, split_header

def column_values(df, name, where) -> tuple:
    """(values as floats, is a time type) of the column ``name`` of ``df``: timedeltas and
    timestamps in seconds (timestamps from the first), booleans 0 / 1, missing values NaN."""
    col = df[name]
    arr = np.asarray(col.to_numpy() if hasattr(col, "to_numpy") else col)
    if arr.dtype.kind == "m":
        sec = arr / np.timedelta64(1, "s")
        return np.where(np.isnat(arr), np.nan, sec).astype(float), True
    if arr.dtype.kind == "M":
        ok = ~np.isnat(arr)
        if not ok.any():
            return np.full(len(arr), np.nan), True
        sec = (arr - arr[ok][0]) / np.timedelta64(1, "s")
        return np.where(ok, sec, np.nan).astype(float), True
    if arr.dtype.kind == "b":
        return arr.astype(float), False
    try:  # pandas' nullable dtypes (Float64, Int64, boolean): their NA is NaN
        return np.asarray(col.to_numpy(dtype=float, na_value=np.nan), dtype=float), False
    except (TypeError, ValueError, AttributeError):
        raise ProblemError(f"{where}, column '{name}': not numbers (dtype {arr.dtype}); "
                           f"allowed: numbers, booleans, timedeltas or timestamps") from None


def frame_log(df, columns=None, units=None, name=None):
    """The ``ParsedLog`` of a DataFrame (module docstring) and its other channels: (log,
    {column name: values over the whole log}). ProblemError naming the frame, the row (its
    position, from 0) and the column."""
    where = name or "DataFrame"
    if not is_dataframe(df):
        raise ProblemError(f"{where}: a pandas DataFrame expected, got {type(df).__name__}")
    header = [str(c) for c in df.columns]
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ProblemError(f"{where}: column '{dup}' twice; column names must be unique")
    columns, units = dict(columns or {}), dict(units or {})
    bare = [split_header(h) for h in header]
    index = role_index(header, bare, {r: str(c) for r, c in columns.items()}, units, where)
    n = len(df)
    if n < 2:
        raise ProblemError(f"{where}: {n} row(s); a lap needs at least 2")
    cols, unit_of = {}, {}
    for role, i in index.items():
        vals, timed = column_values(df, df.columns[i], where)
        if role in ("distance", "time", "speed"):
            bad = np.nonzero(~np.isfinite(vals))[0]
            if len(bad):
                raise ProblemError(f"{where}, row {bad[0]}, column '{header[i]}': "
                                   f"{'missing' if np.isnan(vals[bad[0]]) else vals[bad[0]]} "
                                   f"{role} value; allowed: finite numbers")
        if timed:
            if role != "time":
                raise ProblemError(f"{where}, column '{header[i]}': timedeltas or timestamps "
                                   f"are a time; allowed for {role}: numbers")
            unit_of[role] = "s"
        else:
            unit_of[role] = column_unit(role, bare[i], units, "", f"{where}, column "
                                                                  f"'{header[i]}'")
        cols[role] = vals * (1.0 if timed else UNITS[role][unit_of[role]])
    extra = {}
    for i, h in enumerate(header):
        if i in index.values():
            continue
        try:
            vals, _ = column_values(df, df.columns[i], where)
        except ProblemError:
            continue  # text (a driver's name, a source flag): not a channel
        extra[h] = vals
    log = ParsedLog(path=Path(where), format="dataframe", metadata=dict(getattr(df, "attrs", {})),
                    beacons=[], cols=cols, rows=np.arange(n),
                    names={role: header[i] for role, i in index.items()}, units=unit_of)
    return log, extra


def lap_channels(extra: dict, log: ParsedLog, start, t, s) -> dict:
    """The log's other channels (``frame_log``) on a lap's samples: at its times ``t`` [s from
    the lap's start] when the log has a time (``start``: the lap's start in the log's time), else
    at its distances ``s``; integer and 0 / 1 channels (a gear, a brake flag) from the nearest
    sample, the others interpolated."""
    if not extra:
        return {}
    if "time" in log.cols:
        axis, at = log.cols["time"], np.asarray(t, float) + (log.cols["time"][0]
                                                           if start is None else start)
    else:
        axis = log.cols["distance"]
        at = np.asarray(s, float) + axis[0]
    out = {}
    for name, vals in extra.items():
        ok = np.isfinite(vals) & np.isfinite(axis)
        if not ok.any():
            continue
        x, y = axis[ok], vals[ok]
        if np.all(y == np.round(y)):
            k = np.clip(np.searchsorted(x, at), 1, len(x) - 1) if len(x) > 1 else \
                np.zeros(len(at), int)
            if len(x) > 1:
                k = np.where(np.abs(at - x[k - 1]) <= np.abs(x[k] - at), k - 1, k)
            out[name] = y[k]
        else:
            out[name] = np.interp(at, x, y)
    return out


def measured_frame(m):
    """The DataFrame of a measured lap with a trace: s_m, t_s, v_mps, v_kmh and, where the lap
    has them, ax_mps2, ay_mps2, throttle (a fraction), lat_deg, lon_deg and its channels; attrs:
    name, source, lap number and kind, time_s, length_m, fuel_litres, energy_kwh, columns (the
    log's column and unit of each role)."""
    if not m.has_trace:
        raise ProblemError(f"{m.name}: a lap known by its figures has no trace to tabulate; "
                           f"its figures: {m.figures}")
    cols = {"s_m": m.s, "t_s": m.t, "v_mps": m.v, "v_kmh": m.v * 3.6}
    for key, arr in (("ax_mps2", m.ax), ("ay_mps2", m.ay), ("throttle", m.throttle),
                     ("lat_deg", m.lat), ("lon_deg", m.lon)):
        if arr is not None:
            cols[key] = arr
    for key, arr in m.channels.items():
        cols.setdefault(key, arr)
    attrs = {"name": m.name, "source": m.source, "lap_number": m.lap_number,
             "lap_kind": m.lap_kind, "time_s": m.time, "length_m": m.length,
             "fuel_litres": m.fuel_litres, "energy_kwh": m.energy_kwh,
             "columns": {r: list(v) for r, v in m.columns.items()}, **m.figures}
    return frame(cols, attrs)


__all__ = ["column_values", "frame_log", "lap_channels", "measured_frame"]
