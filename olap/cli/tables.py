"""The command line's text tables: a lap's summary record and the paper's Table-2-like
table of laps, the sector and corner times, where one lap gains on another, a sweep's rows."""
from __future__ import annotations

import math

import numpy as np

from ..lap import format_time
from ..lap.energy import energy
from ..lap.states import state_summary


def lap_summary(lap, problem, vehicle=None) -> dict:
    """The summary.json record of one lap: what it is (``label``: model, method, line), its
    solver status and figures. A lap that is not finite is a ``SolverError`` (before anything
    is printed or written)."""
    lap.check_finite()
    car = vehicle or lap.vehicle or problem.vehicle
    e = energy(lap, car)
    tr = problem.track
    rec = {
        "label": lap.label,
        "problem": problem.name,
        "track": tr.name,
        "vehicle": car.name,
        "model": car.model,
        "method": lap.method,
        "line": lap.line,
        "success": bool(lap.success),
        "status": lap.status,
        "message": lap.message,
        "iterations": int(lap.iterations),
        "solve_time_s": float(lap.solve_time),
        "lap_time_s": lap.time,
        "lap_time": format_time(lap.time),
        "length_m": tr.length,
        "distance_m": lap.distance,
        "avg_speed_kmh": lap.avg_speed * 3.6,
        "top_speed_kmh": lap.top_speed * 3.6,
        "min_speed_kmh": lap.min_speed * 3.6,
        "sector_times_s": [float(x) for x in lap.sector_times()],
        "wheel_energy_kWh": e.traction_kwh,
        "net_wheel_energy_kWh": e.net_kwh,
        "braking_energy_kWh": e.braking / 3.6e6,
        "regen_energy_kWh": e.regen_kwh,
        "store_energy_kWh": e.store_kwh,
        "store": e.store_kind,
        "fuel_litres": e.fuel_litres,
        "energy_split": e.fractions("traction"),
        "energy_split_net_kWh": {k: v / 3.6e6 for k, v in e.net_split.items()},
        "ds_m": tr.ds,
        "smoothing": tr.smoothing,
        "closed": tr.closed,
    }
    if not tr.closed:
        rec["start_speed_kmh"] = (tr.start_speed or 0.0) * 3.6
    states = state_summary(lap)
    if states:  # a car with powertrain states: the final SOC, the peak temperatures
        rec["powertrain_states"] = {what: {"value": value, "limit": limit, "unit": unit,
                                           "held": held}
                                    for what, value, limit, unit, held in states}
    ref = getattr(problem, "reference", None)
    if ref is not None:  # the real lap's figures, and this lap's (simulated - real)
        rec["reference"] = ref.figures()
        rec["deltas"] = ref.deltas(lap, car)
    return rec


def _delta(d, key, unit="", digits=1):
    """A delta cell: "+1.234 s (+1.3 %)"; empty when the figure was not measured."""
    if key not in d:
        return ""
    x, pct = round(d[key], digits) + 0.0, round(d[key + "_pct"], 1) + 0.0  # never "-0.0"
    return f"{x:+.{digits}f}{unit} ({pct:+.1f} %)"


def _fuel_delta(d):
    parts = [_delta(d, "fuel_kwh", "", 2), _delta(d, "fuel_litres", " L", 2)]
    return "; ".join(p for p in parts if p)


def _ref_fuel(f):
    kwh, litres = f.get("fuel_per_lap_kwh"), f.get("fuel_per_lap_l")
    if kwh is None:
        return "" if litres is None else f"({litres:.2f} L)"
    return f"{kwh:.2f}" + (f" ({litres:.2f} L)" if litres is not None else "")


