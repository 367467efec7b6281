"""Sensitivity analysis: parameter sweeps on any executor, and exact gradients of the optimal
lap (seed paper sections 3.3-3.4, done properly).

* ``sweep(problem, {"vehicle.aero.cda": values, ...}, method="qss" | "ocp")``: a grid or
  one-at-a-time design, run on any ``concurrent.futures.Executor`` (default a local process
  pool; a ``dask.distributed.Client`` or its ``get_executor()`` for a cluster). Every variant is
  a row with its status; a failed variant never stops the sweep. OCP variants of one worker
  share one NLP (parameter updates, no rebuild) and warm-start from each other.
* ``gradients(problem, parameters)``: dT/dp and dE/dp of the minimum-time lap from one solve:
  parametric sensitivity of the NLP's KKT conditions (an adjoint solve with the KKT matrix at
  the optimum, active constraints and bounds held), plus elasticities.
"""
from __future__ import annotations

import csv
import io
import itertools
import math
import os
import sys
import time as _time
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ._io import write_text_atomic
from .energy import KWH, TERMS, energy
from .errors import OlapError, ProblemError, SolverError
from .vehicle import G

DEFAULT_GRADIENT_PARAMS = ("mass", "aero.cda", "aero.cla", "tyre.frr", "tyre.pdx1",
                           "tyre.pdx2", "tyre.pdy1", "tyre.pdy2")
POWER_PARAM = {"ice": "powertrain.torque_factor", "electric": "powertrain.max_power",
               "power": "powertrain.max_power"}
ACTIVE_TOL = 1e-6  # a constraint or bound met to this (scaled) slack counts as active
KKT_REG = 1e-8  # primal-dual regularisation of the KKT matrix (degenerate active sets)
GRADIENT_TOL = 1e-8  # IPOPT tolerance of the solve the gradients are taken at
TWO_TRACK_GRADIENT_PARAMS = ("mass", "aero.cda", "aero.cla", "chassis.cog_height",
                             "chassis.front_weight_fraction",
                             "chassis.roll_stiffness_front_fraction", "tyre_front.pdy1",
                             "tyre_rear.pdy1", "tyre_rear.pdx1")


# ============================================================================ gradients
@dataclass(frozen=True)
class Gradients:
    """Derivatives of the optimal lap's time T [s] and store energy E [J] with respect to
    vehicle parameters (SI units of each parameter), with elasticities (% per %)."""

    parameters: tuple
    values: dict
    dT: dict
    dE: dict
    time: float
    energy: float
    lap: object
    wall_time: float

    def elasticity(self, name, of="time"):
        base = self.time if of == "time" else self.energy
        d = self.dT if of == "time" else self.dE
        return d[name] * self.values[name] / base if base else float("nan")

    def table(self) -> str:
        w = max([26] + [len(n) + 2 for n in self.parameters])
        lines = [f"{'parameter':<{w}}{'value':>12}{'dT/dp':>13}{'elast. T':>10}"
                 f"{'dE/dp (kWh)':>14}{'elast. E':>10}"]
        for n in self.parameters:
            lines.append(f"{n:<{w}}{self.values[n]:>12.5g}{self.dT[n]:>13.5g}"
                         f"{self.elasticity(n):>10.4f}{self.dE[n] / KWH:>14.5g}"
                         f"{self.elasticity(n, 'energy'):>10.4f}")
        return "\n".join(lines)


