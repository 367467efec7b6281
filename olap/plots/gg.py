"""g-g diagrams: the envelope of a car at a speed (paper Fig. 3, eq. 12-13) with a lap's points,
several laps side by side, and the g-g-v surface."""
from __future__ import annotations

import numpy as np
from matplotlib import colormaps, patheffects
from matplotlib.colors import Normalize

from ..lap import format_time
from ..vehicle import G
from .style import (KMH, SPEED_CMAP, as_list, finish, fit_titles, has_channel, lap_colors,
                    lap_label, legend, legend_labels, new_figure, side_colorbar, vehicle_of)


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
    vs = np.concatenate([np.asarray(lap.v, float).ravel() for lap in as_list(laps)])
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
    if lap is not None and has_channel(lap, "ax") and has_channel(lap, "ay"):
        lax, lay = np.asarray(lap.ax) / G, np.asarray(lap.ay) / G
        name = lap_label(lap) if label is None else str(label)
        if near is None:
            sc = ax.scatter(lay, lax, c=np.asarray(lap.v) * KMH, cmap=cmap, norm=norm, s=7,
                            alpha=0.8, lw=0, zorder=2,
                            label="_points" if label is False else f"{name}, all points")
            if colorbar:
                side_colorbar(fig, ax, sc).set_label("Speed [km/h]")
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
    fig = new_figure((7.8, 7))
    ax = fig.add_subplot()
    norm = _gg_norm(speeds, [lap])
    _gg_axes(fig, ax, vehicle, speeds, lap, near, norm, label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_ylabel("Longitudinal acceleration a$_x$ [g]  (negative: braking)")
    name = getattr(vehicle, "name", "car")
    ax.set_title(f"g-g diagram of the {name} at {_at_text(speeds)}")
    fig.set_layout_engine("constrained")
    legend(fig, [ax], loc="outside lower center", fontsize=8,
            ncol=2 if len(speeds) < 3 else 3, frameon=False)
    return finish(fig)


def gg_compare(laps, labels=None, v=None, near=None):
    """g-g diagrams of several laps side by side, each with the envelopes of its own car
    (``lap.vehicle``) at the speeds ``v`` [m/s] (default ``gg_speeds`` of all the laps) and its
    points coloured by speed, on shared axes and one speed scale: e.g. a point-mass and a
    two-track lap of the same car."""
    laps = as_list(laps)
    labels = legend_labels(laps, labels)
    speeds = gg_speeds(laps) if v is None else [float(x) for x in np.atleast_1d(v)]
    n = len(laps)
    fig = new_figure((min(6.0 * n + 1.4, 20.0), 6.2))
    axs = np.atleast_1d(fig.subplots(1, n, sharex=True, sharey=True))
    norm = _gg_norm(speeds, laps)
    sc = None
    names = []
    for ax, lap, label, c in zip(axs, laps, labels, lap_colors(laps, labels)):
        veh = vehicle_of([lap])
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
    legend(fig, axs, loc="outside lower center", fontsize=8, ncol=min(len(speeds), 4),
            frameon=False)
    return finish(fig)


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
    fig = new_figure((9, 7.5))
    ax = fig.add_axes([0.0, 0.04, 0.8, 0.9], projection="3d")
    surf = ax.plot_surface(X, Y, Z, cmap=SPEED_CMAP, linewidth=0, antialiased=True, alpha=0.55,
                           rstride=1, cstride=2)
    if lap is not None and has_channel(lap, "ax") and has_channel(lap, "ay"):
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
    legend(fig, [ax], loc="lower left", bbox_to_anchor=(0.02, 0.02), fontsize=8,
            markerscale=2.5)
    return fit_titles(fig)
