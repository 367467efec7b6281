#!/usr/bin/env python3
"""How model complexity changes lap time and energy: the point mass, the quasi-static
two-track car and the dynamic two-track car of one vehicle file (``car.simpler_model()`` walked
down from the dynamic car), each on the free racing line (OCP), side by side.

    python bench/model_complexity.py [--ds 5] [--tracks estoril berlin spa norisring]

Cases: Estoril (bundled) with the LMP3 (problems/vehicles/lmp3_dynamic.toml; its quasi-static
twin is lmp3_two_track.toml's car, its point mass lmp3.toml's), Berlin 2018 with TUM mintime's
car (mintime_car.toml, at mintime's own 3 m step unless --ds is given), and with the LMP3 Spa
(7 km, fast and aero-bound: long straights and high-speed sweepers, where lateral load transfer
at speed matters) and Norisring (2.3 km, stop-and-go: hairpins and straights, where traction
out of slow corners and the brake balance matter) from ../shared/tracks (or
$OLAP_SHARED_TRACKS). Monza is notebook 03's circuit. A case whose file is missing is skipped
with a message (exit 0).

Per tier: lap time, gap to the dynamic car, top and minimum speed, wheel (traction) energy,
store energy (kWh; litres for an ICE car), the traction energy's split (olap.lap.energy: inertia,
aero, rolling, grade, and a dynamic lap's tyre cornering drag and brakes, its braking while it
drives), IPOPT iterations, IPOPT time (lap.solve_time) and the wall time of the whole
``solve_ocp`` call (its QSS warm start, NLP build and, for the dynamic car, the optimal lap of
its quasi-static twin it starts from, which lap.solve_time leaves out).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import olap  # noqa: E402
from olap.problem import bundled_dir  # noqa: E402
from olap.vehicle import load_vehicle  # noqa: E402

SHARED_TRACKS = Path(os.environ.get("OLAP_SHARED_TRACKS") or ROOT.parent / "shared" / "tracks")
LABELS = {"point_mass": "point mass", "two_track": "two-track", "dynamic": "dynamic"}
SPLIT = ("inertia", "aero", "rolling", "grade", "tyre", "brakes")

# key: (name, track file (bundled "tracks/..." or relative to the shared track folder),
#       vehicle file in problems/vehicles, default ds [m],
#       reference (lap time [s], store energy [kWh] or None, source) or None)
CASES = {
    "estoril": ("Estoril", "tracks/estoril.toml", "lmp3_dynamic.toml", 5.0,
                (98.295, 19.22, "real LMP3 lap, seed paper: 2 L of fuel")),
    "berlin": ("Berlin 2018", "extra/berlin_2018.csv", "mintime_car.toml", 3.0,
               (85.864, None, "TUM mintime, its own dynamic two-track car")),
    "spa": ("Spa", "Spa.csv", "lmp3_dynamic.toml", 5.0, None),
    "norisring": ("Norisring", "Norisring.csv", "lmp3_dynamic.toml", 5.0, None),
}


def track_file(key: str) -> Path:
    """The file of case ``key``'s track: bundled, or in the shared track folder."""
    rel = CASES[key][1]
    if rel.startswith("tracks/"):
        return bundled_dir("tracks") / rel.removeprefix("tracks/")
    return SHARED_TRACKS / rel


def load_case(key: str, ds: float | None = None):
    """(track, dynamic car) of case ``key`` at step ``ds`` (default: the case's own).
    FileNotFoundError when its track file is absent."""
    _, _, vehicle, ds_default, _ = CASES[key]
    path = track_file(key)
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found")
    ds = ds or ds_default
    reader = olap.Track.from_toml if path.suffix == ".toml" else olap.Track.from_csv
    return reader(path, ds=ds), load_vehicle(bundled_dir("problems") / "vehicles" / vehicle)


def tiers(car) -> list:
    """The car and its simpler models, simplest first (point mass, two-track, dynamic)."""
    out = []
    while car is not None:
        out.insert(0, car)
        car = car.simpler_model()
    return out


def run_tiers(track, car, line: str = "free") -> list:
    """Each tier's optimal lap: [(car, lap, wall time of the whole solve_ocp call [s])]."""
    out = []
    for c in tiers(car):
        t0 = time.perf_counter()
        lap = olap.solve_ocp(track, c, line=line)
        out.append((c, lap, time.perf_counter() - t0))
    return out