def _sensitivity_functions(nlp):
    """SX functions of a segment for the sensitivities, cached on the NLP: the lap-time and
    store-energy terms with their gradients, and the mixed second derivatives of the
    Lagrangian (d/dp of its gradient in y) and the parameter Jacobian of the constraints."""
    if "_sens" in nlp.variants:
        return nlp.variants["_sens"]
    import casadi as ca

    from .energy import store_energy
    from .ocp import V_SCALE
    from .vehicle import Vehicle

    seg = nlp.segment
    y, d, p = seg.y, seg.d, seg.p
    nz = seg.nz
    base = nlp.vehicle if nlp.vehicle is not None else Vehicle(powertrain=nlp.powertrain)
    car = base.with_params({n: p[k] for k, n in enumerate(nlp.param_names)})
    mg = car.mass * G
    v0, v1 = V_SCALE * y[0], V_SCALE * y[nz]
    fd, fb = mg * y[2 * nz], mg * y[2 * nz + 1]
    k0, k1, ds = d[0], d[1], d[3]
    if nlp.line == "free":
        sig = 0.5 * ((1 - y[1] * k0) / ca.cos(y[2]) + (1 - y[nz + 1] * k1) / ca.cos(y[nz + 2]))
    else:
        sig = 1.0
    length = ds * sig
    force = fd - fb  # = M a + kd mean(v^2) + c by the dynamics: olap.energy's wheel force
    traction = ca.fmax(force, 0) * length
    regen = 0.0
    if nlp.powertrain.kind == "electric":  # olap.energy: braking power capped at regen_power
        vm = 0.5 * (v0 + v1)
        regen = ca.fmin(ca.fmax(-force, 0), car.powertrain.regen_power / vm) * length
    E = store_energy(car.powertrain, traction, regen)
    T = 2.0 * length / (v0 + v1)
    lam = ca.SX.sym("lam", seg.g.numel())
    lag = seg.obj + ca.dot(lam, seg.g)
    fns = {
        "terms": ca.Function("sens_terms", [y, d, p],
                             [E, T, ca.gradient(E, y), ca.gradient(T, y), ca.gradient(E, p)]),
        "mixed": ca.Function("sens_mixed", [y, d, p, lam],
                             [ca.vec(ca.densify(ca.jacobian(ca.gradient(lag, y), p))),
                              ca.vec(ca.densify(ca.jacobian(seg.g, p)))]),
    }
    nlp.variants["_sens"] = fns
    return fns


