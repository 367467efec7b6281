"""Stint planning speed: the 20-lap LMP3 stint at Estoril (problems/lmp3_estoril_stint.toml:
28 L, fuel burn-off, 0.2 %/lap grip decay, two safety-car laps) at ds = 5 m, planned
``--repeat`` times, each in a fresh process (imports, the NLP builds and the numba kernel's
load included in the process, the plan's own wall time measured by ``olap.stint``). Prints one
row per run and the minimum and median; with ``--compare`` also the two baselines (equal energy
per lap, flat out until empty). The issue's target: the plan in <= 60 s on a 2-core machine.

    python bench/bench_stint.py [--repeat 3] [--ds 5] [--laps 20] [--compare]
                                [--problem problems/lmp3_estoril_stint.toml]
"""
import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, sys, time
t0 = time.perf_counter()
import olap
from olap.planning.stint import settings_from
from olap.problem import Problem
from types import SimpleNamespace
problem = Problem.from_toml(sys.argv[1], ds=float(sys.argv[2]), stint=True)
args = SimpleNamespace(laps=int(sys.argv[3]), energy=None, fuel=None, fuel_density=None,
                       grip_decay=None, fixed_time=[], speed_cap=[])
kw = settings_from(args, problem.stint_table, problem.vehicle, sys.argv[1])
t1 = time.perf_counter()
st = problem.stint(compare=sys.argv[4] == "1", **kw)
out = {"plan_s": st.wall_time, "load_s": t1 - t0, "solves": st.solves,
       "success": st.success, "total_s": st.total_time, "energy_kWh": st.total_energy / 3.6e6,
       "nu": st.nu * 3.6e6, "spread": st.marginal_spread,
       "fixed_point": [len(h) for h in st.history],
       "baselines": {n: (b.total_time if b.success else None) for n, b in st.baselines.items()}}
print(json.dumps(out))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--problem", default=str(ROOT / "problems" / "lmp3_estoril_stint.toml"))
    ap.add_argument("--ds", type=float, default=5.0)
    ap.add_argument("--laps", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--compare", action="store_true", help="also the baselines")
    args = ap.parse_args()
    print(f"stint plan: {Path(args.problem).name}, {args.laps} laps, ds = {args.ds} m"
          f"{', with the baselines' if args.compare else ''}; {args.repeat} fresh processes")
    print(f"{'run':>4}{'plan s':>9}{'load s':>8}{'solves':>8}{'total time s':>14}"
          f"{'energy kWh':>12}{'nu s/kWh':>10}{'spread %':>10}  baselines")
    rows = []
    for k in range(args.repeat):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", CHILD, args.problem, str(args.ds),
                               str(args.laps), "1" if args.compare else "0"],
                              capture_output=True, text=True, cwd=ROOT)
        if proc.returncode != 0:
            sys.exit(f"bench_stint: run {k + 1} failed:\n{proc.stderr.strip()}")
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append(r)
        total = r["total_s"]
        base = ", ".join(f"{n} " + ("-" if t is None else f"{t - total:+.3f} s")
                         for n, t in r["baselines"].items())
        print(f"{k + 1:>4}{r['plan_s']:>9.2f}{r['load_s']:>8.2f}{r['solves']:>8}"
              f"{r['total_s']:>14.3f}{r['energy_kWh']:>12.3f}{r['nu']:>10.4f}"
              f"{100 * r['spread']:>10.2f}  {base or '-'}   (process {time.perf_counter() - t0:.1f} s"
              f"{'' if r['success'] else ', FAILED'})")
    times = [r["plan_s"] for r in rows]
    print(f"plan wall time: min {min(times):.2f} s, median {statistics.median(times):.2f} s "
          f"over {len(times)} runs (target <= 60 s)")


if __name__ == "__main__":
    main()
