"""Figures of laps, vehicles and energy (matplotlib), in the style of the seed paper's figures.

Every function builds and returns a :class:`matplotlib.figure.Figure` of its own, never touching
pyplot's global state, so it is safe on a headless machine (Agg), in threads and in notebooks
(the figure displays as the cell's value, after ``%matplotlib inline``). Nothing here calls
``show()``. ``write_figures`` saves the standard set as PNGs, each atomically;
``write_validation_figures`` the comparison of simulated laps with a measured one.

Laps are :class:`olap.Lap` results or :class:`olap.measured.MeasuredLap` logged data; anything
with ``s`` [m] and ``v`` [m/s] arrays (and ``ax``/``ay``/``t`` where a figure needs them) works.
Plots use km/h for speeds, g for accelerations, m for distances, N for forces and kWh for
energies.

Colours: each method has one colour in every figure (``METHOD_COLORS``: QSS, OCP fixed line,
OCP free line, point mass, two-track, measured), found from the lap's label when it names one
(``labels=("point mass", "two-track")``), else from the lap's method (``method_key``). Laps no
method claims, or a second lap of a method already drawn, take the next of ``OTHER_COLORS``.
"""
from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib import patheffects
from matplotlib.collections import Collection, LineCollection, PathCollection
from matplotlib.colors import Normalize
from matplotlib.container import BarContainer
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import blended_transform_factory

from .util.fileio import atomic_path
from .lap import format_time
from .vehicle import G

KMH = 3.6
PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
# one colour per method, the same in every figure
METHOD_COLORS = {"qss": "tab:blue", "ocp fixed": "tab:orange", "ocp free": "tab:green",
                 "point mass": "tab:purple", "two-track": "tab:red", "measured": "black"}
PREFERRED = METHOD_COLORS  # the former name
# for laps no method claims: none of them is a method's colour
OTHER_COLORS = ("tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray", "goldenrod",
                "navy", "teal", "crimson", "darkslategray")
# how a label names a method (checked in this order, on the label in lower case with '-', '_'
# and ',' as spaces): the method and line first ("point mass, OCP, free line": "ocp free"),
# then the model (a label naming a model only: "two-track")
_METHOD_KEYS = ((r"\bmeasured\b", "measured"), (r"\bocp (free|racing)\b", "ocp free"),
                (r"\bocp (fixed|centre|gps)\b", "ocp fixed"), (r"\bocp\b", "ocp fixed"),
                (r"\bqss\b", "qss"))
_MODEL_KEYS = ((r"\bpoint ?mass\b", "point mass"), (r"\btwo ?track\b", "two-track"))
_LABEL_KEYS = _METHOD_KEYS + _MODEL_KEYS
SPEED_CMAP = "turbo"
DPI = 120


# ---------------------------------------------------------------------- helpers
def _as_list(laps):
    if isinstance(laps, (list, tuple)):
        return list(laps)
    return [laps]


def _kind(lap) -> str:
    method = getattr(lap, "method", "lap")
    if method == "ocp":
        info = getattr(lap, "info", None) or {}
        return f"ocp {info.get('line', 'fixed')}"
    return method


def lap_label(lap) -> str:
    """Legend label of a lap: what it is (``Lap.label``: model, method, line; a measured lap's
    name), its lap time, '(failed)' when unconverged."""
    kind = _kind(lap)
    if kind == "measured":
        name = getattr(lap, "name", "") or "measured"
    else:
        name = getattr(lap, "label", None) or kind.upper()
    t = getattr(lap, "time", None)
    label = f"{name} {format_time(t)}" if t is not None and np.isfinite(t) else name
    if getattr(lap, "success", True) is False:
        label += " (failed)"
    return label


def _labels(laps, labels):
    if labels is None:
        return [lap_label(lap) for lap in laps]
    labels = list(labels)
    if len(labels) != len(laps):
        raise ValueError(f"{len(labels)} labels for {len(laps)} laps")
    return [str(x) for x in labels]


def method_key(lap=None, label=None):
    """The key in ``METHOD_COLORS`` of a lap: "measured" for logged data, else the method a
    ``label`` names ("point mass", "two-track", "OCP free line ...", "QSS ..."), else the lap's
    own ("qss", "ocp fixed", "ocp free"); None when neither is a known method."""
    if lap is not None and _kind(lap) == "measured":
        return "measured"
    if label is not None:
        key = _label_key(label, _LABEL_KEYS)
        if key is not None:
            return key
    if lap is not None:
        kind = _kind(lap)
        return kind if kind in METHOD_COLORS else None
    return None


def _label_key(label, keys):
    """The first key of ``keys`` ((pattern, key), ...) whose pattern ``label`` matches."""
    text = " ".join(re.sub(r"[-_,]", " ", str(label).lower()).split())
    for pattern, key in keys:
        if re.search(pattern, text):
            return key
    return None


def _model_key(lap, label):
    """The model a lap's label (or its car) names, for figures of one method's laps of
    several models (``--compare-models``): "point mass", "two-track", else None."""
    if label is not None:
        key = _label_key(label, _MODEL_KEYS)
        if key is not None:
            return key
    model = getattr(getattr(lap, "vehicle", None), "model", None)
    return {"point_mass": "point mass", "two_track": "two-track"}.get(model)


def method_color(lap=None, label=None):
    """The colour of a lap's method (``method_key``) in every figure, None when it has none."""
    return METHOD_COLORS.get(method_key(lap, label))


def lap_colors(laps, labels=None, keys=None):
    """Each lap's colour: its method's (``method_key``, or ``keys``: one per lap), unless an
    earlier lap of the figure took it; then the next of ``OTHER_COLORS``. Laps of one method
    and of different models (``--compare-models``) take their models' colours."""
    laps = list(laps)
    labels = [None] * len(laps) if labels is None else list(labels)
    if keys is None:
        keys = [method_key(lap, label) for lap, label in zip(laps, labels)]
    keys = list(keys)
    models = [_model_key(lap, label) for lap, label in zip(laps, labels)]
    if len(laps) > 1 and len(set(keys)) < len(keys) and None not in models \
            and len(set(models)) == len(models):  # one method, several models: by model
        keys = models
    used, out = set(), []
    for key in keys:
        c = METHOD_COLORS.get(key)
        if c is None or c in used:
            free = [x for x in OTHER_COLORS if x not in used]
            c = free[0] if free else OTHER_COLORS[len(out) % len(OTHER_COLORS)]
        used.add(c)
        out.append(c)
    return out


def _track_of(laps):
    for lap in laps:
        tr = getattr(lap, "track", None)
        if tr is not None:
            return tr
    return None


def _vehicle_of(laps, vehicle=None):
    if vehicle is not None:
        return vehicle
    for lap in laps:
        veh = getattr(lap, "vehicle", None)
        if veh is not None:
            return veh
    raise ValueError("no vehicle: pass vehicle= (the laps carry none)")


def _has(lap, name):
    arr = getattr(lap, name, None)
    return arr is not None and len(np.atleast_1d(arr)) == len(lap.s)