def lap_gradients(ocp, lap, parameters=None) -> Gradients:
    """dT/dp and dE/dp at the optimum ``lap`` of ``ocp`` (a ``LapOCP``); see the module doc."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    t0 = _time.perf_counter()
    raw = lap.info.get("_solution")
    if raw is None or raw[0] is not ocp.nlp or not lap.success:
        raise SolverError("gradients need a converged solution of this OCP")
    nlp, x, lam_x, lam_g, pval = raw
    vehicle = lap.vehicle
    names = list(nlp.param_names)
    parameters = tuple(parameters or names)
    for n in parameters:
        if n not in names:
            raise ProblemError(f"gradients: '{n}' is not an OCP parameter; allowed: "
                               f"{', '.join(names)}")
    fns = _sensitivity_functions(nlp)
    nseg, local = nlp.nseg, nlp.local
    ny = local.shape[1]
    npar = len(names)
    Y = x[local].T  # (ny, nseg)
    D = np.asarray(nlp.data)
    E_k, T_k, gE, gT, gEp = (np.asarray(a) for a in fns["terms"].map(nseg)(Y, D, pval))
    ng = nlp.segment.g.numel()
    Lyp, gp = (np.asarray(a) for a in fns["mixed"].map(nseg)(Y, D, pval, lam_g.reshape(nseg, ng).T))
    nx = nlp.nx
    # assemble: gradients in x, the mixed Hessian L_xp (nx, np), the parameter Jacobian g_p
    gradE, gradT = np.zeros(nx), np.zeros(nx)
    np.add.at(gradE, local.ravel(), gE.T.ravel())
    np.add.at(gradT, local.ravel(), gT.T.ravel())
    Lxp = np.zeros((nx, npar))
    blocks = Lyp.T.reshape(nseg, npar, ny).transpose(0, 2, 1)  # (nseg, ny, np)
    np.add.at(Lxp, local.ravel(), blocks.reshape(nseg * ny, npar))
    Gp = gp.T.reshape(nseg, npar, ng).transpose(0, 2, 1).reshape(nseg * ng, npar)
    dEdp_direct = gEp.sum(axis=1)
    # the KKT matrix at the optimum, active set held
    H = _csc(nlp.derivatives["hess_lag"](x, pval, 1.0, lam_g))
    H = (H + H.T - sp.diags(H.diagonal())).tocsc()
    J = _csc(nlp.derivatives["jac_g"](x, pval)[1])
    # active set: equalities, and inequalities / bounds met to ACTIVE_TOL (IPOPT leaves slack
    # ~ mu / multiplier ~ 1e-8 on active ones; inactive ones keep slack >> 1e-6 but may carry
    # multipliers ~ mu / slack, so the multipliers alone would not tell)
    g = np.asarray(nlp.derivatives["jac_g"](x, pval)[0]).ravel()
    eq = nlp.lbg == nlp.ubg
    rows = np.nonzero(eq | _met(g, nlp.lbg) | _met(g, nlp.ubg))[0]
    lbx, ubx = ocp._bounds(vehicle)
    bound = _met(x, lbx) | _met(x, ubx)
    free = np.nonzero(~bound)[0]
    fixed = np.nonzero(bound)[0]
    # drop active rows that only involve held variables (e.g. fd + fb <= grip with all four at
    # zero): they constrain nothing that moves
    moving = np.asarray(abs(J[rows][:, free]).sum(axis=1)).ravel() > 0
    rows = rows[moving]
    # bounds that move with the parameters (the speed cap, a sprint's start grip)
    dxB = np.zeros((len(fixed), npar))
    for j, n in enumerate(names):
        h = 1e-6 * max(abs(pval[j]), 1e-3)
        lo2, hi2 = ocp._bounds(vehicle.with_params({n: pval[j] + h}))  # forward: p >= 0 too
        upper = np.abs(x[fixed] - ubx[fixed]) <= np.abs(x[fixed] - lbx[fixed])
        b2 = np.where(upper, hi2[fixed], lo2[fixed])
        b1 = np.where(upper, ubx[fixed], lbx[fixed])
        with np.errstate(invalid="ignore"):
            dxB[:, j] = np.nan_to_num((b2 - b1) / h, posinf=0.0, neginf=0.0)
    HFF, HFB = H[free][:, free], H[free][:, fixed]
    JAF, JAB = J[rows][:, free], J[rows][:, fixed]
    nA = len(rows)
    # degenerate active sets (dependent constraints at apexes) make K singular; a tiny
    # primal-dual regularisation picks the least-change solution
    K = sp.bmat([[HFF + KKT_REG * sp.eye(len(free)), JAF.T],
                 [JAF, -KKT_REG * sp.eye(nA)]], format="csc")
    lu = splu(K)
    rhs = np.zeros((len(free) + nA, 2))
    rhs[: len(free), 0] = gradT[free]
    rhs[: len(free), 1] = gradE[free]
    adj = lu.solve(rhs)
    R = np.vstack([Lxp[free] + HFB @ dxB, Gp[rows] + JAB @ dxB])  # (nF + nA, np)
    dT = gradT[fixed] @ dxB - adj[:, 0] @ R
    dE = dEdp_direct + gradE[fixed] @ dxB - adj[:, 1] @ R
    values = {n: float(pval[names.index(n)]) for n in parameters}
    idx = [names.index(n) for n in parameters]
    return Gradients(parameters=parameters, values=values,
                     dT={n: float(dT[i]) for n, i in zip(parameters, idx)},
                     dE={n: float(dE[i]) for n, i in zip(parameters, idx)},
                     time=float(T_k.sum()), energy=float(E_k.sum()), lap=lap,
                     wall_time=_time.perf_counter() - t0)


def _met(values, bounds):
    """Where ``values`` meet finite ``bounds`` to ACTIVE_TOL (relative)."""
    finite = np.isfinite(bounds)
    out = np.zeros(len(values), dtype=bool)
    out[finite] = np.abs(values[finite] - bounds[finite]) <= ACTIVE_TOL * (1 + np.abs(
        bounds[finite]))
    return out


def _csc(m):
    import scipy.sparse as sp

    m = m.tocsc() if hasattr(m, "tocsc") else m
    a = m.sparse() if hasattr(m, "sparse") else m
    return sp.csc_matrix(a)


def gradients(problem, parameters=None, line: str | None = None, warm_start=None,
              ipopt: dict | None = None) -> Gradients:
    """Solve the minimum-time OCP of ``problem`` and return dT/dp, dE/dp for ``parameters``
    (default: mass, cda, cla, frr, pdx1, pdx2, pdy1, pdy2 and the power parameter)."""
    from .ocp import LapOCP

    car = problem.vehicle
    if parameters is None and getattr(car, "model", "point_mass") == "two_track":
        parameters = TWO_TRACK_GRADIENT_PARAMS + (POWER_PARAM[car.powertrain.kind],)
    elif parameters is None:
        parameters = DEFAULT_GRADIENT_PARAMS + (POWER_PARAM[car.powertrain.kind],)
    parameters = tuple(p.removeprefix("vehicle.") for p in parameters)
    line = line or problem.solver.get("line", "fixed")
    ocp = LapOCP(problem.track, car, line=line)
    # the active set is read off the solution: solve it tightly (a 1e-6 solve leaves slacks
    # that blur active and inactive constraints)
    lap = ocp.solve(car, warm_start=warm_start, ipopt=dict({"tol": GRADIENT_TOL}, **(ipopt or {})))
    if not lap.success:
        raise SolverError(f"the OCP did not converge: {lap.message}")
    return lap_gradients(ocp, lap, parameters)


# ============================================================================ sweeps
@dataclass(frozen=True)
class SweepTable:
    """One row per variant: its parameters, lap time, speeds, energy and split, status."""

    columns: tuple
    rows: list = field(default_factory=list)
    wall_time: float = 0.0

    def column(self, name):
        return np.array([r.get(name, np.nan) for r in self.rows], dtype=float)

    def to_csv(self, path=None) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(self.columns), lineterminator="\n",
                           extrasaction="ignore")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: _cell(r.get(k)) for k in self.columns})
        text = buf.getvalue()
        if path is not None:
            write_text_atomic(path, text)
        return text

    def __len__(self):
        return len(self.rows)


def _cell(v):
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.8g}"
    return "" if v is None else v


def design(params: dict, kind: str = "grid") -> list:
    """Variants from {parameter: values}: the full grid, or one-at-a-time ("oat") around the
    problem's own values (each parameter swept with the others at nominal)."""
    names = [n.removeprefix("vehicle.") for n in params]
    values = [list(np.atleast_1d(v).astype(float)) for v in params.values()]
    if kind == "grid":
        return [dict(zip(names, combo)) for combo in itertools.product(*values)]
    if kind == "oat":
        return [{n: v} for n, vals in zip(names, values) for v in vals]
    raise ProblemError(f"sweep design = {kind!r}: allowed: 'grid', 'oat'")


