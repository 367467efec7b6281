"""Minimum-time optimal control of the point-mass car on a discretised track (IPOPT via CasADi).

The problem, in the spatial domain (arc length s of the centre line as independent variable):

    minimise    T = sum_i 2 ds sigma_i / (v_i + v_i+1)                     (lap time)
    states      v (speed); free line also n (lateral offset), xi (heading error)
    controls    fd, fb >= 0 (tyre drive / brake force, constant per segment); free line ay
    dynamics    M (v_i+1^2 - v_i^2) / (2 ds sigma_i) = fd_i - fb_i - kd vbar_i^2 - c_i
                n'  = sigma sin(xi),  xi' = sigma ay / v^2 - kappa        (trapezoidal)
                sigma = (1 - n kappa) / cos(xi), per segment the mean of its two nodes
    path        node:    (m ay_i / Fy_max(v_i))^2 <= 1                    (pure lateral, eq. 9-10)
                segment: ((fd - fb)/Fx_max(vbar))^2 + (m aybar/Fy_max(vbar))^2 <= 1 (eq. 13)
                         powertrain envelope at vbar (eq. 5, 8b)
                bounds:  -w_right + w/2 <= n <= w_left - w/2, 1 - n kappa >= 0.1
    boundary    closed lap: periodic; sprint: v_0 = start speed

with M = m + m_f, vbar^2 and aybar the means of the segment's nodes, and on the fixed line
n = xi = 0, ay = v^2 kappa. This is the QSS's discretisation (``olap.qss``) exactly, so the QSS lap
is a feasible point and the warm start, and the OCP lap time is <= the QSS's. The scheme is
second-order in ds (limits and resistance at the segment's mean v^2; trapezoidal n, xi).

The NLP is built once per problem shape with vectorised SX expressions (no per-node loop) and
cached; vehicle parameters are NLP parameters, so ``LapOCP.solve(vehicle=...)`` re-solves a
changed car without rebuilding.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .errors import SolverError, TrackError
from .lap import Lap, make_lap, segment_grade
from .vehicle import G

V_SCALE = 50.0  # m/s
XI_MAX = 1.2  # rad, bound on the heading error
SIGMA_MIN = 0.1  # lower bound on 1 - n kappa (the curvilinear singularity)
MAP_THREADS = 2  # threads evaluating the mapped segment functions
V_FLOOR = 1.0  # m/s, lowest speed on a free line (ay / v^2 is singular at v = 0)

PARAMS = ("mass", "rotating_mass", "aero.cda", "aero.cla", "aero.rho", "tyre.frr", "tyre.fz0",
          "tyre.pdx1", "tyre.pdx2", "tyre.pdy1", "tyre.pdy2", "tyre.pdy3", "tyre.gamma",
          "tyre.lambda_mux", "tyre.lambda_muy")
POWERTRAIN_PARAMS = {"power": ("powertrain.max_power",),
                     "electric": ("powertrain.max_power", "powertrain.max_torque"),
                     "ice": ("powertrain.torque_factor",)}

DEFAULT_IPOPT = {
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    # from a (near-)feasible QSS warm start a monotone barrier from mu = 0.01 takes the fewest
    # iterations (Spa, ds = 5 m, free line: 36 vs 51 adaptive); the retry uses adaptive
    "mu_strategy": "monotone",
    "mu_init": 1e-2,
    "max_iter": 500,
    "tol": 1e-6,
    "acceptable_tol": 1e-4,
    "print_level": 0,
    "sb": "yes",
}


def parameter_names(vehicle) -> tuple:
    """The vehicle parameters that are NLP parameters (re-solve without rebuilding)."""
    return PARAMS + POWERTRAIN_PARAMS[vehicle.powertrain.kind]


def _structure_key(vehicle):
    """What the NLP's shape depends on, beyond the parameter values."""
    pt = vehicle.powertrain
    if pt.kind == "ice":
        return ("ice", pt.rpm, pt.torque, pt.gear_ratios, pt.final_drive, pt.wheel_radius,
                pt.rpm_limit, pt.driveline_efficiency)
    return (pt.kind,)


