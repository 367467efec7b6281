"""Minimum-time OCP on real circuits (../shared/tracks): nodes, IPOPT iterations, build and
solve time, lap time against the QSS, for ds = 5 and 2 m, fixed and free line.

    python bench/bench_ocp.py [--tracks Spa Monza Budapest] [--ds 5 2] [--lines fixed free]
"""
import argparse
import sys
import time
from pathlib import Path

import olap
from olap.ocp import LapOCP, _build

ROOT = Path(__file__).resolve().parents[1]
TRACKS = ROOT.parent / "shared" / "tracks"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracks", nargs="+", default=["Spa", "Monza", "Budapest"])
    ap.add_argument("--ds", nargs="+", type=float, default=[5.0, 2.0])
    ap.add_argument("--lines", nargs="+", default=["fixed", "free"])
    ap.add_argument("--problem", default=str(ROOT / "problems" / "vehicles" / "lmp3.toml"))
    args = ap.parse_args()
    if not TRACKS.exists():
        sys.exit(f"bench_ocp: {TRACKS} not found (needs ../shared/tracks)")
    car = olap.Vehicle.from_toml(args.problem)
    print(f"{'track':<12}{'ds':>4}{'line':>7}{'nodes':>7}{'iter':>6}{'build s':>9}{'solve s':>9}"
          f"{'total s':>9}{'OCP':>10}{'QSS':>10}{'vs QSS':>9}  status")
    for name in args.tracks:
        for ds in args.ds:
            tr = olap.Track.from_csv(TRACKS / f"{name}.csv", ds=ds)
            qss = olap.solve_qss(tr, car)
            for line in args.lines:
                _build.cache_clear()
                t0 = time.perf_counter()
                ocp = LapOCP(tr, car, line=line)
                tb = time.perf_counter() - t0
                t0 = time.perf_counter()
                lap = ocp.solve(warm_start=qss)
                ts = time.perf_counter() - t0
                print(f"{name:<12}{ds:>4g}{line:>7}{tr.n_segments:>7d}{lap.iterations:>6d}"
                      f"{tb:>9.2f}{ts:>9.2f}{tb + ts:>9.2f}{olap.format_time(lap.time):>10}"
                      f"{olap.format_time(qss.time):>10}{100 * (lap.time / qss.time - 1):>+8.2f}%"
                      f"  {lap.status}", flush=True)


if __name__ == "__main__":
    main()