def _run_chunk(problem, method, line, variants):
    """Solve a chunk of variants in one worker (one NLP, warm starts from the previous)."""
    from .qss import solve_qss

    out = []
    ocp, warm = None, None
    for var in variants:
        row = dict(var)
        t0 = _time.perf_counter()
        try:
            car = problem.vehicle.with_params(var)
            lap = solve_qss(problem.track, car)
            if method == "ocp" and lap.success:
                from .ocp import LapOCP

                if ocp is None:
                    ocp = LapOCP(problem.track, car, line=line)
                lap = ocp.solve(car, warm_start=warm or lap)
                if lap.success:
                    warm = lap
            row.update(_lap_row(lap, car))
        except OlapError as exc:
            row.update(status="error", success=False, message=str(exc))
        except Exception as exc:  # a broken variant is a row, never a crash of the sweep
            row.update(status="error", success=False, message=f"{type(exc).__name__}: {exc}")
        row["wall_s"] = _time.perf_counter() - t0
        out.append(row)
    return out


def _lap_row(lap, car):
    row = {"status": lap.status, "success": bool(lap.success), "message": lap.message,
           "iterations": lap.iterations}
    if np.all(np.isfinite(lap.t)):
        e = energy(lap, car)
        row.update(lap_time_s=lap.time, avg_speed_kmh=lap.avg_speed * 3.6,
                   top_speed_kmh=lap.top_speed * 3.6, min_speed_kmh=lap.min_speed * 3.6,
                   wheel_energy_kWh=e.traction_kwh, net_energy_kWh=e.net_kwh,
                   store_energy_kWh=e.store_kwh,
                   **{f"{k}_fraction": v for k, v in e.fractions("traction").items()})
    return row


