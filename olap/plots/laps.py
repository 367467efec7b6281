"""Figures of laps along the track: the speed profile, the accelerations, the aerodynamic
forces, the time delta of two laps (paper Figs 4-10), the track map; and the standard set of a
run's figures (``write_figures``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize

from ..lap import format_time
from ..vehicle import G
from . import style
from .energy import energy_balance, energy_split
from .gg import gg_compare, gg_diagram, gg_speeds
from .style import (KMH, SPEED_CMAP, as_list, corner_marks, finish, finite_laps, has_channel,
                    lap_colors, lap_kind, lap_label, legend, legend_labels, new_figure,
                    side_colorbar, track_of, vehicle_of)


# ---------------------------------------------------------------------- profiles
def speed_profile(laps, labels=None, corners=True):
    """Speed [km/h] against distance [m] of one or more laps, with the corners (from the first
    lap that carries a track) shaded and numbered, as in the paper's Figs 4-6."""
    laps = as_list(laps)
    labels = legend_labels(laps, labels)
    fig = new_figure((11, 4.8))
    ax = fig.add_subplot()
    for lap, label, c in zip(laps, labels, lap_colors(laps, labels)):
        ls = "--" if lap_kind(lap) == "measured" else "-"
        ax.plot(lap.s, np.asarray(lap.v) * KMH, color=c, ls=ls, lw=1.5, label=label)
    vmax = max(float(np.nanmax(np.asarray(lap.v))) for lap in laps) * KMH
    ax.set_ylim(0, vmax * 1.12)
    ax.set_xlim(0, max(float(lap.s[-1]) for lap in laps))
    if corners:
        corner_marks(ax, track_of(laps))
    ax.set_xlabel("Distance [m]")
    ax.set_ylabel("Speed [km/h]")
    tr = track_of(laps)
    ax.set_title("Speed profile" + (f": {tr.name}" if tr is not None else ""))
    ax.grid(alpha=0.3)
    legend(ax, loc="lower right", fontsize=9, framealpha=0.9)
    return finish(fig)


def accel_traces(laps, labels=None, corners=True):
    """Longitudinal and lateral acceleration [g] against distance (paper Figs 8, 10)."""
    laps = as_list(laps)
    labels = legend_labels(laps, labels)
    fig = new_figure((11, 6.4))
    axs = fig.subplots(2, 1, sharex=True)
    colors = lap_colors(laps, labels)
    for k, (name, title) in enumerate((("ax", "Longitudinal acceleration a$_x$ [g]"),
                                       ("ay", "Lateral acceleration a$_y$ [g]"))):
        ax = axs[k]
        for lap, label, c in zip(laps, labels, colors):
            if has_channel(lap, name):
                ls = "--" if lap_kind(lap) == "measured" else "-"
                ax.plot(lap.s, np.asarray(getattr(lap, name)) / G, color=c, ls=ls, lw=1.2,
                        label=label)
        ax.axhline(0.0, color="0.4", lw=0.6)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + (0.12 * (hi - lo) if k == 0 else 0.0))
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
        if corners:
            corner_marks(ax, track_of(laps), text=(k == 0))
    # one entry per lap drawn in either panel (a logged lap may have only one of ax, ay)
    legend(axs[0], axs, loc="lower right", fontsize=9, framealpha=0.9,
            ncol=min(len(laps), 3))
    axs[1].set_xlabel("Distance [m]")
    axs[1].set_xlim(0, max(float(lap.s[-1]) for lap in laps))
    axs[0].set_title("Accelerations (positive a$_y$ = left turn)")
    return finish(fig)


def aero_traces(laps, labels=None, vehicle=None, corners=True):
    """Aerodynamic drag and downforce [N] against distance (paper Figs 7, 9): constant SCx and
    SCz of ``vehicle`` (default: each lap's own) applied to each lap's speed, with the car's
    static weight m g as a reference line under the downforce."""
    laps = as_list(laps)
    labels = legend_labels(laps, labels)
    fig = new_figure((11, 6.4))
    axs = fig.subplots(2, 1, sharex=True)
    weight = None
    for lap, label, c in zip(laps, labels, lap_colors(laps, labels)):
        veh = vehicle or getattr(lap, "vehicle", None) or vehicle_of(laps)
        a = veh.aero
        v2 = np.asarray(lap.v) ** 2
        ls = "--" if lap_kind(lap) == "measured" else "-"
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
            corner_marks(ax, track_of(laps), text=(k == 0))
    legend(axs[0], loc="lower right", fontsize=9, framealpha=0.9)
    legend(axs[1], loc="lower right", fontsize=9, framealpha=0.9)
    axs[1].set_xlabel("Distance [m]")
    axs[1].set_xlim(0, max(float(lap.s[-1]) for lap in laps))
    return finish(fig)


