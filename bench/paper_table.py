#!/usr/bin/env python3
"""The seed paper's study with the bundled (fitted) LMP3: the real lap, the paper's PMSim and
RaceLap, and olap's point mass and two-track car, each on the centre line (QSS and OCP) and on
the free racing line (OCP): lap time, top and average speed, wheel (traction) energy, fuel
energy, and the energy split (inertia / aero / rolling / grade of the traction energy).
Errors are (sim - real) / real. Prints a markdown table (the README's).

With ``--chain``: the loss chain's rows instead, the fuel per lap of every tier on the free
line (OCP; the centre-line QSS beside) against the real 2 L, the chain built up stage by stage
(the paper's constant 30 % and 9.6111 kWh/L; + the gasoline's heating value and density; + the
Willans engine; + the tyres' slip; + the cornering drag) and each loss's share of the fuel.
Nothing is fitted to fuel: every figure is the vehicle file's, cited there.

Usage:  python bench/paper_table.py [--ds 2] [--chain]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import olap  # noqa: E402
from olap.problem import Problem  # noqa: E402

REAL = dict(time=98.295, top=257.0)  # paper section 3
REAL_LITRES = 2.0  # L of fuel per lap, measured (the paper's 19.22 kWh: 2 L x 9.6111 kWh/L)
# paper Tables 1-2 and section 3.1-3.2 (average speeds: the paper's means over distance)
PAPER_KWH_PER_LITRE = 9.6111  # the paper's fuel figure (its ref. [9]): its kWh -> litres
PAPER = [("PMSim (paper: point mass, QSS)", 91.507, 267.6, 49.87 * 3.6, 6.62, 22.98,
          22.98 / PAPER_KWH_PER_LITRE, "73.2 / 24.7 / 2.2 / -"),
         ("RaceLap (paper: 4-wheel, QSS)", 99.588, 256.6, 46.59 * 3.6, 5.62, 19.51,
          19.51 / PAPER_KWH_PER_LITRE, "")]


def rows(ds):
    out = []
    for label, path in (("point mass", "lmp3_estoril.toml"),
                        ("two-track", "lmp3_estoril_two_track.toml")):
        pb = Problem.from_toml(ROOT / "problems" / path, ds=ds)
        qss = olap.solve_qss(pb.track, pb.vehicle)
        for how, lap in (("QSS, centre line", qss),
                         ("OCP, centre line", olap.solve_ocp(pb.track, pb.vehicle, line="fixed",
                                                             warm_start=qss)),
                         ("OCP, free line", olap.solve_ocp(pb.track, pb.vehicle, line="free",
                                                           warm_start=qss))):
            if not lap.success:
                raise SystemExit(f"{label} {how}: {lap.status}: {lap.message}")
            e = olap.energy(lap, pb.vehicle)
            split = " / ".join(f"{100 * x:.1f}" for x in e.fractions("traction").values())
            out.append((f"olap {label}, {how}", lap.time, lap.top_speed * 3.6,
                        lap.avg_speed * 3.6, e.traction_kwh, e.store_kwh, e.fuel_litres,
                        split))
    return out


TIERS = (("point mass", "lmp3_estoril.toml", None),
         ("two-track", "lmp3_estoril_two_track.toml", None),
         ("dynamic", "lmp3_estoril_two_track.toml", "vehicles/lmp3_dynamic.toml"))
STEPS = ("constant 30 % + 9.6111 kWh/L", "+ LHV fuel (43.2 MJ/kg, 745 kg/m3)",
         "+ Willans engine (VK50VE, Heywood fmep)", "+ tyre slip", "+ cornering drag")


def chain_steps(lap, car):
    """[(step, Energy)] of ``STEPS``: the chain built up on one lap."""
    from dataclasses import replace

    from olap.vehicle.powertrain import without_stages

    pt = car.powertrain
    const = without_stages(pt)
    lhv = replace(const, fuel=pt.fuel) if pt.fuel is not None else const
    cars = [replace(car, powertrain=p) for p in (const, lhv, pt)]
    es = [olap.energy(lap, c, tyre_losses=False) for c in cars]
    es += [olap.energy(lap, car, tyre_losses="slip"), olap.energy(lap, car)]
    return list(zip(STEPS, es))


def chain_rows(ds):
    """Per tier and lap (free-line OCP, centre-line QSS): the steps' litres and the full
    chain's balance shares."""
    out = []
    for label, path, vehicle in TIERS:
        pb = Problem.from_toml(ROOT / "problems" / path, ds=ds,
                               vehicle=None if vehicle is None else ROOT / "problems" / vehicle)
        qss = olap.solve_qss(pb.track, pb.vehicle)
        t0 = time.perf_counter()
        free = olap.solve_ocp(pb.track, pb.vehicle, line="free", warm_start=qss)
        if not free.success:
            raise SystemExit(f"{label} free line: {free.status}: {free.message}")
        for how, lap in (("OCP, free line", free), ("QSS, centre line", qss)):
            steps = chain_steps(lap, pb.vehicle)
            out.append((f"{label}, {how}", lap.time, steps))
        print(f"({label}: free line {time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return out


def print_chain(ds):
    table = chain_rows(ds)
    print("| lap | time | " + " | ".join(STEPS) + " |")
    print("|---|---|" + "---|" * len(STEPS))
    for name, t, steps in table:
        cells = [f"{e.fuel_litres:.3f} L ({pct(e.fuel_litres, REAL_LITRES)})" for _, e in steps]
        print(f"| {name} | {olap.format_time(t)} | " + " | ".join(cells) + " |")
    print(f"\nreal lap: {olap.format_time(REAL['time'])}, {REAL_LITRES} L\n")
    balances = [steps[-1][1].balance() for _, _, steps in table]
    keep = [k for k in range(len(balances[0].rows)) if any(b.rows[k][1] for b in balances)]
    items = [balances[0].rows[k][0] for k in keep]
    print("| lap (full chain) | " + " | ".join(items) + " | fuel kWh (LHV) |")
    print("|---|" + "---|" * (len(items) + 1))
    for (name, _, _), b in zip(table, balances):
        cells = [f"{b.rows[k][1] / 3.6e6:.2f} ({100 * b.rows[k][1] / b.store:.1f} %)"
                 for k in keep]
        print(f"| {name} | " + " | ".join(cells) + f" | {b.store / 3.6e6:.2f} |")


def pct(x, ref):
    return f"{100 * (x / ref - 1):+.1f} %"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=None)
    ap.add_argument("--chain", action="store_true", help="the loss chain's rows")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.chain:
        print_chain(args.ds)
        print(f"\n({time.perf_counter() - t0:.0f} s)")
        return
    table = PAPER + rows(args.ds)
    # fuel compared in litres, what was measured (each tool's kWh is on its own heating value:
    # the paper's 9.6111 kWh/L, olap's fuel stage, gasoline's LHV: 8.94 kWh/L)
    print("| lap | time | Δ time | top km/h | Δ top | avg km/h | wheel kWh | fuel kWh (L) "
          "| Δ fuel (L) | split % (inertia / aero / rolling / grade) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    print(f"| real lap (AD03 test, paper) | {olap.format_time(REAL['time'])} | | "
          f"{REAL['top']:.1f} | | 153.2 | | (2.00 L) | | |")
    for name, t, top, avg, wheel, fuel, litres, split in table:
        print(f"| {name} | {olap.format_time(t)} | {pct(t, REAL['time'])} | {top:.1f} | "
              f"{pct(top, REAL['top'])} | {avg:.1f} | {wheel:.2f} | {fuel:.2f} "
              f"({litres:.2f} L) | {pct(litres, REAL_LITRES)} | {split} |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
