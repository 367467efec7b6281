"""The hybrid's figures (docs/powertrain_states.md, "Hybrid powertrain"): the LMDh-like car
(problems/vehicles/lmdh_hybrid.toml) at Estoril, the optimal deployment against a flat one of
the same energy (a deploy cap E / t_on: the energy spread evenly over the time on power), on
the centre line and the free line, and the QSS lap's rule-based deployment (olap.qss.deployment:
a flat deploy power and a harvest fraction, the largest the rules allow). `python
bench/bench_hybrid.py [--line fixed|free]`."""
from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

import numpy as np

import olap
from olap.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
LMDH = ROOT / "problems" / "vehicles" / "lmdh_hybrid.toml"


def row(name, lap, wall):
    ch = lap.channels
    soc = np.asarray(ch["soc"], float)
    e = float(np.asarray(ch["E_deploy_J"])[-1])
    n = len(lap.v) - 1
    v = np.asarray(lap.v, float)
    vm = 0.5 * (v[:-1] + v[1:])
    harvest = float(np.sum(np.asarray(ch["harvest_power_W"], float)[:n] * np.diff(lap.t)))
    peak = float((np.asarray(ch["deploy_N"], float)[:n] * vm).max())
    print(f"{name:<28} {lap.time:9.3f} s  {lap.iterations:4d} it  {wall:6.1f} s wall  "
          f"SOC {soc[0]:.4f} -> {soc[-1]:.4f} (min {soc.min():.4f})  deploy {e / 1e6:.4f} MJ  "
          f"harvest {harvest / 1e6:.4f} MJ  peak deploy {peak / 1e3:.1f} kW at the wheels")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--line", default="fixed")
    ap.add_argument("--ds", type=float, default=5.0)
    ap.add_argument("--soc-free", action="store_true",
                    help="no net-SOC rule: both laps may deploy all 0.9 MJ (the same energy)")
    a = ap.parse_args()
    track = olap.Track.from_file(ROOT / "tracks" / "estoril.toml", ds=a.ds)
    d = tomllib.loads(LMDH.read_text())["vehicle"]
    if a.soc_free:
        d["powertrain"]["hybrid"]["soc_net_per_lap"] = "free"
    car = load_vehicle(d)
    t0 = time.perf_counter()
    qss = olap.solve_qss(track, car)  # the rule-based deployment (olap.qss.deployment)
    row("QSS, rule-based (centre line)", qss, time.perf_counter() - t0)
    t0 = time.perf_counter()
    opt = olap.solve_ocp(track, car, line=a.line)
    row("optimal", opt, time.perf_counter() - t0)
    n = len(opt.v) - 1
    dt = np.diff(np.asarray(opt.t, float))
    t_on = float(dt[np.asarray(opt.channels["fd_N"], float)[:n] > 1.0].sum())
    e_opt = float(np.asarray(opt.channels["E_deploy_J"])[-1])
    eta = d["powertrain"]["machine"]["efficiency"]
    # flat: the same energy spread evenly over the time on power, P_flat = E eta / t_on at the
    # shaft (the allowance E kept); where the engine is below full load the machine's share
    # changes no time, so the OCP may leave part of P_flat unused there: the lap is the one of
    # P_flat deployed wherever on power, whose energy P_flat t_on' / eta it quotes
    # (then once more over the flat lap's own time on power)
    t_on_flat = t_on
    for _ in range(2):
        p_flat = e_opt * eta / t_on_flat
        d["powertrain"]["hybrid"]["deploy_power_max_kw"] = p_flat / 1e3
        t0 = time.perf_counter()
        flat = olap.solve_ocp(track, load_vehicle(d), line=a.line, warm_start=opt)
        row(f"flat ({p_flat / 1e3:.2f} kW cap)", flat, time.perf_counter() - t0)
        dtf = np.diff(np.asarray(flat.t, float))
        t_on_flat = float(dtf[np.asarray(flat.channels["fd_N"], float)[:n] > 1.0].sum())
        print(f"  at its cap wherever on power ({t_on_flat:.2f} s): "
              f"{p_flat * t_on_flat / eta / 1e6:.4f} MJ")
    d["powertrain"]["hybrid"]["deploy_energy_per_lap_mj"] = 1e-9
    d["powertrain"]["hybrid"]["soc_net_per_lap"] = "free"
    t0 = time.perf_counter()
    none = olap.solve_ocp(track, load_vehicle(d), line=a.line, warm_start=opt)
    row("no deployment", none, time.perf_counter() - t0)
    print(f"time on power {t_on:.2f} s; flat - optimal = {flat.time - opt.time:.3f} s; "
          f"no deployment - optimal = {none.time - opt.time:.3f} s")


if __name__ == "__main__":
    main()