def _has_data(artist) -> bool:
    """Whether a legend handle draws anything (a line with a finite point, a scatter with a
    point, a filled area, a bar)."""
    if isinstance(artist, Line2D):
        x = np.asarray(artist.get_xdata(), float)
        y = np.asarray(artist.get_ydata(), float)
        return bool(np.any(np.isfinite(x) & np.isfinite(y)))
    if isinstance(artist, PathCollection):
        return len(artist.get_offsets()) > 0
    if isinstance(artist, Collection):
        return len(artist.get_paths()) > 0
    if isinstance(artist, BarContainer):
        return len(artist.patches) > 0
    return True


def _legend_entries(axes):
    """(handles, labels) of the labelled artists of ``axes`` that draw something, each label
    once."""
    handles, labels, seen = [], [], set()
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab in seen or not _has_data(h):
                continue
            seen.add(lab)
            handles.append(h)
            labels.append(lab)
    return handles, labels


def _legend(where, axes=None, **kw):
    """A legend on ``where`` (an axes or the figure) of the series of ``axes`` (default
    ``where``) that have data: none when there is no such series."""
    axes = [where] if axes is None else list(axes)
    handles, labels = _legend_entries(axes)
    if not handles:
        return None
    return where.legend(handles, labels, **kw)


def _corner_marks(ax, track, text=True, fontsize=8):
    """Shade each corner (entry to exit) and write its number at the top of the axes."""
    if track is None:
        return []
    corners = track.corners()
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    last, row = -np.inf, 0
    for number, s0, apex, s1, _ in corners:
        ax.axvspan(s0, s1, color="0.5", alpha=0.08, lw=0, zorder=0)
        if text:
            row = 1 - row if apex - last < 0.025 * track.length else 0
            last = apex
            ax.text(apex, 0.97 - 0.07 * row, f"T{number}", transform=trans, ha="center",
                    va="top", fontsize=fontsize, color="0.3", fontweight="bold")
    return corners


def _side_colorbar(fig, ax, mappable):
    """A colourbar in an inset just right of ``ax``: it follows the axes box after an equal
    aspect has shrunk it (a layout-managed colourbar would stay at the original box's edge)."""
    cax = ax.inset_axes([1.03, 0.08, 0.035, 0.84])
    return fig.colorbar(mappable, cax=cax)


def _titles(fig):
    out = [t for ax in fig.axes for t in (ax.title,) if t.get_text()]
    sup = getattr(fig, "_suptitle", None)
    if sup is not None and sup.get_text():
        out.append(sup)
    return out


def _fit_titles(fig, pad_px=4.0):
    """Wrap, and if need be shrink, every title (axes titles and the suptitle) that does not fit
    in the figure: a title is centred on its axes, so the room is twice the distance from that
    centre to the nearer figure edge. The text is broken after ': ' (a track's name) first,
    then between words."""
    for _ in range(4):
        fig.draw_without_rendering()
        fb = fig.bbox
        bad = []
        for t in _titles(fig):
            bb = t.get_window_extent()
            if bb.x0 < fb.x0 + pad_px - 0.5 or bb.x1 > fb.x1 - pad_px + 0.5 \
                    or bb.y1 > fb.y1 + 0.5:
                bad.append((t, bb))
        if not bad:
            return fig
        for t, bb in bad:
            centre = 0.5 * (bb.x0 + bb.x1)
            room = 2.0 * min(centre - fb.x0, fb.x1 - centre) - 2.0 * pad_px
            text = t.get_text()
            lines = text.split("\n")
            longest = max(len(x) for x in lines)
            if bb.width > 0 and room > 0 and len(lines) < 3:
                chars = max(12, int(longest * room / bb.width * 0.97))
                head, sep, tail = text.replace("\n", " ").partition(": ")
                if sep and len(head) + 1 <= chars and "\n" not in text:
                    parts = [head + ":"] + textwrap.wrap(tail, chars)
                else:
                    parts = textwrap.wrap(text.replace("\n", " "), chars)
                t.set_text("\n".join(parts))
            else:
                t.set_fontsize(t.get_fontsize() * max(0.6, room / max(bb.width, 1.0)))
    return fig


def _finish(fig):
    if fig.get_layout_engine() is None:
        fig.set_layout_engine("constrained")
    return _fit_titles(fig)


def _new(figsize):
    return Figure(figsize=figsize, dpi=DPI)


# ---------------------------------------------------------------------- profiles
def speed_profile(laps, labels=None, corners=True):
    """Speed [km/h] against distance [m] of one or more laps, with the corners (from the first
    lap that carries a track) shaded and numbered, as in the paper's Figs 4-6."""
    laps = _as_list(laps)
    labels = _labels(laps, labels)
    fig = _new((11, 4.8))
    ax = fig.add_subplot()
    for lap, label, c in zip(laps, labels, lap_colors(laps, labels)):
        ls = "--" if _kind(lap) == "measured" else "-"
        ax.plot(lap.s, np.asarray(lap.v) * KMH, color=c, ls=ls, lw=1.5, label=label)
    vmax = max(float(np.nanmax(np.asarray(lap.v))) for lap in laps) * KMH
    ax.set_ylim(0, vmax * 1.12)
    ax.set_xlim(0, max(float(lap.s[-1]) for lap in laps))
    if corners:
        _corner_marks(ax, _track_of(laps))
    ax.set_xlabel("Distance [m]")
    ax.set_ylabel("Speed [km/h]")
    tr = _track_of(laps)
    ax.set_title("Speed profile" + (f": {tr.name}" if tr is not None else ""))
    ax.grid(alpha=0.3)
    _legend(ax, loc="lower right", fontsize=9, framealpha=0.9)
    return _finish(fig)


def accel_traces(laps, labels=None, corners=True):
    """Longitudinal and lateral acceleration [g] against distance (paper Figs 8, 10)."""
    laps = _as_list(laps)
    labels = _labels(laps, labels)
    fig = _new((11, 6.4))
    axs = fig.subplots(2, 1, sharex=True)
    colors = lap_colors(laps, labels)
    for k, (name, title) in enumerate((("ax", "Longitudinal acceleration a$_x$ [g]"),
                                       ("ay", "Lateral acceleration a$_y$ [g]"))):
        ax = axs[k]
        for lap, label, c in zip(laps, labels, colors):
            if _has(lap, name):
                ls = "--" if _kind(lap) == "measured" else "-"
                ax.plot(lap.s, np.asarray(getattr(lap, name)) / G, color=c, ls=ls, lw=1.2,
                        label=label)
        ax.axhline(0.0, color="0.4", lw=0.6)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + (0.12 * (hi - lo) if k == 0 else 0.0))
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
        if corners:
            _corner_marks(ax, _track_of(laps), text=(k == 0))
    # one entry per lap drawn in either panel (a logged lap may have only one of ax, ay)
    _legend(axs[0], axs, loc="lower right", fontsize=9, framealpha=0.9,
            ncol=min(len(laps), 3))
    axs[1].set_xlabel("Distance [m]")
    axs[1].set_xlim(0, max(float(lap.s[-1]) for lap in laps))
    axs[0].set_title("Accelerations (positive a$_y$ = left turn)")
    return _finish(fig)


