"""Fatrop against IPOPT + MUMPS on the fixed-line OCP: the same NLP (``olap.ocp``'s segment, its
rows and bounds) in Fatrop's stage-wise form, solved by CasADi's ``nlpsol("fatrop")`` with
manual structure, beside ``LapOCP``'s IPOPT solve from the same QSS warm start.

    python bench/bench_fatrop.py [--track Spa] [--ds 2] [--power 310] [--expand]

The stage form ("copy" form, the same discretisation): stage k holds the state
x_k = (z_k, c_k), z_k the node's variables and c_k a copy of z_0 carried along (the periodic
closure: c_0 = z_0 at the first stage, z_N = c_N at the last), and the controls
u_k = (the segment's controls, z_k+1), so that the dynamics are x_k+1 = (u_k.z_next, c_k) and
every row of segment k, its implicit dynamics included, is a path constraint of stage k. The
derivatives are CasADi's of the mapped MX problem (Fatrop takes no hand-assembled ones).

Measured (Spa, 2 m, 310 kW LMP3, 2-core machine): Fatrop 268 iterations, 19.5 s (of it
4.9 s computing search directions, 18 ms each, and 13 s evaluating the derivatives) and 14 s
to build; IPOPT 20 iterations, 0.5 s, 0.1 s to build; the same lap to 2e-7. With the car's
figures of earlier that day (the same power, other aero and tyres) Fatrop took 70 iterations
(5.3 s) against IPOPT's 18 (0.5 s). It is not the default (README, "Solvers").
"""
import argparse
import dataclasses
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

import olap
from olap.ocp import LapOCP
from olap.ocp.layout import V_SCALE
from olap.vehicle.powertrain import PowerLimited

ROOT = Path(__file__).resolve().parents[1]
TRACKS = ROOT.parent / "shared" / "tracks"


def stage_form(nlp):
    """The Fatrop solver of ``nlp`` (a closed lap's ``olap.ocp.nlp.NLP``) and the maps of x,
    the bounds and the rows' bounds into the stage layout."""
    lay, seg = nlp.layout, nlp.segment
    nz, nc, N = lay.nz, len(lay.control), lay.nseg
    xk, uk, xn = ca.SX.sym("x", 2 * nz), ca.SX.sym("u", nc + nz), ca.SX.sym("xn", 2 * nz)
    z0, c, u, z1 = xk[:nz], xk[nz:], uk[:nc], uk[nc:]
    y = ca.vertcat(z0, z1, u)
    g_seg = ca.substitute(seg.g, seg.y, y)
    obj = ca.substitute(seg.obj, seg.y, y)
    gap = xn - ca.vertcat(z1, c)
    stage = ca.Function("stage", [xk, uk, xn, seg.d, seg.p], [obj, ca.vertcat(gap, g_seg)])
    stage0 = ca.Function("stage0", [xk, uk, xn, seg.d, seg.p],
                         [obj, ca.vertcat(gap, g_seg, c - z0)])
    xf = ca.SX.sym("xf", 2 * nz)
    final = ca.Function("final", [xf], [xf[:nz] - xf[nz:]])
    nxs, nus = 2 * nz, nc + nz
    blk = nxs + nus
    nX = N * blk + nxs
    X, P = ca.MX.sym("X", nX), ca.MX.sym("P", seg.p.numel())
    Xs = ca.reshape(X[: N * blk], blk, N)
    XK, UK = Xs[:nxs, :], Xs[nxs:, :]
    XN = ca.horzcat(Xs[:nxs, 1:], X[N * blk:])
    D = nlp.data
    f0, g0 = stage0(XK[:, 0], UK[:, 0], XN[:, 0], D[:, 0], P)
    fm, gm = stage.map(N - 1, "serial")(XK[:, 1:], UK[:, 1:], XN[:, 1:], D[:, 1:], P)
    f = f0 + ca.sum2(fm)
    g = ca.vertcat(g0, ca.vec(gm), final(X[N * blk:]))
    lo, hi = seg.bounds[:, 0], seg.bounds[:, 1]
    zeros = np.zeros(nxs)
    lbg = np.concatenate([zeros, lo, np.zeros(nz)] + [np.concatenate([zeros, lo])] * (N - 1)
                         + [np.zeros(nz)])
    ubg = np.concatenate([zeros, hi, np.zeros(nz)] + [np.concatenate([zeros, hi])] * (N - 1)
                         + [np.zeros(nz)])
    ng = seg.g.numel()
    return {"problem": {"x": X, "p": P, "f": f, "g": g}, "lbg": lbg, "ubg": ubg, "nX": nX,
            "blk": blk, "structure": {"N": N, "nx": [nxs] * (N + 1), "nu": [nus] * N + [0],
                                      "ng": [ng + nz] + [ng] * (N - 1) + [nz]}}


