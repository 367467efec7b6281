"""The powertrain states' section of the lap report (``olap.report``): a car with states
(``olap.vehicle.powertrain_states``: the battery's SOC, the temperatures, a hybrid's split)
gets, under the traces and on their distance axis and cursor,

* the SOC against distance with its window (dashed lines at soc_min and soc_max);
* every temperature against distance, each with its limit (a dotted line of its colour);
* a hybrid's power split: the engine's and the machine's drive force at the wheels;
* a table of each lap's final SOC, peak temperatures and a hybrid's energies per lap against
  their limits, "held" or "EXCEEDED" (``olap.lap.states.summary_of``).

An OCP lap has its states from its solution; any other lap (a QSS lap, a lap CSV read with
its car) has them integrated forward (``olap.lap.states.state_channels``). Units at this
edge: degC, kN, MJ; SI inside.
"""
from __future__ import annotations

import html
import math
from dataclasses import dataclass

import numpy as np

SPLIT = (("ice_N", "engine"), ("deploy_N", "machine"))  # a hybrid's drive force channels [N]


@dataclass(frozen=True)
class LapStates:
    """A lap's states as the report draws them: ``channels`` {channel: node values} (``soc``,
    ``T_<state>_degC``, a hybrid's ``ice_N`` and ``deploy_N``), ``limits`` {channel: (lo, hi)}
    in the channels' units (None: no bound), and the summary ``rows`` (what, value, limit,
    unit, held)."""

    channels: dict
    limits: dict
    rows: tuple


def lap_states(channels: dict, vehicle, n: int) -> LapStates | None:
    """The ``LapStates`` of a lap of ``n`` points whose channels are ``channels`` (its own
    state channels, or none: then those of ``olap.lap.states.state_channels`` must be in it
    already), for ``vehicle``; None for a car without states or a lap that lacks them."""
    from .lap.states import node_channel, summary_of
    from .vehicle.battery_state import CELSIUS

    states = None if vehicle is None else vehicle.powertrain_states()
    if states is None:
        return None
    out, limits = {}, {}
    for name, (lo, hi) in states.bounds().items():
        key = node_channel(name)
        if key not in channels or key.startswith("E_"):
            continue
        out[key] = np.asarray(channels[key], float)
        limits[key] = (lo, hi) if name == "soc" else (None, hi - CELSIUS)
    for key, _ in SPLIT:
        if key in channels:
            out[key] = np.asarray(channels[key], float)
    if not out or any(len(a) != n for a in out.values()):
        return None
    return LapStates(channels=out, limits=limits, rows=tuple(summary_of(channels, states)))


def of_lap(lap, vehicle) -> LapStates | None:
    """``lap_states`` of an ``olap.Lap`` (its states integrated forward where it has none)."""
    from .lap.states import state_channels

    if vehicle is None or vehicle.powertrain_states() is None:
        return None
    ch = {**lap.channels, **state_channels(lap, vehicle)}
    return lap_states(ch, vehicle, len(lap.s))


def _fmt(value, unit) -> str:
    if unit == "J":
        return f"{value / 1e6:.3f} MJ"
    if unit == "degC":
        return f"{value:.1f} °C"
    return f"{value:.4f}"


def _limit(limit, unit) -> str:
    if isinstance(limit, tuple):
        return f"window {limit[0]:.2f} - {limit[1]:.2f}"
    if limit is None or not math.isfinite(limit):
        return "-"
    return _fmt(limit, unit)


def table_html(laps, colors) -> str:
    """The states' table: a row per figure, a column per lap (value, limit, held)."""
    with_states = [(lap, c) for lap, c in zip(laps, colors) if lap.states is not None]
    names = []
    for lap, _ in with_states:
        names += [r[0] for r in lap.states.rows if r[0] not in names]
    out = ["<h3>Powertrain states</h3><table class='olap-summary olap-states'><tr>"
           "<th>figure</th>" + "".join(f"<th style='color:{c}'>{html.escape(lap.label)}</th>"
                                       for lap, c in with_states) + "</tr>"]
    for name in names:
        cells = []
        for lap, _ in with_states:
            row = next((r for r in lap.states.rows if r[0] == name), None)
            if row is None:
                cells.append("<td>-</td>")
                continue
            _, value, limit, unit, held = row
            mark = "held" if held else "<b style='color:#c00'>EXCEEDED</b>"
            cells.append(f"<td>{html.escape(_fmt(value, unit))} "
                         f"({html.escape(_limit(limit, unit))}): {mark}</td>")
        out.append(f"<tr><td>{html.escape(name)}</td>{''.join(cells)}</tr>")
    return "".join(out) + "</table>"


