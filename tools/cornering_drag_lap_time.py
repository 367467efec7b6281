#!/usr/bin/env python3
"""What the tyres' cornering drag would do to the lap time if the point mass and the two-track
car carried it in their dynamics (it is a post-processed loss of ``olap.lap.energy`` there):
a script, not the solvers. The drag force per node, F_y alpha (``olap.lap.energy.cornering_drag``
at the lap's own lateral acceleration), is added as a resistance through the track's grade
(m g sin(zeta') = m g sin(zeta) + D: the only place the solvers take a force along the path from
the track), and the lap re-solved on that track until the drag stops moving (a fixed point, 4
passes). The QSS on the centre line and the OCP on the free line, for the bundled LMP3.

Usage:  python tools/cornering_drag_lap_time.py [--ds 2]
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import olap  # noqa: E402
from olap.lap.energy import (cornering_drag, lateral_shapes, segment_mean,  # noqa: E402
                              wheel_grips)
from olap.problem import Problem  # noqa: E402
from olap.vehicle import G  # noqa: E402


def drag_nodes(lap, car):
    """The cornering drag force [N] at the nodes (the segments' means, averaged)."""
    grips = wheel_grips(lap, car, segment_mean(lap.v))
    seg = cornering_drag(car.mass * np.abs(segment_mean(lap.ay)), grips[1], lateral_shapes(car))
    return np.concatenate([[seg[0]], 0.5 * (seg[:-1] + seg[1:]), [seg[-1]]])


def with_drag(track, car, drag):
    """The track with the drag folded into its grade."""
    s = np.clip(np.sin(track.grade) + drag / (car.mass * G), -0.99, 0.99)
    return replace(track, grade=np.arcsin(s))


def solve(track, car, how, warm=None):
    if how == "qss":
        return olap.solve_qss(track, car)
    return olap.solve_ocp(track, car, line="free", warm_start=warm)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=None)
    args = ap.parse_args()
    print("| car | lap | without | with the drag as a resistance | change |")
    print("|---|---|---|---|---|")
    for label, path in (("point mass", "lmp3_estoril.toml"),
                        ("two-track", "lmp3_estoril_two_track.toml")):
        pb = Problem.from_toml(ROOT / "problems" / path, ds=args.ds)
        car = pb.vehicle
        for how in ("qss", "ocp"):
            base = solve(pb.track, car, how)
            lap = base
            for _ in range(4):
                lap = solve(with_drag(pb.track, car, drag_nodes(lap, car)), car, how, warm=lap)
                if not lap.success:
                    raise SystemExit(f"{label} {how}: {lap.status}: {lap.message}")
            name = "QSS, centre line" if how == "qss" else "OCP, free line"
            print(f"| {label} | {name} | {olap.format_time(base.time)} | "
                  f"{olap.format_time(lap.time)} | {100 * (lap.time / base.time - 1):+.2f} % |")


if __name__ == "__main__":
    main()