def aero_traces(laps, labels=None, vehicle=None, corners=True):
    """Aerodynamic drag and downforce [N] against distance (paper Figs 7, 9): constant SCx and
    SCz of ``vehicle`` (default: each lap's own) applied to each lap's speed, with the car's
    static weight m g as a reference line under the downforce."""
    laps = _as_list(laps)
    labels = _labels(laps, labels)
    fig = _new((11, 6.4))
    axs = fig.subplots(2, 1, sharex=True)
    weight = None
    for lap, label, c in zip(laps, labels, lap_colors(laps, labels)):
        veh = vehicle or getattr(lap, "vehicle", None) or _vehicle_of(laps)
        a = veh.aero
        v2 = np.asarray(lap.v) ** 2
        ls = "--" if _kind(lap) == "measured" else "-"
        axs[0].plot(lap.s, 0.5 * a.rho * a.cda * v2, color=c, ls=ls, lw=1.3, label=label)
        axs[1].plot(lap.s, 0.5 * a.rho * a.cla * v2, color=c, ls=ls, lw=1.3, label=label)
        weight = veh.mass * G
    axs[1].axhline(weight, color="k", lw=1.0, ls=":", label=f"static weight m g = {weight:.0f} N")
    axs[0].set_ylabel("Drag F$_D$ [N]")
    axs[1].set_ylabel("Downforce F$_L$ [N]")
    axs[0].set_title("Aerodynamic forces (constant SCx, SCz: eq. 6a, 6b)")
    for k, ax in enumerate(axs):
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
        if corners:
            _corner_marks(ax, _track_of(laps), text=(k == 0))
    _legend(axs[0], loc="lower right", fontsize=9, framealpha=0.9)
    _legend(axs[1], loc="lower right", fontsize=9, framealpha=0.9)
    axs[1].set_xlabel("Distance [m]")
    axs[1].set_xlim(0, max(float(lap.s[-1]) for lap in laps))
    return _finish(fig)


def time_delta(lap_a, lap_b, labels=None, corners=True):
    """Time difference t_b - t_a [s] against distance (negative: b is ahead). Lap b is
    interpolated on lap a's distances; when the two lengths differ (a measured lap on a
    different trajectory), b's distance is first scaled to a's length."""
    la, lb = _labels([lap_a, lap_b], labels)
    sa = np.asarray(lap_a.s, float)
    sb = np.asarray(lap_b.s, float)
    scaled = abs(sb[-1] - sa[-1]) > 1e-6 * max(sa[-1], 1.0)
    if scaled:
        sb = sb * (sa[-1] / sb[-1])
    delta = np.interp(sa, sb, np.asarray(lap_b.t, float)) - np.asarray(lap_a.t, float)
    fig = _new((11, 4.2))
    ax = fig.add_subplot()
    ax.plot(sa, delta, color="k", lw=1.4)
    if np.any(delta < 0):
        ax.fill_between(sa, delta, 0, where=delta <= 0, color="tab:green", alpha=0.25, lw=0,
                        label=f"{lb} ahead")
    if np.any(delta > 0):
        ax.fill_between(sa, delta, 0, where=delta > 0, color="tab:red", alpha=0.25, lw=0,
                        label=f"{lb} behind")
    ax.axhline(0.0, color="0.4", lw=0.6)
    if corners:
        _corner_marks(ax, _track_of([lap_a, lap_b]))
    pad = 0.15 * max(float(np.ptp(delta)), 0.05)
    ax.set_ylim(min(delta.min(), 0) - pad, max(delta.max(), 0) + 2 * pad)
    ax.set_xlim(0, sa[-1])
    ax.set_xlabel("Distance [m]" + (" (lap b scaled to lap a's length)" if scaled else ""))
    ax.set_ylabel("Time delta t$_b$ − t$_a$ [s]")
    ax.set_title(f"Time delta, b = {lb} vs a = {la}: {delta[-1]:+.3f} s over the lap")
    ax.grid(alpha=0.3)
    _legend(ax, loc="lower left", fontsize=9, framealpha=0.9)
    return _finish(fig)


# ---------------------------------------------------------------------- map
_MAP_CHANNELS = {
    "speed": (lambda lap: np.asarray(lap.v) * KMH, "Speed [km/h]", SPEED_CMAP),
    "ax": (lambda lap: np.asarray(lap.ax) / G, "Longitudinal acceleration [g]", "RdYlGn"),
    "ay": (lambda lap: np.asarray(lap.ay) / G, "Lateral acceleration [g]", "coolwarm"),
    "gear": (lambda lap: np.asarray(lap.gear, float), "Gear", "viridis"),
    "power": (lambda lap: np.asarray(lap.power) / 1e3, "Wheel power [kW]", "magma"),
}


def track_map(lap, color="speed", corners=True, label=None):
    """Bird's-eye map of ``lap``: its line (the racing line when the lap has a lateral offset,
    else the centre line) coloured by ``color`` ("speed", "ax", "ay", "gear" or "power") with a
    colourbar, the track edges (centre line +- w_left / w_right along the normal), the start
    and driving direction, and the corner numbers, at equal aspect. The title names the track
    and the lap (``label``, default ``lap_label``); a long one is wrapped to the figure."""
    if color not in _MAP_CHANNELS:
        raise ValueError(f"color = {color!r}: allowed: {', '.join(_MAP_CHANNELS)}")
    tr = getattr(lap, "track", None)
    if tr is None or getattr(lap, "x", None) is None:
        raise ValueError("track_map needs a simulated lap (with a track and x, y)")
    fn, clabel, cmap = _MAP_CHANNELS[color]
    values = fn(lap)
    wx = np.ptp(tr.x) + 2 * float(np.max(tr.w_left + tr.w_right))
    wy = np.ptp(tr.y) + 2 * float(np.max(tr.w_left + tr.w_right))
    height = 8.0
    width = float(np.clip(0.9 * height * wx / wy + 2.4, 6.5, 15.0))
    fig = _new((width, height))
    # metres per typographic point at the scale the map will be drawn (axes ~ figure less the
    # colourbar and labels), to place the corner numbers a few points off the track
    m_per_pt = max(wx / ((width - 2.4) * 72.0), wy / ((height - 1.0) * 72.0))
    ax = fig.add_subplot()
    nx, ny = -np.sin(tr.heading), np.cos(tr.heading)
    for w, sign in ((tr.w_left, 1.0), (tr.w_right, -1.0)):
        ax.plot(tr.x + sign * w * nx, tr.y + sign * w * ny, color="0.15", lw=0.8)
    n = np.asarray(lap.n, float)
    free = bool(np.any(np.abs(n) > 1e-6))
    if free:
        ax.plot(tr.x, tr.y, color="0.55", lw=0.6, ls="--", label="centre line")
    pts = np.column_stack([lap.x, lap.y]).reshape(-1, 1, 2)
    segs = np.concatenate([pts[:-1], pts[1:]], axis=1)
    vals = 0.5 * (values[:-1] + values[1:])
    lc = LineCollection(segs, cmap=cmap, norm=Normalize(np.nanmin(values), np.nanmax(values)),
                        linewidths=3.0, capstyle="round", zorder=3)
    lc.set_array(vals)
    ax.add_collection(lc)
    cb = _side_colorbar(fig, ax, lc)
    cb.set_label(clabel)
    # start / finish and the driving direction
    ax.plot([tr.x[0] + tr.w_left[0] * nx[0], tr.x[0] - tr.w_right[0] * nx[0]],
            [tr.y[0] + tr.w_left[0] * ny[0], tr.y[0] - tr.w_right[0] * ny[0]], color="k", lw=3,
            zorder=4)
    span = max(np.ptp(tr.x), np.ptp(tr.y))
    k = min(len(tr.s) - 1, max(1, int(0.03 * span / max(tr.ds, 1e-9))))
    ax.annotate("", xy=(tr.x[k], tr.y[k]), xytext=(tr.x[0], tr.y[0]), zorder=5,
                arrowprops=dict(arrowstyle="-|>", color="k", lw=1.5, mutation_scale=18))
    ax.text(tr.x[0] + (tr.w_left[0] + 0.03 * span) * nx[0],
            tr.y[0] + (tr.w_left[0] + 0.03 * span) * ny[0], "start", fontsize=9,
            ha="center", va="center")
    if corners:
        _map_corner_numbers(ax, tr, m_per_pt)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.margins(0.06)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    line = "racing line" if free else "centre line"
    if label is None:
        name = lap_label(lap)
    else:  # an explicit label, with the lap time when it does not give it
        name = str(label)
        t = getattr(lap, "time", None)
        if t is not None and np.isfinite(t) and format_time(t) not in name:
            name += f" {format_time(t)}"
    ax.set_title(f"{tr.name}: {name}, {line}, coloured by {color}")
    ax.grid(alpha=0.2)
    if free:
        _legend(ax, loc="best", fontsize=9)
    return _finish(fig)