def _executor_of(executor, n_tasks):
    """(executor, owned): a given Executor, a dask Client (its get_executor()), or a local
    process pool we create (and shut down)."""
    if executor is None:
        workers = min(os.cpu_count() or 1, max(n_tasks, 1))
        return ProcessPoolExecutor(max_workers=workers), True
    if isinstance(executor, Executor):
        return executor, False
    if hasattr(executor, "get_executor"):  # dask.distributed.Client
        return executor.get_executor(), False
    raise ProblemError("sweep executor: give a concurrent.futures.Executor or a "
                       "dask.distributed.Client")


def sweep(problem, params: dict, method: str = "qss", design_kind: str = "grid",
          line: str | None = None, executor=None, chunks: int | None = None,
          progress: bool | None = None) -> SweepTable:
    """Run the variants of ``params`` ({dotted parameter: values}) of ``problem``.

    method: "qss" or "ocp"; design_kind: "grid" or "oat"; executor: any
    ``concurrent.futures.Executor`` or a ``dask.distributed.Client`` (default: a local process
    pool). Variants are sent in ``chunks`` (default 2 per worker) so each worker pays its start
    and, for the OCP, builds one NLP and warm-starts from its previous variant. A progress bar
    goes to stderr when it is a terminal (or ``progress=True``).
    """
    if method not in ("qss", "ocp"):
        raise ProblemError(f"sweep method = {method!r}: allowed: 'qss', 'ocp'")
    variants = design(params, design_kind)
    for n in variants[0] if variants else ():
        problem.vehicle.get(n)  # an unknown parameter is an error before anything runs
    line = line or problem.solver.get("line", "fixed")
    t0 = _time.perf_counter()
    ex, owned = _executor_of(executor, len(variants))
    workers = getattr(ex, "_max_workers", None) or (os.cpu_count() or 1)
    n_chunks = chunks or min(len(variants), 2 * workers)
    parts = [variants[k::n_chunks] for k in range(n_chunks)] if variants else []
    show = sys.stderr.isatty() if progress is None else progress
    rows = [None] * len(variants)
    try:
        futures = [ex.submit(_run_chunk, problem, method, line, part) for part in parts]
        done = 0
        for k, fut in enumerate(futures):
            for j, row in enumerate(fut.result()):
                rows[k + j * n_chunks] = row
            done += len(parts[k])
            if show:
                bar = "#" * int(30 * done / len(variants))
                print(f"\rsweep {done}/{len(variants)} [{bar:<30}]", end="", file=sys.stderr,
                      flush=True)
        if show:
            print(file=sys.stderr)
    finally:
        if owned:
            ex.shutdown()
    names = list(variants[0]) if variants else []
    cols = tuple(names) + ("status", "success", "lap_time_s", "avg_speed_kmh", "top_speed_kmh",
                           "min_speed_kmh", "wheel_energy_kWh", "net_energy_kWh",
                           "store_energy_kWh") + tuple(f"{k}_fraction" for k in TERMS) + \
        ("iterations", "wall_s", "message")
    return SweepTable(columns=cols, rows=rows, wall_time=_time.perf_counter() - t0)
