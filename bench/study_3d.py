#!/usr/bin/env python3
"""The 3D road's study (issue 32): for each of fastest-lap's 3D circuits
(../shared/tracks/fastest-lap/*_3d.xml), the same car's optimal lap on the 3D road and on the
same centre line flattened (``Track.from_xml(flatten=True)``: elevation and banking ignored, the
same s), on one line. Prints per circuit: the lap times 3D and 2D [s] and their difference
[s, %], the store energy of each [kWh] (``olap.lap.energy``: on the 3D road with its grade
work, which a closed lap's elevation returns), and where the time goes: the WINDOWS stretches
of WINDOW metres where the 3D lap gains or loses the most on the 2D one (their start s [m],
the time [s], and what the road does there: mean |banking| [deg], mean normal curvature
[1/km, < 0 crests], mean slope [deg]).

Usage:  python bench/study_3d.py [--car lmp3] [--line free] [--ds 4] [--tracks catalunya_3d ...]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from olap import Track, load_vehicle, solve_ocp  # noqa: E402
from olap.lap.energy import energy  # noqa: E402

SHARED = ROOT.parent / "shared" / "tracks" / "fastest-lap"
WINDOW = 250.0  # m: the stretches over which the 3D lap's gain or loss is summed
WINDOWS = 2  # the stretches shown per circuit (the largest gain and the largest loss first)


def where_time_goes(road, lap3, lap2):
    """[(s0, dt [s], |banking| [deg], kappa_n [1/km], slope [deg])] of the stretches of WINDOW
    metres with the largest |3D - 2D time| (non-overlapping, largest first)."""
    s = road.s
    dt = np.interp(s, lap3.s, lap3.t) - np.interp(s, lap2.s, lap2.t)
    edges = np.arange(0.0, s[-1], WINDOW)
    rows = []
    for a in edges:
        b = min(a + WINDOW, s[-1])
        on = (s >= a) & (s <= b)
        change = float(np.interp(b, s, dt) - np.interp(a, s, dt))
        rows.append((a, change, float(np.degrees(np.abs(road.banking[on])).mean()),
                     float(1e3 * road.kappa_n[on].mean()),
                     float(np.degrees(road.grade[on]).mean())))
    rows.sort(key=lambda r: -abs(r[1]))
    return rows[:WINDOWS]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--car", default="lmp3")
    ap.add_argument("--line", default="free", choices=("fixed", "free"))
    ap.add_argument("--ds", type=float, default=4.0)
    ap.add_argument("--tracks", nargs="*", default=None)
    args = ap.parse_args()
    car = load_vehicle(ROOT / "problems" / "vehicles" / f"{args.car}.toml")
    names = args.tracks or sorted(p.stem for p in SHARED.glob("*_3d.xml"))
    print(f"car {args.car}, {args.line} line, ds {args.ds:g} m; where: the {WINDOWS} "
          f"{WINDOW:g} m stretches of largest |3D - 2D|")
    print(f"{'track':<24}{'3D [s]':>9}{'2D [s]':>9}{'3D-2D':>8}{'[%]':>7}{'E 3D':>7}{'E 2D':>7}"
          f"  where: s0 [m] dt [s] (|bank| deg, kappa_n 1/km, slope deg)")
    for name in names:
        path = SHARED / f"{name}.xml"
        if not path.is_file():
            print(f"{name}: {path} not present, skipped")
            continue
        road = Track.from_xml(path, ds=args.ds)
        flat = Track.from_xml(path, ds=args.ds, flatten=True)
        lap3 = solve_ocp(road, car, line=args.line)
        lap2 = solve_ocp(flat, car, line=args.line)
        if not (lap3.success and lap2.success):
            print(f"{name:<24} not converged: 3D {lap3.status}, 2D {lap2.status}")
            continue
        e3 = energy(lap3, car).store / 3.6e6
        e2 = energy(lap2, car).store / 3.6e6
        where = "; ".join(f"{a:5.0f} {d:+6.3f} ({b:3.1f}, {k:+5.2f}, {g:+4.1f})"
                          for a, d, b, k, g in where_time_goes(road, lap3, lap2))
        print(f"{name:<24}{lap3.time:9.3f}{lap2.time:9.3f}{lap3.time - lap2.time:8.3f}"
              f"{100 * (lap3.time - lap2.time) / lap2.time:7.2f}{e3:7.3f}{e2:7.3f}  {where}",
              flush=True)


if __name__ == "__main__":
    main()
