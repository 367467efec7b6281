#!/usr/bin/env python3
"""The 3D road in the QSS (olap.qss.road): fastest-lap's 3D circuits (../shared/tracks/fastest-lap)
against the same centre lines flattened (``Track.from_xml(flatten=True)``: elevation and banking
ignored), a point-mass car on the centre line. Prints per circuit: the lap times 3D and flat and
their difference [s, %], and the QSS cost of each (the best wall time of repeated solves with the
compiled kernel, tables and kernel warmed: the machine is shared, so the median carries other
processes' load) with the ratio 3D / flat.

Usage:  python bench/bench_3d.py [--tracks catalunya_3d mugello_3d] [--car lmp3] [--ds 2]
        [--repeat 20]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from olap import Track, load_vehicle, solve_qss  # noqa: E402

SHARED = ROOT.parent / "shared" / "tracks" / "fastest-lap"


def cost(track, car, repeat):
    """Best wall time [s] of ``repeat`` QSS solves (compiled kernel, after one warm-up)."""
    solve_qss(track, car, use_numba=True)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        solve_qss(track, car, use_numba=True)
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", nargs="+", default=["catalunya_3d"])
    ap.add_argument("--car", default="lmp3")
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    car = load_vehicle(ROOT / "problems" / "vehicles" / f"{args.car}.toml")
    print(f"car {args.car}, ds {args.ds:g} m, QSS on the centre line")
    print(f"{'track':<28}{'3D [s]':>9}{'flat [s]':>10}{'3D-flat':>9}{'[%]':>7}"
          f"{'QSS 3D [ms]':>13}{'flat [ms]':>11}{'ratio':>7}")
    for name in args.tracks:
        path = SHARED / f"{name}.xml"
        if not path.is_file():
            print(f"{name}: {path} not present, skipped")
            continue
        road = Track.from_xml(path, ds=args.ds)
        flat = Track.from_xml(path, ds=args.ds, flatten=True)
        t3, t2 = solve_qss(road, car).time, solve_qss(flat, car).time
        c3, c2 = cost(road, car, args.repeat), cost(flat, car, args.repeat)
        print(f"{name:<28}{t3:9.3f}{t2:10.3f}{t3 - t2:9.3f}{100 * (t3 - t2) / t2:7.2f}"
              f"{1e3 * c3:13.2f}{1e3 * c2:11.2f}{c3 / c2:7.2f}")


if __name__ == "__main__":
    main()
