"""QSS wall time on Spa (../shared/tracks/Spa.csv) at ds = 5, 2, 1 m, track building excluded:
min and median of repeated runs of ``solve_qss`` (the kernel's passes, the car's tables, which
are cached per car, and the lap's post-processing), the compiled kernel's passes alone, the
pure-Python fallback, the lap's energy through the car's loss chain (``olap.energy``, min), and
what a sweep's variant costs: a new car (another mass), its QSS lap and its energy (the mean of
40 variants, the best of 3 sets); for the point mass and the two-track LMP3.

    python bench/bench_qss.py [--repeat 50] [--cars lmp3 lmp3_two_track]
    valgrind --tool=callgrind python bench/bench_qss.py --kernel-calls 25 [--cars lmp3]

``--kernel-calls N`` only runs the compiled passes N times on Spa at the first --ds (1 m by
default there) and prints nothing: two callgrind runs (N = 25 and 5) differ by 20 calls'
instructions, a count other processes on the machine do not disturb.

Timings on a shared 2-core machine vary by tens of per cent; the minimum is the load-independent
figure (``valgrind --tool=callgrind`` counts the kernel's instructions, see the README).
"""
import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import olap
from olap import qss as _qss
from olap.lap import segment_grade

ROOT = Path(__file__).resolve().parents[1]
SPA = ROOT.parent / "shared" / "tracks" / "Spa.csv"


def run_times(fn, repeat):
    """(min, median) wall time [s] of ``fn`` over ``repeat`` calls after one warm-up call
    (numba's cache load, the car's tables)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def median_time(fn, repeat):
    """The median wall time [s] of ``fn`` over ``repeat`` calls after a warm-up call."""
    return run_times(fn, repeat)[1]


def kernel_call(track, car):
    """The compiled forward/reverse passes of ``solve_qss`` alone, its inputs prepared once."""
    M = track.n_segments if track.closed else track.n_segments + 1
    kappa = np.ascontiguousarray(track.kappa[:M], dtype=float)
    cap = car.speed_cap
    model, grip, FD = _qss.vehicle_tables(car, cap)
    vapex = np.ascontiguousarray(_qss.apex_speeds(car, kappa, model, grip, cap), dtype=float)
    kd, cseg = car.resistance_coeffs(segment_grade(track))
    args = (kappa, np.ascontiguousarray(cseg, dtype=float), vapex,
            np.ascontiguousarray(np.diff(track.s)), float(kd), float(car.mass_long),
            float(car.mass), _qss.TABLE_DV, grip, FD, bool(track.closed),
            float(track.start_speed or 0.0), _qss.MAX_LAPS)
    kernel = _qss._kernel(True, model)
    return lambda: kernel(*args)


def variant_time(track, car, count=40, sets=3):
    """The mean wall time [s] of a sweep variant (a new car of another mass, its QSS lap and
    its energy) over ``count`` variants, the best of ``sets`` sets (each its own masses)."""
    best = float("inf")
    for k in range(sets):
        cars = [car.with_params({"mass": car.mass * (1.0 + 1e-3 * (k * count + j + 1))})
                for j in range(count)]
        t0 = time.perf_counter()
        for c in cars:
            olap.energy(olap.solve_qss(track, c), c)
        best = min(best, (time.perf_counter() - t0) / count)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--cars", nargs="+", default=["lmp3", "lmp3_two_track"])
    ap.add_argument("--ds", nargs="+", type=float, default=None)
    ap.add_argument("--kernel-calls", type=int, default=0)
    args = ap.parse_args()
    if not SPA.exists():
        sys.exit(f"bench_qss: {SPA} not found (needs ../shared/tracks)")
    if args.kernel_calls:
        car = olap.load_vehicle(ROOT / "problems" / "vehicles" / f"{args.cars[0]}.toml")
        call = kernel_call(olap.Track.from_csv(SPA, ds=(args.ds or [1.0])[0]), car)
        call()  # loaded (or compiled) before the counted calls
        for _ in range(args.kernel_calls):
            call()
        return
    args.ds = args.ds or [5.0, 2.0, 1.0]
    print(f"{'car':<16}{'ds (m)':>7}{'nodes':>7}{'solve min':>11}{'median':>9}"
          f"{'kernel min':>12}{'median':>9}{'python':>9}{'energy':>8}{'variant':>9}"
          f"{'lap time':>11}   (ms)")
    for name in args.cars:
        car = olap.load_vehicle(ROOT / "problems" / "vehicles" / f"{name}.toml")
        for ds in args.ds:
            tr = olap.Track.from_csv(SPA, ds=ds)
            s_min, s_med = run_times(lambda: olap.solve_qss(tr, car, use_numba=True),
                                     args.repeat)
            k_min, k_med = run_times(kernel_call(tr, car), args.repeat)
            t_py = median_time(lambda: olap.solve_qss(tr, car, use_numba=False),
                               max(3, args.repeat // 10))
            lap = olap.solve_qss(tr, car)
            e_min, _ = run_times(lambda: olap.energy(lap, car), args.repeat)
            t_var = variant_time(tr, car)
            print(f"{name:<16}{ds:>7.1f}{tr.n_segments:>7d}{s_min * 1e3:>11.2f}"
                  f"{s_med * 1e3:>9.2f}{k_min * 1e3:>12.2f}{k_med * 1e3:>9.2f}"
                  f"{t_py * 1e3:>9.0f}{e_min * 1e3:>8.2f}{t_var * 1e3:>9.2f}"
                  f"{olap.format_time(lap.time):>11}", flush=True)


if __name__ == "__main__":
    main()
