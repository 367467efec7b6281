"""The two-track car against its point mass (issue 8): lap times and solver wall times, QSS and
OCP (fixed and free line), on the authored Estoril and on real circuits (../shared/tracks).

    python bench/bench_two_track.py [--tracks estoril Spa Norisring] [--ds 2] [--repeat 20]
                                    [--ocp-repeat 5]
                                    [--vehicle problems/vehicles/lmp3_two_track.toml]
                                    [--set chassis.roll_stiffness_front_fraction=0.45 ...]

The point mass is ``TwoTrackVehicle.to_point_mass()``: the same mass, aero, powertrain and
(front) tyre, so the difference is load transfer, the driven wheels and the brake balance.
QSS times are medians of --repeat runs (the envelope tables built once per car, excluded, and
timed on their own); OCP times are the medians of --ocp-repeat identical solves from the QSS
warm start, the two cars in turn, after one solve each that is not counted (the process's
first-solve costs; build excluded, timed on its own).
The last column is the two-track time over the point-mass time.
"""
import argparse
import sys
import time
from pathlib import Path

import olap
from olap.ocp import LapOCP
from olap.qss.tables import qss_tables
from olap.vehicle.two_track import TwoTrackVehicle, build_envelope

from bench_qss import median_time  # run as a script: bench/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
TRACKS = ROOT.parent / "shared" / "tracks"
PAPER = {"estoril": ("1:31.507 point mass, 1:39.6 RaceLap 4-wheel, 1:38.295 real lap")}


def load_track(name, ds):
    if name == "estoril":
        return olap.Track.from_toml(ROOT / "tracks" / "estoril.toml", ds=ds)
    return olap.Track.from_csv(TRACKS / f"{name}.csv", ds=ds)


def parse_set(items):
    out = {}
    for item in items:
        key, _, val = item.partition("=")
        try:
            out[key] = float(val)
        except ValueError:
            out[key] = val
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracks", nargs="+", default=["estoril", "Spa", "Norisring"])
    ap.add_argument("--ds", nargs="+", type=float, default=[2.0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--lines", nargs="+", default=["fixed", "free"])
    ap.add_argument("--ocp-repeat", type=int, default=5)
    ap.add_argument("--vehicle", default=str(ROOT / "problems" / "vehicles" /
                                             "lmp3_two_track.toml"))
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="change vehicle parameters, e.g. chassis.cog_height=0.35")
    args = ap.parse_args()
    if any(t != "estoril" for t in args.tracks) and not TRACKS.exists():
        sys.exit(f"bench_two_track: {TRACKS} not found (needs ../shared/tracks)")
    car = TwoTrackVehicle.from_toml(args.vehicle).with_params(parse_set(args.set))
    pm = car.to_point_mass()
    build_envelope(car, 4, 4)
    t0 = time.perf_counter()
    build_envelope(car, 30, 40)
    t_env = time.perf_counter() - t0
    t0 = time.perf_counter()
    qss_tables(car, car.speed_cap)
    t_tab = time.perf_counter() - t0
    print(f"{car.name}: envelope 30 x 40 built in {t_env:.3f} s; QSS tables "
          f"(exact solve, {car.speed_cap * 3.6:.0f} km/h) in {t_tab:.2f} s; "
          f"inner wheel limits: {car.inner_wheel_limits}, slides before lift: "
          f"{car.slides_before_lift}")
    head = (f"{'track':<10}{'ds':>4} {'solver':<10}{'point mass':>11}{'two-track':>11}"
            f"{'gap':>8}{'pm time':>10}{'tt time':>10}{'it pm/tt':>10}{'x':>6}  status")
    print(head)
    for name in args.tracks:
        for ds in args.ds:
            tr = load_track(name, ds)
            q = {}
            for key, c in (("pm", pm), ("tt", car)):
                q[key] = olap.solve_qss(tr, c)
                q[key + "_t"] = median_time(lambda c=c: olap.solve_qss(tr, c, use_numba=True),
                                            args.repeat)  # the compiled kernel, once loaded
            print(f"{name:<10}{ds:>4g} {'QSS':<10}{olap.format_time(q['pm'].time):>11}"
                  f"{olap.format_time(q['tt'].time):>11}"
                  f"{100 * (q['tt'].time / q['pm'].time - 1):>+7.2f}%"
                  f"{q['pm_t'] * 1e3:>8.1f}ms{q['tt_t'] * 1e3:>8.1f}ms{'':>10}"
                  f"{q['tt_t'] / q['pm_t']:>6.2f}  {q['pm'].status}/{q['tt'].status}",
                  flush=True)
            for line in args.lines:
                ocps, builds, laps = {}, {}, {"pm": [], "tt": []}
                for key, c in (("pm", pm), ("tt", car)):
                    t0 = time.perf_counter()
                    ocps[key] = LapOCP(tr, c, line=line)
                    builds[key] = time.perf_counter() - t0
                    ocps[key].solve(c, warm_start=q[key])  # the first pays one-off costs
                # the same solves repeated, the two cars in turn (the machine's drift hits
                # both): the median time
                for _ in range(args.ocp_repeat):
                    for key, c in (("pm", pm), ("tt", car)):
                        laps[key].append(ocps[key].solve(c, warm_start=q[key]))
                res = {key: (sorted(laps[key], key=lambda x: x.solve_time)[len(laps[key]) // 2],
                             builds[key]) for key in laps}
                a, b = res["pm"][0], res["tt"][0]
                print(f"{name:<10}{ds:>4g} {'OCP ' + line:<10}{olap.format_time(a.time):>11}"
                      f"{olap.format_time(b.time):>11}{100 * (b.time / a.time - 1):>+7.2f}%"
                      f"{a.solve_time:>9.2f}s{b.solve_time:>9.2f}s"
                      f"{a.iterations:>5d}/{b.iterations:<4d}{b.solve_time / a.solve_time:>6.2f}"
                      f"  {a.status}/{b.status} (build {res['pm'][1]:.2f}/{res['tt'][1]:.2f} s)",
                      flush=True)
            if name in PAPER:
                print(f"{'':<15}paper (Estoril, LMP3): {PAPER[name]}")


if __name__ == "__main__":
    main()
