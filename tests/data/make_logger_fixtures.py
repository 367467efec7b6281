"""Write the logger fixtures of tests/test_loggers.py: an AiM Race Studio and a MoTeC i2 CSV
export of two laps (with an out- and an in-lap) of the bundled LMP3 at Estoril, lapped by the
free-line OCP, through ``olap.synthetic.synthetic_log``; and estoril_logs.json, what they hold
(the crossing times, lap times, fastest lap, the line's length, the GPS origin), with
fixture_lmp3.toml, a copy of the car they were made from (the bundled car may be re-fitted
later; the fixtures' truth stays this one).

    .venv/bin/python tests/data/make_logger_fixtures.py

The fixtures are committed: the tests read them as a logger's files, without solving.
"""
from __future__ import annotations

import json
from pathlib import Path

import olap
from olap.problem import Problem
from olap.synthetic import synthetic_log

HERE = Path(__file__).resolve().parent
FIXTURES = {"aim": dict(rate_hz=10.0, seed=1), "motec": dict(rate_hz=12.5, seed=2)}


def main():
    car = HERE / "fixture_lmp3.toml"
    car.write_text((HERE.parents[1] / "problems" / "vehicles" / "lmp3.toml").read_text())
    problem = Problem.from_toml(HERE.parents[1] / "problems" / "lmp3_estoril.toml", ds=2.0,
                                vehicle=car)
    qss = olap.solve_qss(problem.track, problem.vehicle)
    lap = olap.solve_ocp(problem.track, problem.vehicle, line="free", warm_start=qss)
    if not lap.success:
        raise SystemExit(f"the OCP did not converge: {lap.status}")
    out = {"lap": {"track": "tracks/estoril.toml", "vehicle": "tests/data/fixture_lmp3.toml",
                   "ds_m": 2.0, "method": "ocp", "line": "free", "time_s": lap.time,
                   "path_length_m": lap.distance, "top_speed_kmh": lap.top_speed * 3.6}}
    for fmt, opts in FIXTURES.items():
        log = synthetic_log(lap, HERE / f"{fmt}_estoril.csv", fmt=fmt, laps=2,
                            venue="Estoril", vehicle="LMP3", **opts)
        out[fmt] = {"file": log.path.name, "rate_hz": log.rate_hz, "laps": 2,
                    "seed": opts["seed"], "speed_noise_kmh": 1.0, "gps_noise_m": 1.5,
                    "distance_scale": 1.005, "crossings_s": list(log.crossings),
                    "lap_times_s": list(log.lap_times), "fastest": log.fastest,
                    "line_length_m": log.lap_length, "origin_deg": list(log.origin),
                    "samples": log.samples}
        print(f"{log.path}: {log.path.stat().st_size / 1024:.0f} KB, {log.samples} samples")
    (HERE / "estoril_logs.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
