#!/usr/bin/env python3
"""Benchmark of ``olap.gradients`` over the real circuits (../shared/tracks): for each circuit
and line, the OCP solve, the sensitivities (their wall time; whether the active set read off
the solve held or the solve was refined first, olap.ocp.gradients.CONSISTENT; parameters whose
derivative is one-sided) and gradients against one solve. Prints a row a lap and a summary a
line.

Usage:  python bench/bench_gradients.py [--vehicle problems/vehicles/lmp3.toml] [--ds 5]
                                        [--lines fixed free] [--tracks Spa Monza ...]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TRACKS = ROOT.parent / "shared" / "tracks"

import olap  # noqa: E402
from olap.problem import Problem  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vehicle", default=str(ROOT / "problems" / "vehicles" / "lmp3.toml"))
    ap.add_argument("--ds", type=float, default=5.0)
    ap.add_argument("--lines", nargs="+", default=["fixed", "free"], choices=["fixed", "free"])
    ap.add_argument("--tracks", nargs="+", default=None)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    if not TRACKS.is_dir():
        sys.exit(f"bench_gradients: {TRACKS} not found (needs ../shared/tracks)")
    names = args.tracks or sorted(p.stem for p in TRACKS.glob("*.csv"))
    car = olap.load_vehicle(args.vehicle)
    print(f"olap.gradients, {car.name}, ds = {args.ds:g} m, the car's default parameters "
          f"({len(car.default_gradient_parameters())})")
    print(f"{'track':<16}{'line':>6}{'iter':>6}{'solve s':>9}{'sens s':>8}{'x solve':>9}"
          f"{'refined':>9}  one-sided")
    summary = {line: [] for line in args.lines}
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a crossing taken as a bridge, a one-sided note
            track = olap.Track.from_csv(TRACKS / f"{name}.csv", ds=args.ds)
        problem = Problem(name=name, track=track, vehicle=car)
        for line in args.lines:
            runs = []
            for _ in range(max(1, args.repeat)):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    runs.append(problem.gradients(line=line))
            g = runs[-1]
            solve = min(r.lap.solve_time for r in runs)
            sens = min(r.wall_time for r in runs)
            ratio = (solve + sens) / solve
            summary[line].append((g.refined, bool(g.one_sided), sens, ratio))
            print(f"{name:<16}{line:>6}{g.lap.iterations:>6d}{solve:>9.2f}{sens:>8.3f}"
                  f"{ratio:>9.2f}{'yes' if g.refined else 'no':>9}  "
                  f"{', '.join(g.one_sided) or '-'}", flush=True)
    for line, rows in summary.items():
        if rows:
            print(f"{line}: {len(rows)} laps, refined {sum(r[0] for r in rows)}, with a "
                  f"one-sided derivative {sum(r[1] for r in rows)}; sensitivities median "
                  f"{statistics.median(r[2] for r in rows):.3f} s, gradients median "
                  f"{statistics.median(r[3] for r in rows):.2f} x one solve")


if __name__ == "__main__":
    main()
