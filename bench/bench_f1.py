"""fastest-lap's F1 car on fastest-lap's Catalunya (issue 32): olap's optimal lap of the
Perantoni-Limebeer 2014 car (problems/vehicles/f1_limebeer2014.toml, the dynamic two-track car
with the simple Pacejka tyre) on the free line of the flat catalunya.xml (4634 m), against
fastest-lap's own optimal lap of the same car on the same file, over a range of mesh steps:
olap's lap, fastest-lap's, the difference, the solve time (the quasi-static twin's warm start,
the build and the solve: what `olap solve` spends) and IPOPT's iterations.

fastest-lap's lap: 77.791438 s, its src/test/applications/data/
f1_optimal_laptime_catalunya_discrete.xml at commit 0660208 (test Catalunya_discrete of
src/test/applications/f1_optimal_laptime_test.cpp: database/tracks/catalunya/catalunya.xml, 500
points, roll and pitch inertias 0, no boost). Skipped when ../shared is missing.

    python bench/bench_f1.py [--ds 4 6 8 9.268 12]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import olap
from olap.ocp import LapOCP, cached_build
from olap.ocp.lap_ocp import default_warm_start
from olap.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
TRACK = ROOT.parent / "shared" / "tracks" / "fastest-lap" / "catalunya.xml"
CAR = ROOT / "problems" / "vehicles" / "f1_limebeer2014.toml"
FASTEST_LAP = 77.791438  # s, f1_optimal_laptime_catalunya_discrete.xml (commit 0660208)
DS = (4.0, 6.0, 8.0, 9.268, 12.0)  # 9.268 m: fastest-lap's own 500 points


def run(ds: float) -> dict:
    """olap's lap at step ds [m]: lap time [s], the time to solve it [s] (twin, build, solve),
    IPOPT's iterations of the dynamic solve, its status."""
    track = olap.Track.from_xml(TRACK, ds=ds)
    car = load_vehicle(CAR)
    cached_build.cache_clear()
    t0 = time.perf_counter()
    twin = default_warm_start(track, car, "free")
    lap = LapOCP(track, car, line="free").solve(car, warm_start=twin)
    return dict(ds=ds, nodes=len(track.s) - 1, lap=lap.time, seconds=time.perf_counter() - t0,
                iterations=lap.iterations, status=lap.status)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ds", nargs="+", type=float, default=list(DS))
    args = ap.parse_args(argv)
    if not TRACK.exists():
        print(f"{TRACK} not found: skipped")
        return
    print(f"{'ds m':>7}{'nodes':>7}{'olap s':>10}{'fastest-lap s':>15}{'delta':>9}"
          f"{'solve s':>9}{'iter':>6}  status")
    for ds in args.ds:
        r = run(ds)
        delta = 100.0 * (r["lap"] / FASTEST_LAP - 1.0)
        print(f"{r['ds']:>7g}{r['nodes']:>7}{r['lap']:>10.3f}{FASTEST_LAP:>15.3f}"
              f"{delta:>+8.2f}%{r['seconds']:>9.2f}{r['iterations']:>6}  {r['status']}",
              flush=True)


if __name__ == "__main__":
    main()
