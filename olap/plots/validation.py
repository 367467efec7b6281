"""Simulated laps against a measured one (speeds and the time slip) and a fit of a car to a
measured lap (``olap.fit``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..lap import format_time
from . import style
from .laps import accel_traces
from .style import (KMH, METHOD_COLORS, as_list, corner_marks, finish, finite_laps, has_channel,
                    lap_colors, legend, legend_labels, new_figure, track_of)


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
    sims = as_list(sim_lap)
    if not sims:
        raise ValueError("no simulated lap")
    if getattr(measured, "s", None) is None or getattr(measured, "v", None) is None:
        raise ValueError("the measured lap has no trace (distance and speed samples) to plot")
    labels = legend_labels(sims + [measured], labels)
    colors = lap_colors(sims + [measured], labels)
    length = float(np.asarray(sims[0].s, float)[-1])
    ms = np.asarray(measured.s, float) - float(measured.s[0])
    scaled = abs(ms[-1] - length) > 1e-6 * max(length, 1.0)
    ms_scaled = ms * (length / ms[-1]) if scaled else ms
    mv = np.asarray(measured.v, float)
    mt = _times(measured)
    fig = new_figure((11, 7.2))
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
            corner_marks(ax, track_of(sims), text=(k == 0))
    legend(axs[0], loc="lower right", fontsize=9, framealpha=0.9)
    legend(axs[1], loc="best", fontsize=9, framealpha=0.9)
    tr = track_of(sims)
    where = f" at {tr.name}" if tr is not None else ""
    mtime = format_time(float(mt[-1]))
    axs[0].set_title(f"Simulated vs measured{where}: {mlabel}"
                     + ("" if mtime in mlabel else f", {mtime}"))
    return finish(fig)


def write_validation_figures(sim_laps, measured, out, labels=None) -> list:
    """Write the comparison of simulated laps with a measured one into the folder ``out``:
    validation.png (``validation_figure``: speeds overlaid and the time slip) and, when the
    measured lap has ax or ay, validation_accel.png (``accel_traces`` of the simulated laps and
    the measured one, its distance scaled to the simulated length). ``labels``: one per
    simulated lap, then the measured lap's. Simulated laps whose speeds are not finite (a
    failed solve) are left out. Each file is written atomically. Returns the paths written."""
    out = Path(out)
    sims = as_list(sim_laps)
    labels = legend_labels(sims + [measured], labels)
    sims, sim_labels = finite_laps(sims, labels[:-1])
    if not sims:
        return []
    labels = sim_labels + [labels[-1]]
    out.mkdir(parents=True, exist_ok=True)
    written = [style.save(validation_figure(sims, measured, labels), out / "validation.png")]
    if has_channel(measured, "ax") or has_channel(measured, "ay"):
        length = float(np.asarray(sims[0].s, float)[-1])
        meas = measured
        if hasattr(measured, "scaled") and getattr(measured, "has_trace", True):
            meas = measured.scaled(length)
        written.append(style.save(accel_traces(sims + [meas], labels),
                                  out / "validation_accel.png"))
    return written


def fit_figure(result):
    """A fit (``olap.fit``'s ``FitResult``): with a measured trace, the speed of the measured,
    starting and fitted laps over distance (top) and the speed residual sim - measured of the
    start and the fit [km/h] (bottom), with the fitted values in the title; with summary
    figures only, the error of each figure before and after the fit [%]."""
    fig = new_figure((11, 7.2))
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
            corner_marks(ax, result.lap.track, text=(k == 0))
        legend(axs[0], loc="lower right", fontsize=9, framealpha=0.9)
        legend(axs[1], loc="best", fontsize=9, framealpha=0.9)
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
        legend(ax, loc="best", fontsize=9)
        ax.set_title(_fit_result_title(result, "Fit to figures", names))
    return finish(fig)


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
    return style.save(fit_figure(result), Path(path))
