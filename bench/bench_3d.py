#!/usr/bin/env python3
"""The 3D road's cost: fastest-lap's 3D circuits (../shared/tracks/fastest-lap) against the same
centre lines flattened (``Track.from_xml(flatten=True)``: elevation and banking ignored), per car
model (point mass, two-track, dynamic) and line.

Prints per circuit, car and line: the lap times 3D and flat [s], the OCP's build time [s] (the
NLP, once per problem shape), its IPOPT iterations and its solve time (the best wall time of
``--repeat`` solves from the same warm start, the car's default one computed once: the machine
is shared, so the median carries other processes' load) and its CPU time (process_time, the
best of the same solves: on a loaded machine the fairer figure), the ratio 3D / flat of the
solve's CPU time and of its CPU time per iteration; and the QSS's cost (the best of ``--repeat`` compiled solves,
tables and kernel warmed; the first call of a two-track car on a 3D road also tabulates its
g-g-g-v tables, cached on disk).

The F1 car's whole solve (its twin's warm start included) against both flat roads, issue 32's
criterion: bench/bench_f1.py.

Usage:  python bench/bench_3d.py [--tracks catalunya_3d mugello_3d] [--cars lmp3 lmp3_two_track
        lmp3_dynamic f1_limebeer2014] [--lines fixed free] [--ds 4] [--repeat 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from olap import Track, load_vehicle, solve_qss  # noqa: E402
from olap.ocp import LapOCP  # noqa: E402
from olap.ocp.lap_ocp import default_warm_start  # noqa: E402

SHARED = ROOT.parent / "shared" / "tracks" / "fastest-lap"


def best(fn, repeat, cpu=False):
    """(best wall time [s], last result) of ``repeat`` calls of fn(); with ``cpu`` (best wall
    time, best CPU time [s], last result)."""
    times, cpus, out = [], [], None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return (min(times), min(cpus), out) if cpu else (min(times), out)


def ocp_cost(track, car, line, repeat):
    """(lap time [s], build [s], iterations, best solve [s], success, best solve CPU [s]) of
    the OCP of ``car`` on ``track`` and ``line`` from its default warm start (computed once,
    not timed)."""
    warm = default_warm_start(track, car, line)
    t0 = time.perf_counter()
    ocp = LapOCP(track, car, line=line)
    build = time.perf_counter() - t0
    wall, cpu, lap = best(lambda: ocp.solve(car, warm_start=warm), repeat, cpu=True)
    return lap.time, build, lap.iterations, wall, lap.success, cpu


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", nargs="+", default=["catalunya_3d"])
    ap.add_argument("--cars", nargs="+", default=["lmp3", "lmp3_two_track", "lmp3_dynamic"])
    ap.add_argument("--lines", nargs="+", default=["fixed", "free"])
    ap.add_argument("--ds", type=float, default=4.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"ds {args.ds:g} m; OCP solve: best of {args.repeat} from the default warm start")
    print(f"{'track':<14}{'car':<16}{'line':<6}{'3D [s]':>9}{'flat [s]':>9}{'build 3D':>9}"
          f"{'flat':>6}{'it 3D':>6}{'flat':>5}{'solve 3D':>9}{'flat':>6}{'CPU 3D':>7}"
          f"{'flat':>6}{'ratio':>6}{'/it':>6}")
    for name in args.tracks:
        path = SHARED / f"{name}.xml"
        if not path.is_file():
            print(f"{name}: {path} not present, skipped")
            continue
        road = Track.from_xml(path, ds=args.ds)
        flat = Track.from_xml(path, ds=args.ds, flatten=True)
        for car_name in args.cars:
            car = load_vehicle(ROOT / "problems" / "vehicles" / f"{car_name}.toml")
            for line in args.lines:
                r3 = ocp_cost(road, car, line, args.repeat)
                r2 = ocp_cost(flat, car, line, args.repeat)
                ok = "" if r3[4] and r2[4] else "  (not converged)"
                print(f"{name:<14}{car_name:<16}{line:<6}{r3[0]:9.3f}{r2[0]:9.3f}{r3[1]:9.2f}"
                      f"{r2[1]:6.2f}{r3[2]:6d}{r2[2]:5d}{r3[3]:9.2f}{r2[3]:6.2f}{r3[5]:7.2f}"
                      f"{r2[5]:6.2f}{r3[5] / r2[5]:6.2f}"
                      f"{(r3[5] / r3[2]) / (r2[5] / r2[2]):6.2f}{ok}",
                      flush=True)
            solve_qss(road, car, use_numba=True)  # tables and kernel warmed
            solve_qss(flat, car, use_numba=True)
            q3, lap3 = best(lambda: solve_qss(road, car, use_numba=True), 5 * args.repeat)
            q2, lap2 = best(lambda: solve_qss(flat, car, use_numba=True), 5 * args.repeat)
            print(f"{name:<14}{car_name:<16}{'qss':<6}{lap3.time:9.3f}{lap2.time:9.3f}"
                  f"{'':>54}{1e3 * q3:7.1f}ms{1e3 * q2:5.1f}ms {q3 / q2:5.2f}", flush=True)


if __name__ == "__main__":
    main()
