#!/usr/bin/env python3
"""The README's figure: the bundled two-track LMP3 at Estoril (the paper's case), its optimal
racing line coloured by speed beside the speed traces of the three laps olap gives it (the QSS
and the OCP on the centre line, the OCP on the free racing line). Every lap is solved here by
olap itself; a lap that does not converge stops the script (no figure).

Usage:  python tools/readme_figure.py [--ds 2] [--out docs/img/estoril.png]
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import olap  # noqa: E402

PROBLEM = ROOT / "problems" / "lmp3_estoril_two_track.toml"
KMH = 3.6


def laps(ds):
    """The QSS lap and the OCP's centre-line and free-line laps of the problem."""
    pb = olap.Problem.from_toml(PROBLEM, ds=ds)
    qss = olap.solve_qss(pb.track, pb.vehicle)
    fixed = olap.solve_ocp(pb.track, pb.vehicle, line="fixed", warm_start=qss)
    free = olap.solve_ocp(pb.track, pb.vehicle, line="free", warm_start=qss)
    for lap in (qss, fixed, free):
        if not lap.success:
            raise SystemExit(f"{lap.label}: {lap.status}: {lap.message}")
    return pb, (qss, fixed, free)


def racing_line_map(ax, lap, cmap, norm):
    """The track's edges and ``lap``'s line coloured by its speed [km/h], at equal aspect."""
    from matplotlib.collections import LineCollection

    tr = lap.track
    nx, ny = -np.sin(tr.heading), np.cos(tr.heading)
    for w, sign in ((tr.w_left, 1.0), (tr.w_right, -1.0)):
        ax.plot(tr.x + sign * w * nx, tr.y + sign * w * ny, color="0.25", lw=0.6)
    pts = np.column_stack([lap.x, lap.y]).reshape(-1, 1, 2)
    segs = np.concatenate([pts[:-1], pts[1:]], axis=1)
    v = np.asarray(lap.v) * KMH
    lc = LineCollection(segs, cmap=cmap, norm=norm, linewidths=2.6, capstyle="round")
    lc.set_array(0.5 * (v[:-1] + v[1:]))
    ax.add_collection(lc)
    k = max(1, int(120 / tr.ds))  # the driving direction: an arrow over the first 120 m
    ax.annotate("", xy=(tr.x[k], tr.y[k]), xytext=(tr.x[0], tr.y[0]),
                arrowprops=dict(arrowstyle="-|>", color="k", lw=1.2, mutation_scale=12))
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_axis_off()
    return lc


def figure(pb, qss, fixed, free):
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 3.9), dpi=100, layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=(1.0, 1.6))
    v_all = np.concatenate([np.asarray(lap.v) for lap in (qss, fixed, free)]) * KMH
    norm = Normalize(float(v_all.min()), float(v_all.max()))
    lc = racing_line_map(left, free, "viridis", norm)
    cb = fig.colorbar(lc, ax=left, location="bottom", shrink=0.75, pad=0.02, aspect=30)
    cb.set_label("speed [km/h]")
    left.set_title(f"{pb.track.name}: free racing line, {olap.format_time(free.time)}",
                   fontsize=10)
    for lap, color, lw, ls in ((qss, "tab:orange", 1.6, "-"), (fixed, "tab:red", 1.0, "--"),
                               (free, "tab:blue", 1.4, "-")):
        right.plot(lap.s, np.asarray(lap.v) * KMH, color=color, lw=lw, ls=ls,
                   label=f"{lap.label}  {olap.format_time(lap.time)}")
    right.set_xlim(0, pb.track.length)
    right.set_ylim(0, 1.32 * float(v_all.max()))  # room for the legend above the laps
    right.set_xlabel("distance [m]")
    right.set_ylabel("speed [km/h]")
    right.set_title(f"{pb.vehicle.name} at {pb.track.name}: speed along the lap", fontsize=10)
    right.grid(alpha=0.3)
    right.legend(loc="upper center", fontsize=8, framealpha=0.9)
    return fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=2.0, help="discretisation step [m]")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "estoril.png")
    args = ap.parse_args(argv)
    pb, (qss, fixed, free) = laps(args.ds)
    fig = figure(pb, qss, fixed, free)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(f".{args.out.name}.tmp")  # never half a file at --out
    try:
        fig.savefig(tmp, format="png")
        os.replace(tmp, args.out)
    finally:
        tmp.unlink(missing_ok=True)
    for lap in (qss, fixed, free):
        print(f"{lap.label:40s} {olap.format_time(lap.time)}  {lap.status}")
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