@dataclass(eq=False)
class _NLP:
    """A built NLP: the IPOPT solver, its symbolic problem and the variable layout."""

    solver: object
    problem: dict  # {"x", "p", "f", "g"}: MX expressions
    derivatives: dict  # grad_f, jac_g, hess_lag: CasADi Functions
    lbg: np.ndarray
    ubg: np.ndarray
    nx: int
    layout: dict  # name -> slice of x
    M: int
    nseg: int
    line: str
    closed: bool
    param_names: tuple
    build_time: float
    variants: dict = field(default_factory=dict)  # solvers with other IPOPT options


class LapOCP:
    """The minimum-time problem of one track, line and vehicle structure, built once.

    ``solve(vehicle, warm_start)`` solves it for any vehicle with the same structure (same
    powertrain kind and curves), updating the NLP parameters only.
    """

    def __init__(self, track, vehicle, line: str = "fixed", regularisation: float = 1e-3):
        if line not in ("fixed", "free"):
            raise SolverError(f"line = {line!r}: allowed: 'fixed', 'free'")
        self.track = track
        self.vehicle = vehicle
        self.line = line
        self.regularisation = float(regularisation)
        self.nlp = _build(track, line, _structure_key(vehicle), vehicle.powertrain,
                          self.regularisation)

    # ------------------------------------------------------------------ solve
    def solve(self, vehicle=None, warm_start: Lap | None = None, ipopt: dict | None = None,
              retry: bool = True) -> Lap:
        from .qss import solve_qss

        vehicle = vehicle or self.vehicle
        if _structure_key(vehicle) != _structure_key(self.vehicle):
            raise SolverError("this OCP was built for another powertrain; build a new LapOCP")
        track, nlp = self.track, self.nlp
        t0 = _time.perf_counter()
        if warm_start is None:
            warm_start = solve_qss(track, vehicle)
        self._warm_status, self._warm_message = warm_start.status, warm_start.message
        x0 = self._initial_guess(vehicle, warm_start)
        lbx, ubx = self._bounds(vehicle)
        x0 = np.clip(x0, lbx, ubx)
        p = np.array([float(vehicle.get(n)) for n in nlp.param_names])
        opts = dict(ipopt or {})
        attempts = [opts]
        if retry:
            attempts.append(dict(opts, mu_strategy="adaptive", mu_init=1e-1))
        messages = []
        for k, extra in enumerate(attempts):
            sol, stats = _call(nlp, x0, p, lbx, ubx, extra)
            status = stats.get("return_status", "unknown")
            ok = bool(stats.get("success", False))
            messages.append(f"attempt {k + 1}: {status} after {stats.get('iter_count', 0)} it")
            if ok:
                break
        x = np.asarray(sol["x"]).ravel()
        lap = self._to_lap(vehicle, x, ok, status, stats, messages,
                           _time.perf_counter() - t0)
        return lap

    # ------------------------------------------------------------------ pieces
    def _initial_guess(self, vehicle, lap: Lap) -> np.ndarray:
        """Decision variables from a lap (QSS or OCP), interpolated to this track's nodes."""
        nlp, track = self.nlp, self.track
        s = track.s
        M, nseg = nlp.M, nlp.nseg
        x = np.zeros(nlp.nx)
        v = np.interp(s, lap.s, lap.v)
        x[nlp.layout["v"]] = v[:M] / V_SCALE
        mg = vehicle.mass * G
        drive = np.interp(s, lap.s, lap.drive)[:nseg]
        brake = np.interp(s, lap.s, lap.brake)[:nseg]
        x[nlp.layout["fd"]] = drive / mg
        x[nlp.layout["fb"]] = brake / mg
        if nlp.line == "free":
            n = np.interp(s, lap.s, lap.n)
            xi = np.interp(s, lap.s, lap.channels.get("xi_rad", np.zeros_like(lap.s)))
            ay = np.interp(s, lap.s, lap.ay)
            x[nlp.layout["n"]] = n[:M]
            x[nlp.layout["xi"]] = xi[:M]
            x[nlp.layout["ay"]] = ay[:M] / G
        return x

    def _bounds(self, vehicle):
        nlp, track = self.nlp, self.track
        M = nlp.M
        lbx = np.full(nlp.nx, -np.inf)
        ubx = np.full(nlp.nx, np.inf)
        cap = vehicle.speed_cap
        lo = V_FLOOR if nlp.line == "free" else 0.0
        lbx[nlp.layout["v"]] = lo / V_SCALE
        ubx[nlp.layout["v"]] = cap / V_SCALE
        if not track.closed:
            v0 = max(track.start_speed or 0.0, lo)
            i0 = nlp.layout["v"].start
            lbx[i0] = ubx[i0] = v0 / V_SCALE
        for key in ("fd", "fb"):
            lbx[nlp.layout[key]] = 0.0
        if nlp.line == "free":
            hw = 0.5 * vehicle.width
            nmax = track.w_left[:M] - hw
            nmin = -(track.w_right[:M] - hw)
            k = track.kappa[:M]
            with np.errstate(divide="ignore"):
                lim = (1.0 - SIGMA_MIN) / k
            nmax = np.where(k > 0, np.minimum(nmax, lim), nmax)
            nmin = np.where(k < 0, np.maximum(nmin, lim), nmin)
            bad = np.nonzero(nmax <= nmin)[0]
            if len(bad):
                i = bad[0]
                raise TrackError(f"{track.name}: at s = {track.s[i]:.0f} m the track "
                                 f"({track.w_left[i] + track.w_right[i]:.1f} m) leaves no room "
                                 f"for a car {vehicle.width:.2f} m wide")
            lbx[nlp.layout["n"]] = nmin
            ubx[nlp.layout["n"]] = nmax
            lbx[nlp.layout["xi"]] = -XI_MAX
            ubx[nlp.layout["xi"]] = XI_MAX
        return lbx, ubx

    def _to_lap(self, vehicle, x, ok, status, stats, messages, wall) -> Lap:
        nlp, track = self.nlp, self.track
        M = nlp.M

        def nodes(a):
            a = np.asarray(a, float)
            return np.concatenate([a, a[:1]]) if nlp.closed else a

        v = nodes(x[nlp.layout["v"]] * V_SCALE)
        kw = {}
        channels = {}
        if nlp.line == "free":
            kw = dict(n=nodes(x[nlp.layout["n"]]), xi=nodes(x[nlp.layout["xi"]]),
                      ay=nodes(x[nlp.layout["ay"]] * G))
            channels["xi_rad"] = kw["xi"]
        msg = f"IPOPT: {status}"
        if len(messages) > 1:
            msg += " (" + "; ".join(messages) + ")"
        if not ok and self._warm_status == "infeasible":
            msg = f"{self._warm_message}; {msg}"
        lap = make_lap(track, vehicle, v, method="ocp", success=ok, status=status,
                       message=msg, iterations=int(stats.get("iter_count", 0)),
                       solve_time=wall, channels=channels,
                       info={"line": nlp.line, "build_time": nlp.build_time,
                             "attempts": len(messages)}, **kw)
        return lap