# the rows of lap_table the real lap has: its cell from the reference's figures, the delta
# row's cell from a lap's deltas (olap.lap.reference)
REFERENCE_ROWS = {
    "Lap time (m:ss.sss)": (lambda f: format_time(f["lap_time"]) if "lap_time" in f else "",
                            lambda d: _delta(d, "lap_time_s", " s", 3)),
    "Avg speed (km/h)": (lambda f: f"{f['avg_speed_kmh']:.1f}" if "avg_speed_kmh" in f else "",
                         lambda d: _delta(d, "avg_speed_kmh")),
    "Top speed (km/h)": (lambda f: f"{f['top_speed_kmh']:.1f}" if "top_speed_kmh" in f else "",
                         lambda d: _delta(d, "top_speed_kmh")),
    "energy (kWh)": (_ref_fuel, _fuel_delta),
}
REFERENCE_HEAD = "real lap"


def reference_note(recs) -> str:
    """The line under a table with a real lap's column: where its figures come from."""
    f = recs[0].get("reference") if recs else None
    if not f:
        return ""
    avg = "; its average speed: the track's length over its lap time" \
        if f.get("avg_speed_from") else ""
    return (f"{REFERENCE_HEAD}: {f.get('source') or 'the [reference] table'}{avg}; "
            f"'vs real lap': simulated - real")


def lap_table(recs: list, budget: float | None = None) -> str:
    """Paper Table-2-like text table, one column per lap; ``budget`` [kWh] the OCP's energy
    budget, named in its column's head."""
    rows = [
        ("Lap time (m:ss.sss)", lambda r: r["lap_time"]),
        ("Avg speed (km/h)", lambda r: f"{r['avg_speed_kmh']:.1f}"),
        ("Top speed (km/h)", lambda r: f"{r['top_speed_kmh']:.1f}"),
        ("Min speed (km/h)", lambda r: f"{r['min_speed_kmh']:.1f}"),
        ("Wheel energy, traction (kWh)", lambda r: f"{r['wheel_energy_kWh']:.3f}"),
        ("  inertia / aero / rolling / grade (%)", split_cell),
        ("Wheel energy, net (kWh)", lambda r: f"{r['net_wheel_energy_kWh']:.3f}"),
        (lambda r: f"{'Fuel' if r['store'] == 'fuel' else 'Battery' if r['store'] == 'battery' else 'Store'} energy (kWh)",
         lambda r: f"{r['store_energy_kWh']:.2f}" + (f" ({r['fuel_litres']:.2f} L)"
                                                      if r.get("fuel_litres") else "")),
        ("Status", lambda r: r["status"] + (f" ({r['iterations']} it)" if r["iterations"]
                                            else "")),
    ]
    def title(r):  # the lap's label; a QSS beside a budgeted OCP is the unbudgeted baseline
        return r["label"] + (", no budget" if r["method"] == "qss" and budget is not None
                             else "")

    ref = recs[0].get("reference")
    head = ["", *([REFERENCE_HEAD] if ref else []), *[title(r) for r in recs]]
    lines = []
    for label, fn in rows:
        name = label(recs[0]) if callable(label) else label
        if not ref:
            lines.append([name, *[fn(r) for r in recs]])
            continue
        key = next((k for k in REFERENCE_ROWS if name.endswith(k)), None)
        real, delta = REFERENCE_ROWS[key] if key else (lambda f: "", None)
        lines.append([name, real(ref), *[fn(r) for r in recs]])
        cells = [delta(r.get("deltas", {})) for r in recs] if delta else []
        if any(cells):
            lines.append(["  vs real lap", "", *cells])
    widths = [max(len(str(row[c])) for row in [head] + lines) for c in range(len(head))]
    out = ["  ".join(str(x).ljust(w) if c == 0 else str(x).rjust(w)
                     for c, (x, w) in enumerate(zip(row, widths))) for row in [head] + lines]
    out.insert(1, "-" * len(out[0]))
    return "\n".join(out)


def split_cell(r) -> str:
    """The traction split in %: inertia / aero / rolling / grade, and a dynamic car's tyre
    (cornering drag) and brakes (braking while driving) terms after a '+'."""
    def pct(k):
        return f"{round(100 * r['energy_split'].get(k, 0.0), 1) + 0.0:.1f}"  # never "-0.0"

    cell = " / ".join(pct(k) for k in ("inertia", "aero", "rolling", "grade"))
    extra = [f"{k} {pct(k)}" for k in ("tyre", "brakes") if k in r["energy_split"]]
    return cell + (" + " + ", ".join(extra) if extra else "")