def _map_corner_numbers(ax, tr, m_per_pt):
    """Number each corner beside its apex: outside the corner, unless that lands on another
    part of the track (a hairpin next to a straight) or on another number, then further out or
    inside, else at the clearest of those spots."""
    wmax = float(np.max(tr.w_left + tr.w_right))
    nx, ny = -np.sin(tr.heading), np.cos(tr.heading)
    placed = []
    for number, s0, apex, s1, direction in tr.corners():
        i = int(np.argmin(np.abs(tr.s - apex)))
        outside = -1.0 if direction == "left" else 1.0  # right of a left turn, left of a right
        best, best_score = None, -np.inf
        for sign in (outside, -outside):
            for extra in (14.0, 24.0, 36.0):  # points from the edge to the label's centre
                off = (tr.w_left[i] if sign > 0 else tr.w_right[i]) + extra * m_per_pt
                px, py = tr.x[i] + sign * off * nx[i], tr.y[i] + sign * off * ny[i]
                dist = np.hypot(tr.x - px, tr.y - py)
                track_clear = float(np.min(dist)) - wmax / 2
                # the label must sit by its own corner, not by another stretch of track
                near = float(tr.s[int(np.argmin(dist))])
                if tr.closed:
                    gap = min(abs(near - apex), tr.length - abs(near - apex))
                else:
                    gap = abs(near - apex)
                if gap > 0.5 * (s1 - s0) + 60.0:
                    track_clear = min(track_clear, 5.0 * m_per_pt)
                label_clear = min((np.hypot(px - qx, py - qy) for qx, qy in placed),
                                  default=np.inf)
                score = min(track_clear / (10.0 * m_per_pt), label_clear / (18.0 * m_per_pt))
                if score > best_score:
                    best, best_score = (px, py), score
                if score >= 1.0:
                    break
            if best_score >= 1.0:
                break
        placed.append(best)
        ax.text(best[0], best[1], str(number), fontsize=9, fontweight="bold", ha="center",
                va="center", color="0.15", zorder=6,
                bbox=dict(boxstyle="circle,pad=0.2", fc="white", ec="0.5", lw=0.6))


# ---------------------------------------------------------------------- g-g
def gg_envelope(vehicle, v, n: int = 181):
    """(ay, ax_drive, ax_brake) [m/s^2] of the g-g envelope at speed v [m/s] on a flat road
    (paper Fig. 3, eq. 12-13): for ay in [-ay_max, ay_max], drive ax = (min(drive force,
    tyre force left) - resistance) / (m + m_f), brake ax = -(tyre force left + resistance) /
    (m + m_f). The tyre force left is the point mass's ellipse, or a two-track car's envelope
    (its drive and brake grip apart)."""
    v = float(v)
    aymax = float(vehicle.ay_max(v))
    ay = aymax * np.sin(np.linspace(-0.5 * np.pi, 0.5 * np.pi, n))
    fxd, fxb = vehicle.grip_limits(np.full_like(ay, v), vehicle.mass * ay)
    res = float(vehicle.resistance(v))
    m = vehicle.mass_long
    drive = (np.minimum(float(np.asarray(vehicle.drive_force(np.asarray(v)))), fxd) - res) / m
    brake = -(fxb + res) / m
    return ay, drive, brake


def gg_speeds(laps, n: int = 4):
    """``n`` round speeds [m/s] (multiples of 10 km/h, or 5 km/h on a slow lap) spanning the
    speed range of ``laps`` (one or several; from the slowest, at least 10 km/h, to the
    fastest), for the envelopes of a g-g diagram."""
    vs = np.concatenate([np.asarray(lap.v, float).ravel() for lap in _as_list(laps)])
    vs = vs[np.isfinite(vs)]
    if not len(vs):
        raise ValueError("no finite speeds")
    lo, hi = max(float(vs.min()) * KMH, 10.0), max(float(vs.max()) * KMH, 10.0)
    step = 10.0 if hi - lo >= 60.0 else 5.0
    lo_r = min(np.ceil(lo / step) * step, hi)
    hi_r = max(np.floor(hi / step) * step, lo_r)
    kmh = np.unique(np.round(np.linspace(lo_r, hi_r, max(int(n), 1)) / step) * step)
    return [float(k / KMH) for k in kmh]


def _speed_text(u):
    return f"{u * KMH:.0f} km/h ({u:.3g} m/s)"


def _gg_axes(fig, ax, vehicle, speeds, lap, near, norm, label, colorbar=True):
    """Draw one g-g diagram (envelopes of ``vehicle`` at ``speeds``, the points of ``lap``)
    into ``ax``; returns the scatter of all points (or None). ``label`` False: the points get
    no legend entry."""
    cmap = colormaps[SPEED_CMAP]
    single = len(speeds) == 1
    sc = None
    if lap is not None and _has(lap, "ax") and _has(lap, "ay"):
        lax, lay = np.asarray(lap.ax) / G, np.asarray(lap.ay) / G
        name = lap_label(lap) if label is None else str(label)
        if near is None:
            sc = ax.scatter(lay, lax, c=np.asarray(lap.v) * KMH, cmap=cmap, norm=norm, s=7,
                            alpha=0.8, lw=0, zorder=2,
                            label="_points" if label is False else f"{name}, all points")
            if colorbar:
                _side_colorbar(fig, ax, sc).set_label("Speed [km/h]")
        else:
            for u in speeds:
                sel = np.abs(np.asarray(lap.v) - u) <= near
                if not np.any(sel):  # no point of the lap at this speed: no empty series
                    continue
                ax.scatter(lay[sel], lax[sel], s=14, lw=0, alpha=0.9, zorder=2,
                           color="tab:blue" if single else cmap(norm(u * KMH)),
                           label="_points" if label is False
                           else f"{name}, points at {u:g} ± {near:g} m/s")
    # several envelopes in the points' speed colours, each outlined so it shows over them
    stroke = [patheffects.Stroke(linewidth=2.8, foreground="k"), patheffects.Normal()]
    for u in speeds:
        ay, drive, brake = gg_envelope(vehicle, u)
        c = "k" if single else cmap(norm(u * KMH))
        ax.plot(np.concatenate([ay, ay[::-1], ay[:1]]) / G,
                np.concatenate([drive, brake[::-1], drive[:1]]) / G, color=c,
                lw=2 if single else 1.6, zorder=3 if single else 1.5,
                path_effects=None if single else stroke,
                label=f"envelope at {_speed_text(u)}")
    ax.axhline(0, color="0.4", lw=0.6)
    ax.axvline(0, color="0.4", lw=0.6)
    ax.set_xlabel("Lateral acceleration a$_y$ [g]")
    ax.grid(alpha=0.3)
    return sc


