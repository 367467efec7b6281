"""A lap as a pandas DataFrame and back to the lap CSV (``olap.frames``: pandas is optional).

``lap_frame(lap)`` (``Lap.to_dataframe``): one row per node, the lap CSV's columns in its order
with their units in their names (``s_m``, ``t_s``, ``v_mps``, ``v_kmh``, ..., then the car's
channels), at full precision; ``attrs`` holds what the lap is: ``label``, ``model``,
``method``, ``line``, ``status``, ``success``, ``message``, ``iterations``, ``solve_time_s``,
``closed``, ``time_s``, ``track``, ``vehicle``, ``comment`` (the CSV's first line) and
``units`` (column -> unit). ``write_lap_csv(df, path)`` writes such a frame as the lap CSV,
byte for byte what ``Lap.to_csv`` writes; ``read_lap(path)`` reads a lap CSV into a frame
(every cell exactly as written: ``write_lap_csv`` of it gives the file back, byte for byte).
"""
from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from ..errors import ProblemError
from ..frames import frame
from ..util.fileio import read_text, write_text_atomic
from .table import lap_csv_text

# the unit of each lap CSV column (``Lap.COLUMNS``; channels: from their name's suffix)
UNITS = {"s_m": "m", "t_s": "s", "v_mps": "m/s", "v_kmh": "km/h", "ax_mps2": "m/s^2",
         "ay_mps2": "m/s^2", "n_m": "m", "x_m": "m", "y_m": "m", "gear": "", "rpm": "1/min",
         "fz_N": "N", "drive_N": "N", "brake_N": "N", "power_W": "W", "kappa_1pm": "1/m",
         "grade_rad": "rad"}
SUFFIXES = {"m": "m", "s": "s", "N": "N", "W": "W", "kW": "kW", "rad": "rad", "mps": "m/s",
            "mps2": "m/s^2", "kmh": "km/h", "J": "J", "kWh": "kWh", "Nm": "N m", "deg": "deg"}
COMMENT = re.compile(r"^# olap lap: (?P<label>.*?); status (?P<status>\S+) "
                     r"\((?P<state>converged|FAILED)(?:, (?P<iterations>\d+) iterations)?\)"
                     r"(?:; (?P<where>.*))?$")


def unit_of(column: str) -> str:
    """The unit of a lap CSV column: ``UNITS``, else its name's suffix (``fz_fl_N`` -> N),
    else '' (a ratio: friction usage)."""
    if column in UNITS:
        return UNITS[column]
    tail = column.rsplit("_", 1)
    return SUFFIXES.get(tail[1], "") if len(tail) == 2 else ""


def lap_frame(lap):
    """The DataFrame of ``lap`` (module docstring)."""
    names, cols = lap.csv_columns()
    attrs = {"label": lap.label, "model": getattr(lap.vehicle, "model", None),
             "method": lap.method, "line": lap.line, "status": lap.status,
             "success": bool(lap.success), "message": lap.message,
             "iterations": int(lap.iterations), "solve_time_s": float(lap.solve_time),
             "closed": bool(lap.closed), "time_s": lap.time,
             "track": getattr(lap.track, "name", ""), "vehicle": getattr(lap.vehicle, "name", ""),
             "comment": " ".join(lap.csv_comment().split()),
             "units": {n: unit_of(n) for n in names}}
    return frame({n: np.asarray(c, dtype=float) for n, c in zip(names, cols)}, attrs)


def write_lap_csv(df, path) -> None:
    """Write a lap's DataFrame (``lap_frame``, ``read_lap``) as the lap CSV, atomically: its
    ``attrs["comment"]`` line (else '# olap lap'), its columns in order, 6 significant digits
    (``olap.lap.table.lap_csv_text``)."""
    comment = df.attrs.get("comment") or "# olap lap"
    if not str(comment).startswith("#"):
        comment = "# " + str(comment)
    names = [str(c) for c in df.columns]
    try:
        cols = [df[c].to_numpy(dtype=float) for c in df.columns]
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"{path}: a lap's DataFrame has numbers only ({exc})") from None
    write_text_atomic(path, lap_csv_text(comment, names, cols))


def read_lap(path):
    """A lap CSV (``Lap.to_csv``, ``olap solve``'s ``lap.csv``) as a DataFrame: its columns,
    each cell read exactly (an empty cell NaN), and ``attrs`` parsed from its comment line
    (label, status, success, iterations, track and car as written; ``comment``, ``units``,
    ``source``). ProblemError naming the file and the row for a file that is not one."""
    path = Path(path)
    lines = read_text(path, ProblemError).splitlines()
    comment = lines[0] if lines and lines[0].startswith("#") else ""
    body = lines[1:] if comment else lines
    rows = list(csv.reader(body))
    if not rows or not rows[0]:
        raise ProblemError(f"{path}: no header row; a lap CSV has '# olap lap: ...', then the "
                           f"header (s_m, t_s, v_mps, ...), then one row per node")
    names = rows[0]
    data = np.full((len(rows) - 1, len(names)), np.nan)
    first = 2 if comment else 1
    for k, row in enumerate(rows[1:]):
        if len(row) != len(names):
            raise ProblemError(f"{path}, row {k + first + 1}: {len(row)} cells, the header "
                               f"has {len(names)}")
        for j, cell in enumerate(row):
            if cell.strip():
                try:
                    data[k, j] = float(cell)
                except ValueError:
                    raise ProblemError(f"{path}, row {k + first + 1}, column '{names[j]}': "
                                       f"{cell!r} is not a number") from None
    attrs = {"comment": comment, "source": str(path), "units": {n: unit_of(n) for n in names}}
    m = COMMENT.match(comment)
    if m:
        where = (m.group("where") or "").split(", ")
        attrs.update(label=m.group("label"), status=m.group("status"),
                     success=m.group("state") == "converged",
                     iterations=int(m.group("iterations") or 0),
                     track=where[0] if where and where[0] else "",
                     vehicle=where[1] if len(where) > 1 else "")
    if "t_s" in names and len(data):
        t_end = data[-1, names.index("t_s")]
        attrs["time_s"] = float(t_end) if math.isfinite(t_end) else float("nan")
    return frame({n: data[:, j] for j, n in enumerate(names)}, attrs)


__all__ = ["COMMENT", "SUFFIXES", "UNITS", "lap_frame", "read_lap", "unit_of", "write_lap_csv"]
