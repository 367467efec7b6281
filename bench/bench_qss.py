"""QSS wall time on Spa (../shared/tracks/Spa.csv) at ds = 5, 2, 1 m: median of repeated runs,
track building excluded; numba kernel and pure-Python fallback.

    python bench/bench_qss.py [--repeat 20]
"""
import argparse
import statistics
import sys
import time
from pathlib import Path

import olap

ROOT = Path(__file__).resolve().parents[1]
SPA = ROOT.parent / "shared" / "tracks" / "Spa.csv"


def median_time(fn, repeat):
    fn()  # warm-up (numba compile / cache load)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    if not SPA.exists():
        sys.exit(f"bench_qss: {SPA} not found (needs ../shared/tracks)")
    car = olap.Vehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3.toml")
    print(f"{'ds (m)':>7} {'nodes':>7} {'numba (ms)':>11} {'python (ms)':>12} {'lap time':>10}")
    for ds in (5.0, 2.0, 1.0):
        tr = olap.Track.from_csv(SPA, ds=ds)
        t_nb = median_time(lambda: olap.solve_qss(tr, car), args.repeat)
        t_py = median_time(lambda: olap.solve_qss(tr, car, use_numba=False),
                           max(3, args.repeat // 5))
        lap = olap.solve_qss(tr, car)
        print(f"{ds:>7.1f} {tr.n_segments:>7d} {t_nb * 1e3:>11.2f} {t_py * 1e3:>12.1f} "
              f"{olap.format_time(lap.time):>10}")


if __name__ == "__main__":
    main()
