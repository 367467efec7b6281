"""Minimum-time OCP on real circuits (../shared/tracks): nodes, IPOPT iterations, build and
solve time, lap time against the QSS, for ds = 5 and 2 m, fixed and free line.

    python bench/bench_ocp.py [--tracks Spa Monza Budapest] [--ds 5 2] [--lines fixed free]
                              [--vehicle problems/vehicles/lmp3.toml] [--power 310]
                              [--repeat 3] [--threads 1]
    python bench/bench_ocp.py --scaling [--ds 8 4 2 1 0.5] [--models point_mass two_track]

``--power KW`` swaps the car's powertrain for a power-limited one of that many kW (the issue's
"power" car); ``--repeat`` solves each problem that many times (the first solve of each
problem shape builds the NLP; the table gives the minimum and the median of the solves, the
build apart). ``--scaling``: Spa at ds = 8, 4, 2, 1, 0.5 m for both lines and both car models
(the LMP3 and its two-track version): build and solve time, iterations, time per iteration and
per iteration and node, and IPOPT's own CPU split between the linear solver (MUMPS) and the
function evaluations; a cost that grows linearly with the nodes keeps the last columns flat.
Timings on a shared 2-core machine vary by tens of per cent: compare minima, and IPOPT's CPU
times, which other processes disturb less than the wall clock. ``OLAP_NATIVE=0`` times CasADi's
virtual machine instead of the compiled segment functions (olap.ocp.native; the first solve of
a problem shape the machine has not seen compiles them, ~0.5-2 s, in its build time).
"""
import argparse
import dataclasses
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

import olap
from olap.ocp import MAP_THREADS, LapOCP, _build
from olap.vehicle.powertrain import PowerLimited

ROOT = Path(__file__).resolve().parents[1]
TRACKS = ROOT.parent / "shared" / "tracks"
MODELS = {"point_mass": "lmp3.toml", "two_track": "lmp3_two_track.toml"}


def load_car(path, power_kw=None):
    car = olap.load_vehicle(path)
    if power_kw:
        car = dataclasses.replace(car, powertrain=PowerLimited(max_power=1e3 * power_kw))
    return car


def timed_solve(ocp, car, warm, stats=False):
    """(lap, wall [s], IPOPT CPU seconds {total, linear, functions} or None)."""
    opts, path = {}, None
    if stats:
        fd, path = tempfile.mkstemp(suffix=".ipopt.txt")
        os.close(fd)
        opts = {"print_timing_statistics": "yes", "output_file": path, "file_print_level": 3}
    t0 = time.perf_counter()
    lap = ocp.solve(car, warm_start=warm, ipopt=opts)
    wall = time.perf_counter() - t0
    cpu = None
    if path:
        text = Path(path).read_text()
        os.unlink(path)

        def grab(label):
            m = re.findall(rf"{label}\.+:\s+([\d.]+)", text)
            return float(m[-1]) if m else float("nan")

        cpu = {"total": grab("OverallAlgorithm"), "linear": grab("PDSystemSolverTotal"),
               "functions": grab("Function Evaluations")}
    return lap, wall, cpu


def native_line():
    """Which code evaluates the segment functions (olap.ocp.native; OLAP_NATIVE=0: the
    virtual machine, the reference)."""
    from olap.ocp import native

    if native.enabled():
        return f"segment functions: native code ({native.compiler()[1] or native.compiler()[0]})"
    return "segment functions: CasADi's SX virtual machine"


