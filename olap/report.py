"""The interactive lap report: one self-contained HTML file to explore laps in a browser.

``write_report(laps, "lap.html", track=..., vehicle=...)`` writes, for one or more laps
overlaid (QSS and OCP, point mass and two-track, simulated and measured):

* the track map (edges, centre line, corner numbers) with each lap's line and one lap
  coloured by a chosen channel (speed, time delta, ax, ay, drive and brake force, gear, rpm);
* against distance, on one shared, zoomable distance axis: speed, time delta to the first lap
  (the reference), ax, ay, gear and rpm, the drive / brake / regenerative forces at the wheels
  and the cumulative wheel energies;
* the g-g diagram, the energy split (inertia, aero, rolling, grade: seed paper eq. 1-2, of the
  traction segments) and a summary table with every lap's solver status.

A **distance cursor** links them, as in a data logger's analysis tool: moving the mouse over any
trace (or over the map: the nearest point of the reference lap) moves a vertical line through
every trace, a marker per lap on the map and on the g-g diagram, and a readout of every lap's
values at that distance.

Laps are ``olap.Lap`` results, lap CSVs written by ``olap solve`` (``read_lap_csv``) or a
``MeasuredLap`` (aligned to the reference lap by ``olap.calibration.alignment.align``, as ``olap
validate`` and ``olap fit`` align it: its start offset, direction and distance scale estimated; the
note under its name in the summary says how it was laid). A lap that did not converge is not drawn:
the report names it with its status.

Plotting library: Bokeh (the optional extra ``olap[report]``), imported only inside the
functions here, so ``import olap`` stays free of it. Bokeh because its inline resources
(BokehJS, about 1.3 MB minified for the models used here) leave room for the data within the
5 MB the report may take, where Plotly's one self-contained bundle is 4.8 MB by itself; a
document's plots share one data source per lap (binary, float32 arrays), and linked ranges
and JavaScript callbacks (the cursor) are part of its model. The HTML needs no network: every
script is inlined. Laps longer than ``MAX_POINTS`` nodes are thinned to that many for display
(the report says so); every figure is computed from the full lap first.

Units at this edge: km/h, g, kN, kWh, rpm; SI inside.
"""
from __future__ import annotations

import csv
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .util.fileio import write_text_atomic
from .errors import OlapError
from .lap import describe, format_time
from .report_states import distance_trace, lap_states, of_lap
from .report_states import section as states_section
from .vehicle import G  # m/s^2 per g
KMH = 3.6
MAX_POINTS = 6000  # nodes per lap drawn at most (a 12 km lap at 2 m)
MAX_BYTES = 5_000_000  # the report's size budget (checked by the tests)
WIDTH = 1180  # px, the traces' width
MAP_CHANNELS = {  # column -> (title, unit)
    "v_kmh": ("speed", "km/h"), "dt": ("time delta to the reference", "s"),
    "ax_g": ("longitudinal acceleration", "g"), "ay_g": ("lateral acceleration", "g"),
    "drive_kn": ("drive force", "kN"), "brake_kn": ("brake force", "kN"),
    "gear": ("gear", ""), "rpm": ("engine speed", "rpm"),
}


def require(what: str = "the report") -> None:
    """Raise a one-line ``OlapError`` saying what to install when Bokeh is missing."""
    try:
        import bokeh
    except ImportError:
        raise OlapError(f"{what} needs the report extra (Bokeh): pip install 'olap[report]'") \
            from None
    major, minor = (int(x) for x in bokeh.__version__.split(".")[:2])
    if (major, minor) < (3, 4):
        raise OlapError(f"{what} needs Bokeh >= 3.4 (found {bokeh.__version__}): pip install "
                        f"-U 'olap[report]'")


# ============================================================================ laps
@dataclass(frozen=True, eq=False)
class ReportLap:
    """What the report draws of a lap, in SI units: node arrays ``s`` [m], ``t`` [s], ``v``
    [m/s], ``x``, ``y`` [m] (None: not on the map), and ``channels`` (ax, ay [m/s^2], gear,
    rpm, drive, brake, regen [N], grade [rad], each optional); the solver's ``status``;
    ``energy``: an ``olap.lap.energy.Energy`` when the car is known; ``method``: the colour key
    (``olap.plots.METHOD_COLORS``)."""

    label: str
    s: np.ndarray
    t: np.ndarray
    v: np.ndarray
    x: np.ndarray | None = None
    y: np.ndarray | None = None
    channels: dict = field(default_factory=dict)
    success: bool = True
    status: str = ""
    message: str = ""
    iterations: int = 0
    method: str | None = None
    energy: object = None
    source: str = ""
    note: str = ""
    states: object = None  # olap.report_states.LapStates of a car with powertrain states

    @property
    def time(self) -> float:
        return float(self.t[-1])

    @property
    def length(self) -> float:
        return float(self.s[-1])


def from_lap(lap, label: str | None = None, vehicle=None) -> ReportLap:
    """A ``ReportLap`` of an ``olap.Lap`` (its energy with ``vehicle``, default its own)."""
    from .lap.energy import energy
    from .plots import method_key

    if lap.success:  # drawn: never a NaN (a failed lap is named, not drawn)
        lap.check_finite()
    car = vehicle or lap.vehicle
    e = None
    if lap.success and car is not None:
        e = energy(lap, car)
    ch = {"ax": lap.ax, "ay": lap.ay, "gear": lap.gear, "rpm": lap.rpm, "drive": lap.drive,
          "brake": lap.brake, "grade": lap.grade}
    if "regen_N" in lap.channels:
        ch["regen"] = lap.channels["regen_N"]
    label = label or lap.label
    return ReportLap(label=label, s=np.asarray(lap.s, float), t=np.asarray(lap.t, float),
                     v=np.asarray(lap.v, float), x=np.asarray(lap.x, float),
                     y=np.asarray(lap.y, float),
                     channels={k: np.asarray(a, float) for k, a in ch.items()},
                     success=bool(lap.success), status=lap.status, message=lap.message,
                     iterations=int(lap.iterations), method=method_key(lap, label), energy=e,
                     source="solve", states=of_lap(lap, car) if lap.success else None)


