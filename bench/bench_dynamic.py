"""The dynamic two-track car's optimal laps (issue 17): build and solve time, IPOPT iterations
and time per iteration, against its quasi-static twin (its warm start) and a reference.

Cases: TUM mintime's car on Berlin 2018 at its own 3 m step (mintime: 85.864 s in 6.8-7.6 min
on this machine, ../shared/reference/mintime-car.md), the LMP3 on Spa at 2 m and on Estoril at
2 m, all on the free line. Cases whose ../shared files are missing are skipped.

    python bench/bench_dynamic.py [--cases berlin spa estoril]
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
SHARED = ROOT.parent / "shared" / "tracks"
VEH = ROOT / "problems" / "vehicles"
CASES = {
    "berlin": ("Berlin 2018, mintime car", SHARED / "extra" / "berlin_2018.csv", 3.0,
               VEH / "mintime_car.toml", 85.864),
    "spa": ("Spa, LMP3", SHARED / "Spa.csv", 2.0, VEH / "lmp3_dynamic.toml", None),
    "estoril": ("Estoril, LMP3", ROOT / "tracks" / "estoril.toml", 2.0,
                VEH / "lmp3_dynamic.toml", 98.295),
}


def run(label, path, ds, vehicle, ref):
    if not path.exists():
        print(f"{label}: {path} not found, skipped")
        return
    track = olap.Track.from_csv(path, ds=ds) if path.suffix == ".csv" else \
        olap.Track.from_toml(path, ds=ds)
    car = load_vehicle(vehicle)
    cached_build.cache_clear()
    t0 = time.perf_counter()
    twin = default_warm_start(track, car, "free")  # the quasi-static twin's optimal lap
    t1 = time.perf_counter()
    ocp = LapOCP(track, car, line="free")
    t2 = time.perf_counter()
    lap = ocp.solve(car, warm_start=twin)
    t3 = time.perf_counter()
    it = max(lap.iterations, 1)
    refs = f"{100 * (lap.time / ref - 1):+.2f} %" if ref else "-"
    print(f"{label:<26}{ds:>4g}{len(track.s) - 1:>7}{t1 - t0:>9.2f}{twin.time:>10.3f}"
          f"{t2 - t1:>8.2f}{t3 - t2:>8.2f}{lap.iterations:>6}{1e3 * (t3 - t2) / it:>8.0f}"
          f"{t3 - t1:>9.2f}{t3 - t0:>8.2f}{lap.time:>10.3f}{refs:>10}  {lap.status}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="+", choices=sorted(CASES), default=list(CASES))
    args = ap.parse_args(argv)
    print(f"{'case':<26}{'ds':>4}{'nodes':>7}{'twin s':>9}{'twin lap':>10}{'build':>8}"
          f"{'solve':>8}{'iter':>6}{'ms/it':>8}{'b+s s':>9}{'all s':>8}{'lap s':>10}"
          f"{'vs ref':>10}  status")
    for name in args.cases:
        run(*CASES[name])


if __name__ == "__main__":
    main()