def sections_table(laps) -> str:
    """Sector times and, corner by corner, the minimum speed and the time from entry to exit
    (the corners of ``Track.corners``), one column per lap."""
    track = laps[0].track
    names = [lap.label for lap in laps]
    w = max(16, *(len(n) + 2 for n in names))
    head = f"{'':<24}" + "".join(f"{n:>{w}}" for n in names)
    lines = [head, "-" * len(head)]
    sec = [lap.sector_times() for lap in laps]
    for k in range(len(sec[0])):
        lines.append(f"{f'Sector {k + 1} (s)':<24}" + "".join(f"{s[k]:>{w}.3f}" for s in sec))
    for num, s0, apex, s1, side in track.corners():
        cells = []
        for lap in laps:
            t0, t1 = lap.time_at([s0, s1])
            inside = (lap.s >= s0) & (lap.s <= s1)
            vmin = float(np.min(lap.v[inside])) if inside.any() else float(np.interp(apex, lap.s,
                                                                                  lap.v))
            cells.append(f"{t1 - t0:7.3f} s {vmin * 3.6:4.0f}")
        lines.append(f"{f'T{num} {side[0].upper()} {s0:.0f}-{s1:.0f} m':<24}"
                     + "".join(f"{c:>{w}}" for c in cells))
    if track.corners():
        lines.append("(corners: time from entry to exit, minimum speed in km/h)")
    return "\n".join(lines)


def sweep_table(table, names, kind, base) -> str:
    """The console table of a sweep: every parameter's value (a one-at-a-time row's varied
    one marked with '*', the others at the car's own value), lap time, top speed, energy and
    status; the label of its laps above it."""
    from ..sweeps import VARIES

    tails = [n.split(".")[-1] for n in names]
    widths = [max(12, len(t) + 2) for t in tails]
    lines = []
    if kind == "oat":
        lines.append("one at a time: * the parameter a row varies, the others at the car's "
                     "own value (" + ", ".join(f"{t} = {base[n]:.6g}"
                                               for n, t in zip(names, tails)) + ")")
    states = [(k, head, spec) for k, head, spec in (("final_soc", "SOC end", ".4f"),
                                                     ("at_limit_s", "at limit s", ".2f"))
              if k in table.columns]  # a car with powertrain states (the file has the peaks)
    nlp = "nlp" in table.columns  # an OCP sweep: whether a variant built its own NLP
    lines.append("".join(f"{t:>{w}}" for t, w in zip(tails, widths))
                 + f"{'lap time s':>12}{'top km/h':>10}{'store kWh':>11}"
                 + "".join(f"{head:>11}" for _, head, _ in states)
                 + (f"{'NLP':>8}" if nlp else "") + "  status")
    for r in table.rows:
        def cell(n, w):
            mark = "*" if r.get(VARIES) == n else " "
            return f"{r[n]:>{w - 1}.4g}{mark}"

        def num(key, w, spec):  # a failed variant has no figures: '-', never 'nan'
            x = r.get(key)
            return f"{x:>{w}{spec}}" if x is not None and math.isfinite(x) else f"{'-':>{w}}"

        lines.append("".join(cell(n, w) for n, w in zip(names, widths))
                     + num("lap_time_s", 12, ".3f") + num("top_speed_kmh", 10, ".1f")
                     + num("store_energy_kWh", 11, ".3f")
                     + "".join(num(k, 11, spec) for k, _, spec in states)
                     + (f"{r.get('nlp') or '-':>8}" if nlp else "") + f"  {r['status']}")
    return "\n".join(lines)


