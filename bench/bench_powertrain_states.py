"""The powertrain states (issue 33, docs/powertrain_states.md) on TUM mintime's car with its
published powertrain (problems/vehicles/mintime_car_powertrain.toml) at Berlin 2018, free
line: one lap (its time, final SOC, peak temperatures, wall time), then a 10-lap stint
through ``olap.stint`` (a car with powertrain states: its laps carry them, each lap's OCP
from where the last ended, docs/stint.md) from a cold start (the file's 30 degC) and from a
hot one (HOT), both from SOC_START; the stint's table and totals as ``olap stint`` prints
them.

    python bench/bench_powertrain_states.py [--laps 10] [--ds 3] [--no-lap]

needs the catalogue's Berlin (`olap tracks seed ../shared/tracks` offline). ``--ds`` other
than the file's 3 m turns the problem's mesh check off (a coarse mesh: the test's 12 m)."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import olap
from olap.lap.states import state_summary
from olap.problem import Problem

ROOT = Path(__file__).resolve().parents[1]
C = 273.15
SOC_START = 0.9  # the stint's (the file's 0.4 holds 16 kWh: about 5.8 laps)
HOT = {"T_machine": C + 100.0, "T_inverter": C + 80.0, "T_coolant_drive": C + 80.0,
       "T_battery": C + 45.0, "T_coolant_battery": C + 40.0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=10)
    ap.add_argument("--ds", type=float, default=None, help="mesh step [m] (default: the "
                    "file's 3 m)")
    ap.add_argument("--no-lap", action="store_true", help="skip the single lap")
    args = ap.parse_args(argv)
    over = [] if args.ds is None else ["track.check_mesh=false"]
    problem = Problem.from_toml(ROOT / "problems" / "mintime_berlin_powertrain.toml",
                                ds=args.ds, overrides=over)
    track, car = problem.track, problem.vehicle
    print(f"{track.name}, ds = {track.ds:.2f} m, free line; {car.name}")
    if not args.no_lap:
        t0 = time.perf_counter()
        lap = olap.solve_ocp(track, car, line="free")
        print(f"one lap: {lap.time:.3f} s, {lap.iterations} it, "
              f"{time.perf_counter() - t0:.1f} s wall (the warm start's twin OCP included)")
        for what, value, limit, unit, held in state_summary(lap):
            print(f"  {what:<24} {value:9.4f} {unit:<5} limit {limit}  "
                  f"{'held' if held else 'NO'}")
    for name, extra in (("cold", {}), ("hot", HOT)):
        print(f"\n{args.laps}-lap stint, {name} start:", flush=True)
        st = problem.stint(laps=args.laps, start={"soc": SOC_START, **extra},
                           progress=lambda text: print(text, flush=True))
        print(f"({st.wall_time:.0f} s wall, {st.solves} OCP solves)")
        print(st.table())
        print(st.totals())


if __name__ == "__main__":
    main()
