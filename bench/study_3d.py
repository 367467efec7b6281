#!/usr/bin/env python3
"""The 3D road's study (issue 32): for each of fastest-lap's 3D circuits
(../shared/tracks/fastest-lap/*_3d.xml), the same car's optimal lap on the 3D road and on the
same centre line flattened (``Track.from_xml(flatten=True)``: elevation and banking ignored, the
same s), on one line (``olap.road_study``). Prints per circuit: the lap times 3D and 2D [s] and
their difference [s, %], the store energy of each [kWh] (``olap.lap.energy``: on the 3D road
with its grade work, which a closed lap's elevation returns), and where the time goes: the
``olap.road_study.WINDOWS`` stretches of ``WINDOW`` metres where the 3D lap gains or loses the
most on the 2D one (their start s [m], the time [s], and what the road does there: mean
|banking| [deg], mean normal curvature [1/km, < 0 crests], mean slope [deg]).

Usage:  python bench/study_3d.py [--car lmp3] [--line free] [--ds 4] [--tracks catalunya_3d ...]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from olap import load_vehicle  # noqa: E402
from olap.errors import OlapError  # noqa: E402
from olap.road_study import WINDOW, WINDOWS, study_3d  # noqa: E402

SHARED = ROOT.parent / "shared" / "tracks" / "fastest-lap"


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
        try:
            (c,) = study_3d([path], car, ds=args.ds, line=args.line)
        except OlapError as exc:
            print(f"{name:<24} {exc}")
            continue
        r = c.row()
        print(f"{name:<24}{c.time3:9.3f}{c.time2:9.3f}{c.dt:8.3f}{r['[%]']:7.2f}{c.e3:7.3f}"
              f"{c.e2:7.3f}  {r['where']}", flush=True)


if __name__ == "__main__":
    main()
