"""What a first and a later call cost: fresh processes (the median of --repeat runs each), the
disk caches warm (numba's kernel cache, olap's table cache) and, for the two-track cars, cold
(an empty OLAP_CACHE_DIR: the tables computed).

    python bench/bench_first_call.py [--repeat 3]

Rows: ``import olap``; ``olap solve`` on the default problem (the CLI, wall clock of the whole
process), with the caches warm and with every cache cold (an empty OLAP_CACHE_DIR and
NUMBA_CACHE_DIR: a fresh install's first call); in one process the first QSS lap (Estoril) of the point mass and of the two-track
LMP3, and of an F1 car mapped from the figures of TUM's laptime-simulation (F1_Shanghai: 733 kg
+ 50 kg fuel, 687 kW, c_w A 1.56, c_z A 2.20 + 2.68 m2, mu 1.65/1.95 front/rear, ideal
brakes), split into imports, the car's grip tables and the kernel, and a second lap.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

F1_TOML = """[vehicle]
model = "two_track"
name = "F1 (TUM laptime-simulation F1_Shanghai figures)"
mass = 783.0
width = 2.0
[vehicle.chassis]
wheelbase = 3.6
cog_height = 0.335
front_weight_fraction = 0.4533
track_front = 1.6
track_rear = 1.6
roll_stiffness_front_fraction = 0.5
[vehicle.aero]
cda = 1.56
cla = 4.88
rho = 1.18
front_downforce_fraction = 0.4508
[vehicle.tyre]
frr = 0.03
fz0 = 3000.0
pdx1 = 1.65
pdx2 = -0.15
pdy1 = 1.85
pdy2 = -0.15
[vehicle.tyre.rear]
pdx1 = 1.95
pdy1 = 2.15
[vehicle.powertrain]
type = "power"
max_power = 687000.0
driven = "rear"
[vehicle.brakes]
front_fraction = "ideal"
"""

FIRST_QSS = """
import json, sys, time
t0 = time.perf_counter()
import olap
from olap.qss.tables import kernel_tables
t1 = time.perf_counter()
car = olap.load_vehicle(sys.argv[1])
track = olap.Track.from_toml(sys.argv[2])
t2 = time.perf_counter()
if hasattr(car, "chassis"):
    kernel_tables(car, float(car.speed_cap))
t3 = time.perf_counter()
olap.solve_qss(track, car)
t4 = time.perf_counter()
olap.solve_qss(track, car)
t5 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "tables": t3 - t2, "first": t4 - t3, "second": t5 - t4,
                  "beyond_imports": t4 - t2}))
"""


def run(args, env=None):
    t0 = time.perf_counter()
    out = subprocess.run(args, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        sys.exit(f"bench_first_call: {' '.join(map(str, args))} failed:\n{out.stderr}")
    return wall, out.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        f1 = Path(tmp) / "f1_two_track.toml"
        f1.write_text(F1_TOML)
        walls = [run([PY, "-c", "import olap"])[0] for _ in range(args.repeat)]
        print(f"{'import olap':<46}{statistics.median(walls):>8.2f} s")
        out = Path(tmp) / "out"
        olap_cli = [PY, "-m", "olap.cli", "solve", "--out", str(out)]
        run(olap_cli)  # numba's cache and the tables written once
        walls = [run(olap_cli)[0] for _ in range(args.repeat)]
        print(f"{'olap solve (default problem, whole process)':<46}{statistics.median(walls):>8.2f}"
              f" s")
        cold = []  # every cache olap and numba write empty: a fresh install's first call
        for k in range(args.repeat):
            e = dict(env, OLAP_CACHE_DIR=str(Path(tmp) / f"solve-cold{k}"),
                     NUMBA_CACHE_DIR=str(Path(tmp) / f"numba-cold{k}"))
            cold.append(run(olap_cli, env=e)[0])
        print(f"{'  the same, every cache cold':<46}{statistics.median(cold):>8.2f} s")
        print(f"\n{'first QSS in a fresh process (Estoril)':<40}{'cache':>6}{'imports':>9}"
              f"{'tables':>8}{'first':>8}{'beyond':>8}{'second':>9}   (s)")
        track = ROOT / "tracks" / "estoril.toml"
        cars = [("point mass LMP3", ROOT / "problems" / "vehicles" / "lmp3.toml"),
                ("two-track LMP3", ROOT / "problems" / "vehicles" / "lmp3_two_track.toml"),
                ("two-track F1 (TUM figures)", f1)]
        for label, car in cars:
            for cache in ("warm", "cold"):
                if cache == "cold" and label.startswith("point"):
                    continue
                rows = []
                for k in range(args.repeat):
                    e = dict(env)
                    if cache == "cold":
                        e["OLAP_CACHE_DIR"] = str(Path(tmp) / f"cold{k}-{len(label)}")
                    else:
                        run([PY, "-c", FIRST_QSS, str(car), str(track)], env=e)  # fill it
                    rows.append(json.loads(run([PY, "-c", FIRST_QSS, str(car), str(track)],
                                               env=e)[1]))
                med = {key: statistics.median(r[key] for r in rows) for key in rows[0]}
                print(f"{label:<40}{cache:>6}{med['import']:>9.2f}{med['tables']:>8.2f}"
                      f"{med['first']:>8.2f}{med['beyond_imports']:>8.2f}"
                      f"{1e3 * med['second']:>7.1f}ms", flush=True)


if __name__ == "__main__":
    main()
