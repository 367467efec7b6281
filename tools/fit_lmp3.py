#!/usr/bin/env python3
"""Fit the bundled LMP3's grip scale and drag area to the seed paper's real Estoril lap.

The two-track car (problems/vehicles/lmp3_two_track.toml) on the free racing line (the OCP), at
the problem's step, is fitted to the lap time 1:38.295 and the top speed 257 km/h; one grip
scale ties lambda_mux and lambda_muy on both axles. The fitted values go into the two-track
file (with the fit record at its top) and into the point mass (problems/vehicles/lmp3.toml),
which carries the same tyre and aero data. Average speed (153.2 km/h = 4.182 km / 98.295 s)
follows from the time; the fuel (2 L per lap) is reported, not fitted.

Usage:  python tools/fit_lmp3.py [--ds 2] [--dry-run]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import olap  # noqa: E402
from olap.util.fileio import write_text_atomic  # noqa: E402
from olap.calibration import set_toml_value  # noqa: E402
from olap.measured import MeasuredLap  # noqa: E402
from olap.problem import Problem  # noqa: E402

PROBLEM = ROOT / "problems" / "lmp3_estoril_two_track.toml"
TWO_TRACK = ROOT / "problems" / "vehicles" / "lmp3_two_track.toml"
POINT_MASS = ROOT / "problems" / "vehicles" / "lmp3.toml"
PARAMETERS = ["tyre.lambda_mux+tyre.lambda_muy", "aero.cda"]
# the authored starting values (the file's comments): the fit starts from these, not from the
# file's last fit, so the record shows what was fitted from what
START = {"tyre_front.lambda_mux": 1.0, "tyre_rear.lambda_mux": 1.0,
         "tyre_front.lambda_muy": 1.0, "tyre_rear.lambda_muy": 1.0, "aero.cda": 1.1}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=None, help="step (default: the problem's)")
    ap.add_argument("--dry-run", action="store_true", help="fit and print, write nothing")
    args = ap.parse_args()
    pb = Problem.from_toml(PROBLEM, ds=args.ds)
    real = MeasuredLap.from_figures(98.295, avg_speed_kmh=153.2, top_speed_kmh=257.0,
                                    fuel_litres=2.0,
                                    name="the paper's real lap (AD03, Estoril test day)")
    t0 = time.perf_counter()
    res = olap.fit(pb.track, pb.vehicle.with_params(START), real, parameters=PARAMETERS,
                   targets=["time", "top_speed"], method="ocp", line="free",
                   progress=lambda n, c: print(f"  evaluation {n}: cost {c:.4g} "
                                               f"({time.perf_counter() - t0:.0f} s)", flush=True))
    print(res.table())
    if not res.success:
        raise SystemExit(f"fit failed: {res.message}")
    if args.dry_run:
        return
    res.to_toml(TWO_TRACK, PROBLEM)
    text = POINT_MASS.read_text()
    grip = res.vehicle.get("tyre_front.lambda_muy")
    for key in ("lambda_mux", "lambda_muy"):
        text = set_toml_value(text, "vehicle.tyre", key, grip)
    text = set_toml_value(text, "vehicle.aero", "cda", res.vehicle.get("aero.cda"))
    write_text_atomic(POINT_MASS, text)
    olap.load_vehicle(POINT_MASS)  # it still loads
    print(f"wrote {TWO_TRACK.relative_to(ROOT)} and {POINT_MASS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