def distance_trace(name, ylabel, height, width, x_range=None, **kw):
    """(figure, its cursor span): a trace of the report on the distance axis [m], sharing
    ``x_range`` when given (Bokeh's figure options ``kw``, e.g. a title); the span, hidden,
    follows the report's cursor."""
    from bokeh.models import Span
    from bokeh.plotting import figure

    if x_range is not None:
        kw["x_range"] = x_range
    p = figure(name=name, width=width, height=height, tools="xpan,xwheel_zoom,box_zoom,reset,save",
               active_drag="xpan", active_scroll="xwheel_zoom", y_axis_label=ylabel, **kw)
    p.xaxis.axis_label = "distance [m]"
    sp = Span(location=0, dimension="height", line_color="#444", line_width=1,
              line_dash="dashed", visible=False, name=f"span_{name}")
    p.add_layout(sp)
    return p, sp


def section(laps, colors, x_range, thin, width):
    """(figures, their cursor spans, the table's Div) of the laps with states (``laps``:
    ``olap.report.ReportLap`` with ``states``); ([], [], None) when none has. ``thin(n)``: the
    indices drawn of n nodes; ``x_range``: the traces' shared distance range."""
    from bokeh.models import ColumnDataSource, Div, Range1d, Span
    from bokeh.palettes import Category10_10

    with_states = [(lap, c) for lap, c in zip(laps, colors) if lap.states is not None]
    if not with_states:
        return [], [], None
    sources = []
    for lap, _ in with_states:
        idx = thin(len(lap.s))
        data = {"s": np.asarray(lap.s, float)[idx].astype(np.float32)}
        for key, a in lap.states.channels.items():
            data[key] = (a[idx] * (1e-3 if key in dict(SPLIT) else 1.0)).astype(np.float32)
        sources.append(ColumnDataSource(data, name=f"states_{len(sources)}"))
    figures, spans = [], []

    def trace(name, ylabel, title, height=220):
        p, sp = distance_trace(name, ylabel, height, width, x_range, title=title)
        spans.append(sp)
        figures.append(p)
        return p

    def fit(p, keys, bounds):
        """The y range over the laps' values of ``keys`` and the ``bounds``, 5 % padded."""
        vals = [v for src in sources for k in keys if k in src.data
                for v in (np.nanmin(src.data[k]), np.nanmax(src.data[k]))]
        vals += [b for b in bounds if b is not None and math.isfinite(b)]
        lo, hi = float(min(vals)), float(max(vals))
        pad = 0.05 * (hi - lo) or 0.05
        p.y_range = Range1d(lo - pad, hi + pad)

    dashes = ("solid", "dashed", "dotdash", "dotted")
    keys = [k for k in dict.fromkeys(k for lap, _ in with_states for k in lap.states.channels)]
    limits = {}
    for lap, _ in with_states:
        limits.update(lap.states.limits)
    if "soc" in keys:
        p = trace("soc", "SOC [-]", "state of charge (its window dashed)")
        for src, (lap, c) in zip(sources, with_states):
            if "soc" in src.data:
                p.line("s", "soc", source=src, color=c, line_width=1.6, legend_label=lap.label)
        for bound in limits["soc"]:
            p.add_layout(Span(location=bound, dimension="width", line_color="#c00",
                              line_dash="dashed", line_width=1.2))
        fit(p, ["soc"], limits["soc"])
        p.legend.location = "top_right"
    temps = [k for k in keys if k.startswith("T_")]
    if temps:
        p = trace("temperatures", "temperature [°C]",
                  "temperatures (each limit dotted in its colour; a line style per lap)", 300)
        for j, key in enumerate(temps):
            col = Category10_10[j % 10]
            for k, (src, (lap, _)) in enumerate(zip(sources, with_states)):
                if key in src.data:
                    p.line("s", key, source=src, color=col, line_width=1.5,
                           line_dash=dashes[k % len(dashes)],
                           legend_label=key[2:].removesuffix("_degC").replace("_", " "))
            hi = limits[key][1]
            p.add_layout(Span(location=hi, dimension="width", line_color=col,
                              line_dash="dotted", line_width=1.5))
        fit(p, temps, [limits[k][1] for k in temps])
        p.legend.location = "top_left"
        p.legend.click_policy = "hide"
    if any(k in keys for k, _ in SPLIT):
        p = trace("power_split", "drive force [kN]",
                  "hybrid power split: engine (solid) and machine (dashed) at the wheels")
        for src, (lap, c) in zip(sources, with_states):
            for (key, what), dash in zip(SPLIT, ("solid", "dashed")):
                if key in src.data:
                    p.line("s", key, source=src, color=c, line_width=1.3, line_dash=dash,
                           legend_label=f"{what} ({lap.label})")
        p.legend.location = "top_right"
        p.legend.click_policy = "hide"
    return figures, spans, Div(text=table_html(laps, colors), width=width, name="states")


__all__ = ["LapStates", "lap_states", "of_lap", "section", "table_html"]
