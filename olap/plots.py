"""Figures of laps, vehicles and energy (matplotlib), in the style of the seed paper's figures.

Every function builds and returns a :class:`matplotlib.figure.Figure` of its own, never touching
pyplot's global state, so it is safe on a headless machine (Agg), in threads and in notebooks
(the figure displays as the cell's value, after ``%matplotlib inline``). Nothing here calls
``show()``. ``write_figures`` saves the standard set as PNGs, each atomically.

Laps are :class:`olap.Lap` results or :class:`olap.measured.MeasuredLap` logged data; anything
with ``s`` [m] and ``v`` [m/s] arrays (and ``ax``/``ay``/``t`` where a figure needs them) works.
Plots use km/h for speeds, g for accelerations, m for distances, N for forces and kWh for
energies.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from ._io import atomic_path
from .lap import format_time
from .vehicle import G

KMH = 3.6
PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
PREFERRED = {"qss": "tab:blue", "ocp fixed": "tab:orange", "ocp free": "tab:green",
             "measured": "black"}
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
    """Short legend label of a lap: method (and line), lap time, '(failed)' when unconverged."""
    kind = _kind(lap)
    if kind == "measured":
        name = getattr(lap, "name", "") or "measured"
    else:
        name = kind.upper().replace("FIXED", "fixed line").replace("FREE", "free line")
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


def _colors(laps):
    used, out = set(), []
    for lap in laps:
        c = PREFERRED.get(_kind(lap))
        if c is None or c in used:
            c = next((p for p in PALETTE if p not in used), "tab:gray")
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


def _finish(fig):
    fig.set_layout_engine("constrained")
    return fig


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
    for lap, label, c in zip(laps, labels, _colors(laps)):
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
    ax.legend(loc="lower right", fontsize=9, framealpha=0.9)
    return _finish(fig)


def accel_traces(laps, labels=None, corners=True):
    """Longitudinal and lateral acceleration [g] against distance (paper Figs 8, 10)."""
    laps = _as_list(laps)
    labels = _labels(laps, labels)
    fig = _new((11, 6.4))
    axs = fig.subplots(2, 1, sharex=True)
    colors = _colors(laps)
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
    axs[0].legend(loc="lower right", fontsize=9, framealpha=0.9, ncol=min(len(laps), 3))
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
    for lap, label, c in zip(laps, labels, _colors(laps)):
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
    axs[0].legend(loc="lower right", fontsize=9, framealpha=0.9)
    axs[1].legend(loc="lower right", fontsize=9, framealpha=0.9)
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
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower left", fontsize=9, framealpha=0.9)
    return _finish(fig)


# ---------------------------------------------------------------------- map
_MAP_CHANNELS = {
    "speed": (lambda lap: np.asarray(lap.v) * KMH, "Speed [km/h]", SPEED_CMAP),
    "ax": (lambda lap: np.asarray(lap.ax) / G, "Longitudinal acceleration [g]", "RdYlGn"),
    "ay": (lambda lap: np.asarray(lap.ay) / G, "Lateral acceleration [g]", "coolwarm"),
    "gear": (lambda lap: np.asarray(lap.gear, float), "Gear", "viridis"),
    "power": (lambda lap: np.asarray(lap.power) / 1e3, "Wheel power [kW]", "magma"),
}


def track_map(lap, color="speed", corners=True):
    """Bird's-eye map of ``lap``: its line (the racing line when the lap has a lateral offset,
    else the centre line) coloured by ``color`` ("speed", "ax", "ay", "gear" or "power") with a
    colourbar, the track edges (centre line +- w_left / w_right along the normal), the start
    and driving direction, and the corner numbers, at equal aspect."""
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
    ax.set_title(f"{tr.name}: {lap_label(lap)}, {line}, coloured by {color}")
    ax.grid(alpha=0.2)
    if free:
        ax.legend(loc="best", fontsize=9)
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
    if hasattr(vehicle, "drive_limit"):  # a two-track car: drive and brake grip differ
        fxd = vehicle.drive_limit(np.full_like(ay, v), vehicle.mass * ay)
        fxb = vehicle.brake_limit(np.full_like(ay, v), vehicle.mass * ay)
    else:
        fxd = fxb = vehicle.longitudinal_limit(v, vehicle.mass * ay)
    res = float(vehicle.resistance(v))
    m = vehicle.mass_long
    drive = (np.minimum(float(np.asarray(vehicle.drive_force(np.asarray(v)))), fxd) - res) / m
    brake = -(fxb + res) / m
    return ay, drive, brake


def gg_diagram(vehicle, v=40.0, lap=None, near=None):
    """The g-g diagram of ``vehicle`` at speed ``v`` [m/s] (a number or several), as in paper
    Fig. 3, with the (ay, ax) points of ``lap`` over it: all of them coloured by speed, or, with
    ``near`` [m/s], only those within +-near of a v (in the envelope's colour)."""
    speeds = [float(x) for x in np.atleast_1d(v)]
    fig = _new((7.8, 7))
    ax = fig.add_subplot()
    vs = np.asarray(lap.v) if lap is not None else np.asarray(speeds)
    norm = Normalize(min(vs.min(), min(speeds)) * KMH, max(vs.max(), max(speeds)) * KMH)
    cmap = colormaps[SPEED_CMAP]
    single = len(speeds) == 1
    if lap is not None and _has(lap, "ax") and _has(lap, "ay"):
        lax, lay = np.asarray(lap.ax) / G, np.asarray(lap.ay) / G
        if near is None:
            sc = ax.scatter(lay, lax, c=np.asarray(lap.v) * KMH, cmap=cmap, norm=norm, s=7,
                            alpha=0.8, lw=0, label=f"{lap_label(lap)}, all points", zorder=2)
            _side_colorbar(fig, ax, sc).set_label("Speed [km/h]")
        else:
            for k, u in enumerate(speeds):
                sel = np.abs(np.asarray(lap.v) - u) <= near
                ax.scatter(lay[sel], lax[sel], s=14, lw=0, alpha=0.9, zorder=2,
                           color="tab:blue" if single else cmap(norm(u * KMH)),
                           label=f"{lap_label(lap)}, points at {u:g} ± {near:g} m/s")
    for u in speeds:
        ay, drive, brake = gg_envelope(vehicle, u)
        c = "k" if single else cmap(norm(u * KMH))
        ax.plot(np.concatenate([ay, ay[::-1], ay[:1]]) / G,
                np.concatenate([drive, brake[::-1], drive[:1]]) / G, color=c, lw=2, zorder=3,
                label=f"envelope at {u:g} m/s ({u * KMH:.0f} km/h)")
    ax.axhline(0, color="0.4", lw=0.6)
    ax.axvline(0, color="0.4", lw=0.6)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("Lateral acceleration a$_y$ [g]")
    ax.set_ylabel("Longitudinal acceleration a$_x$ [g]  (negative: braking)")
    name = getattr(vehicle, "name", "car")
    at = f"{speeds[0]:g} m/s" if single else ", ".join(f"{u:g}" for u in speeds) + " m/s"
    ax.set_title(f"g-g diagram of the {name} at {at}")
    ax.grid(alpha=0.3)
    fig.set_layout_engine("constrained")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", fontsize=8,
               ncol=2 if len(speeds) > 1 else 2, frameon=False)
    return fig


