"""The text of a lap CSV (``Lap.to_csv``; ``olap.lap.frames.write_lap_csv`` writes a lap's
DataFrame with it, byte for byte the same)."""
from __future__ import annotations

import csv
import io
import math

import numpy as np


def lap_csv_text(comment: str, names, cols) -> str:
    """The text of a lap CSV: the comment line (one line), the header ``names``, one row per
    node of the arrays ``cols`` (6 significant digits, 8 from 1e6 up; empty when not
    finite). ``Lap.to_csv`` and ``olap.lap.frames.write_lap_csv`` both write it."""
    buf = io.StringIO()
    buf.write(" ".join(str(comment).split()) + "\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    data = np.column_stack([np.asarray(c, dtype=float) for c in cols])
    for row in data:
        w.writerow([fmt_cell(x) for x in row])
    return buf.getvalue()


def fmt_cell(x: float) -> str:
    """A lap CSV cell: 6 significant digits, 8 from 1e6 up, empty when not finite."""
    if not math.isfinite(x):
        return ""
    return f"{x:.6g}" if abs(x) < 1e6 else f"{x:.8g}"
