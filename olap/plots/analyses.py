"""Figures of the analyses: the sensitivities of the optimal lap (a tornado of elasticities,
``olap.gradients``) and the lap-time / energy front (``olap.pareto``)."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..util.fileio import atomic_path


def write_tornado(g, path):
    """Write the tornado plot of ``g`` (``tornado_figure``) to ``path``, atomically."""
    fig = tornado_figure(g)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")


def tornado_figure(g):
    """The sensitivities ``g`` (``olap.gradients``): elasticities of lap time and energy,
    largest first, the lap's label in the title."""
    names = sorted(g.parameters, key=lambda n: abs(g.elasticity(n)))
    fig = Figure(figsize=(10, 0.45 * len(names) + 1.5), layout="constrained")
    fig.get_layout_engine().set(w_pad=0.15, h_pad=0.1)  # in: a margin round the tick labels
    ax1, ax2 = fig.subplots(1, 2, sharey=True)
    y = np.arange(len(names))
    ax1.barh(y, [g.elasticity(n) for n in names], color="tab:blue")
    ax2.barh(y, [g.elasticity(n, "energy") for n in names], color="tab:orange")
    ax1.set_yticks(y, names)
    ax1.set_xlabel("% lap time per % parameter")
    ax2.set_xlabel("% store energy per % parameter")
    for ax in (ax1, ax2):
        ax.axvline(0, color="k", lw=0.8)
        ax.grid(True, axis="x", alpha=0.3)
    fig.suptitle(f"Sensitivities of the optimal lap (elasticities): {g.lap.label}")
    return fig


def write_pareto(front, path):
    """Write the Pareto figure of ``front`` (``pareto_figure``) to ``path``, atomically."""
    fig = pareto_figure(front)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")


def pareto_figure(front):
    """The front ``front`` (``olap.pareto``): lap time vs energy, and where the plans of the largest and smallest budget drive, coast
    and brake: the largest budget's net wheel force as a broad pale line under the smallest's
    thin dark one (where they agree, both show), the stretches where the smallest coasts and
    the largest drives shaded."""
    fig = Figure(figsize=(10, 7.5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1)
    e = [pt.store / 3.6e6 for pt in front.points]
    t = [pt.time for pt in front.points]
    ax1.plot(e, t, "o-")
    for pt, ei, ti in zip(front.points, e, t):
        spk = pt.seconds_per_kwh
        if spk is not None:
            ax1.annotate(f"{spk:.2f} s/kWh", (ei, ti), textcoords="offset points",
                         xytext=(-5, 6), ha="right", fontsize=8)
    ax1.margins(x=0.12, y=0.12)  # room for the annotations inside the axes
    ax1.set_xlabel("store energy per lap [kWh]")
    ax1.set_ylabel("lap time [s]")
    ax1.set_title(f"Minimum lap time against energy budget: {front.points[0].lap.label}")
    ax1.grid(True, alpha=0.3)
    big, small = front.points[0], front.points[-1]
    styles = ((big, dict(color="tab:blue", lw=3.2, alpha=0.45, zorder=2)),
              (small, dict(color="darkred", lw=0.9, zorder=3)))
    for pt, style in styles:
        lap = pt.lap
        pct = 100 * pt.budget / front.energy_unconstrained
        ax2.plot(lap.s, (lap.drive - lap.brake) / 1e3, label=f"{pct:.0f} % budget "
                 f"({pt.store / 3.6e6:.2f} kWh): drive > 0, brake < 0", **style)
        if "regen_N" in lap.channels:
            ax2.plot(lap.s, -lap.channels["regen_N"] / 1e3, ls=":", label=f"{pct:.0f} %: "
                     f"regeneration", **{**style, "lw": style["lw"] * 0.8})
    if np.array_equal(big.lap.s, small.lap.s):
        coast = (small.lap.drive <= 1.0) & (small.lap.brake <= 1.0) & (big.lap.drive > 1.0)
        ax2.fill_between(big.lap.s, 0, 1, where=coast, transform=ax2.get_xaxis_transform(),
                         color="0.85", zorder=1, lw=0,
                         label=f"{100 * small.budget / front.energy_unconstrained:.0f} % "
                         f"coasts where {100 * big.budget / front.energy_unconstrained:.0f} "
                         f"% drives")
    ax2.set_xlabel("distance [m]")
    ax2.set_ylabel("net wheel force [kN]")
    ax2.legend(fontsize=8, loc="lower right")
    ax2.grid(True, alpha=0.3)
    return fig