CSV_COLUMNS = {"s_m": "s", "t_s": "t", "v_mps": "v", "x_m": "x", "y_m": "y", "ax_mps2": "ax",
               "ay_mps2": "ay", "gear": "gear", "rpm": "rpm", "drive_N": "drive",
               "brake_N": "brake", "regen_N": "regen", "grade_rad": "grade"}


def read_lap_csv(path, label: str | None = None, vehicle=None) -> ReportLap:
    """A lap CSV written by ``olap solve`` (``Lap.to_csv``: s_m, t_s, v_mps and the other
    channels; see the README). Its first line (``Lap.csv_comment``) gives the label ("point
    mass, QSS, centre line") and the solver status; the ``summary.json`` of the same run
    beside it, when its record of the lap has that label, the solver's message too. ``vehicle``:
    the car, for the energy split (eq. 1-2). Errors name the file, the row and the column."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise OlapError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise OlapError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") \
            from None
    lines = text.splitlines()
    comment = _csv_comment(lines)
    off = next((k for k, ln in enumerate(lines) if not ln.lstrip().startswith("#")), 0)
    rows = list(csv.reader(lines[off:]))  # a line's number in the file: its index + 1 + off
    if not rows:
        raise OlapError(f"{path}: empty file; expected a lap CSV of olap solve (columns s_m, "
                        f"t_s, v_mps, ...)")
    head = [h.strip() for h in rows[0]]
    missing = [c for c in ("s_m", "t_s", "v_mps") if c not in head]
    if missing:
        raise OlapError(f"{path}: no column {', '.join(missing)}; a lap CSV of olap solve has "
                        f"s_m, t_s, v_mps, x_m, y_m, ... (found: {', '.join(head[:8])})")
    data = {}
    idx = {c: head.index(c) for c in CSV_COLUMNS if c in head}
    if vehicle is not None:  # a car with powertrain states: their columns too
        idx.update({c: j for j, c in enumerate(head) if c == "soc" or c in ("ice_N", "deploy_N")
                    or (c.startswith("T_") and c.endswith("_degC"))})
    body = rows[1:]
    if len(body) < 2:
        raise OlapError(f"{path}: {len(body)} data rows; a lap has at least 2")
    for col, j in idx.items():
        vals = np.empty(len(body))
        for r, row in enumerate(body, start=2 + off):
            cell = row[j].strip() if j < len(row) else ""
            try:
                vals[r - 2 - off] = float(cell) if cell else math.nan
            except ValueError:
                raise OlapError(f"{path}: row {r}, column {col}: {cell!r} is not a number") \
                    from None
        data[CSV_COLUMNS.get(col, col)] = vals
    s, t, v = data.pop("s"), data.pop("t"), data.pop("v")
    for name, arr in (("s_m", s), ("t_s", t), ("v_mps", v)):
        bad = np.nonzero(~np.isfinite(arr))[0]
        if len(bad):
            raise OlapError(f"{path}: row {bad[0] + 2 + off}, column {name}: empty or not "
                            f"finite")
    if np.any(np.diff(s) <= 0):
        r = int(np.nonzero(np.diff(s) <= 0)[0][0]) + 3 + off
        raise OlapError(f"{path}: row {r}, column s_m: distance must increase")
    x, y = data.pop("x", None), data.pop("y", None)
    state_ch = {c: data.pop(c) for c in list(data) if c not in CSV_COLUMNS.values()}
    rec = _summary_record(path)
    if comment is not None and (rec is None or rec.get("label") != comment["label"]):
        rec = comment  # the file's own first line: a summary.json beside it is another run's
    label = label or (rec.get("label") if rec else None) or path.stem
    e = None
    if vehicle is not None:
        from .lap.energy import energy

        grade = data.get("grade", np.zeros_like(s))
        e = energy(_Profile(v=v, t=t, grade=np.nan_to_num(grade)), vehicle)
    from .plots import method_key

    return ReportLap(label=label, s=s, t=t, v=v, x=x, y=y, channels=data,
                     status=(rec or {}).get("status", "read from file"),
                     message=(rec or {}).get("message", ""),
                     iterations=int((rec or {}).get("iterations", 0) or 0),
                     method=(rec or {}).get("key") or method_key(label=label), energy=e,
                     source=str(path), states=lap_states(state_ch, vehicle, len(s)))


def _csv_comment(lines) -> dict | None:
    """The label and status of a lap CSV's own first line (``Lap.csv_comment``: "# olap lap:
    LABEL; status STATUS (...)"), for a CSV without its summary.json."""
    head = lines[0].strip() if lines else ""
    if not head.startswith("# olap lap:"):
        return None
    parts = [p.strip() for p in head.removeprefix("# olap lap:").split(";")]
    rec = {"label": parts[0]}
    for p in parts[1:]:
        if p.startswith("status "):
            rec["status"] = p.removeprefix("status ").split(" (")[0]
    return rec


@dataclass(frozen=True)
class _Profile:
    """The speed profile ``olap.lap.energy.energy`` integrates (eq. 1-2)."""

    v: np.ndarray
    t: np.ndarray
    grade: np.ndarray