def ggv_surface(vehicle, speeds=None, lap=None, n: int = 73):
    """The g-g-v performance envelope as a 3-D surface: the g-g envelope (``gg_envelope``) at
    each speed of ``speeds`` [m/s] (default: 5 m/s to the top speed), stacked along a speed
    axis [km/h]; optionally the lap's (ay, ax, v) points inside it."""
    if speeds is None:
        speeds = np.linspace(5.0, 0.98 * vehicle.top_speed, 24)
    speeds = np.asarray(speeds, float)
    X, Y, Z = [], [], []
    for u in speeds:
        ay, drive, brake = gg_envelope(vehicle, u, n)
        X.append(np.concatenate([ay, ay[::-1]]) / G)
        Y.append(np.concatenate([drive, brake[::-1]]) / G)
        Z.append(np.full(2 * n, u * KMH))
    X, Y, Z = np.array(X), np.array(Y), np.array(Z)
    fig = _new((9, 7.5))
    ax = fig.add_subplot(projection="3d")
    surf = ax.plot_surface(X, Y, Z, cmap=SPEED_CMAP, linewidth=0, antialiased=True, alpha=0.55,
                           rstride=1, cstride=2)
    if lap is not None and _has(lap, "ax") and _has(lap, "ay"):
        ax.scatter(np.asarray(lap.ay) / G, np.asarray(lap.ax) / G, np.asarray(lap.v) * KMH,
                   s=3, color="k", depthshade=False, label=lap_label(lap))
        ax.legend(loc="upper left", fontsize=8, bbox_to_anchor=(0.02, 0.95))
    fig.colorbar(surf, ax=ax, shrink=0.6, pad=0.12).set_label("Speed [km/h]")
    ax.set_xlabel("a$_y$ [g]")
    ax.set_ylabel("a$_x$ [g]")
    ax.set_zlabel("Speed [km/h]")
    ax.view_init(elev=22, azim=-60)
    ax.set_box_aspect(None, zoom=0.95)
    ax.set_title(f"g-g-v envelope of the {getattr(vehicle, 'name', 'car')}", y=1.0)
    fig.subplots_adjust(left=0.02, right=0.95, bottom=0.03, top=0.97)
    return fig