def _gg_norm(speeds, laps):
    vs = [np.asarray(speeds, float)]
    vs += [np.asarray(lap.v, float) for lap in laps if lap is not None]
    allv = np.concatenate(vs)
    allv = allv[np.isfinite(allv)]
    lo, hi = float(allv.min()) * KMH, float(allv.max()) * KMH
    return Normalize(lo, hi if hi > lo else lo + 1.0)


def _at_text(speeds):
    if len(speeds) == 1:
        return f"{speeds[0]:g} m/s ({speeds[0] * KMH:.0f} km/h)"
    return ", ".join(f"{u * KMH:.0f}" for u in speeds) + " km/h"


def gg_diagram(vehicle, v=40.0, lap=None, near=None, label=None):
    """The g-g diagram of ``vehicle`` at speed ``v`` [m/s] (a number or several, e.g.
    ``gg_speeds(lap)``), as in paper Fig. 3, with the (ay, ax) points of ``lap`` over it: all
    of them coloured by speed (several envelopes are drawn in the same speed colours), or, with
    ``near`` [m/s], only those within +-near of a v (in the envelope's colour; a speed the
    lap never drives at gets no points and no legend entry). ``label``: the lap's, default
    ``lap_label``."""
    speeds = [float(x) for x in np.atleast_1d(v)]
    fig = _new((7.8, 7))
    ax = fig.add_subplot()
    norm = _gg_norm(speeds, [lap])
    _gg_axes(fig, ax, vehicle, speeds, lap, near, norm, label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_ylabel("Longitudinal acceleration a$_x$ [g]  (negative: braking)")
    name = getattr(vehicle, "name", "car")
    ax.set_title(f"g-g diagram of the {name} at {_at_text(speeds)}")
    fig.set_layout_engine("constrained")
    _legend(fig, [ax], loc="outside lower center", fontsize=8,
            ncol=2 if len(speeds) < 3 else 3, frameon=False)
    return _finish(fig)


def gg_compare(laps, labels=None, v=None, near=None):
    """g-g diagrams of several laps side by side, each with the envelopes of its own car
    (``lap.vehicle``) at the speeds ``v`` [m/s] (default ``gg_speeds`` of all the laps) and its
    points coloured by speed, on shared axes and one speed scale: e.g. a point-mass and a
    two-track lap of the same car."""
    laps = _as_list(laps)
    labels = _labels(laps, labels)
    speeds = gg_speeds(laps) if v is None else [float(x) for x in np.atleast_1d(v)]
    n = len(laps)
    fig = _new((min(6.0 * n + 1.4, 20.0), 6.2))
    axs = np.atleast_1d(fig.subplots(1, n, sharex=True, sharey=True))
    norm = _gg_norm(speeds, laps)
    sc = None
    names = []
    for ax, lap, label, c in zip(axs, laps, labels, lap_colors(laps, labels)):
        veh = _vehicle_of([lap])
        names.append(getattr(veh, "name", "car"))
        sc = _gg_axes(fig, ax, veh, speeds, lap, near, norm, False, colorbar=False) or sc
        ax.set_aspect("equal", adjustable="box")
        t = getattr(lap, "time", None)
        ax.set_title(label + (f", {format_time(t)}" if t is not None and np.isfinite(t)
                              and format_time(t) not in label else ""),
                     color=c, fontweight="bold")
    axs[0].set_ylabel("Longitudinal acceleration a$_x$ [g]  (negative: braking)")
    fig.set_layout_engine("constrained")
    if sc is not None:
        fig.colorbar(sc, ax=list(axs), shrink=0.85, pad=0.02).set_label(
            "Speed of the lap's points [km/h]")
    cars = list(dict.fromkeys(names))
    fig.suptitle(f"g-g diagrams of the {' and the '.join(cars)} at {_at_text(speeds)}, "
                 f"each lap in its own car's envelopes")
    _legend(fig, axs, loc="outside lower center", fontsize=8, ncol=min(len(speeds), 4),
            frameon=False)
    return _finish(fig)


def ggv_grid(vehicle, speeds=None, n: int = 73):
    """(X, Y, Z) of the g-g-v surface: row k is the closed outline of the g-g envelope
    (``gg_envelope``) at ``speeds[k]`` [m/s] (default: 24 from 5 m/s to 98 % of the top
    speed), X = ay [g], Y = ax [g] (drive side from -ay_max to +ay_max, then the brake side
    back, then the first point again: a two-track car's envelope is not closed at +-ay_max by
    itself), Z = speed [km/h]."""
    if speeds is None:
        speeds = np.linspace(5.0, 0.98 * vehicle.top_speed, 24)
    speeds = np.asarray(speeds, float)
    X, Y, Z = [], [], []
    for u in speeds:
        ay, drive, brake = gg_envelope(vehicle, u, n)
        X.append(np.concatenate([ay, ay[::-1], ay[:1]]) / G)
        Y.append(np.concatenate([drive, brake[::-1], drive[:1]]) / G)
        Z.append(np.full(2 * n + 1, u * KMH))
    return np.array(X), np.array(Y), np.array(Z)


def ggv_surface(vehicle, speeds=None, lap=None, n: int = 73, label=None):
    """The g-g-v performance envelope as a 3-D surface: the g-g envelope at each speed of
    ``speeds`` [m/s] (``ggv_grid``), stacked along a speed axis [km/h]; optionally the lap's
    (ay, ax, v) points inside it (legend at the bottom, clear of the title)."""
    X, Y, Z = ggv_grid(vehicle, speeds, n)
    fig = _new((9, 7.5))
    ax = fig.add_axes([0.0, 0.04, 0.8, 0.9], projection="3d")
    surf = ax.plot_surface(X, Y, Z, cmap=SPEED_CMAP, linewidth=0, antialiased=True, alpha=0.55,
                           rstride=1, cstride=2)
    if lap is not None and _has(lap, "ax") and _has(lap, "ay"):
        ax.scatter(np.asarray(lap.ay) / G, np.asarray(lap.ax) / G, np.asarray(lap.v) * KMH,
                   s=3, color="k", depthshade=False,
                   label=lap_label(lap) if label is None else str(label))
    cax = fig.add_axes([0.88, 0.2, 0.025, 0.6])
    fig.colorbar(surf, cax=cax).set_label("Speed [km/h]")
    ax.set_xlabel("a$_y$ [g]")
    ax.set_ylabel("a$_x$ [g]")
    ax.set_zlabel("Speed [km/h]")
    ax.view_init(elev=22, azim=-60)
    ax.set_box_aspect(None, zoom=1.05)
    fig.suptitle(f"g-g-v envelope of the {getattr(vehicle, 'name', 'car')}", y=0.95,
                 va="top")
    _legend(fig, [ax], loc="lower left", bbox_to_anchor=(0.02, 0.02), fontsize=8,
            markerscale=2.5)
    return _fit_titles(fig)


# ---------------------------------------------------------------------- energy
TERM_NAMES = ("inertia", "aero", "rolling", "grade")


def _kwh_text(v):
    return f"{v:.2f}" if abs(v) >= 0.095 else f"{v:.3f}"


def energy_split(energies, labels=None, colors=None):
    """Bar chart of the wheel energy per lap [kWh], split into inertia, aero, rolling and grade
    work: traction (segments with F > 0, the paper's split, with its percentages) and net (all
    segments; on a closed lap the inertia term is ~0). Each bar has its value over it (under
    it when negative); a term ~0 (under 0.5 % of the largest) is marked '≈0' just above the
    zero line, whatever its sign, so the mark stays inside the axes, clear of the term names.
    ``colors``: one per energy, default each label's method colour (``method_color``)."""
    energies = _as_list(energies)
    if labels is None:
        labels = [f"lap {k + 1}" for k in range(len(energies))]
    labels = [str(x) for x in labels]
    if len(labels) != len(energies):
        raise ValueError(f"{len(labels)} labels for {len(energies)} energies")
    if colors is None:
        colors = lap_colors([None] * len(energies), labels)
    colors = list(colors)
    if len(colors) != len(energies):
        raise ValueError(f"{len(colors)} colors for {len(energies)} energies")
    fig = _new((12, 5.2))
    axs = fig.subplots(1, 2, sharey=True)
    names = tuple(TERM_NAMES) + tuple(t for t in ("tyre", "brakes")
                                      if any(t in e.traction_split for e in energies))
    x = np.arange(len(names))
    width = 0.8 / len(energies)
    values = {which: [np.array([(e.traction_split if which == "traction" else e.net_split)
                                .get(t, 0.0) for t in names]) / 3.6e6 for e in energies]
              for which in ("traction", "net")}
    biggest = max(float(np.max(np.abs(v))) for vals in values.values() for v in vals)
    tiny = max(5e-3 * biggest, 1e-9)
    lowest = min(0.0, min(float(np.min(v)) for vals in values.values() for v in vals))
    for k, (e, label, c) in enumerate(zip(energies, labels, colors)):
        for ax, which in ((axs[0], "traction"), (axs[1], "net")):
            vals = values[which][k]
            total = vals.sum()
            store = {"fuel": "fuel", "battery": "battery"}.get(e.store_kind, "store")
            lab = (f"{label}: {total:.2f} kWh" + (f" ({store} {e.store_kwh:.1f} kWh)"
                                                  if which == "traction" else ""))
            xs = x + (k - (len(energies) - 1) / 2) * width
            ax.bar(xs, vals, width * 0.95, color=c, label=lab)
            for xc, v in zip(xs, vals):
                if abs(v) < tiny:
                    text, y, up = "≈0", 0.0, True
                elif which == "traction" and total:
                    text, y, up = f"{_kwh_text(v)}\n{100 * v / total:.1f}%", v, v >= 0
                else:
                    text, y, up = _kwh_text(v), v, v >= 0
                ax.annotate(text, (xc, y), xytext=(0, 2 if up else -2),
                            textcoords="offset points", ha="center",
                            va="bottom" if up else "top", fontsize=8, annotation_clip=False)
    for ax, title in ((axs[0], "Traction energy at the wheels (F > 0)"),
                      (axs[1], "Net energy at the wheels (all segments)")):
        ax.set_xticks(x, [t.capitalize() for t in names])
        ax.axhline(0, color="0.4", lw=0.6)
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
        _legend(ax, loc="upper right", fontsize=8, framealpha=0.9)
    axs[0].set_ylabel("Energy per lap [kWh]")
    # room above the tallest bar for its label and the legend; below 0 for a '≈0' mark's
    # baseline and the labels under negative bars
    top = max(biggest, tiny)
    lo = lowest - (0.16 * top if lowest < -tiny else 0.02 * top)
    axs[0].set_ylim(lo, max(float(np.max([np.max(v) for vals in values.values()
                                          for v in vals])), 0.0) + 0.3 * top)
    return _finish(fig)


# ---------------------------------------------------------------------- validation
def _times(lap):
    """Elapsed time [s] at each of ``lap.s``: its own ``t`` when it has one, else integrated
    at constant acceleration per interval (as olap's laps are)."""
    t = getattr(lap, "t", None)
    if t is not None and len(np.atleast_1d(t)) == len(lap.s) \
            and np.all(np.isfinite(np.asarray(t, float))):
        return np.asarray(t, float) - float(np.asarray(t, float)[0])
    s = np.asarray(lap.s, float)
    v = np.asarray(lap.v, float)
    vm = np.maximum(v[:-1] + v[1:], 1e-9)
    return np.concatenate([[0.0], np.cumsum(2.0 * np.diff(s) / vm)])


def validation_figure(sim_lap, measured, labels=None, corners=True):
    """A simulated lap (or several) against a measured one: speed [km/h] of each over distance
    (top; the measured lap dashed in its colour), and the time slip t_sim - t_measured [s] at
    each distance (bottom; negative: the simulation is ahead), with the lap-time difference
    and the RMS speed difference in the legend. The measured distance is scaled to the (first)
    simulated lap's length when they differ (a different trajectory), as ``olap.measured.
    compare`` does. ``labels``: one per simulated lap, then the measured lap's (default
    ``lap_label``). Raises ValueError for a measured lap with no trace (``from_figures``)."""
    sims = _as_list(sim_lap)
    if not sims:
        raise ValueError("no simulated lap")
    if getattr(measured, "s", None) is None or getattr(measured, "v", None) is None:
        raise ValueError("the measured lap has no trace (distance and speed samples) to plot")
    labels = _labels(sims + [measured], labels)
    colors = lap_colors(sims + [measured], labels)
    length = float(np.asarray(sims[0].s, float)[-1])
    ms = np.asarray(measured.s, float) - float(measured.s[0])
    scaled = abs(ms[-1] - length) > 1e-6 * max(length, 1.0)
    ms_scaled = ms * (length / ms[-1]) if scaled else ms
    mv = np.asarray(measured.v, float)
    mt = _times(measured)
    fig = _new((11, 7.2))
    axs = fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1.3])
    vmax = float(np.nanmax(mv))
    for lap, label, c in zip(sims, labels, colors):
        sa = np.asarray(lap.s, float)
        va = np.asarray(lap.v, float)
        vmax = max(vmax, float(np.nanmax(va)))
        s_on = sa * (ms_scaled[-1] / sa[-1]) if abs(sa[-1] - length) > 1e-6 * length else sa
        diff = (va - np.interp(s_on, ms_scaled, mv)) * KMH
        w = np.gradient(sa)
        rms = float(np.sqrt(np.sum(w * diff * diff) / np.sum(w)))
        axs[0].plot(sa, va * KMH, color=c, lw=1.5, label=f"{label} (RMS Δv {rms:.1f} km/h)")
        slip = _times(lap) - np.interp(s_on, ms_scaled, mt)
        axs[1].plot(sa, slip, color=c, lw=1.5, label=f"{label}: {slip[-1]:+.3f} s at the end")
    mlabel = labels[-1]
    mc = colors[-1]
    axs[0].plot(ms_scaled, mv * KMH, color=mc, ls="--", lw=1.4, label=mlabel)
    axs[0].set_ylim(0, vmax * KMH * 1.12)
    axs[0].set_ylabel("Speed [km/h]")
    axs[1].axhline(0.0, color="0.4", lw=0.6)
    lo, hi = axs[1].get_ylim()
    pad = 0.1 * max(hi - lo, 0.05)
    axs[1].set_ylim(min(lo, 0.0) - pad, max(hi, 0.0) + pad)
    axs[1].set_ylabel("Time slip t$_{sim}$ − t$_{meas}$ [s]\n(negative: simulation ahead)")
    axs[1].set_xlabel("Distance [m]" + (f" (measured lap scaled from {ms[-1]:.0f} m to "
                                        f"{length:.0f} m)" if scaled else ""))
    axs[1].set_xlim(0, max(length, float(ms_scaled[-1])))
    for k, ax in enumerate(axs):
        ax.grid(alpha=0.3)
        if corners:
            _corner_marks(ax, _track_of(sims), text=(k == 0))
    _legend(axs[0], loc="lower right", fontsize=9, framealpha=0.9)
    _legend(axs[1], loc="best", fontsize=9, framealpha=0.9)
    tr = _track_of(sims)
    where = f" at {tr.name}" if tr is not None else ""
    mtime = format_time(float(mt[-1]))
    axs[0].set_title(f"Simulated vs measured{where}: {mlabel}"
                     + ("" if mtime in mlabel else f", {mtime}"))
    return _finish(fig)


