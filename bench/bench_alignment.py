#!/usr/bin/env python3
"""Alignment of logs to the track (olap.calibration.alignment) and the fits on them: a hidden LMP3
(three parameters 3-4 % off the shipped car), lapped by the QSS, logged by
olap.synthetic.synthetic_log (15 Hz, 1 km/h speed and 1.5 m GPS noise) with the beacon at 5 places
along the lap, both directions, the distance 1 % long or short; fitted with the alignment estimated
(align='auto') and with it switched off (align='none'). Prints, per log: the errors of the start
[m] and of the distance scale, the largest parameter error [%], the speed residual over its sigma,
the wall time, and with the alignment off the status and residual ratio.
Circuits: Estoril (bundled) and those of ../shared/tracks named (skipped when missing).

Usage:  python bench/bench_alignment.py [--circuits estoril Monza] [--ds 4]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import olap  # noqa: E402
from olap.calibration.alignment import reversed_track  # noqa: E402
from olap.measured import MeasuredLap  # noqa: E402
from olap.problem import Problem  # noqa: E402
from olap.qss import solve_qss  # noqa: E402
from olap.synthetic import synthetic_log  # noqa: E402

SHARED = ROOT.parent / "shared" / "tracks"
FACTORS = {"tyre.lambda_muy": 1.04, "aero.cda": 0.96, "powertrain.torque_factor": 1.03}
STARTS = (0.07, 0.26, 0.45, 0.63, 0.86)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--circuits", nargs="+", default=["estoril", "Monza"])
    ap.add_argument("--ds", type=float, default=4.0)
    args = ap.parse_args()
    # the logs are driven on the centre line and fitted on it: the warning is moot here
    warnings.filterwarnings("ignore", message="fit on the track's centre line")
    pb = Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=args.ds)
    car = pb.vehicle
    hidden = car.with_params({n: car.get(n) * f for n, f in FACTORS.items()})
    print(f"{'circuit':<10}{'start m':>9}{'dir':>5}{'scale':>7}{'shift err m':>13}"
          f"{'scale err':>11}{'max par err %':>15}{'RMS/sigma':>11}{'time s':>8}"
          f"{'  align none':<14}{'RMS/sigma':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        for where in args.circuits:
            if where == "estoril":
                track = pb.track
            elif (SHARED / f"{where}.csv").exists():
                track = olap.Track.from_csv(SHARED / f"{where}.csv", ds=args.ds)
            else:
                print(f"{where}: not in {SHARED}, skipped")
                continue
            solve_qss(track, car)  # warm: numba
            for rev in (False, True):
                lap = solve_qss(reversed_track(track) if rev else track, hidden)
                for k, frac in enumerate(STARTS):
                    start, scale = frac * lap.length, 1.01 if (k + rev) % 2 else 0.99
                    path = Path(tmp) / "log.csv"
                    synthetic_log(lap, path, fmt=("aim", "motec", "csv")[k % 3], start=start,
                                  distance_scale=scale, seed=k)
                    m = MeasuredLap.from_csv(path)
                    truth = (track.length - start) % track.length if rev else start
                    t0 = time.perf_counter()
                    res = olap.fit(track, car, m, parameters=list(FACTORS), method="qss")
                    wall = time.perf_counter() - t0
                    off = olap.fit(track, car, m, parameters=list(FACTORS), method="qss",
                                   align="none")
                    d = (res.shift - truth + track.length / 2) % track.length - track.length / 2
                    err = max(abs(res.values[n] / hidden.get(n) - 1) for n in FACTORS) * 100
                    print(f"{where:<10}{start:>9.0f}{'rev' if rev else 'fwd':>5}{scale:>7.2f}"
                          f"{d:>+13.3f}{res.scale * scale - 1:>+11.1e}{err:>15.3f}"
                          f"{res.goodness['noise_ratio']['speed']:>11.3f}{wall:>8.2f}"
                          f"  {off.status:<12}{off.goodness['noise_ratio']['speed']:>10.1f}"
                          + ("" if res.success and res.reversed is rev else "  FAILED"))


if __name__ == "__main__":
    main()
