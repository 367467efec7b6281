"""fastest-lap's F1 car on fastest-lap's Catalunya (issue 32): olap's optimal lap of the
Perantoni-Limebeer 2014 car (problems/vehicles/f1_limebeer2014.toml, the dynamic two-track car
with the simple Pacejka tyre) on the free line of three roads: the 3D catalunya_3d.xml, the same
file flattened (``Track.from_xml(path, flatten=True)``: elevation and banking ignored, the fair
flat road) and the flat catalunya.xml (4634 m, another fit of the circuit's edges), over a range
of mesh steps. Per road and step: olap's lap, fastest-lap's own lap of the same car on the same
file and the difference, IPOPT's iterations (the quasi-static twin's warm start + the dynamic
solve), and what the solve costs (the twin's warm start, the build and the solve: what `olap
solve` spends), CPU (process_time) and wall time, the best of ``--repeat`` (the NLPs rebuilt
each time, their native code cached on disk). Then issue 32's criterion: the 3D solve <= 15 s
and <= 1.3x the flattened road's (CPU: the machine is shared, wall times carry its load).

fastest-lap's laps (its repository at commit 0660208, src/test/applications/data/):
77.791438 s on catalunya.xml (f1_optimal_laptime_catalunya_discrete.xml, test
Catalunya_discrete: 500 points, roll and pitch inertias 0, no boost) and 77.383 s on
catalunya_3d.xml (f1_optimal_laptime_catalunya_3d.xml, test Catalunya_3d). Skipped when
../shared is missing.

    python bench/bench_f1.py [--ds 2 3 4 5 8] [--roads 3d flat 2d] [--repeat 3]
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
SHARED = ROOT.parent / "shared" / "tracks" / "fastest-lap"
CAR = ROOT / "problems" / "vehicles" / "f1_limebeer2014.toml"
# road: (file, flattened, fastest-lap's lap [s] of the same car on that file, or None)
ROADS = {"3d": ("catalunya_3d.xml", False, 77.383),
         "flat": ("catalunya_3d.xml", True, None),
         "2d": ("catalunya.xml", False, 77.791438)}
DS = (2.0, 3.0, 4.0, 5.0, 8.0)
LIMIT_S, LIMIT_RATIO = 15.0, 1.3  # issue 32: the 3D solve's cost, and against the flat road's


def run(road: str, ds: float, repeat: int = 1) -> dict:
    """olap's lap on ``road`` (a ROADS key) at step ds [m]: lap time [s], the twin's and the
    dynamic solve's IPOPT iterations, CPU and wall time [s] of the whole solve (twin, build,
    solve; the best of ``repeat``), its status."""
    name, flatten, _ = ROADS[road]
    track = olap.Track.from_xml(SHARED / name, ds=ds, flatten=flatten)
    car = load_vehicle(CAR)
    cpu, wall = [], []
    for _ in range(repeat):
        cached_build.cache_clear()
        c0, t0 = time.process_time(), time.perf_counter()
        twin = default_warm_start(track, car, "free")
        lap = LapOCP(track, car, line="free").solve(car, warm_start=twin)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    return dict(road=road, ds=ds, nodes=len(track.s) - 1, lap=lap.time, cpu=min(cpu),
                wall=min(wall), twin_it=twin.iterations, iterations=lap.iterations,
                status=lap.status)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ds", nargs="+", type=float, default=list(DS))
    ap.add_argument("--roads", nargs="+", choices=list(ROADS), default=list(ROADS))
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    if not (SHARED / "catalunya_3d.xml").exists():
        print(f"{SHARED} not found: skipped")
        return
    print(f"F1 car, free line; solve = twin + build + solve, best of {args.repeat}")
    print(f"{'road':<6}{'ds m':>6}{'nodes':>7}{'olap s':>9}{'f-l s':>9}{'delta':>8}"
          f"{'it twin':>8}{'dyn':>5}{'CPU s':>7}{'wall s':>8}  status")
    results = {}
    for ds in args.ds:
        for road in args.roads:
            r = results[road, ds] = run(road, ds, args.repeat)
            ref = ROADS[road][2]
            fl = f"{ref:9.3f}{100.0 * (r['lap'] / ref - 1.0):+7.2f}%" if ref else f"{'-':>9}{'-':>8}"
            print(f"{road:<6}{ds:>6g}{r['nodes']:>7}{r['lap']:>9.3f}{fl}{r['twin_it']:>8}"
                  f"{r['iterations']:>5}{r['cpu']:>7.2f}{r['wall']:>8.2f}  {r['status']}",
                  flush=True)
    for ds in args.ds:
        if ("3d", ds) not in results:
            continue
        r3 = results["3d", ds]
        line = f"criterion at {ds:g} m: 3D {r3['cpu']:.2f} s CPU ({r3['wall']:.2f} s wall), " \
               f"<= {LIMIT_S:g} s: {'yes' if r3['cpu'] <= LIMIT_S else 'NO'}"
        for road, label in (("flat", "flattened"), ("2d", "catalunya.xml")):
            if (road, ds) in results:
                ratio = r3["cpu"] / results[road, ds]["cpu"]
                line += f"; 3D / {label} {ratio:.2f}x CPU"
                if road == "flat":
                    line += f" (<= {LIMIT_RATIO:g}: {'yes' if ratio <= LIMIT_RATIO else 'NO'})"
        if ("2d", ds) in results:
            line += f"; 3D - 2D lap {r3['lap'] - results['2d', ds]['lap']:+.3f} s"
        print(line)


if __name__ == "__main__":
    main()