def _finite(laps, labels):
    keep = [k for k, lap in enumerate(laps) if np.all(np.isfinite(np.asarray(lap.v, float)))]
    return [laps[k] for k in keep], [labels[k] for k in keep]


def write_validation_figures(sim_laps, measured, out, labels=None) -> list:
    """Write the comparison of simulated laps with a measured one into the folder ``out``:
    validation.png (``validation_figure``: speeds overlaid and the time slip) and, when the
    measured lap has ax or ay, validation_accel.png (``accel_traces`` of the simulated laps and
    the measured one, its distance scaled to the simulated length). ``labels``: one per
    simulated lap, then the measured lap's. Simulated laps whose speeds are not finite (a
    failed solve) are left out. Each file is written atomically. Returns the paths written."""
    out = Path(out)
    sims = _as_list(sim_laps)
    labels = _labels(sims + [measured], labels)
    sims, sim_labels = _finite(sims, labels[:-1])
    if not sims:
        return []
    labels = sim_labels + [labels[-1]]
    out.mkdir(parents=True, exist_ok=True)
    written = [_save(validation_figure(sims, measured, labels), out / "validation.png")]
    if _has(measured, "ax") or _has(measured, "ay"):
        length = float(np.asarray(sims[0].s, float)[-1])
        meas = measured
        if hasattr(measured, "scaled") and getattr(measured, "has_trace", True):
            meas = measured.scaled(length)
        written.append(_save(accel_traces(sims + [meas], labels), out / "validation_accel.png"))
    return written