# ---------------------------------------------------------------------- energy
TERM_NAMES = ("inertia", "aero", "rolling", "grade")


def energy_split(energies, labels=None):
    """Bar chart of the wheel energy per lap [kWh], split into inertia, aero, rolling and grade
    work: traction (segments with F > 0, the paper's split, with its percentages) and net (all
    segments; on a closed lap the inertia term is ~0)."""
    energies = _as_list(energies)
    if labels is None:
        labels = [f"lap {k + 1}" for k in range(len(energies))]
    labels = [str(x) for x in labels]
    if len(labels) != len(energies):
        raise ValueError(f"{len(labels)} labels for {len(energies)} energies")
    fig = _new((12, 5.2))
    axs = fig.subplots(1, 2, sharey=True)
    x = np.arange(len(TERM_NAMES))
    width = 0.8 / len(energies)
    for k, (e, label) in enumerate(zip(energies, labels)):
        c = PALETTE[k % len(PALETTE)]
        for ax, which in ((axs[0], "traction"), (axs[1], "net")):
            split = e.traction_split if which == "traction" else e.net_split
            vals = np.array([split[t] for t in TERM_NAMES]) / 3.6e6
            total = vals.sum()
            store = {"fuel": "fuel", "battery": "battery"}.get(e.store_kind, "store")
            lab = (f"{label}: {total:.2f} kWh" + (f" ({store} {e.store_kwh:.1f} kWh)"
                                                  if which == "traction" else ""))
            bars = ax.bar(x + (k - (len(energies) - 1) / 2) * width, vals, width * 0.95,
                          color=c, label=lab)
            txt = ["≈0" if abs(v) < 0.005 else f"{v:.2f}\n{100 * v / total:.1f}%"
                   if which == "traction" and total else f"{v:.2f}" for v in vals]
            ax.bar_label(bars, labels=txt, fontsize=8, padding=2)
    for ax, title in ((axs[0], "Traction energy at the wheels (F > 0)"),
                      (axs[1], "Net energy at the wheels (all segments)")):
        ax.set_xticks(x, [t.capitalize() for t in TERM_NAMES])
        ax.axhline(0, color="0.4", lw=0.6)
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    axs[0].set_ylabel("Energy per lap [kWh]")
    lo, hi = axs[0].get_ylim()
    axs[0].set_ylim(min(lo, 0), hi * 1.18)
    return _finish(fig)


# ---------------------------------------------------------------------- all at once
def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=DPI)
    return path


def write_figures(laps, problem, out, gg_speed=40.0) -> list:
    """Write the standard figures of ``laps`` (simulated for ``problem``) into the folder
    ``out``: speed.png, map.png (the last lap, i.e. the OCP when there are two), gg.png
    (envelope at ``gg_speed`` m/s, the paper's 40, with every point of that lap coloured by
    speed), energy.png, and with two or more laps accel.png and delta.png (second minus
    first). Each file is written atomically. Laps whose speeds are not finite (a failed solve)
    are left out. Returns the paths written."""
    from .energy import energy

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    laps = [lap for lap in _as_list(laps) if np.all(np.isfinite(np.asarray(lap.v, float)))]
    if not laps:
        return []
    vehicle = problem.vehicle
    sims = [lap for lap in laps if getattr(lap, "track", None) is not None]
    written = [_save(speed_profile(laps), out / "speed.png")]
    if sims:
        written.append(_save(track_map(sims[-1]), out / "map.png"))
    main = sims[-1] if sims else None
    written.append(_save(gg_diagram(vehicle, gg_speed, lap=main), out / "gg.png"))
    if sims:
        es = [energy(lap, getattr(lap, "vehicle", None) or vehicle) for lap in sims]
        written.append(_save(energy_split(es, [lap_label(lap) for lap in sims]),
                             out / "energy.png"))
    if len(laps) >= 2:
        written.append(_save(accel_traces(laps), out / "accel.png"))
        if all(np.all(np.isfinite(np.asarray(lap.t, float))) for lap in laps[:2]):
            written.append(_save(time_delta(laps[0], laps[1]), out / "delta.png"))
    return written


__all__ = ["speed_profile", "track_map", "gg_diagram", "gg_envelope", "ggv_surface",
           "accel_traces", "aero_traces", "energy_split", "time_delta", "write_figures",
           "lap_label"]