def solve_ocp(track, vehicle, line: str = "fixed", warm_start: Lap | None = None,
              regularisation: float = 1e-3, ipopt: dict | None = None, retry: bool = True,
              max_iter: int | None = None, tol: float | None = None,
              print_level: int | None = None, **unknown) -> Lap:
    """Minimum-time lap of ``vehicle`` on ``track`` (see the module docstring).

    line: "fixed" (centre line) or "free" (racing line inside the track width, with the car's
    half width as margin). warm_start: a Lap to start from (default: ``solve_qss``). The Lap
    carries IPOPT's return status and iteration count; an unconverged solve has
    ``success=False``.
    """
    if unknown:
        raise SolverError(f"solve_ocp: unknown option(s) {', '.join(sorted(unknown))}; allowed: "
                          f"line, warm_start, regularisation, ipopt, retry, max_iter, tol, "
                          f"print_level")
    opts = dict(ipopt or {})
    for key, val in (("max_iter", max_iter), ("tol", tol), ("print_level", print_level)):
        if val is not None:
            opts[key] = val
    ocp = LapOCP(track, vehicle, line=line, regularisation=regularisation)
    return ocp.solve(vehicle, warm_start=warm_start, ipopt=opts, retry=retry)


# ---------------------------------------------------------------------- transcription
def _segment_function(powertrain, line, names, reg):
    """One segment of the transcription as a CasADi SX function of its local variables.

    y: the scaled variables of its start node z0, end node z1 (v/V_SCALE; free line also
    n [m], xi [rad], ay/g) and its controls u = (fd, fb)/(m g); d = (kappa0, kappa1, grade, ds);
    p: vehicle parameters. Outputs: the objective term (segment time in units of ds/V_SCALE,
    plus the ay-rate regularisation) and the constraint rows, with their bounds.
    """
    import casadi as ca

    from .vehicle import Vehicle

    nz = 4 if line == "free" else 1
    y = ca.SX.sym("y", 2 * nz + 2)
    d = ca.SX.sym("d", 4)
    p = ca.SX.sym("p", len(names))
    car = Vehicle(powertrain=powertrain).with_params({n: p[k] for k, n in enumerate(names)})
    k0, k1, grade, ds = d[0], d[1], d[2], d[3]
    mg = car.mass * G
    v0, v1 = V_SCALE * y[0], V_SCALE * y[nz]
    fd, fb = mg * y[2 * nz], mg * y[2 * nz + 1]
    if line == "free":
        n0, xi0, ay0 = y[1], y[2], G * y[3]
        n1, xi1, ay1 = y[nz + 1], y[nz + 2], G * y[nz + 3]
        sig0 = (1.0 - n0 * k0) / ca.cos(xi0)
        sig1 = (1.0 - n1 * k1) / ca.cos(xi1)
        sigma = 0.5 * (sig0 + sig1)
    else:
        ay0, ay1 = v0 * v0 * k0, v1 * v1 * k1
        sigma = 1.0
    w0, w1 = v0 * v0, v1 * v1
    wbar = 0.5 * (w0 + w1)
    vbar = ca.sqrt(wbar)
    aybar = 0.5 * (ay0 + ay1)
    # objective: segment time, in units of ds / V_SCALE so that a node's gradient is O(1)
    # (IPOPT's absolute tolerances then mean the same on every mesh)
    obj = 2.0 * sigma / (v0 + v1) * V_SCALE
    if line == "free" and reg > 0:  # control-rate regularisation: stops trapezoidal ringing
        obj += reg * (y[nz + 3] - y[3]) ** 2
    # dynamics: constant acceleration over the segment (v^2 linear), eq. 1
    kd, c = car.resistance_coeffs(grade)
    rows = [(car.mass_long * (w1 - w0) / (2.0 * ds * sigma) - (fd - fb - kd * wbar - c)) / mg]
    bounds = [(0.0, 0.0)]
    if line == "free":  # trapezoidal n' = sigma sin(xi), xi' = sigma ay / v^2 - kappa
        dn0, dn1 = sig0 * ca.sin(xi0), sig1 * ca.sin(xi1)
        dxi0, dxi1 = sig0 * ay0 / w0 - k0, sig1 * ay1 / w1 - k1
        rows += [n1 - n0 - 0.5 * ds * (dn0 + dn1), xi1 - xi0 - 0.5 * ds * (dxi0 + dxi1)]
        bounds += [(0.0, 0.0), (0.0, 0.0)]
    # path constraints: lateral limit at the end node (eq. 9-10), friction ellipse over the
    # segment (eq. 13), powertrain envelope (eq. 5, 8b)
    _, fym1 = car.tyre_limits(v1)
    fxm, fym = car.tyre_limits(vbar)
    rows += [(car.mass * ay1 / fym1) ** 2, ((fd - fb) / fxm) ** 2 + (car.mass * aybar / fym) ** 2]
    bounds += [(-ca.inf, 1.0), (-ca.inf, 1.0)]
    for gd in car.drive_constraints(vbar, fd):
        rows.append(gd)
        bounds.append((-ca.inf, 0.0))
    return y, d, p, obj, ca.vertcat(*rows), np.array(bounds, dtype=float)


