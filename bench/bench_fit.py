#!/usr/bin/env python3
"""Benchmark of olap.fit: 4 parameters of the LMP3 fitted to a synthetic 15 Hz log of a hidden
car (the shipped car with lambda_muy, cda, the torque factor and lambda_mux perturbed by
5-10 %; 1 km/h speed noise, 0.5 % distance error) at Estoril (4.18 km), with the QSS (fixed
line; Jacobian by forward differences) and the OCP (free line; Jacobian from the NLP's
parametric sensitivities). Prints evaluations, Jacobians, wall time and the recovery error.

Usage:  python bench/bench_fit.py [--ds 2] [--repeat 3] [--skip-ocp]
"""
from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import olap  # noqa: E402
from olap.calibration.alignment import path_distance  # noqa: E402
from olap.measured import MeasuredLap  # noqa: E402
from olap.ocp import LapOCP  # noqa: E402
from olap.problem import Problem  # noqa: E402
from olap.qss import solve_qss  # noqa: E402

FACTORS = {"tyre.lambda_muy": 1.08, "aero.cda": 0.92, "powertrain.torque_factor": 0.94,
           "tyre.lambda_mux": 0.90}


def synthetic_log(lap, dist, seed=0):
    rng = np.random.default_rng(seed)
    t = np.append(np.arange(0.0, lap.time, 1 / 15), lap.time)
    v = np.interp(t, lap.t, lap.v) + rng.normal(0, 1 / 3.6, len(t))
    return MeasuredLap.from_arrays(v, distance=np.interp(t, lap.t, dist) * 1.005, time=t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=3, help="QSS fits to time (the minimum is "
                    "shown; the OCP fit runs once)")
    ap.add_argument("--skip-ocp", action="store_true")
    args = ap.parse_args()
    # the QSS log is driven on the centre line and fitted on it: the fit's centre-line warning
    # is moot here
    warnings.filterwarnings("ignore", message="fit on the track's centre line")
    pb = Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=args.ds)
    car, track = pb.vehicle, pb.track
    hidden = car.with_params({n: car.get(n) * f for n, f in FACTORS.items()})
    rows = []
    lap = solve_qss(track, hidden)
    measured = synthetic_log(lap, np.asarray(lap.s))
    olap.fit(track, car, measured, parameters=list(FACTORS), method="qss")  # warm: numba
    walls = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = olap.fit(track, car, measured, parameters=list(FACTORS), method="qss")
        walls.append(time.perf_counter() - t0)
    rows.append(("qss", "fixed", res, min(walls)))
    if not args.skip_ocp:
        lap = LapOCP(track, hidden, line="free").solve(hidden)
        measured = synthetic_log(lap, path_distance(lap))
        t0 = time.perf_counter()
        res = olap.fit(track, car, measured, parameters=list(FACTORS), method="ocp",
                       line="free")
        rows.append(("ocp", "free", res, time.perf_counter() - t0))
    print(f"olap.fit, LMP3 at Estoril ({track.length / 1000:.2f} km, ds = {args.ds:g} m, "
          f"{track.n_segments} segments), 4 parameters, 15 Hz synthetic log")
    print(f"{'method':<8}{'line':<7}{'status':<11}{'evals':>6}{'jacs':>6}{'wall s':>9}"
          f"{'max |err| %':>13}{'RMS km/h':>10}")
    for method, line, res, wall in rows:
        err = max(abs(res.values[n] / hidden.get(n) - 1) for n in res.parameters) * 100
        rms = float(np.sqrt(np.mean(res.residuals["speed"] ** 2))) * 3.6
        print(f"{method:<8}{line:<7}{res.status:<11}{res.nfev:>6}{res.njev:>6}{wall:>9.2f}"
              f"{err:>13.3f}{rms:>10.3f}")


if __name__ == "__main__":
    main()