def table(args):
    car = load_car(args.vehicle, args.power)
    print(native_line())
    print(f"car: {car.name}" + (f" with a {args.power:g} kW power-limited powertrain"
                                if args.power else "") + f"; {args.threads} thread(s)")
    print(f"{'track':<12}{'ds':>4}{'line':>7}{'nodes':>7}{'iter':>6}{'build s':>9}"
          f"{'solve min':>10}{'median':>8}{'total s':>9}{'OCP':>10}{'QSS':>10}{'vs QSS':>9}"
          f"  status")
    for name in args.tracks:
        for ds in args.ds:
            tr = olap.Track.from_csv(TRACKS / f"{name}.csv", ds=ds)
            qss = olap.solve_qss(tr, car)
            for line in args.lines:
                _build.cache_clear()
                t0 = time.perf_counter()
                ocp = LapOCP(tr, car, line=line, threads=args.threads)
                tb = time.perf_counter() - t0
                walls = []
                for _ in range(args.repeat):
                    lap, wall, _ = timed_solve(ocp, car, qss)
                    walls.append(wall)
                ts = min(walls)
                print(f"{name:<12}{ds:>4g}{line:>7}{tr.n_segments:>7d}{lap.iterations:>6d}"
                      f"{tb:>9.2f}{ts:>10.2f}{statistics.median(walls):>8.2f}{tb + ts:>9.2f}"
                      f"{olap.format_time(lap.time):>10}{olap.format_time(qss.time):>10}"
                      f"{100 * (lap.time / qss.time - 1):>+8.2f}%  {lap.status}", flush=True)


def scaling(args):
    print(native_line())
    spa = TRACKS / "Spa.csv"
    print("Spa; build and solve wall [s], IPOPT CPU [s]: total, linear solver, functions; "
          "per iteration [ms] and per iteration and node [us]")
    print(f"{'model':<11}{'line':<6}{'ds':>5}{'nodes':>7}{'build':>7}{'solve':>7}{'iter':>5}"
          f"{'cpu':>7}{'lin':>7}{'fun':>7}{'ms/it':>7}{'us/it/node':>11}  status")
    for model in args.models:
        car = load_car(ROOT / "problems" / "vehicles" / MODELS[model], args.power)
        for line in args.lines:
            for ds in args.ds:
                tr = olap.Track.from_csv(spa, ds=ds)
                qss = olap.solve_qss(tr, car)
                _build.cache_clear()
                t0 = time.perf_counter()
                ocp = LapOCP(tr, car, line=line, threads=args.threads)
                tb = time.perf_counter() - t0
                best = None
                for _ in range(args.repeat):
                    lap, wall, cpu = timed_solve(ocp, car, qss, stats=True)
                    if best is None or cpu["total"] < best[2]["total"]:
                        best = (lap, wall, cpu)
                lap, wall, cpu = best
                it = max(lap.iterations, 1)
                n = tr.n_segments
                print(f"{model:<11}{line:<6}{ds:>5g}{n:>7d}{tb:>7.2f}{wall:>7.2f}"
                      f"{lap.iterations:>5d}{cpu['total']:>7.2f}{cpu['linear']:>7.2f}"
                      f"{cpu['functions']:>7.2f}{1e3 * wall / it:>7.1f}"
                      f"{1e6 * wall / it / n:>11.2f}  {lap.status}", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracks", nargs="+", default=["Spa", "Monza", "Budapest"])
    ap.add_argument("--ds", nargs="+", type=float)
    ap.add_argument("--lines", nargs="+", default=["fixed", "free"])
    ap.add_argument("--vehicle", "--problem", dest="vehicle",
                    default=str(ROOT / "problems" / "vehicles" / "lmp3.toml"))
    ap.add_argument("--power", type=float, help="kW: a power-limited powertrain instead")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--threads", type=int, default=MAP_THREADS)
    ap.add_argument("--scaling", action="store_true")
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
    args = ap.parse_args()
    if not TRACKS.exists():
        sys.exit(f"bench_ocp: {TRACKS} not found (needs ../shared/tracks)")
    if args.scaling:
        args.ds = args.ds or [8.0, 4.0, 2.0, 1.0, 0.5]
        scaling(args)
    else:
        args.ds = args.ds or [5.0, 2.0]
        table(args)


if __name__ == "__main__":
    main()