def _derivatives(y, d, p, obj, g):
    """SX functions of a segment: value (objective term, constraints), objective gradient,
    constraint Jacobian and Lagrangian Hessian; and the local sparsity (row, col) of the
    Jacobian and of the Hessian's lower triangle."""
    import casadi as ca

    sigma = ca.SX.sym("sigma")
    lam = ca.SX.sym("lam", g.numel())
    grad = ca.gradient(obj, y)
    jac = ca.jacobian(g, y)
    hess = ca.tril(ca.hessian(sigma * obj + ca.dot(lam, g), y)[0])
    fns = {
        "f": ca.Function("segment_f", [y, d, p], [obj]),
        "g": ca.Function("segment_g", [y, d, p], [g]),
        "grad": ca.Function("segment_grad", [y, d, p], [grad]),
        "jac": ca.Function("segment_jac", [y, d, p], [ca.vertcat(*jac.nonzeros())]),
        "hess": ca.Function("segment_hess", [y, d, p, sigma, lam],
                            [ca.vertcat(*hess.nonzeros())]),
    }
    return fns, jac.sparsity().get_triplet(), hess.sparsity().get_triplet()


@lru_cache(maxsize=16)
def _build(track, line, structure, powertrain, reg) -> _NLP:
    """Build the NLP once per (track, line, powertrain structure, regularisation).

    One SX function of a segment (``_segment_function``) and its exact derivatives are mapped
    over all segments (``Function.map``); the global gradient, constraint Jacobian and
    Lagrangian Hessian are assembled from the mapped blocks with constant sparse index maps and
    handed to IPOPT. Building therefore costs the same on any mesh, and evaluation runs compiled
    SX code per segment.
    """
    import casadi as ca

    t0 = _time.perf_counter()
    closed = track.closed
    nseg = track.n_segments
    M = nseg if closed else nseg + 1
    names = PARAMS + POWERTRAIN_PARAMS[powertrain.kind]
    y, d, p, obj, g, seg_bounds = _segment_function(powertrain, line, names, reg)
    fns, (jr, jc), (hr, hc) = _derivatives(y, d, p, obj, g)
    nz, ng, ny = (4 if line == "free" else 1), g.numel(), y.numel()

    # decision variables: per node k its scaled state z_k, then segment k's controls u_k
    block = nz + 2
    nx = block * nseg + (0 if closed else nz)
    node0 = np.arange(M) * block
    layout = {"v": slice(0, nx, block), "fd": slice(nz, nx, block),
              "fb": slice(nz + 1, nx, block)}
    if line == "free":
        layout.update(n=slice(1, nx, block), xi=slice(2, nx, block), ay=slice(3, nx, block))
    k = np.arange(nseg)
    start, end = node0[k], node0[(k + 1) % M]
    local = np.concatenate([start[:, None] + np.arange(nz), end[:, None] + np.arange(nz),
                            start[:, None] + nz + np.arange(2)], axis=1)  # (nseg, ny)

    X = ca.MX.sym("x", nx)
    P = ca.MX.sym("p", len(names))
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ng * nseg)
    Y = ca.reshape(X[local.ravel().tolist()], ny, nseg)
    D = ca.DM(np.vstack([track.kappa[:nseg], track.kappa[1:nseg + 1], segment_grade(track),
                         np.diff(track.s)]))
    def mapped(name, *args):  # the segment function over all segments, on both cores
        return fns[name].map(nseg, "thread", MAP_THREADS)(*args)

    f_blk = mapped("f", Y, D, P)
    g_blk = mapped("g", Y, D, P)
    gr_blk = mapped("grad", Y, D, P)
    j_blk = mapped("jac", Y, D, P)
    h_blk = mapped("hess", Y, D, P, lam_f, ca.reshape(lam_g, ng, nseg))
    f = ca.sum2(f_blk)
    gvec = ca.vec(g_blk)

    # gradient: scatter-add the segment gradients onto x
    cols = np.arange(ny * nseg)
    A_grad = _scatter(local.ravel(), cols, nx, ny * nseg)
    grad = ca.mtimes(A_grad, ca.vec(gr_blk))
    # Jacobian: every block entry has its own place; only the CCS order differs
    rows_j = (k[:, None] * ng + np.asarray(jr)[None, :]).ravel()
    cols_j = local[:, np.asarray(jc)].ravel()
    sp_j, perm_j = _ccs(ng * nseg, nx, rows_j, cols_j)
    jac = ca.MX(sp_j, ca.vec(j_blk)[perm_j.tolist()])
    # Hessian (upper triangle for IPOPT): blocks overlap on shared nodes, so scatter-add
    gi, gj = local[:, np.asarray(hr)].ravel(), local[:, np.asarray(hc)].ravel()
    r_h, c_h = np.minimum(gi, gj), np.maximum(gi, gj)
    sp_h, uniq = _ccs_unique(nx, r_h, c_h)
    A_h = _scatter(uniq, np.arange(len(uniq)), sp_h.nnz(), len(uniq))
    hess = ca.MX(sp_h, ca.mtimes(A_h, ca.vec(h_blk)))

    problem = {"x": X, "p": P, "f": f, "g": gvec}
    derivs = {
        "grad_f": ca.Function("grad_f", [X, P], [f, grad], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("jac_g", [X, P], [gvec, jac], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [X, P, lam_f, lam_g], [hess],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
    lbg = np.tile(seg_bounds[:, 0], nseg)
    ubg = np.tile(seg_bounds[:, 1], nseg)
    solver = _ipopt(problem, derivs, {})
    return _NLP(solver=solver, problem=problem, derivatives=derivs, lbg=lbg, ubg=ubg, nx=nx,
                layout=layout, M=M, nseg=nseg, line=line, closed=closed, param_names=names,
                build_time=_time.perf_counter() - t0)


def _scatter(rows, cols, nrow, ncol):
    """Sparse 0/1 matrix (DM) with ones at (rows[i], cols[i]); duplicates add up."""
    import casadi as ca
    from scipy.sparse import coo_matrix

    m = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nrow, ncol)).tocsc()
    m.sum_duplicates()
    m.sort_indices()
    sp = ca.Sparsity(nrow, ncol, m.indptr.tolist(), m.indices.tolist())
    return ca.DM(sp, m.data.tolist())


def _ccs(nrow, ncol, rows, cols):
    """Sparsity of distinct entries (rows[i], cols[i]) and the permutation into CCS order."""
    import casadi as ca

    order = np.lexsort((rows, cols))
    r, c = rows[order], cols[order]
    colptr = np.searchsorted(c, np.arange(ncol + 1))
    return ca.Sparsity(nrow, ncol, colptr.tolist(), r.tolist()), order


def _ccs_unique(n, rows, cols):
    """Sparsity of the distinct (row, col) pairs of an n x n matrix, and for each input entry the
    index of its nonzero."""
    import casadi as ca

    key = cols.astype(np.int64) * n + rows
    uniq, inverse = np.unique(key, return_inverse=True)
    r, c = uniq % n, uniq // n
    colptr = np.searchsorted(c, np.arange(n + 1))
    return ca.Sparsity(n, n, colptr.tolist(), r.tolist()), inverse


def _ipopt(problem, derivatives, options):
    import casadi as ca

    return ca.nlpsol("lap_ocp", "ipopt", problem,
                     {"ipopt": dict(DEFAULT_IPOPT, **options), "print_time": False,
                      "error_on_fail": False, **derivatives})


def _call(nlp, x0, p, lbx, ubx, ipopt_opts):
    """Run IPOPT; other options than the defaults use a solver variant built (once) from the
    same symbolic problem."""
    solver = nlp.solver
    if ipopt_opts:
        key = tuple(sorted(ipopt_opts.items()))
        if key not in nlp.variants:
            nlp.variants[key] = _ipopt(nlp.problem, nlp.derivatives, ipopt_opts)
        solver = nlp.variants[key]
    sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    return sol, solver.stats()