def summary_rows(results) -> list:
    """One dict per tier of ``run_tiers``' results: the table's numbers (SI, kWh, km/h)."""
    ref = results[-1][1].time  # the most detailed model: the dynamic car
    rows = []
    for c, lap, wall in results:
        e = olap.energy(lap)
        frac = e.fractions("traction")
        rows.append(dict(model=LABELS.get(c.model, c.model), time=lap.time,
                         gap=100 * (lap.time / ref - 1), top=lap.top_speed * 3.6,
                         vmin=lap.min_speed * 3.6, wheel=e.traction_kwh, store=e.store_kwh,
                         litres=e.fuel_litres, split={k: frac.get(k) for k in SPLIT},
                         it=lap.iterations, ipopt=lap.solve_time, wall=wall,
                         status=lap.status, success=lap.success))
    return rows


def format_table(rows, track_name: str = "", header: bool = True) -> str:
    """The rows of ``summary_rows`` as a fixed-width text table."""
    lines = []
    if header:
        lines.append(f"{'track':<12}{'model':<11}{'lap s':>9}{'gap %':>7}{'top':>7}{'min':>6}"
                     f"{'wheel':>7}{'store':>7}{'L':>6}  "
                     + "".join(f"{k:>8}" for k in SPLIT)
                     + f"{'it':>5}{'ipopt s':>8}{'wall s':>8}  status")
        lines.append(f"{'':<12}{'':<11}{'':>9}{'':>7}{'km/h':>7}{'km/h':>6}{'kWh':>7}"
                     f"{'kWh':>7}{'':>6}  {'split of the traction energy, %':^48}")
    for r in rows:
        split = "".join(f"{'-':>8}" if r["split"][k] is None else f"{100 * r['split'][k]:8.1f}"
                        for k in SPLIT)
        litres = f"{r['litres']:6.2f}" if r["litres"] is not None else f"{'-':>6}"
        lines.append(f"{track_name:<12}{r['model']:<11}{r['time']:9.3f}{r['gap']:+7.2f}"
                     f"{r['top']:7.1f}{r['vmin']:6.1f}{r['wheel']:7.2f}{r['store']:7.2f}"
                     f"{litres}  {split}{r['it']:5d}{r['ipopt']:8.2f}{r['wall']:8.2f}"
                     f"  {r['status']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=None,
                    help="step [m] for every case (default: 5, Berlin 3 as mintime)")
    ap.add_argument("--tracks", nargs="+", default=list(CASES), choices=list(CASES),
                    metavar="CASE", help=f"cases among {', '.join(CASES)}")
    args = ap.parse_args(argv)
    print("free racing line (OCP); gap to the dynamic car; wall: the whole solve_ocp call",
          flush=True)
    first, failed, t_all = True, [], time.perf_counter()
    for key in args.tracks:
        name, _, vehicle, _, reference = CASES[key]
        try:
            track, car = load_case(key, args.ds)
        except FileNotFoundError as exc:
            print(f"SKIPPED {name}: {exc} (needs the shared track folder beside the "
                  f"repository, or OLAP_SHARED_TRACKS)", flush=True)
            continue
        rows = summary_rows(run_tiers(track, car))
        if not first:
            print()
        print(f"{name}, {vehicle}, ds = {track.ds:.2f} m, {track.length:.0f} m")
        print(format_table(rows, name, header=True))
        if reference is not None:
            t_ref, store_ref, source = reference
            print(f"{'':<12}reference ({source}): {t_ref:.3f} s, the dynamic car "
                  f"{100 * (rows[-1]['time'] / t_ref - 1):+.2f} %"
                  + (f"; store {store_ref:.2f} kWh, the dynamic car "
                     f"{100 * (rows[-1]['store'] / store_ref - 1):+.1f} %" if store_ref else ""))
        sys.stdout.flush()
        failed += [f"{name} {r['model']}: {r['status']}" for r in rows if not r["success"]]
        first = False
    print(f"\ntotal {time.perf_counter() - t_all:.1f} s")
    if failed:
        print("FAILED solves: " + "; ".join(failed))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