def to_stage(form, lay, a, next_z=None, copy=None):
    """x (or a bound) of the IPOPT layout in the stage layout: z_k, the copy of z_0 (``copy``:
    a fill value instead), the controls and z_k+1 (``next_z``: a fill value instead)."""
    nz, nc, N, blk = lay.nz, len(lay.control), lay.nseg, form["blk"]
    Z = a[np.stack([lay[n] for n in lay.node], axis=1)]
    U = a[np.stack([lay[n] for n in lay.control], axis=1)]
    out = np.empty(form["nX"])
    blocks = out[: N * blk].reshape(N, blk)
    blocks[:, :nz] = Z
    blocks[:, nz:2 * nz] = Z[0] if copy is None else copy
    blocks[:, 2 * nz:2 * nz + nc] = U
    blocks[:, 2 * nz + nc:] = np.roll(Z, -1, axis=0) if next_z is None else next_z
    out[N * blk:N * blk + nz] = Z[0]
    out[N * blk + nz:] = Z[0] if copy is None else copy
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--track", default="Spa")
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--vehicle", default=str(ROOT / "problems" / "vehicles" / "lmp3.toml"))
    ap.add_argument("--power", type=float, default=310.0, help="kW; 0: the car's powertrain")
    ap.add_argument("--expand", action="store_true", help="expand the MX problem to SX")
    args = ap.parse_args()
    if not TRACKS.exists():
        sys.exit(f"bench_fatrop: {TRACKS} not found (needs ../shared/tracks)")
    car = olap.load_vehicle(args.vehicle)
    if args.power:
        car = dataclasses.replace(car, powertrain=PowerLimited(max_power=1e3 * args.power))
    tr = olap.Track.from_csv(TRACKS / f"{args.track}.csv", ds=args.ds)
    qss = olap.solve_qss(tr, car)
    t0 = time.perf_counter()
    ocp = LapOCP(tr, car, line="fixed")
    t_ipopt_build = time.perf_counter() - t0
    nlp, lay = ocp.nlp, ocp.nlp.layout
    t0 = time.perf_counter()
    form = stage_form(nlp)
    solver = ca.nlpsol("lap_fatrop", "fatrop", form["problem"],
                       {"structure_detection": "manual", **form["structure"],
                        "expand": args.expand, "print_time": False,
                        "fatrop": {"print_level": 0, "mu_init": 1e-2, "tol": 1e-6,
                                   "max_iter": 500}})
    t_fatrop_build = time.perf_counter() - t0
    lbx, ubx = ocp.bounds(car)
    x0 = np.clip(ocp.initial_guess(car, qss, ubx[lay["v"]] * V_SCALE), lbx, ubx)
    t0 = time.perf_counter()
    sol = solver(x0=to_stage(form, lay, x0), p=nlp.parameters(car),
                 lbx=to_stage(form, lay, lbx, -np.inf, -np.inf),
                 ubx=to_stage(form, lay, ubx, np.inf, np.inf), lbg=form["lbg"],
                 ubg=form["ubg"])
    t_fatrop = time.perf_counter() - t0
    st = solver.stats()
    xs = np.asarray(sol["x"]).ravel()
    v = xs[: lay.nseg * form["blk"]].reshape(lay.nseg, form["blk"])[:, 0] * V_SCALE
    T = float(np.sum(2 * np.diff(tr.s) / (v + np.roll(v, -1))))
    t0 = time.perf_counter()
    lap = ocp.solve(car, warm_start=qss)
    t_ipopt = time.perf_counter() - t0
    fat = st.get("fatrop", {})
    print(f"{args.track}, ds = {args.ds:g} m, {lay.nseg} segments, fixed line, {car.name}")
    print(f"{'solver':<8}{'build s':>9}{'solve s':>9}{'iter':>6}{'sd s':>8}{'evals s':>9}"
          f"{'lap s':>13}  status")
    evals = sum(fat.get(k, 0.0) for k in ("eval_hess_time", "eval_jac_time", "eval_cv_time",
                                           "eval_grad_time", "eval_obj_time"))
    print(f"{'fatrop':<8}{t_fatrop_build:>9.2f}{t_fatrop:>9.2f}{st['iter_count']:>6d}"
          f"{fat.get('compute_sd_time', float('nan')):>8.2f}{evals:>9.2f}{T:>13.6f}  "
          f"{st['return_status']} (success {st['success']})")
    print(f"{'ipopt':<8}{t_ipopt_build:>9.2f}{t_ipopt:>9.2f}{lap.iterations:>6d}{'':>8}{'':>9}"
          f"{lap.time:>13.6f}  {lap.status}")
    print(f"lap time, fatrop / ipopt - 1: {T / lap.time - 1:+.2e}")


if __name__ == "__main__":
    main()
