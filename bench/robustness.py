"""Robustness of the minimum-time OCP on the real circuits (issue 7): does every solve converge,
with an honest status, and is a converged fixed-line lap never slower than the QSS (whose lap is a
feasible point of the same discretisation)?

For every circuit in ../shared/tracks/*.csv x ds x line: the QSS lap, then
``olap.solve_ocp(track, car, line=...)`` from the car's own warm start (its QSS lap; a dynamic
car's: its quasi-static twin's optimal lap, whose solve the wall time includes) with the bundled
LMP3. One row per run, and a summary of what did not converge.

    python bench/robustness.py [--tracks Spa Monza] [--ds 5 2] [--lines fixed free]
                               [--vehicle problems/vehicles/lmp3.toml]
"""
from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import olap
from olap.errors import OlapWarning
from olap.ocp.lap_ocp import default_warm_start
from olap.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
TRACKS = ROOT.parent / "shared" / "tracks"
SLOWER_TOL = 1e-4  # relative: a converged fixed-line OCP may not be slower than the QSS


def _row(cells):
    track, ds, line, conv, status, it, wall, ocp, qss, pct, notes = cells
    return (f"{track:<14}{ds:>4}  {line:<6}{conv:>9}  {status:<34}{it:>5}{wall:>8}{ocp:>10}"
            f"{qss:>10}{pct:>10}  {notes}")


HEAD = ("track", "ds", "line", "converged", "IPOPT status", "iter", "wall s", "OCP s",
        "QSS s", "vs QSS", "")


def run(name, path, ds, line, car):
    """One solve; returns a dict for the table and the summary."""
    rec = {"track": name, "ds": ds, "line": line, "success": False, "status": "", "iter": 0,
           "wall": 0.0, "ocp": float("nan"), "qss": float("nan"), "notes": []}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OlapWarning)  # Suzuka's bridge: noted below
            track = olap.Track.from_csv(path, ds=ds)
        if "crossings" in track.info:
            rec["notes"].append("crosses itself (bridge)")
        qss = olap.solve_qss(track, car)
        rec["qss"] = qss.time
        if not qss.success:
            rec["notes"].append(f"QSS {qss.status}")
        t0 = time.perf_counter()
        # the car's own start: its QSS lap (= qss), a dynamic car's quasi-static twin's OCP
        warm = default_warm_start(track, car, line)
        lap = olap.solve_ocp(track, car, line=line, warm_start=warm)
        rec["wall"] = time.perf_counter() - t0
    except olap.OlapError as exc:
        rec["status"] = f"{type(exc).__name__}"
        rec["notes"].append(str(exc))
        return rec
    rec.update(success=bool(lap.success), status=lap.status, iter=lap.iterations, ocp=lap.time)
    if lap.info.get("attempts", 1) > 1:
        rec["notes"].append(lap.message.removeprefix(f"IPOPT: {lap.status} "))
    # IPOPT's own verdict: olap.ocp turns a converged lap slower than its QSS warm start into
    # success=False, status 'slower_than_qss'; flag it either way
    ipopt_ok = lap.success or lap.status == "slower_than_qss"
    if ipopt_ok and line == "fixed" and car.qss_feasible_in_ocp \
            and lap.time > qss.time * (1 + SLOWER_TOL):
        rec["notes"].insert(0, "SLOWER THAN QSS")
    return rec


def _tag(r):
    return f"{r['track']} ds={r['ds']:g} {r['line']}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", nargs="+", default=None, help="circuit names (default: all)")
    ap.add_argument("--ds", nargs="+", type=float, default=[5.0, 2.0])
    ap.add_argument("--lines", nargs="+", choices=("fixed", "free"), default=["fixed", "free"])
    ap.add_argument("--vehicle", default=str(ROOT / "problems" / "vehicles" / "lmp3.toml"))
    args = ap.parse_args(argv)
    if not TRACKS.is_dir():
        print(f"robustness: {TRACKS} not found (needs ../shared/tracks); nothing to do")
        return 0
    paths = {p.stem: p for p in sorted(TRACKS.glob("*.csv"))}
    names = args.tracks or list(paths)
    unknown = [n for n in names if n not in paths]
    if unknown:
        print(f"robustness: unknown track(s) {', '.join(unknown)}; allowed: "
              f"{', '.join(paths)}", file=sys.stderr)
        return 2
    car = load_vehicle(args.vehicle)  # any vehicle model
    print(f"{len(names)} circuits x ds {args.ds} x {args.lines}, {car.name} "
          f"({Path(args.vehicle).name}), IPOPT defaults of olap.ocp")
    print(_row(HEAD))
    print("-" * len(_row(HEAD)))
    recs = []
    t_all = time.perf_counter()
    for name in names:
        for ds in args.ds:
            for line in args.lines:
                r = run(name, paths[name], ds, line, car)
                recs.append(r)
                pct = 100 * (r["ocp"] / r["qss"] - 1)
                print(_row((name, f"{ds:g}", line, "yes" if r["success"] else "NO",
                            r["status"], r["iter"], f"{r['wall']:.1f}", f"{r['ocp']:.3f}",
                            f"{r['qss']:.3f}", f"{pct:+.3f}%", "; ".join(r["notes"]))),
                      flush=True)
    ok = [r for r in recs if r["success"]]
    bad = [r for r in recs if not r["success"]]
    slower = [r for r in recs if "SLOWER THAN QSS" in r["notes"]]
    retried = [r for r in ok if any("attempt 1" in n for n in r["notes"])]
    print()
    print(f"summary: {len(ok)} of {len(recs)} runs converged "
          f"({time.perf_counter() - t_all:.0f} s in all)")
    for line in args.lines:
        for ds in args.ds:
            sub = [r for r in recs if r["line"] == line and r["ds"] == ds]
            if sub:
                print(f"  {line:5s} ds = {ds:g}: {sum(r['success'] for r in sub)}/{len(sub)} "
                      f"converged, {sum(r['iter'] for r in sub if r['success'])} iterations "
                      f"and {sum(r['wall'] for r in sub):.0f} s in all")
    if retried:
        print(f"  converged on the retry (adaptive barrier): "
              f"{', '.join(_tag(r) for r in retried)}")
    if slower:
        print(f"  SLOWER THAN QSS (IPOPT converged, fixed line, > {SLOWER_TOL:g} relative): "
              f"{', '.join(_tag(r) for r in slower)}")
    if bad:
        print("  not converged:")
        for r in bad:
            note = "; ".join(r["notes"])
            print(f"    {_tag(r)}: {r['status']}"
                  + (f" ({note})" if note else ""))
    else:
        print("  every run converged")
    return 0


if __name__ == "__main__":
    sys.exit(main())
