"""Energy planning and gradients on Spa (../shared/tracks/Spa.csv), fixed line: the 5-point
Pareto front (100 ... 80 % of the unconstrained energy) and `gradients` against one solve.

    python bench/bench_planning.py [--ds 2] [--vehicle problems/vehicles/electric_prototype.toml]
                                   [--repeat 3] [--workers N] [--willans]

``--willans`` (an ICE car): its engine a Willans line instead of its constant efficiency
(``olap.vehicle.chain.WillansEngine``: a 5.026 L engine, 30 % brake efficiency at the torque
curve's maximum power, Heywood's friction, fuel cut on overrun), the cost of the chain's
energy row in the OCP.

Each figure is the minimum of ``--repeat`` runs (the median beside it): the front from scratch
(QSS, the unconstrained OCP, the budgets; its NLPs are built by its first run, later runs of
this process reuse them unless they run in worker processes), one OCP solve from the QSS lap,
and ``gradients`` of the default parameters (its solve from the QSS lap and the sensitivities;
the first run also builds the sensitivity functions, given apart). Timings on a shared 2-core
machine vary by tens of per cent: compare minima.
"""
import argparse
import statistics
import sys
import time
from pathlib import Path

import olap
from olap.ocp import LapOCP
from olap.planning import pareto
from olap.problem import Problem

ROOT = Path(__file__).resolve().parents[1]
SPA = ROOT.parent / "shared" / "tracks" / "Spa.csv"


def timed(fn, repeat):
    """(last result, wall times [s])."""
    walls, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
    return out, walls


def fmt(walls):
    return f"{min(walls):.2f} s (median {statistics.median(walls):.2f}, first {walls[0]:.2f})"


def willans(car):
    """``car`` (an ICE) with a Willans engine of 5.026 L, 30 % brake efficiency at its torque
    curve's maximum power (the LMP3's: 440 N m at 6800 rpm, 313 kW)."""
    import dataclasses

    import numpy as np

    from olap.vehicle.chain import RPM, WillansEngine

    pt = car.powertrain
    power = np.asarray(pt.torque) * np.asarray(pt.rpm) * RPM
    k = int(np.argmax(power))
    engine = WillansEngine.from_brake_efficiency(5.026e-3, pt.engine_efficiency, power[k],
                                                 pt.rpm[k])
    return dataclasses.replace(car, powertrain=dataclasses.replace(pt, engine_map=engine))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--vehicle", default=str(ROOT / "problems" / "vehicles" /
                                             "electric_prototype.toml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=None,
                    help="Pareto worker processes (default: olap.planning's choice)")
    ap.add_argument("--willans", action="store_true",
                    help="an ICE car's engine as a Willans line (fuel cut on overrun)")
    args = ap.parse_args()
    if not SPA.exists():
        sys.exit(f"bench_planning: {SPA} not found (needs ../shared/tracks)")
    car = olap.Vehicle.from_toml(args.vehicle)
    if args.willans:
        car = willans(car)
    tr = olap.Track.from_csv(SPA, ds=args.ds)
    front, walls = timed(lambda: pareto(tr, car, workers=args.workers), args.repeat)
    its = [pt.lap.iterations for pt in front.points]
    print(f"Pareto front, Spa, ds = {args.ds} m, {car.name}: {fmt(walls)} for "
          f"{len(front.points)} points (incl. QSS and the unconstrained OCP; iterations "
          f"{front.unconstrained.iterations} unconstrained, {its[1:]} budgets)")
    print(front.table())
    qss = olap.solve_qss(tr, car)
    ocp = LapOCP(tr, car)
    lap, w_one = timed(lambda: ocp.solve(car, warm_start=qss), args.repeat)
    pb = Problem(name="spa", track=tr, vehicle=car)
    g, w_grad = timed(lambda: pb.gradients(warm_start=qss), args.repeat)
    print(f"\none OCP solve {fmt(w_one)} ({lap.iterations} it); gradients of "
          f"{len(g.parameters)} parameters {fmt(w_grad)} ({g.lap.iterations} it + "
          f"{g.wall_time:.2f} s sensitivities): {min(w_grad) / min(w_one):.2f} x "
          f"(first {w_grad[0] / min(w_one):.2f} x)")
    print(g.table())


if __name__ == "__main__":
    main()
