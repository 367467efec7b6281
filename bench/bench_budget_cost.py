"""What an energy budget costs: budgets of the minimum-time lap's store energy, each solved
from that lap on the fixed line (Spa, ../shared/tracks/Spa.csv), with its iterations, budget
rounds and CPU (minimum of ``--repeat``), beside the minimum-time solve.

    python bench/bench_budget_cost.py [--vehicle problems/vehicles/lmp3.toml] [--ds 2]
                                      [--budgets 95 90 85 80] [--repeat 3] [--budget-of row]

CPU is ``process_time``; on a shared 2-core machine it varies by tens of per cent from one run
to the next, so compare iterations, or instructions: under callgrind with
``--toggle-collect='*OptimizeTNLP*' ... --budgets 90 --repeat 1`` the count is IPOPT's calls
(the minimum-time solve's and the budget's; docs/performance.md, "The loss chain's cost").
"""
import argparse
import sys
import time
from pathlib import Path

import olap
from olap.lap.energy import KWH, energy
from olap.ocp import LapOCP

ROOT = Path(__file__).resolve().parents[1]
SPA = ROOT.parent / "shared" / "tracks" / "Spa.csv"


def cpu(fn, repeat):
    """(last result, minimum CPU [s]) of ``repeat`` calls."""
    best, out = float("inf"), None
    for _ in range(repeat):
        c0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - c0)
    return out, best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vehicle", default=str(ROOT / "problems" / "vehicles" / "lmp3.toml"))
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--budgets", type=float, nargs="+", default=[95.0, 90.0, 85.0, 80.0],
                    help="per cent of the minimum-time lap's store energy")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--budget-of", choices=("lap", "row"), default="lap",
                    help="what a budget bounds: the lap's energy (with rounds) or the NLP's row")
    args = ap.parse_args()
    if not SPA.exists():
        sys.exit(f"bench_budget_cost: {SPA} not found (needs ../shared/tracks)")
    car = olap.Vehicle.from_toml(args.vehicle)
    track = olap.Track.from_csv(SPA, ds=args.ds)
    fastest, t_fast = cpu(lambda: LapOCP(track, car).solve(car), args.repeat)
    e0 = energy(fastest, car).store
    ocp = LapOCP(track, car, planning="budget", regularisation=1e-3)
    print(f"{car.name}, Spa, {args.ds:g} m, fixed line; minimum-time lap {fastest.time:.3f} s, "
          f"{e0 / KWH:.4f} kWh of store energy, {fastest.iterations} iterations, "
          f"{t_fast:.2f} s CPU")
    print(f"{'budget %':>8}  {'lap time s':>10}  {'iterations':>10}  {'rounds':>6}  "
          f"{'CPU s':>6}  {'ms / it':>7}  status")
    total = 0.0
    for pct in args.budgets:
        lap, t = cpu(lambda: ocp.solve(car, warm_start=fastest, energy_budget=pct / 100 * e0,
                                       budget_of=args.budget_of), args.repeat)
        total += t
        print(f"{pct:8.1f}  {lap.time:10.3f}  {lap.iterations:10d}  "
              f"{lap.info.get('budget_rounds', 0):6d}  {t:6.2f}  "
              f"{1e3 * t / max(lap.iterations, 1):7.1f}  {lap.status}")
    print(f"budgets: {total:.2f} s CPU in all")


if __name__ == "__main__":
    main()