def _summary_record(path: Path) -> dict | None:
    """The record of ``path``'s lap in the summary.json of its run, with a label and colour
    key: lap.csv is the summary itself, lap_<method>.csv its laps[method]."""
    summary = path.parent / "summary.json"
    try:
        data = json.loads(summary.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    rec = None
    if path.name == "lap.csv":
        rec = data
    elif path.stem.startswith("lap_") and isinstance(data.get("laps"), dict):
        rec = data["laps"].get(path.stem[4:])
    if not isinstance(rec, dict) or "method" not in rec:
        return None
    method, line = rec.get("method"), rec.get("line", "fixed")
    label = rec.get("label") or describe(rec.get("model"), method, line)
    key = f"ocp {'fixed' if line == 'gps' else line}" if method == "ocp" else method
    return dict(rec, label=label, key=key)


def from_measured(measured, length: float | None = None, label: str | None = None,
                  reference=None, align: str = "auto") -> ReportLap:
    """A ``MeasuredLap`` with a trace: laid on ``reference`` (a lap: ``ReportLap`` or ``Lap``) by
    ``olap.calibration.alignment.align`` with ``align`` ("auto", "shift", "scale", "none"), or else
    its distance scaled to ``length`` [m]."""
    from .calibration.alignment import align as _align, laid_on

    if measured.s is None:
        raise OlapError(f"{measured.name}: a measured lap known only by its figures has no "
                        f"trace to draw")
    note = ""
    if reference is not None:
        a = _align(reference, measured, mode=align)
        note = f"aligned to {reference.label if hasattr(reference, 'label') else 'the lap'}: " \
            + a.describe() + "".join(f"; {w}" for w in a.warnings())
        measured = laid_on(reference, measured, a)
        length = None
    s = np.asarray(measured.s, float)
    if length is not None and s[-1] > 0 and abs(length / s[-1] - 1) > 1e-9:
        note = f"distance scaled by {length / s[-1]:.4f} to the reference lap's"
        s = s * (length / s[-1])
    ch = {k: np.asarray(getattr(measured, k), float) for k in ("ax", "ay")
          if getattr(measured, k) is not None}
    t = measured.t
    if t is None:  # time from the speed over distance: trapezoidal 1/v
        v = np.maximum(np.asarray(measured.v, float), 0.1)
        t = np.concatenate([[0.0], np.cumsum(np.diff(s) * 0.5 * (1 / v[:-1] + 1 / v[1:]))])
    return ReportLap(label=label or measured.name or "measured", s=s, t=np.asarray(t, float),
                     v=np.asarray(measured.v, float), channels=ch, status="measured",
                     method="measured", source=measured.source, note=note)


def _as_report_lap(lap, label, vehicle):
    if isinstance(lap, ReportLap):
        return lap
    if getattr(lap, "method", None) == "measured":
        return from_measured(lap, label=label)
    return from_lap(lap, label=label, vehicle=vehicle)


# ============================================================================ derived data
def _segment_lengths(lap: ReportLap) -> np.ndarray:
    """Driven length of each segment [m]: dt * mean(v) (the path length on any line, as
    ``olap.lap.energy.lap_segments``)."""
    return np.diff(lap.t) * 0.5 * (lap.v[:-1] + lap.v[1:])


def _cumulative_work(lap: ReportLap, name: str):
    """Cumulative wheel work of a force channel [J] at the nodes (the force is constant over
    a segment and stored at its start node: W_i+1 = W_i + F_i L_i)."""
    f = lap.channels.get(name)
    if f is None or not np.any(np.isfinite(f)):
        return None
    seg = np.nan_to_num(f[:-1]) * _segment_lengths(lap)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _summary_rows(laps) -> list:
    """(row title, [cell per lap]) of the summary table."""
    def energy_cell(lap, what):
        e = lap.energy
        if e is not None:
            return {"traction": f"{e.traction_kwh:.3f}", "net": f"{e.net_kwh:.3f}",
                    "store": f"{e.store_kwh:.2f} ({e.store_kind})"}[what]
        if what == "traction":
            w = _cumulative_work(lap, "drive")
            return "" if w is None else f"{w[-1] / 3.6e6:.3f}"
        return ""

    rows = [
        ("Lap time (m:ss.sss)", [format_time(lap.time) for lap in laps]),
        ("Delta to the reference (s)", [f"{lap.time - laps[0].time:+.3f}" for lap in laps]),
        ("Avg speed (km/h)", [f"{lap.length / lap.time * KMH:.1f}" for lap in laps]),
        ("Top speed (km/h)", [f"{np.max(lap.v) * KMH:.1f}" for lap in laps]),
        ("Min speed (km/h)", [f"{np.min(lap.v) * KMH:.1f}" for lap in laps]),
        ("Wheel energy, traction (kWh)", [energy_cell(lap, "traction") for lap in laps]),
        ("Wheel energy, net (kWh)", [energy_cell(lap, "net") for lap in laps]),
        ("Store energy (kWh)", [energy_cell(lap, "store") for lap in laps]),
        *_balance_rows(laps),
        ("Status", [lap.status + (f" ({lap.iterations} it)" if lap.iterations else "")
                    for lap in laps]),
    ]
    return [(name, cells) for name, cells in rows if any(cells)]


def _balance_rows(laps) -> list:
    """The energy balance's rows (``Energy.balance``: wheel work, every loss, regenerated; kWh
    and % of the store) of the laps whose car is known; an item no lap has is left out."""
    tables = [lap.energy.balance().table() if lap.energy is not None else None for lap in laps]
    some = next((t for t in tables if t is not None), None)
    if some is None:
        return []
    out = []
    for k, (name, _, _) in enumerate(some[:-1]):
        cells = ["" if t is None else f"{t[k][1]:.3f} ({t[k][2]:.1f} %)" for t in tables]
        if any(t is not None and t[k][1] for t in tables) or name == "wheel work":
            out.append((f"Balance: {name} (kWh, % of store)", cells))
    return out


def _reference_rows(rows, laps, ref):
    """The summary rows with the real lap's cells (``ref``: ``olap.lap.reference.Reference``)
    and, under its lap time and top speed, each lap's (simulated - real)."""
    def delta(x, real, unit):
        return f"{round(x - real, 3) + 0.0:+.3f}{unit} ({100 * (x / real - 1):+.1f} %)"

    figures = {"Lap time (m:ss.sss)": (ref.lap_time, format_time, lambda lap: lap.time, " s"),
               "Top speed (km/h)": (ref.top_speed_kmh, lambda x: f"{x:.1f}",
                                    lambda lap: np.max(lap.v) * KMH, " km/h"),
               "Avg speed (km/h)": (ref.avg_speed_kmh, lambda x: f"{x:.1f}",
                                    lambda lap: lap.length / lap.time * KMH, " km/h")}
    out, real = [], []
    for name, cells in rows:
        fig = figures.get(name)
        kwh = ref.fuel_per_lap_kwh if name == "Store energy (kWh)" else None
        out.append((name, cells))
        real.append(fig[1](fig[0]) if fig and fig[0] else f"{kwh:.2f}" if kwh else "")
        if fig and fig[0]:
            out.append(("  vs real lap", [delta(fig[2](lap), fig[0], fig[3]) for lap in laps]))
            real.append("")
    return out, real


def _thin(n: int) -> np.ndarray:
    """Indices of at most MAX_POINTS of n nodes, evenly spaced, with the last."""
    if n <= MAX_POINTS:
        return np.arange(n)
    idx = np.unique(np.linspace(0, n - 1, MAX_POINTS).round().astype(int))
    return idx


def _columns(lap: ReportLap, ref: ReportLap) -> dict:
    """The lap's data source: float32 node columns in display units."""
    idx = _thin(len(lap.s))
    f32 = (lambda a: np.asarray(a, float)[idx].astype(np.float32))
    nan = np.full(len(lap.s), np.nan)
    col = {"s": f32(lap.s), "t": f32(lap.t), "v_kmh": f32(lap.v * KMH),
           "dt": f32(lap.t - np.interp(lap.s, ref.s, ref.t)),
           "x": f32(lap.x if lap.x is not None else nan),
           "y": f32(lap.y if lap.y is not None else nan)}
    ch = lap.channels
    for name, key, scale in (("ax_g", "ax", 1 / G), ("ay_g", "ay", 1 / G),
                             ("drive_kn", "drive", 1e-3), ("brake_kn", "brake", 1e-3),
                             ("regen_kn", "regen", 1e-3), ("gear", "gear", 1.0),
                             ("rpm", "rpm", 1.0)):
        a = ch.get(key)
        col[name] = f32(nan if a is None else a * scale)
    for name, key in (("e_drive", "drive"), ("e_brake", "brake"), ("e_regen", "regen")):
        w = _cumulative_work(lap, key)
        col[name] = f32(nan if w is None else w / 3.6e6)
    col["brake_neg_kn"] = -col["brake_kn"]
    col["regen_neg_kn"] = -col["regen_kn"]
    # the rpm trace drawn: broken at each gear change, where the engine speed jumps (a
    # braking zone shifts down every 20-30 m: joined, its jumps are a saw of vertical lines)
    shift = np.concatenate([[False], np.diff(col["gear"]) != 0])
    col["rpm_drawn"] = np.where(shift, np.float32(np.nan), col["rpm"]).astype(np.float32)
    return col


def _useful(cols_list, name) -> bool:
    """A channel some lap has with finite, not all-zero values."""
    return any(np.any(np.isfinite(c[name]) & (c[name] != 0)) for c in cols_list)


def _colors(laps) -> list:
    """Each lap's colour (hex), as in the PNGs (``olap.plots.lap_colors``): its method's
    (``ReportLap.method``), one model's per lap when the laps differ only by model."""
    from matplotlib.colors import to_hex

    from .plots import lap_colors

    return [to_hex(c) for c in lap_colors(laps, [lap.label for lap in laps],
                                           keys=[lap.method for lap in laps])]


# ============================================================================ the document
_CURSOR_JS = """
// the distance cursor: from a trace (x = distance) or the map (nearest reference node)
let s = cb_obj.x;
if (mode === "map") {
  const d = laps[0].data;
  let best = -1, bd = Infinity;
  for (let i = 0; i < d.x.length; i++) {
    const dx = d.x[i] - cb_obj.x, dy = d.y[i] - cb_obj.y, q = dx * dx + dy * dy;
    if (q < bd) { bd = q; best = i; }
  }
  if (best < 0) return;
  s = d.s[best];
}
if (s == null || !isFinite(s)) return;
for (const sp of spans) { sp.location = s; sp.visible = true; }
const fmt = (v, n) => (v == null || !isFinite(v)) ? "-" : v.toFixed(n);
let rows = "";
for (let k = 0; k < laps.length; k++) {
  const d = laps[k].data, n = d.s.length;
  let lo = 0, hi = n - 1;
  while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (d.s[mid] <= s) lo = mid; else hi = mid; }
  const i = (Math.abs(s - d.s[lo]) <= Math.abs(d.s[hi] - s)) ? lo : hi;
  cursors[k].data = {x: [d.x[i]], y: [d.y[i]], ax: [d.ax_g[i]], ay: [d.ay_g[i]], s: [d.s[i]]};
  rows += "<tr><td style='color:" + colors[k] + ";font-weight:bold'>" + labels[k] + "</td><td>"
    + fmt(d.t[i], 3) + " s</td><td>" + fmt(d.dt[i], 3) + " s</td><td>" + fmt(d.v_kmh[i], 1)
    + " km/h</td><td>" + fmt(d.ax_g[i], 2) + " g</td><td>" + fmt(d.ay_g[i], 2) + " g</td><td>"
    + fmt(d.gear[i], 0) + "</td><td>" + fmt(d.rpm[i], 0) + "</td><td>" + fmt(d.drive_kn[i], 1)
    + " / " + fmt(d.brake_kn[i], 1) + " kN</td></tr>";
}
readout.text = "<table class='olap-readout'><tr><th>cursor at " + s.toFixed(0)
  + " m</th><th>time</th><th>delta</th><th>speed</th><th>ax</th><th>ay</th><th>gear</th>"
  + "<th>rpm</th><th>drive / brake</th></tr>" + rows + "</table>";
"""

_MAP_JS = """
// the map's colouring: one lap, one channel
const k = lap_names.indexOf(lap_select.value), ch = channels[chan_select.value];
const d = laps[Math.max(k, 0)].data, n = d.s.length;
const x0 = [], y0 = [], x1 = [], y1 = [], c = [];
let lo = Infinity, hi = -Infinity;
for (let i = 0; i + 1 < n; i++) {
  const v = 0.5 * (d[ch][i] + d[ch][i + 1]);
  x0.push(d.x[i]); y0.push(d.y[i]); x1.push(d.x[i + 1]); y1.push(d.y[i + 1]); c.push(v);
  if (isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
}
if (!isFinite(lo)) { lo = 0; hi = 1; }
if (hi <= lo) { hi = lo + 1e-6; }
mapper.low = lo; mapper.high = hi;
bar.title = chan_select.value;
src.data = {x0: x0, y0: y0, x1: x1, y1: y1, c: c};
"""

_STYLE = """
<style>
body { font-family: system-ui, sans-serif; margin: 12px; color: #222; }
table.olap-summary, table.olap-readout { border-collapse: collapse; font-size: 13px; }
table.olap-summary td, table.olap-summary th, table.olap-readout td, table.olap-readout th {
  padding: 2px 8px; border-bottom: 1px solid #ddd; text-align: right; }
table.olap-summary td:first-child, table.olap-summary th:first-child,
table.olap-readout td:first-child, table.olap-readout th:first-child { text-align: left; }
</style>
"""


def build(laps, *, track=None, vehicle=None, measured=None, labels=None, title=None,
          align="auto", reference=None):
    """The Bokeh layout of the report (see the module docstring) and the laps drawn: the
    header and summary (``_header``), the map (``_track_map``), the g-g diagram and energy
    split (``_side_blocks``), the cursor's readout (``_readout``) and the traces
    (``_traces``). ``reference``: the real lap's figures (``olap.lap.reference.Reference``), a
    column of the summary table with each lap's deltas."""
    require()
    from bokeh.layouts import column, row
    from bokeh.models import ColumnDataSource

    laps = list(laps)
    if labels is not None and len(labels) != len(laps):
        raise OlapError(f"{len(labels)} labels for {len(laps)} laps")
    items = [_as_report_lap(lap, None if labels is None else labels[k], vehicle)
             for k, lap in enumerate(laps)]
    shown = [lap for lap in items if lap.success]
    failed = [lap for lap in items if not lap.success]
    if measured is not None:
        if shown:
            shown.append(from_measured(measured, reference=shown[0], align=align))
        else:
            shown.append(from_measured(measured))
    if not shown:
        raise OlapError("no lap to report: " + "; ".join(f"{lap.label} {lap.status}"
                                                          for lap in failed))
    seen = set()
    for lap in shown:  # unique labels (they name the laps in the selects and the readout)
        if lap.label in seen:
            raise OlapError(f"two laps labelled '{lap.label}'; give each its own label")
        seen.add(lap.label)
    ref = shown[0]
    colors = _colors(shown)
    cols = [_columns(lap, ref) for lap in shown]
    sources = [ColumnDataSource(c, name=f"lap_{k}") for k, c in enumerate(cols)]
    cursors = [ColumnDataSource({"x": [], "y": [], "ax": [], "ay": [], "s": []},
                                name=f"cursor_{k}") for k in range(len(shown))]
    traces, spans = _traces(shown, cols, sources, colors, track)
    state_figs, state_spans, state_table = states_section(shown, colors, traces[0].x_range,
                                                          _thin, WIDTH)
    p_map, selects, on_map = _track_map(shown, cols, sources, cursors, colors, track)
    blocks = _side_blocks(shown, sources, cursors, colors)
    readout = _readout(shown, sources, cursors, colors, traces + state_figs,
                       spans + state_spans, p_map, on_map)
    header, summary = _header(shown, failed, colors, track, title, reference)
    layout = column(header,
                    row(column(row(*selects), p_map),
                        column(summary, row(*blocks) if len(blocks) > 1 else blocks[0])),
                    readout, *traces, *([state_table] if state_table is not None else []),
                    *state_figs)
    return layout, shown


def _traces(shown, cols, sources, colors, track):
    """(the trace figures over distance, their cursor spans): speed (with the corners'
    numbers), the time delta to the first lap, ax, ay, gear, engine speed, wheel forces and
    cumulative wheel work, each where a lap has it."""
    from bokeh.models import ColumnDataSource, Range1d

    ref = shown[0]
    spans = []
    traces = []
    x_range = None

    def trace(name, ylabel, height=170):
        nonlocal x_range
        p, sp = distance_trace(name, ylabel, height, WIDTH, x_range, toolbar_location="right")
        if x_range is None:
            x_range = p.x_range
        spans.append(sp)
        traces.append(p)
        return p

    p_v = trace("speed", "speed [km/h]", 240)
    v_all = np.concatenate([c["v_kmh"] for c in cols])
    v_lo, v_hi = float(np.nanmin(v_all)), float(np.nanmax(v_all))
    p_v.y_range = Range1d(max(0.0, v_lo - 0.08 * (v_hi - v_lo)), v_hi + 0.22 * (v_hi - v_lo))
    for src, lap, c in zip(sources, shown, colors):
        p_v.line("s", "v_kmh", source=src, color=c, line_width=1.6, legend_label=lap.label)
    p_v.legend.location = "bottom_right"
    p_v.legend.click_policy = "hide"
    if track is not None:
        from bokeh.models import LabelSet

        corners = track.corners()
        if corners:
            apex = [c[2] for c in corners]
            rows, last = [], -math.inf
            for a in apex:  # a corner close behind the previous one: its number a row lower
                rows.append(1 if a - last < 0.025 * ref.length and rows[-1:] == [0] else 0)
                last = a
            top = v_hi + 0.13 * (v_hi - v_lo)
            p_v.add_layout(LabelSet(x="s", y="y", text="t", text_font_size="9pt",
                                    text_color="#555", text_align="center",
                                    source=ColumnDataSource(
                                        {"s": apex,
                                         "y": [top - r * 0.06 * (v_hi - v_lo) for r in rows],
                                         "t": [f"T{c[0]}" for c in corners]})))
    if len(shown) > 1:
        p_dt = trace("delta", f"time delta to {ref.label} [s]")
        for src, c in zip(sources, colors):
            p_dt.line("s", "dt", source=src, color=c, line_width=1.4)
    for name, ylabel in (("ax_g", "ax [g]"), ("ay_g", "ay [g]")):
        if _useful(cols, name):
            p = trace(name.split("_")[0], ylabel)
            for src, c in zip(sources, colors):
                p.line("s", name, source=src, color=c, line_width=1.2)
    if _useful(cols, "gear"):
        p = trace("gear", "gear", 130)
        for src, c in zip(sources, colors):
            p.step("s", "gear", source=src, color=c, line_width=1.2, mode="after")
    if _useful(cols, "rpm"):
        p = trace("rpm", "engine speed [rpm]", 230)
        p.title.text = "engine speed (a line per gear: broken where the gear changes)"
        r_all = np.concatenate([c["rpm"] for c in cols])
        r_lo, r_hi = float(np.nanmin(r_all)), float(np.nanmax(r_all))
        p.y_range = Range1d(r_lo - 0.08 * (r_hi - r_lo), r_hi + 0.08 * (r_hi - r_lo))
        for src, c in zip(sources, colors):
            p.line("s", "rpm_drawn", source=src, color=c, line_width=1.3, alpha=0.85)
    if _useful(cols, "drive_kn") or _useful(cols, "brake_kn"):
        p = trace("forces", "drive +, brake - [kN]", 200)
        p.title.text = ("wheel forces: drive (+), brake (-, faint)"
                        + (", regenerative share (dotted)" if _useful(cols, "regen_kn") else ""))
        for src, c in zip(sources, colors):
            p.line("s", "drive_kn", source=src, color=c, line_width=1.1)
            p.line("s", "brake_neg_kn", source=src, color=c, line_width=1.1, alpha=0.6)
            if _useful(cols, "regen_kn"):
                p.line("s", "regen_neg_kn", source=src, color=c, line_width=1.1,
                       line_dash="dotted")
    if _useful(cols, "e_drive"):
        p = trace("energy", "wheel work [kWh]", 200)
        p.title.text = ("cumulative wheel work: traction (solid), braking (dashed)"
                        + (", regenerated (dotted)" if _useful(cols, "e_regen") else ""))
        for src, c in zip(sources, colors):
            p.line("s", "e_drive", source=src, color=c, line_width=1.4)
            p.line("s", "e_brake", source=src, color=c, line_width=1.1, line_dash="dashed")
            if _useful(cols, "e_regen"):
                p.line("s", "e_regen", source=src, color=c, line_width=1.1, line_dash="dotted")
    return traces, spans


def _track_map(shown, cols, sources, cursors, colors, track):
    """(the map figure, its two selects: the lap and the channel its line is coloured by, the
    indices of the laps on it): the track's edges and corners, each lap's line and cursor."""
    from bokeh.models import ColorBar, ColumnDataSource, CustomJS, LinearColorMapper, Select
    from bokeh.palettes import Turbo256
    from bokeh.plotting import figure

    ref = shown[0]
    on_map = [k for k, lap in enumerate(shown) if lap.x is not None]
    p_map = figure(name="map", width=600, height=600, match_aspect=True,
                   tools="pan,wheel_zoom,box_zoom,reset,save", active_scroll="wheel_zoom",
                   title="track map (scroll to zoom)")
    p_map.axis.visible = False
    p_map.grid.visible = False
    if track is not None:
        nx, ny = -np.sin(track.heading), np.cos(track.heading)
        for w, sign in ((track.w_left, 1.0), (track.w_right, -1.0)):
            p_map.line(track.x + sign * w * nx, track.y + sign * w * ny, color="#333",
                       line_width=1)
        p_map.line(track.x, track.y, color="#999", line_width=0.8, line_dash="dashed")
        p_map.line([track.x[0] + track.w_left[0] * nx[0], track.x[0] - track.w_right[0] * nx[0]],
                   [track.y[0] + track.w_left[0] * ny[0], track.y[0] - track.w_right[0] * ny[0]],
                   color="black", line_width=4)
        from bokeh.models import LabelSet

        corners = track.corners()
        if corners:
            k_apex = np.searchsorted(track.s, [c[2] for c in corners]).clip(0, len(track.s) - 1)
            side = np.array([1.0 if c[4] == "right" else -1.0 for c in corners])  # outside
            off = (track.w_left[k_apex] + track.w_right[k_apex]) * 0.5 + 25.0
            p_map.add_layout(LabelSet(
                x="x", y="y", text="t", text_font_size="9pt", text_color="#555",
                text_align="center", text_baseline="middle",
                source=ColumnDataSource({"x": track.x[k_apex] + side * off * nx[k_apex],
                                         "y": track.y[k_apex] + side * off * ny[k_apex],
                                         "t": [f"T{c[0]}" for c in corners]})))
    for k in on_map:
        p_map.line("x", "y", source=sources[k], color=colors[k], line_width=1.2, alpha=0.8)
    channels = {f"{title_} [{unit}]" if unit else title_: col
                for col, (title_, unit) in MAP_CHANNELS.items() if _useful(cols, col)}
    chan_names = list(channels)
    mapper = LinearColorMapper(palette=Turbo256, low=0, high=1)
    map_src = ColumnDataSource({"x0": [], "y0": [], "x1": [], "y1": [], "c": []},
                               name="map_colour")
    cbar = ColorBar(color_mapper=mapper, title=chan_names[0], width=10)
    if on_map:
        p_map.segment("x0", "y0", "x1", "y1", source=map_src, line_width=4,
                      line_color={"field": "c", "transform": mapper})
        p_map.add_layout(cbar, "right")
    for k in on_map:
        p_map.scatter("x", "y", source=cursors[k], size=11, fill_color=colors[k],
                      line_color="black", line_width=1.5, name=f"marker_{k}")
    lap_names = [shown[k].label for k in on_map] or [ref.label]
    lap_select = Select(title="colour the line of", value=lap_names[0], options=lap_names,
                        width=220, name="map_lap")
    chan_select = Select(title="by", value=chan_names[0], options=chan_names, width=220,
                         name="map_channel")
    colour = CustomJS(args=dict(laps=[sources[k] for k in on_map] or sources[:1],
                                lap_names=lap_names, lap_select=lap_select,
                                chan_select=chan_select, channels=channels, mapper=mapper,
                                bar=cbar, src=map_src), code=_MAP_JS)
    lap_select.js_on_change("value", colour)
    chan_select.js_on_change("value", colour)
    _initial_colour(map_src, mapper, cols[on_map[0]] if on_map else cols[0],
                    channels[chan_names[0]])
    return p_map, (lap_select, chan_select), on_map


def _side_blocks(shown, sources, cursors, colors):
    """The figures beside the map's summary: the g-g diagram (with each lap's cursor) and the
    energy split of the laps that have their car's (or a note that it needs one)."""
    from bokeh.models import ColumnDataSource, Div
    from bokeh.plotting import figure

    p_gg = figure(name="gg", width=380, height=380, match_aspect=True, title="g-g diagram",
                  x_axis_label="ay [g]", y_axis_label="ax [g]", tools="pan,wheel_zoom,reset")
    for src, c in zip(sources, colors):
        p_gg.scatter("ay_g", "ax_g", source=src, size=2.5, color=c, alpha=0.35)
    for k, c in enumerate(colors):
        p_gg.scatter("ay", "ax", source=cursors[k], size=10, fill_color=c, line_color="black")

    # ---------------------------------------------------------------- energy split
    blocks = [p_gg]
    with_energy = [(lap, c) for lap, c in zip(shown, colors) if lap.energy is not None]
    if with_energy:
        from bokeh.models import FactorRange

        terms = ("inertia", "aero", "rolling", "grade") + tuple(
            t for t in ("tyre", "brakes") if any(t in lap.energy.traction_split
                                                 for lap, _ in with_energy))
        factors = [(t, lap.label) for t in terms for lap, _ in with_energy]
        vals = [lap.energy.traction_split.get(t, 0.0) / 3.6e6 for t in terms
                for lap, _ in with_energy]
        cl = [c for _ in terms for _, c in with_energy]
        p_e = figure(name="energy_split", x_range=FactorRange(*factors), width=380, height=300,
                     title="traction energy at the wheels, split (eq. 1)",
                     y_axis_label="kWh per lap", tools="save")
        p_e.vbar(x="f", top="v", width=0.85, color="c",
                 source=ColumnDataSource({"f": factors, "v": vals, "c": cl}))
        p_e.xaxis.major_label_orientation = 1.0
        p_e.xaxis.group_text_font_size = "10pt"
        blocks.append(p_e)
    else:
        blocks.append(Div(text="<p><i>Energy split: needs the car (olap report --problem or "
                          "--vehicle).</i></p>", width=380))
    return blocks


def _readout(shown, sources, cursors, colors, traces, spans, p_map, on_map):
    """The cursor's readout (its space reserved) and the mouse-move callbacks of the traces
    and the map that move the cursors and fill it in."""
    from bokeh.events import MouseMove
    from bokeh.models import CustomJS, Div

    # its space reserved: before the first hover it is the same table, empty (the traces
    # below never move when the readout fills in)
    readout = Div(text=_readout_placeholder(shown, colors), width=WIDTH,
                  height=READOUT_ROW_PX * (len(shown) + 1) + 8, name="readout")
    args = dict(laps=sources, cursors=cursors, spans=spans, readout=readout, colors=colors,
                labels=[html.escape(lap.label) for lap in shown])
    for p in traces:
        p.js_on_event(MouseMove, CustomJS(args=dict(args, mode="trace"), code=_CURSOR_JS))
    if on_map:
        p_map.js_on_event(MouseMove, CustomJS(args=dict(args, mode="map"), code=_CURSOR_JS))
    return readout


def _header(shown, failed, colors, track, title, reference=None):
    """(the header: the title and the notes, the summary table of the laps, with the real
    lap's column when there is a ``reference``)."""
    from bokeh.models import Div

    head = [f"<h2>{html.escape(title or 'olap lap report')}</h2>"]
    notes = []
    if failed:
        notes += [f"<b>not shown</b>: {html.escape(lap.label)} did not converge "
                  f"({html.escape(lap.status)}: {html.escape(lap.message)})" for lap in failed]
    for lap in shown:
        if len(lap.s) > MAX_POINTS:
            notes.append(f"{html.escape(lap.label)}: {len(lap.s)} nodes, drawn at "
                         f"{len(_thin(len(lap.s)))} (every figure from all of them)")
        if lap.note:
            notes.append(f"{html.escape(lap.label)}: {html.escape(lap.note)}")
    if track is None:
        notes.append("no track given: the map shows the laps' lines only")
    head.append("<p>" + "<br>".join(notes) + "</p>" if notes else "")
    rows = _summary_rows(shown)
    real = [""] * len(rows)
    if reference is not None:
        rows, real = _reference_rows(rows, shown, reference)
        notes_ref = f"real lap: {reference.source or 'the [reference] table'}"
        head.append(f"<p>{html.escape(notes_ref)}</p>")
    table = ["<table class='olap-summary'><tr><th></th>"
             + ("<th>real lap</th>" if reference is not None else "")
             + "".join(f"<th style='color:{c}'>{html.escape(lap.label)}</th>"
                       for lap, c in zip(shown, colors)) + "</tr>"]
    for (name, cells), ref in zip(rows, real):
        table.append(f"<tr><td>{html.escape(name)}</td>"
                     + (f"<td>{html.escape(ref)}</td>" if reference is not None else "")
                     + "".join(f"<td>{html.escape(str(x))}</td>" for x in cells) + "</tr>")
    table.append("</table>")
    header = Div(text=_STYLE + "".join(head), width=WIDTH, name="header")
    summary = Div(text="".join(table), width=560, name="summary")
    return header, summary


READOUT_ROW_PX = 22  # a row of the cursor's readout table (13 px text, padding, rule)
READOUT_HEAD = ("time", "delta", "speed", "ax", "ay", "gear", "rpm", "drive / brake")


def _readout_placeholder(laps, colors) -> str:
    """The cursor readout before the mouse first moves: the table ``_CURSOR_JS`` writes, with
    its rows and columns and no values, and the hint in its corner."""
    head = "".join(f"<th>{h}</th>" for h in READOUT_HEAD)
    rows = "".join(f"<tr><td style='color:{c};font-weight:bold'>{html.escape(lap.label)}</td>"
                   + "<td>-</td>" * len(READOUT_HEAD) + "</tr>" for lap, c in zip(laps, colors))
    return (f"<table class='olap-readout'><tr><th><i>cursor: move the mouse over a trace or "
            f"the map</i></th>{head}</tr>{rows}</table>")


def _initial_colour(src, mapper, cols, channel):
    """The map's first colouring (the first lap by the first channel), as _MAP_JS does."""
    c = np.asarray(cols[channel], float)
    v = 0.5 * (c[:-1] + c[1:])
    finite = v[np.isfinite(v)]
    lo, hi = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
    mapper.low, mapper.high = lo, hi if hi > lo else lo + 1e-6
    src.data = {"x0": cols["x"][:-1], "y0": cols["y"][:-1], "x1": cols["x"][1:],
                "y1": cols["y"][1:], "c": v.astype(np.float32)}


def to_html(laps, *, track=None, vehicle=None, measured=None, labels=None,
            title=None, align="auto", reference=None) -> str:
    """The report as one self-contained HTML page (scripts inlined, no network needed)."""
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    layout, _ = build(laps, track=track, vehicle=vehicle, measured=measured, labels=labels,
                      title=title, align=align, reference=reference)
    return file_html(layout, resources=INLINE, title=title or "olap lap report")


def write_report(laps, path, *, track=None, vehicle=None, measured=None, labels=None,
                 title=None, align="auto", reference=None) -> Path:
    """Write the report of ``laps`` (``olap.Lap``, ``ReportLap`` or ``MeasuredLap``; the first
    drawn is the reference of the time delta) to ``path`` atomically. ``track``: the track's edges
    and corners on the map (default the first lap's own); ``vehicle``: the car of laps that carry
    none (lap CSVs), for the energy split; ``measured``: a logged lap to overlay, aligned to the
    reference lap by ``align`` (``olap.calibration.alignment.align``'s mode); ``labels``: one per
    lap (default its method, or the run's summary.json, or the file); ``reference``: the real
    lap's figures (``olap.lap.reference.Reference``: a column of the summary table)."""
    laps = list(laps)
    if track is None:
        track = next((lap.track for lap in laps if getattr(lap, "track", None) is not None),
                     None)
    text = to_html(laps, track=track, vehicle=vehicle, measured=measured, labels=labels,
                   title=title, align=align, reference=reference)
    path = Path(path)
    write_text_atomic(path, text)
    return path