def fit_figure(result):
    """A fit (``olap.fit``'s ``FitResult``): with a measured trace, the speed of the measured,
    starting and fitted laps over distance (top) and the speed residual sim - measured of the
    start and the fit [km/h] (bottom), with the fitted values in the title; with summary
    figures only, the error of each figure before and after the fit [%]."""
    fig = _new((11, 7.2))
    names = ", ".join(f"{n} {result.initial[n]:.4g}→{result.values[n]:.4g}"
                      for n in result.parameters)
    if result.trace_s is not None and "speed" in result.residuals:
        axs = fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1.3])
        s = np.asarray(result.trace_s, float)
        order = np.argsort(s)
        meas_v = np.asarray(result.measured.v, float)
        c_fit, c0 = METHOD_COLORS.get("ocp", "C1"), "0.55"
        axs[0].plot(s[order], meas_v[order] * KMH, color="k", ls="--", lw=1.2,
                    label=f"measured ({getattr(result.measured, 'name', 'measured')})")
        axs[0].plot(result.initial_lap.s, np.asarray(result.initial_lap.v) * KMH, color=c0,
                    lw=1.2, label=f"start ({format_time(result.initial_lap.time)})")
        axs[0].plot(result.lap.s, np.asarray(result.lap.v) * KMH, color=c_fit, lw=1.5,
                    label=f"fitted ({format_time(result.lap.time)})")
        axs[0].set_ylabel("Speed [km/h]")
        for key, color, label in (("initial", c0, "start"), ("fitted", c_fit, "fitted")):
            r = (result.initial_residuals if key == "initial" else result.residuals)["speed"]
            rms = float(np.sqrt(np.mean(r * r))) * KMH
            axs[1].plot(s[order], r[order] * KMH, color=color, lw=0.9,
                        label=f"{label}: RMS {rms:.2f} km/h")
        axs[1].axhline(0.0, color="0.3", lw=0.6)
        axs[1].set_ylabel("Speed residual\nsim − measured [km/h]")
        axs[1].set_xlabel("Distance [m]")
        axs[1].set_xlim(0, float(result.lap.s[-1]))
        for k, ax in enumerate(axs):
            ax.grid(alpha=0.3)
            _corner_marks(ax, result.lap.track, text=(k == 0))
        _legend(axs[0], loc="lower right", fontsize=9, framealpha=0.9)
        _legend(axs[1], loc="best", fontsize=9, framealpha=0.9)
        axs[0].set_title(_fit_result_title(result, "Fit", names))
    else:
        ax = fig.subplots()
        kinds = list(result.figures)
        y = np.arange(len(kinds))
        err0 = [(a / m - 1) * 100 for m, a, _ in result.figures.values()]
        err1 = [(b / m - 1) * 100 for m, _, b in result.figures.values()]
        ax.barh(y + 0.2, err0, height=0.38, color="0.6", label="start")
        ax.barh(y - 0.2, err1, height=0.38, color=METHOD_COLORS.get("ocp", "C1"),
                label="fitted")
        ax.set_yticks(y, kinds)
        ax.axvline(0.0, color="0.3", lw=0.6)
        ax.set_xlabel("Error against the measured figure [%]")
        ax.grid(alpha=0.3, axis="x")
        _legend(ax, loc="best", fontsize=9)
        ax.set_title(_fit_result_title(result, "Fit to figures", names))
    return _finish(fig)


