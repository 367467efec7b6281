#!/usr/bin/env python3
"""Which Estoril, and what its geometry's uncertainty does to the lap and the fuel.

The paper's case drives the authored segment table tracks/estoril.toml (straights and arcs
fitted by tools/fit_estoril.py to the GeoJSON outline pt-1972 of bacinger/f1-circuits, 82
vertices; the official 4182 m; authored elevation, 40 m range, and widths of 12-14 m; the
T9/T10 chicane authored, the outline being too coarse to show it). This script drives the same
LMP3, as the point mass and as the two-track car, on three geometries:

- the segment table as shipped (the default problem's track);
- the same table flat (every dz = 0): what the authored elevation does;
- the catalogue's GeoJSON outline itself (`--track Estoril`: pt-1972 fitted with a smoothing
  spline, 0.5 m RMS, flat, 12 m wide), the geometry the table was fitted to;

each by the QSS on the centre line and by the OCP on the free racing line: lap time, top
speed and fuel per lap (store energy through olap.lap.energy.energy, and litres), each with
its delta on the real lap (1:38.295, 257 km/h, 2 L; fuel compared in litres, what was
measured). Prints a markdown table.

Needs ../shared/tracks (the outline, seeded into a temporary catalogue cache when the user's
has no Estoril); without it the script says so and exits 0.

Usage:  python bench/geometry.py [--ds 2]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHARED = ROOT.parent / "shared" / "tracks"

import olap  # noqa: E402
from olap.lap.energy import energy  # noqa: E402

REAL = dict(time=98.295, top=257.0, fuel_l=2.0)  # paper section 3
CARS = (("point mass", ROOT / "problems" / "vehicles" / "lmp3.toml"),
        ("two-track", ROOT / "problems" / "vehicles" / "lmp3_two_track.toml"))


def segment_tracks(ds):
    """(name, Track) of the shipped segment table and of the same table flat."""
    path = ROOT / "tracks" / "estoril.toml"
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    shipped = olap.Track.from_toml(path, ds=ds)
    flat = [{k: v for k, v in seg.items() if k != "dz"} for seg in data["segment"]]
    opts = {k: data[k] for k in ("width", "start_x", "start_y", "start_heading") if k in data}
    return [("segment table (shipped)", shipped),
            ("segment table, flat", olap.Track.from_segments(flat, ds=ds, closed=True,
                                                             name="Estoril (flat)", **opts))]


def outline_track(ds):
    """The catalogue's Estoril (the GeoJSON outline), from the user's catalogue cache or
    seeded from ../shared/tracks into a temporary one; None without ../shared."""
    if not olap.tracks.is_cached("Estoril"):
        if not SHARED.is_dir():
            return None
        os.environ[olap.tracks.DIR_ENV] = tempfile.mkdtemp(prefix="olap-geometry-")
        olap.tracks.seed(SHARED)
    return olap.tracks.get("Estoril", ds=ds)


def pct(x, ref):
    return f"{100 * (x / ref - 1):+.1f} %"


def rows(tracks):
    out = []
    for gname, track in tracks:
        for cname, vfile in CARS:
            car = olap.load_vehicle(vfile)
            qss = olap.solve_qss(track, car)
            free = olap.solve_ocp(track, car, line="free", warm_start=qss)
            for lap in (qss, free):
                if not lap.success:
                    raise SystemExit(f"{gname}, {lap.label}: {lap.status}: {lap.message}")
                e = energy(lap, car)
                out.append((gname, f"{track.length:.0f}", lap.label, lap.time,
                            3.6 * lap.top_speed, e.store_kwh, e.fuel_litres))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=2.0, help="step [m] (default 2)")
    args = ap.parse_args()
    outline = outline_track(args.ds)
    if outline is None:
        print(f"bench/geometry.py: skipped: {SHARED} is missing (the GeoJSON outline)")
        return 0
    t0 = time.perf_counter()
    table = rows(segment_tracks(args.ds) + [("GeoJSON outline (`--track Estoril`)", outline)])
    print("| geometry | length m | lap | time | Δ time | top km/h | fuel kWh | fuel L | Δ fuel L |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| real lap (AD03 test, paper) | 4182 | | {olap.format_time(REAL['time'])} | | "
          f"{REAL['top']:.1f} | | {REAL['fuel_l']:.2f} | |")
    for gname, length, label, t, top, kwh, litres in table:
        print(f"| {gname} | {length} | {label} | {olap.format_time(t)} | {pct(t, REAL['time'])} "
              f"| {top:.1f} | {kwh:.2f} | {litres:.2f} | {pct(litres, REAL['fuel_l'])} |")
    print("\n| lap | flat vs shipped: Δ time | Δ fuel | outline vs shipped: Δ time | Δ fuel |")
    print("|---|---|---|---|---|")
    n = len(table) // 3
    for k in range(n):
        base, flat, geo = table[k], table[n + k], table[2 * n + k]
        print(f"| {base[2]} | {pct(flat[3], base[3])} | {pct(flat[5], base[5])} | "
              f"{pct(geo[3], base[3])} | {pct(geo[5], base[5])} |")
    print(f"\n(ds = {args.ds:g} m; {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
