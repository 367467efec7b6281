"""Energy planning and gradients on Spa (../shared/tracks/Spa.csv), fixed line: the 5-point
Pareto front (100 ... 80 % of the unconstrained energy) and `gradients` against one solve.

    python bench/bench_planning.py [--ds 2] [--vehicle problems/vehicles/electric_prototype.toml]
"""
import argparse
import sys
import time
from pathlib import Path

import olap
from olap.ocp import LapOCP
from olap.planning import pareto
from olap.problem import Problem
from olap.sensitivity import gradients

ROOT = Path(__file__).resolve().parents[1]
SPA = ROOT.parent / "shared" / "tracks" / "Spa.csv"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--vehicle", default=str(ROOT / "problems" / "vehicles" /
                                             "electric_prototype.toml"))
    args = ap.parse_args()
    if not SPA.exists():
        sys.exit(f"bench_planning: {SPA} not found (needs ../shared/tracks)")
    car = olap.Vehicle.from_toml(args.vehicle)
    tr = olap.Track.from_csv(SPA, ds=args.ds)
    t0 = time.perf_counter()
    front = pareto(tr, car)
    wall = time.perf_counter() - t0
    print(f"Pareto front, Spa, ds = {args.ds} m, {car.name}: {wall:.2f} s for "
          f"{len(front.points)} points (incl. QSS and the unconstrained OCP)")
    print(front.table())
    qss = olap.solve_qss(tr, car)
    ocp = LapOCP(tr, car)
    t0 = time.perf_counter()
    lap = ocp.solve(car, warm_start=qss)
    t_one = time.perf_counter() - t0
    pb = Problem(name="spa", track=tr, vehicle=car)
    t0 = time.perf_counter()
    g = gradients(pb, warm_start=qss)
    t_grad = time.perf_counter() - t0
    print(f"\none OCP solve {t_one:.2f} s ({lap.iterations} it); gradients of "
          f"{len(g.parameters)} parameters {t_grad:.2f} s ({g.lap.iterations} it + "
          f"{g.wall_time:.2f} s sensitivities): {t_grad / t_one:.2f} x")
    print(g.table())


if __name__ == "__main__":
    main()