def _fit_result_title(result, head, names):
    """'Fit (OCP, free line, converged): ...', or with a misfit its goodness of fit, so that the
    figure of a wrong car says so."""
    what = getattr(result, "line_name", result.method.upper())
    title = f"{head} ({what}, {result.status}): {names}"
    g = getattr(result, "goodness", {}) or {}
    if g.get("misfit"):
        ratio = ", ".join(f"{k} RMS {x:.1f}× sigma" for k, x in g.get("noise_ratio", {}).items())
        title += f"\nMISFIT: residuals far above the stated noise ({ratio or 'figures off'}): " \
                 "not a car to use"
    return title


def write_fit_figure(result, path) -> Path:
    """``fit_figure`` written atomically to ``path``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return _save(fit_figure(result), Path(path))


def stint_figure(result):
    """Per-lap energy (the plan's budget and use, the baselines' use) with the plan's marginal
    value, and the lap times of the plan and the baselines; capped laps shaded. A matplotlib
    Figure."""
    from .lap.energy import KWH as kwh
    from .stint import strategy_label

    fig = _new((10, 7.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    n = np.array([x.number for x in result.laps])
    styles = {"plan": ("tab:blue", "o", 1.6), "equal": ("tab:orange", "^", 0.9),
              "flat_out": ("tab:red", "v", 0.9)}
    strategies = [("plan", result.plan), *result.baselines.items()]
    for ax in (ax1, ax2):
        for x in result.laps:
            if x.kind != "free":
                ax.axvspan(x.number - 0.5, x.number + 0.5, color="0.85", lw=0, zorder=0)
    for name, st in strategies:
        if not st.laps:
            continue
        c, m, lw = styles.get(name, ("k", ".", 0.8))
        laps_n = [x.number for x in st.laps]
        ax1.plot(laps_n, [x.energy / kwh for x in st.laps], m + "-", color=c, ms=4, lw=lw,
                 label=f"{strategy_label(name)}: used")
        total = f"{st.total_time:.2f} s" if st.success else st.status
        ax2.plot(laps_n, [x.time for x in st.laps], m + "-", color=c, ms=4, lw=lw,
                 label=f"{strategy_label(name)} ({total})")
    budget = [np.nan if x.budget is None else x.budget / kwh for x in result.laps]
    ax1.plot(n, budget, "_", color="k", ms=12, mew=1.5, label="plan: budget")
    ax1.set_ylabel(f"{result.store} energy per lap [kWh]")
    ax1.set_ylim(bottom=0)
    if result.binding:
        axm = ax1.twinx()
        g = [np.nan if x.marginal is None else (x.marginal + x.credit) * kwh
             for x in result.laps]
        axm.plot(n, g, "s:", color="tab:green", ms=3, lw=0.8,
                 label="plan: marginal value" + (" + mass credit" if result.fuel_burn else ""))
        axm.axhline(result.nu * kwh, color="tab:green", lw=0.6, alpha=0.6)
        axm.set_ylabel("marginal value [s/kWh]", color="tab:green")
        top = np.nanmax(g) if np.any(np.isfinite(g)) else 1.0
        axm.set_ylim(0, 2.0 * max(top, result.nu * kwh, 1e-9))
        axm.legend(loc="lower right", fontsize=8)
    ax1.legend(loc="lower left", fontsize=8)
    shaded = " (grey: capped laps)" if any(x.kind != "free" for x in result.laps) else ""
    ax1.set_title(f"Stint plan: {len(n)} laps on {result.spec.allowance / kwh:.2f} kWh "
                  f"({result.vehicle_name}, {result.track_name}){shaded}")
    ax1.grid(True, alpha=0.3)
    ax2.set_xlabel("lap")
    ax2.set_ylabel("lap time [s]")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    ax2.set_xticks(n if len(n) <= 25 else n[::max(1, len(n) // 20)])
    return _finish(fig)


# ---------------------------------------------------------------------- all at once
def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=DPI)
    return path


def _same(a, b) -> bool:
    if a is b:
        return True
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - a vehicle whose == is not a plain bool
        return False


def write_figures(laps, problem, out, gg_speed=None, labels=None) -> list:
    """Write the standard figures of ``laps`` (simulated for ``problem``) into the folder
    ``out``: speed.png, accel.png, map.png (the last lap, i.e. the OCP when there are two),
    gg.png, energy.png (each lap's own car: ``lap.vehicle``, else ``problem.vehicle``), and
    with two or more laps delta.png (second minus first).

    gg.png: the envelopes at ``gg_speed`` [m/s] (a number or several; default ``gg_speeds``:
    four spanning the lap's speed range) under the last lap's points coloured by speed; when
    the laps are of different cars (``--compare-models``: a point mass and a two-track), one
    panel per car (``gg_compare``) with its own envelopes. ``labels``: one per lap (e.g.
    ``("point mass", "two-track")``), default ``lap_label``; a label naming a method sets the
    lap's colour (``METHOD_COLORS``). Laps whose speeds are not finite (a failed solve) are
    left out. Each file is written atomically. Returns the paths written."""
    from .lap.energy import energy

    out = Path(out)
    laps = _as_list(laps)
    laps, labels = _finite(laps, _labels(laps, labels))
    if not laps:
        return []
    out.mkdir(parents=True, exist_ok=True)

    def car(lap):
        return getattr(lap, "vehicle", None) or problem.vehicle

    sims = [(lap, lab) for lap, lab in zip(laps, labels)
            if getattr(lap, "track", None) is not None]
    written = [_save(speed_profile(laps, labels), out / "speed.png"),
               _save(accel_traces(laps, labels), out / "accel.png")]
    if sims:
        written.append(_save(track_map(sims[-1][0], label=sims[-1][1]), out / "map.png"))
    # one g-g panel per car: the last lap of each
    cars = []
    for lap, lab in sims:
        for k, (veh, _, _) in enumerate(cars):
            if _same(veh, car(lap)):
                cars[k] = (veh, lap, lab)
                break
        else:
            cars.append((car(lap), lap, lab))
    if len(cars) > 1:
        gg_laps = [lap for _, lap, _ in cars]
        v = gg_speeds(gg_laps) if gg_speed is None else gg_speed
        fig = gg_compare(gg_laps, [lab for _, _, lab in cars], v=v)
    else:
        veh, main, lab = cars[0] if cars else (problem.vehicle, None, None)
        v = (gg_speeds(main if main is not None else laps) if gg_speed is None else gg_speed)
        fig = gg_diagram(veh, v, lap=main, label=lab)
    written.append(_save(fig, out / "gg.png"))
    if sims:
        es = [energy(lap, car(lap)) for lap, _ in sims]
        labs = [lab for _, lab in sims]
        written.append(_save(energy_split(es, labs, lap_colors([lap for lap, _ in sims], labs)),
                             out / "energy.png"))
    if len(laps) >= 2:
        if all(np.all(np.isfinite(np.asarray(lap.t, float))) for lap in laps[:2]):
            written.append(_save(time_delta(laps[0], laps[1], labels[:2]), out / "delta.png"))
    return written


__all__ = ["speed_profile", "track_map", "gg_diagram", "gg_compare", "gg_envelope", "gg_speeds",
           "ggv_grid", "ggv_surface", "accel_traces", "aero_traces", "energy_split",
           "time_delta", "validation_figure", "write_figures", "write_validation_figures",
           "lap_label", "lap_colors", "method_key", "method_color", "METHOD_COLORS"]