def time_delta(lap_a, lap_b, labels=None, corners=True):
    """Time difference t_b - t_a [s] against distance (negative: b is ahead). Lap b is
    interpolated on lap a's distances; when the two lengths differ (a measured lap on a
    different trajectory), b's distance is first scaled to a's length."""
    la, lb = legend_labels([lap_a, lap_b], labels)
    sa = np.asarray(lap_a.s, float)
    sb = np.asarray(lap_b.s, float)
    scaled = abs(sb[-1] - sa[-1]) > 1e-6 * max(sa[-1], 1.0)
    if scaled:
        sb = sb * (sa[-1] / sb[-1])
    delta = np.interp(sa, sb, np.asarray(lap_b.t, float)) - np.asarray(lap_a.t, float)
    fig = new_figure((11, 4.2))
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
        corner_marks(ax, track_of([lap_a, lap_b]))
    pad = 0.15 * max(float(np.ptp(delta)), 0.05)
    ax.set_ylim(min(delta.min(), 0) - pad, max(delta.max(), 0) + 2 * pad)
    ax.set_xlim(0, sa[-1])
    ax.set_xlabel("Distance [m]" + (" (lap b scaled to lap a's length)" if scaled else ""))
    ax.set_ylabel("Time delta t$_b$ − t$_a$ [s]")
    ax.set_title(f"Time delta, b = {lb} vs a = {la}: {delta[-1]:+.3f} s over the lap")
    ax.grid(alpha=0.3)
    legend(ax, loc="lower left", fontsize=9, framealpha=0.9)
    return finish(fig)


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
    fig = new_figure((width, height))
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
    cb = side_colorbar(fig, ax, lc)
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
        legend(ax, loc="best", fontsize=9)
    return finish(fig)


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


def _same(a, b) -> bool:
    """Whether two cars are the same (a car whose == is not a plain bool: not)."""
    if a is b:
        return True
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - a vehicle whose == is not a plain bool
        return False


def write_figures(laps, problem, out, gg_speed=None, labels=None) -> list:
    """Write the standard figures of ``laps`` (simulated for ``problem``) into the folder
    ``out``: speed.png, accel.png, map.png (the last lap, i.e. the OCP when there are two),
    gg.png, energy.png (each lap's own car: ``lap.vehicle``, else ``problem.vehicle``), with
    two or more laps delta.png (second minus first), and for a car with powertrain states
    states.png (``olap.plots.states``).

    gg.png: the envelopes at ``gg_speed`` [m/s] (a number or several; default ``gg_speeds``:
    four spanning the lap's speed range) under the last lap's points coloured by speed; when
    the laps are of different cars (``--compare-models``: a point mass and a two-track), one
    panel per car (``gg_compare``) with its own envelopes. ``labels``: one per lap (e.g.
    ``("point mass", "two-track")``), default ``lap_label``; a label naming a method sets the
    lap's colour (``METHOD_COLORS``). Laps whose speeds are not finite (a failed solve) are
    left out. Each file is written atomically. Returns the paths written."""
    from ..lap.energy import energy

    out = Path(out)
    laps = as_list(laps)
    laps, labels = finite_laps(laps, legend_labels(laps, labels))
    if not laps:
        return []
    out.mkdir(parents=True, exist_ok=True)

    def car(lap):
        return getattr(lap, "vehicle", None) or problem.vehicle

    sims = [(lap, lab) for lap, lab in zip(laps, labels)
            if getattr(lap, "track", None) is not None]
    written = [style.save(speed_profile(laps, labels), out / "speed.png"),
               style.save(accel_traces(laps, labels), out / "accel.png")]
    if sims:
        written.append(style.save(track_map(sims[-1][0], label=sims[-1][1]), out / "map.png"))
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
    written.append(style.save(fig, out / "gg.png"))
    if sims:
        es = [energy(lap, car(lap)) for lap, _ in sims]
        labs = [lab for _, lab in sims]
        split = energy_split(es, labs, lap_colors([lap for lap, _ in sims], labs))
        written.append(style.save(split, out / "energy.png"))
        written.append(style.save(energy_balance(es, labs), out / "energy_balance.png"))
    if len(laps) >= 2:
        if all(np.all(np.isfinite(np.asarray(lap.t, float))) for lap in laps[:2]):
            written.append(style.save(time_delta(laps[0], laps[1], labels[:2]), out / "delta.png"))
    from .states import states_figure

    states = states_figure([lap for lap, _ in sims], [lab for _, lab in sims])
    if states is not None:  # a car with powertrain states: SOC, temperatures, current, heat
        written.append(style.save(states, out / "states.png"))
    return written