def comparison_table(a, b, track) -> str:
    """Where along the lap lap b gains on lap a: per corner (entry to next entry) deltas; the
    columns headed by what tells the two laps apart (the parts of their labels that differ)."""
    (ha, hb), common = label_parts([a.label, b.label])
    shared = f" ({common})" if common else ""
    corners = track.corners()
    lines = [f"{hb} vs {ha}{shared}: {b.time - a.time:+.3f} s "
             f"({100 * (b.time / a.time - 1):+.2f} %)"]
    if not corners:
        return lines[0]
    w = max(11, len(ha) + 2, len(hb) + 2)
    edges = [c[1] for c in corners] + [track.length]
    edges = [0.0] + edges if edges[0] > 0 else edges
    lines.append(f"{'section':<22}{'from (m)':>9}{'to (m)':>9}{ha:>{w}}{hb:>{w}}"
                 f"{'delta (s)':>11}")
    ta, tb = a.time_at(np.asarray(edges)), b.time_at(np.asarray(edges))
    names = {c[1]: f"T{c[0]} ({c[4]})" for c in corners}
    for k in range(len(edges) - 1):
        name = names.get(edges[k], "start")
        da, db = ta[k + 1] - ta[k], tb[k + 1] - tb[k]
        lines.append(f"{name:<22}{edges[k]:>9.0f}{edges[k + 1]:>9.0f}{da:>{w}.3f}{db:>{w}.3f}"
                     f"{db - da:>+11.3f}")
    return "\n".join(lines)


def label_parts(labels):
    """(each label's own parts, the parts all share) of labels like "point mass, QSS, centre
    line": (["point mass", "two-track"], "QSS, centre line"); the whole labels, and nothing
    shared, when they are alike."""
    split = [x.split(", ") for x in labels]
    common = [p for p in split[0] if all(p in q for q in split[1:])]
    own = [", ".join(p for p in q if p not in common) for q in split]
    if not all(own):
        return list(labels), ""
    return own, ", ".join(common)


def balance_table(laps, problem) -> str:
    """The energy balance of each lap (``Energy.balance``): item, kWh and % of the store, a
    column per lap (a stage no lap's chain has is left out); store = wheel work + every loss -
    regenerated."""
    es = [energy(lap, lap.vehicle or problem.vehicle) for lap in laps]
    tables = [e.balance().table() for e in es]
    keep = [k for k in range(len(tables[0]))
            if tables[0][k][0] in ("wheel work", "store") or any(t[k][1] for t in tables)]
    cols = [f"{lap.label[:28]:>30}" for lap in laps]
    lines = ["Energy balance: kWh (% of store)", " " * 18 + "".join(cols),
             "-" * (18 + 30 * len(laps))]
    for k in keep:
        cells = "".join(f"{f'{t[k][1]:.3f} ({t[k][2]:.1f} %)':>30}" for t in tables)
        lines.append(f"{tables[0][k][0]:<18}" + cells)
    return "\n".join(lines)


def states_table(laps) -> str:
    """The powertrain states of each lap whose car has them (``olap.lap.states.state_summary``):
    the final SOC against its window, each temperature's peak against its limit; "" when no
    lap has states."""
    lines = []
    for lap in laps:
        rows = state_summary(lap)
        if not rows:
            continue
        lines.append(f"powertrain states, {lap.label}:")
        lines.append(f"  {'':<26}{'value':>9}  {'limit':>13}")
        for what, value, limit, unit, held in rows:
            if unit == "-":
                lim = f"[{limit[0]:.3f}, {limit[1]:.3f}]"
                val = f"{value:.4f}"
            elif unit == "J":  # a hybrid's energy per lap, in MJ at the edge (its file's unit)
                lim, val = f"<= {limit / 1e6:.3f} MJ", f"{value / 1e6:.3f}"
            else:
                lim, val = f"<= {limit:.1f} {unit}", f"{value:.1f}"
            lines.append(f"  {what:<26}{val:>9}  {lim:>13}  {'held' if held else 'EXCEEDED'}")
    return "\n".join(lines)
