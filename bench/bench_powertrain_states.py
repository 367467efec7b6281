"""The powertrain states (issue 33, docs/powertrain_states.md) on TUM mintime's car with its
published powertrain (problems/vehicles/mintime_car_powertrain.toml) at Berlin 2018, free
line, 3 m: one lap (its time, final SOC, peak temperatures, wall time), then a 10-lap stint
whose laps carry the states (olap.planning.carried) from a cold start (the file's 30 degC) and
from a hot one (HOT), both from SOC_START. `python bench/bench_powertrain_states.py [laps]`;
needs the catalogue's Berlin (`olap tracks seed ../shared/tracks` offline)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import olap
from olap.lap.states import state_summary
from olap.planning.carried import carried_stint
from olap.problem import Problem

ROOT = Path(__file__).resolve().parents[1]
C = 273.15
SOC_START = 0.9  # the stint's (the file's 0.4 holds 16 kWh: about 5.8 laps)
HOT = {"T_machine": C + 100.0, "T_inverter": C + 80.0, "T_coolant_drive": C + 80.0,
       "T_battery": C + 45.0, "T_coolant_battery": C + 40.0}


def main(laps=10):
    problem = Problem.from_toml(ROOT / "problems" / "mintime_berlin_powertrain.toml")
    track, car = problem.track, problem.vehicle
    t0 = time.perf_counter()
    lap = olap.solve_ocp(track, car, line="free")
    print(f"one lap: {lap.time:.3f} s, {lap.iterations} it, {time.perf_counter() - t0:.1f} s "
          f"wall (the warm start's twin OCP included)")
    for what, value, limit, unit, held in state_summary(lap):
        print(f"  {what:<24} {value:9.4f} {unit:<5} limit {limit}  {'held' if held else 'NO'}")
    for name, extra in (("cold", {}), ("hot", HOT)):
        t0 = time.perf_counter()

        def show(row):
            print(f"  lap {row[0]}: {row[1]:.3f} s, end "
                  + ", ".join(f"{k} {v - (0 if k == 'soc' else C):.4g}" for k, v in row[3].items())
                  + f", binding: {', '.join(row[4]) or '-'}", flush=True)

        print(f"\n{laps}-lap stint, {name} start:", flush=True)
        try:
            st = carried_stint(track, car, laps=laps, line="free",
                               start={"soc": SOC_START, **extra}, progress=show)
        except olap.SolverError as err:
            print(f"  stopped: {err}")
            st = err.partial
        print(f"({time.perf_counter() - t0:.0f} s wall)")
        if st.laps:
            print(st.table())


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
