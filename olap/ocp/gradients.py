"""Exact gradients of the optimal lap: the OCP's adjoints (seed paper section 3.4, done
properly).

``gradients(track, vehicle, parameters)``: dT/dp and dE/dp of the minimum-time lap from one
solve (or ``gradients(lap)`` of a solved OCP lap, e.g. one under an energy budget, which holds
the budget): parametric sensitivity of the NLP's KKT conditions (an adjoint solve with the KKT
matrix at the optimum, active constraints and bounds held), plus elasticities. The active set is
checked before it is held, and the solve refined where it is contradicted (``CONSISTENT``).
``lap_sensitivity``: the first-order change of the whole lap (the fit's Jacobians).
``olap.problem.Problem.gradients`` takes them with a problem file's [solver] options.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np

from ..errors import OlapError, OlapWarning, SolverError
from ..lap import Lap
from ..lap.energy import KWH
from . import ipopt, native
from .lap_ocp import LapOCP, variable_bounds
from .layout import V_SCALE
from .nlp import OCPSolution
from .parameters import resolve_parameters
from ..vehicle.state_figures import is_state_figure

ACTIVE_TOL = 1e-6  # a constraint or bound met to this (scaled) slack counts as active
KKT_REG = 1e-8  # primal-dual regularisation of the KKT matrix (degenerate active sets)
# IPOPT tolerance of the solve the gradients are taken at: None, the OCP's own (1e-6). The
# active set is told by slack AND multiplier (``_classify``), which holds at 1e-6: against
# central differences of 1e-10 re-solves (0.1 % steps) the largest relative error of dT, dE
# over the parameters was, Estoril 5 m (electric, 5 parameters): 1e-6 tol 7.8e-6 (slack
# alone: 1.8, i.e. wrong), 1e-8 tol 1.7e-6; Spa 2 m (electric prototype, 9 parameters): 1e-6
# tol the same figures as a 1e-10 solve to 1e-5 (slack alone at 1e-8: up to 1.3, wrong too).
# So one solve at the default tolerance, and the caller's lap (``gradients(lap)``) serves as
# it is: bench/bench_planning.py (Spa 2 m, min of 3) gradients 1.40-1.44 x one solve (25 it at
# 1e-8 + 0.14 s) -> 1.15 x (21 it + 0.07 s, the sensitivities contracted: ``_contract``).
GRADIENT_TOL = None
# The active set read off a solve (``_classify``) is checked before it is used: one Newton
# step onto it, from the factorisation the adjoints use, must keep every active row's and held
# bound's multiplier of its sign and every other row and variable within its bounds, to
# CONSISTENT (``_contradicted``). Where it does not, the contradicted constraints are put on
# their other side; where that set is contradicted too, the solve is refined (REFINE_IPOPT)
# and the same is done there (``_settle``). LMP3, Estoril at 5 m, free line, against central
# differences of 1e-11 re-solves: dE/dp read off the solve's own end point was wrong by up
# to 14x (tyre pdy2 -7.92e5 against -5.77e4 J, pdy1 -4.11e6 against -1.007e6, cda 7.82e6
# against 9.27e6; dT within 2e-4), after six refining iterations right to 1e-3 (dT to
# 1e-6); the two-track LMP3 there, fixed line, solved with bound pushes of 1e-3: dT/d
# cog_height 0.343 against 0.486 s/m, refined 0.486. Fixed lines at IPOPT's end point mostly
# pass (Spa 2 m, electric prototype: no refining, the sensitivities 27 ms). Where neither set
# holds after refining, a constraint is at its switch point; where its side changes a
# derivative by more than AGREE in elasticity (% per %) of T or E, that parameter's
# derivative is one-sided.
CONSISTENT = 1e-7
AGREE = 1e-4
# the refinement: IPOPT from the solution's own primal-dual point at mu 1e-8 (nothing pushed
# off its bounds), to 1e-9. Refining iterations (LMP3 Estoril free line 5 / 2 m, electric
# car's free line there at 2 m, two-track LMP3 fixed line at 5 m): 6, 7, 7, 1 (mu 1e-9 to
# 1e-10: 7, 8, 8, 2, the same figures to 7e-8 in elasticity; to 1e-8: 3, 4, 4, 1, but 1.2e-4)
REFINE_IPOPT = {"tol": 1e-9, "max_iter": 50, "warm_start_init_point": "yes", "mu_init": 1e-8,
                "warm_start_bound_push": 1e-12, "warm_start_bound_frac": 1e-12,
                "warm_start_slack_bound_push": 1e-12, "warm_start_slack_bound_frac": 1e-12,
                "warm_start_mult_bound_push": 1e-12}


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
    # the parameters whose dT/dp or dE/dp depends on which side of a constraint the lap lies
    # (a constraint at its switch point, even after refining the solve: a kink of T(p) or E(p),
    # the derivative one-sided); a warning names them
    one_sided: tuple = ()
    # whether the solve was refined before the adjoints (its active set was contradicted:
    # ``CONSISTENT``)
    refined: bool = False

    def elasticity(self, name, of="time"):
        base = self.time if of == "time" else self.energy
        d = self.dT if of == "time" else self.dE
        return d[name] * self.values[name] / base if base else float("nan")

    def to_dataframe(self):
        """The derivatives as a pandas DataFrame indexed by parameter (``olap.frames``):
        value (SI), dT/dp [s per SI unit], its elasticity, dE/dp [J per SI unit], its
        elasticity, one_sided; attrs: time_s, energy_J, label, refined."""
        from ..frames import frame

        p = list(self.parameters)
        return frame({"parameter": p, "value": [self.values[n] for n in p],
                      "dT_dp": [self.dT[n] for n in p],
                      "elasticity_T": [self.elasticity(n) for n in p],
                      "dE_dp_J": [self.dE[n] for n in p],
                      "elasticity_E": [self.elasticity(n, "energy") for n in p],
                      "one_sided": [n in self.one_sided for n in p]},
                     {"time_s": self.time, "energy_J": self.energy, "refined": self.refined,
                      "label": getattr(self.lap, "label", "")}, index="parameter")

    def table(self) -> str:
        w = max([26] + [len(n) + 2 for n in self.parameters])
        lines = [f"{'parameter':<{w}}{'value':>12}{'dT/dp':>13}{'elast. T':>10}"
                 f"{'dE/dp (kWh)':>14}{'elast. E':>10}"]
        for n in self.parameters:
            lines.append(f"{n:<{w}}{self.values[n]:>12.5g}{self.dT[n]:>13.5g}"
                         f"{self.elasticity(n):>10.4f}{self.dE[n] / KWH:>14.5g}"
                         f"{self.elasticity(n, 'energy'):>10.4f}"
                         + ("  one-sided" if n in self.one_sided else ""))
        return "\n".join(lines)


def _sensitivity_functions(nlp):
    """SX functions of a segment for the sensitivities, cached on the NLP, built from the
    transcription's own pieces (``olap.ocp.transcription``): the lap-time term of the objective
    and the store-energy term of the planning row, in s and J, the energy evaluated on the
    segment's net wheel force (``net_wheel_forces``: olap.lap.energy's definition, the lap's own
    energy); with their gradients, the mixed second derivatives of the Lagrangian (d/dp of
    its gradient in y) and the parameter Jacobian of the constraints. Every output dense
    (``_evaluate`` reads their nonzeros as the numbers)."""
    if "sensitivity" in nlp.derived:
        return nlp.derived["sensitivity"]
    import casadi as ca

    from .transcription import lap_time_term, net_wheel_forces, store_energy_term

    seg = nlp.segment
    y, d, p, st, car = seg.y, seg.d, seg.p, seg.state, seg.car
    T = lap_time_term(st) * (st.ds_ref / V_SCALE)  # [s]
    E = store_energy_term(car, st, *net_wheel_forces(car, st)) * (st.mg * st.ds_ref)  # [J]
    lam = ca.SX.sym("lam", seg.g.numel())
    lag = seg.obj + ca.dot(lam, seg.g)
    wy = ca.SX.sym("wy", y.numel(), 2)
    wg = ca.SX.sym("wg", seg.g.numel(), 2)
    grad_lag = ca.gradient(lag, y)
    fns = {
        "terms": lambda: ca.Function("sens_terms", [y, d, p], [
            ca.densify(e) for e in (E, T, ca.gradient(E, y), ca.gradient(T, y),
                                    ca.gradient(E, p))]),
        "mixed": lambda: ca.Function("sens_mixed", [y, d, p, lam],
                                     [ca.vec(ca.densify(ca.jacobian(grad_lag, p))),
                                      ca.vec(ca.densify(ca.jacobian(seg.g, p)))]),
        # w_y^T L_yp + w_g^T g_p of a segment for two weights (the columns of wy, wg): the
        # adjoints' products with the mixed blocks without forming them (2 np numbers a
        # segment instead of (ny + ng) np; Spa 2 m, 9 parameters: lap_gradients 0.14 -> 0.08 s)
        "contract": lambda: ca.Function("sens_contract", [y, d, p, lam, wy, wg], [ca.vec(
            ca.densify(ca.jacobian(ca.vertcat(*(ca.dot(wy[:, k], grad_lag) +
                                                ca.dot(wg[:, k], seg.g) for k in range(2))),
                                   p)))]),
    }
    nlp.derived["sensitivity"] = fns
    return fns


# per sensitivity function: the inputs every segment shares (p) and the outputs wanted summed
# over the segments (the lap's E and T, dE/dp, the contraction), which the map adds up itself
_SHARED_IN = [2]
_SUMMED_OUT = {"terms": [0, 1, 4], "mixed": [], "contract": [0]}


def _mapped(nlp, name):
    """The sensitivity function ``name`` mapped over the NLP's segments (p shared, the outputs
    of ``_SUMMED_OUT`` summed over them), built (and mapped: ~10 ms a function on Spa at 2 m)
    on first use, once per NLP; as native code when the NLP's own functions are
    (``olap.ocp.native``)."""
    cache = nlp.derived.setdefault("sensitivity_mapped", {})
    if name not in cache:
        fn = _sensitivity_functions(nlp)[name]()
        if nlp.native:
            fn = native.functions({name: fn})[name]
        cache[name] = fn.map(f"{name}_lap", "serial", nlp.layout.nseg, _SHARED_IN,
                             _SUMMED_OUT[name])
    return cache[name]


def _evaluate(fn, *args) -> list:
    """The outputs of the CasADi Function ``fn`` at the numbers ``args`` (one dense array an
    input, column-major as CasADi stores it), each as a numpy array of its nonzeros in
    CasADi's column-major order; evaluated into numpy's memory (``Function.buffer``), without
    the DM conversions of a call, which cost more than the evaluation (Spa 2 m, electric
    prototype: the Lagrangian Hessian 3.5 -> 0.4 ms, the constraint Jacobian 4.9 -> 0.3 ms)."""
    buf, run = fn.buffer()
    inputs = []
    for i, a in enumerate(args):
        a = np.ascontiguousarray(np.asarray(a, dtype=float).ravel(order="F"))
        if a.size != fn.nnz_in(i):
            raise ValueError(f"{fn.name()}: input {fn.name_in(i)} has {a.size} numbers, "
                             f"needs {fn.nnz_in(i)}")
        inputs.append(a)  # kept alive until run()
        buf.set_arg(i, memoryview(a))
    outs = [np.empty(fn.nnz_out(i)) for i in range(fn.n_out())]
    for i, out in enumerate(outs):
        buf.set_res(i, memoryview(out))
    run()
    return outs


def _sparse_out(nlp, fn_name, i, values):
    """Output ``i`` of the NLP's derivative Function ``fn_name`` as a scipy CSC matrix from its
    nonzeros ``values`` (``_evaluate``); the sparsity, the same at every point, is read once
    per NLP."""
    import scipy.sparse as sp

    cache = nlp.derived.setdefault("sensitivity_sparsity", {})
    key = (fn_name, i)
    if key not in cache:
        s = nlp.derivatives[fn_name].sparsity_out(i)
        cache[key] = (np.asarray(s.row(), dtype=np.int64),
                      np.asarray(s.colind(), dtype=np.int64), s.shape)
    row, colind, shape = cache[key]
    return sp.csc_matrix((values, row, colind), shape=shape)


@dataclass(frozen=True)
class _SegmentTerms:
    """The sensitivities' pieces assembled over x: the lap time T and energy E [s, J], their
    gradients in x, the direct dE/dp, the mixed Hessian L_xp (nx, np) and the rows' parameter
    Jacobian g_p (rows, np)."""

    T: float
    E: float
    gradT: np.ndarray
    gradE: np.ndarray
    dEdp: np.ndarray
    Lxp: np.ndarray
    Gp: np.ndarray


def _segment_terms(sol, mixed=True) -> _SegmentTerms:
    """``_sensitivity_functions`` mapped over the segments at the solution ``sol`` and
    scatter-added onto x (as the NLP's own assembly); ``mixed=False``: without L_xp and g_p
    (None; ``lap_gradients`` contracts them with its adjoints instead: ``_contract``)."""
    nlp, x, pval = sol.nlp, sol.x, sol.p
    lay = nlp.layout
    nseg, local, nx = lay.nseg, lay.local, lay.nx
    ny, npar, ng = local.shape[1], len(pval), nlp.segment.g.numel()
    Y = x[local].T  # (ny, nseg)
    D = _data(nlp)
    E, T, gE, gT, dEdp = _evaluate(_mapped(nlp, "terms"), Y, D, pval)
    idx = local.ravel()  # segment k's entry j of y is x[local[k, j]]: (ny, nseg) column-major
    gradE = np.bincount(idx, weights=gE.reshape(nseg, ny).ravel(), minlength=nx)
    gradT = np.bincount(idx, weights=gT.reshape(nseg, ny).ravel(), minlength=nx)
    terms = dict(T=float(T[0]), E=float(E[0]), gradT=gradT, gradE=gradE, dEdp=dEdp)
    if not mixed:
        return _SegmentTerms(**terms, Lxp=None, Gp=None)
    lam = sol.lam_g.reshape(nseg, ng).T
    Lyp, gp = _evaluate(_mapped(nlp, "mixed"), Y, D, pval, lam)
    Lxp = np.zeros((nx, npar))
    blocks = Lyp.reshape(nseg, npar, ny).transpose(0, 2, 1)  # (nseg, ny, np)
    np.add.at(Lxp, idx, blocks.reshape(nseg * ny, npar))
    Gp = gp.reshape(nseg, npar, ng).transpose(0, 2, 1).reshape(nseg * ng, npar)
    return _SegmentTerms(**terms, Lxp=Lxp, Gp=Gp)


def _data(nlp) -> np.ndarray:
    d = nlp.derived.get("data_array")
    if d is None:
        d = nlp.derived["data_array"] = np.asarray(nlp.data)
    return d


def _contract(sol, wx, wrows) -> np.ndarray:
    """sum over the segments of w_y^T L_yp + w_g^T g_p for weights ``wx`` on x (nx, 2) and
    ``wrows`` on the rows (rows, 2): (2, np), i.e. wx^T L_xp + wrows^T G_p."""
    nlp = sol.nlp
    lay = nlp.layout
    nseg, local = lay.nseg, lay.local
    ng, npar = nlp.segment.g.numel(), len(sol.p)
    Y, D, lam = sol.x[local].T, _data(nlp), sol.lam_g.reshape(nseg, ng).T
    WY = wx[local].transpose(1, 2, 0).reshape(-1, 2 * nseg, order="F")  # (ny, 2 nseg)
    WG = wrows.reshape(nseg, ng, 2).transpose(1, 2, 0).reshape(-1, 2 * nseg, order="F")
    c = _evaluate(_mapped(nlp, "contract"), Y, D, sol.p, lam, WY, WG)[0]  # (2 np,), summed
    return c.reshape(npar, 2).T


def _kkt_blocks(sol):
    """The Lagrangian Hessian H (symmetric, CSC), the constraint Jacobian J and the rows g at
    the solution."""
    import scipy.sparse as sp

    nlp = sol.nlp
    d = nlp.derivatives
    H = _sparse_out(nlp, "hess_lag", 0, _evaluate(d["hess_lag"], sol.x, sol.p, 1.0,
                                                  sol.lam_g)[0])
    H = (H + H.T - sp.diags(H.diagonal())).tocsc()
    g, jac = _evaluate(d["jac_g"], sol.x, sol.p)
    return H, _sparse_out(nlp, "jac_g", 1, jac), g


def _classify(nlp, x, g, lbx, ubx, lam_x, lam_g):
    """(active, held) masks: the active rows (equalities, and inequalities met to ACTIVE_TOL
    or whose multiplier exceeds their slack) and the variables held at a bound (the same
    test). IPOPT ends with slack x multiplier ~ mu on every inequality: an active one keeps a
    slack mu / multiplier that may be far above 1e-6 at tol 1e-6 (mu ~ 1e-7, a multiplier of
    1e-3 leaves 1e-4), an inactive one a multiplier mu / slack; so the larger of the two tells
    which, where the solve has settled (``_contradicted`` checks that). The slack test alone
    misread Spa at 2 m even at tol 1e-8 (gradients off by up to 130 %)."""
    eq = nlp.lbg == nlp.ubg
    active = eq | _met(g, nlp.lbg) | _met(g, nlp.ubg) | _held(g, nlp.lbg, nlp.ubg, lam_g)
    held = _met(x, lbx) | _met(x, ubx) | _held(x, lbx, ubx, lam_x)
    return active, held


def _sides(J, active, held):
    """(rows, free, fixed) index arrays of the masks of active rows and held variables. Active
    rows that only involve held variables (e.g. fd + fb <= grip with all four at zero)
    constrain nothing that moves: left out."""
    rows = np.nonzero(active)[0]
    free, fixed = np.nonzero(~held)[0], np.nonzero(held)[0]
    moving = np.asarray(abs(J[rows][:, free]).sum(axis=1)).ravel() > 0
    return rows[moving], free, fixed


def _bound_derivatives(sol, track, vehicle, lbx, ubx):
    """(d lbx/dp, d ubx/dp), each (nx, np), by a 1e-6 relative step: the bounds that move with
    the parameters (the speed cap, a sprint's start grip, an energy budget in units of m g ds).
    Forward (p >= 0 stays so); backward where p + h leaves the parameter's domain (an
    efficiency of 1)."""
    nlp, pval = sol.nlp, sol.p
    out = np.zeros((2, len(sol.x), len(pval)))
    for j, n in enumerate(nlp.param_names):
        h = 1e-6 * max(abs(pval[j]), 1e-3)
        try:
            moved = variable_bounds(nlp, track, vehicle.with_params({n: pval[j] + h}),
                                    sol.limit)
        except OlapError:
            h = -h
            moved = variable_bounds(nlp, track, vehicle.with_params({n: pval[j] + h}),
                                    sol.limit)
        for k, (b1, b2) in enumerate(zip((lbx, ubx), moved)):
            with np.errstate(invalid="ignore"):
                out[k, :, j] = np.nan_to_num((b2 - b1) / h, posinf=0.0, neginf=0.0)
    return out[0], out[1]


def _held_bound_derivatives(x, lbx, ubx, dbounds, fixed):
    """d(held bound)/dp (len(fixed), np): of each held variable's nearer bound (``_toward``)."""
    upper = _toward(x[fixed], lbx[fixed], ubx[fixed])
    return np.where(upper[:, None], dbounds[1][fixed], dbounds[0][fixed])


def lap_gradients(lap, parameters=None) -> Gradients:
    """dT/dp and dE/dp at the optimum ``lap`` (a converged OCP lap with its ``solution``); see
    the module doc. With the active set held, x*(p) moves by dx_F = -K^-1 (R_F, R_A) and
    dT/dp = grad_T_B dx_B/dp - adj_T . R, R = (L_xp + H_FB dx_B/dp, g_p + J_AB dx_B/dp); E
    the same plus its direct dependence on p. An energy budget or time cap of the lap's
    solve is held as the bound it is. A solve whose active set is contradicted
    (``_contradicted``) is refined first (``_settled``); parameters whose derivatives still
    depend on the side of a constraint are ``one_sided`` (and warned of)."""
    t0 = _time.perf_counter()
    sol = getattr(lap, "solution", None)
    if sol is None or not lap.success:
        raise SolverError("gradients need a converged OCP lap solved in this process "
                          "(Lap.solution; a QSS lap, a failed solve or a lap sent between "
                          "processes has none)")
    nlp, vehicle, track = sol.nlp, lap.vehicle, lap.track
    names = list(nlp.param_names)
    parameters = resolve_parameters(vehicle, parameters, figures=True) if parameters else \
        tuple(names)
    figures = tuple(n for n in parameters if is_state_figure(vehicle, n))
    if figures:  # the powertrain states' figures: structure, not NLP parameters
        return _with_figures(lap, parameters, figures, t0)
    idx = [names.index(n) for n in parameters]
    lbx, ubx = _solved_bounds(sol, track, vehicle)
    dbounds = _bound_derivatives(sol, track, vehicle, lbx, ubx)
    dT, dE, terms, differ, refined = _settled(sol, lbx, ubx, dbounds, idx)
    one_sided = tuple(n for n, bad in zip(parameters, differ) if bad)
    if one_sided:
        import warnings

        warnings.warn(f"gradients: {', '.join(one_sided)}: the derivative is one-sided "
                      f"(a constraint of the optimal lap is at its switch point: T(p) or E(p) "
                      f"has a kink there); the figure is one side's", OlapWarning, stacklevel=2)
    return Gradients(parameters=parameters,
                     values={n: float(sol.p[i]) for n, i in zip(parameters, idx)},
                     dT={n: float(dT[i]) for n, i in zip(parameters, idx)},
                     dE={n: float(dE[i]) for n, i in zip(parameters, idx)},
                     time=terms.T, energy=terms.E, lap=lap,
                     wall_time=_time.perf_counter() - t0, one_sided=one_sided,
                     refined=refined)


def _with_figures(lap, parameters, figures, t0) -> Gradients:
    """``lap_gradients`` of NLP parameters and the powertrain states' ``figures`` together
    (``figure_gradients``), in the order of ``parameters``."""
    rest = tuple(n for n in parameters if n not in figures)
    base = lap_gradients(lap, rest) if rest else None
    dT, dE, values, sol = figure_gradients(lap, figures)
    if base is not None:
        dT, dE, values = base.dT | dT, base.dE | dE, base.values | values
    terms = _segment_terms(sol, mixed=False)
    return Gradients(parameters=parameters, values={n: values[n] for n in parameters},
                     dT={n: dT[n] for n in parameters}, dE={n: dE[n] for n in parameters},
                     time=terms.T, energy=terms.E, lap=lap,
                     wall_time=_time.perf_counter() - t0,
                     one_sided=base.one_sided if base else (),
                     refined=(base.refined if base else False) or sol is not lap.solution)


FIGURE_STEP = 1e-4  # the relative step of a figure's partial derivatives (``figure_gradients``)


def _at_figure(sol, track, car):
    """(g, grad_x L, lbx, ubx, T, E) of the NLP of ``car`` (its own build, the same layout) at
    ``sol``'s primal-dual point: the rows, the Lagrangian's gradient f_x + J^T lam_g, the
    bounds and the time and energy terms."""
    nlp = LapOCP(track, car, line=sol.nlp.line, planning=sol.nlp.planning).nlp
    if nlp.layout.nx != len(sol.x) or len(nlp.lbg) != len(sol.lam_g):
        raise SolverError("gradients: a powertrain state figure changed the NLP's shape")
    at = OCPSolution(nlp=nlp, x=sol.x, lam_x=sol.lam_x, lam_g=sol.lam_g, p=sol.p,
                     limit=sol.limit)
    g, jac = _evaluate(nlp.derivatives["jac_g"], sol.x, sol.p)
    J = _sparse_out(nlp, "jac_g", 1, jac)
    lbx, ubx = variable_bounds(nlp, track, car, sol.limit)
    terms = _segment_terms(at, mixed=False)
    return (np.asarray(g).ravel(), _objective_gradient(at) + J.T @ sol.lam_g, lbx, ubx,
            terms.T, terms.E)


def figure_gradients(lap, figures) -> tuple:
    """({figure: dT/dθ}, {figure: dE/dθ}, {figure: value}, sol) of the powertrain states'
    ``figures`` (``olap.vehicle.state_figures``, per the file's unit) at the optimum ``lap``.
    A figure is structure of the NLP (its rows and bounds are built from it), so it enters
    as the parameter of a family of NLPs in the same variables: the partial derivatives of
    the rows g_θ, of the Lagrangian's gradient L_xθ, of the bounds and of T and E, each a
    central difference of that family's NLPs (built for θ ± h, FIGURE_STEP) at the solution's
    fixed primal-dual point (no re-solve: smooth functions of θ, O(h^2)), then the same
    adjoint as an NLP parameter's (``_adjoint_derivatives``): dT/dθ = grad_T_B dx_B/dθ -
    adj . (L_xθ + H_FB dx_B/dθ, g_θ + J_AB dx_B/dθ). A start value or a limit is a bound of
    the built NLP alone (its rows unchanged: the same NLP)."""
    from ..vehicle.state_figures import figure_value, with_figures

    sol, vehicle, track = lap.solution, lap.vehicle, lap.track
    lbx, ubx = _solved_bounds(sol, track, vehicle)
    sol, H, J, g, active, held = _confirmed(sol, lbx, ubx)
    terms = _segment_terms(sol, mixed=False)
    rows, free, fixed, adj = _checked_solve(sol, H, J, g, lbx, ubx, active, held,
                                            np.column_stack([terms.gradT, terms.gradE]))[:4]
    dT, dE, values = {}, {}, {}
    for name in figures:
        value = values[name] = float(figure_value(vehicle, name))
        h = FIGURE_STEP * max(abs(value), 1.0)
        plus, minus = (_at_figure(sol, track, with_figures(vehicle, {name: value + d}))
                       for d in (h, -h))
        with np.errstate(invalid="ignore"):  # an infinite bound: inf - inf, no change
            gp, lxp, dlb, dub, dt_dir, de_dir = ((a - b) / (2 * h) for a, b in zip(plus, minus))
        dlb, dub = (np.nan_to_num(d, nan=0.0, posinf=0.0, neginf=0.0) for d in (dlb, dub))
        dxB = _held_bound_derivatives(sol.x, lbx, ubx, (dlb[:, None], dub[:, None]),
                                      fixed)[:, 0]
        r = np.concatenate([lxp[free] + H[free][:, fixed] @ dxB,
                            gp[rows] + J[rows][:, fixed] @ dxB])
        adjR = adj.T @ r
        dT[name] = float(dt_dir + terms.gradT[fixed] @ dxB - adjR[0])
        dE[name] = float(de_dir + terms.gradE[fixed] @ dxB - adjR[1])
    return dT, dE, values, sol


def _settled(sol, lbx, ubx, dbounds, idx):
    """(dT, dE, terms, differ, refined) on an active set the Newton step onto it does not
    contradict (``_settle``). dT, dE (np,); ``differ``: where no set holds even after refining,
    for each parameter of ``idx`` whether its derivatives on the set read off and on that set
    with its contradicted constraints on their other side disagree (beyond AGREE in
    elasticity); else all False; ``refined``: whether they are taken at the refined solve."""
    terms = {}

    def evaluate(sol, H, J, g, active, held):
        if id(sol) not in terms:
            terms[id(sol)] = _segment_terms(sol, mixed=False)
        t = terms[id(sol)]
        dT, dE, *bad = _adjoint_derivatives(sol, t, H, J, g, lbx, ubx, dbounds, active, held)
        return (dT, dE, t), *bad

    settled, (dT, dE, t), last = _settle(sol, lbx, ubx, evaluate)
    differ = np.zeros(len(idx), dtype=bool)
    if last is not None:
        dT2, dE2, _ = last
        p = np.abs(sol.p[idx])
        differ = (np.abs(dT[idx] - dT2[idx]) * p > AGREE * abs(t.T)) | \
            (np.abs(dE[idx] - dE2[idx]) * p > AGREE * abs(t.E))
    return dT, dE, t, differ, settled is not sol


FLIPS = 3  # contradicted constraints put on their other side, at most this many times a solve
# and, where the Newton step crosses a bound (an unsettled solve: a free line at IPOPT's end
# point, 14-88 contradicted, refined instead), only where at most this many are. Where only
# multipliers have the wrong sign (dependent constraints at apexes: the two-track car's fixed
# lines at 5 m, 2-30), any number: its refined solves 14 -> 10 of 25, the figures within
# 3.3e-6 in elasticity of a refined solve's
FLIP_AT_MOST = 16


def _settle(sol, lbx, ubx, evaluate, flips_refined=FLIPS):
    """(sol, out, last): ``evaluate(sol, H, J, g, active, held)`` -> (out, bad_rows,
    bad_vars, crossed) on the active set read off ``sol`` (``_classify``); where the Newton
    step contradicts it (``_contradicted``), on that set with the contradicted constraints on
    their other side, up to FLIPS times (FLIP_AT_MOST; dependent constraints, e.g. a speed
    bound and a grip row at an apex, share a multiplier the step may split with a wrong sign:
    one flip puts both free, the next puts the row back); then the same at the refined solve
    (``_refined``; ``flips_refined`` flips there); flipping stops where it contradicts as
    many constraints as before.
    ``last`` is None where a set held (or no flip was tried), else the ``out`` of the set with
    the first contradicted constraints flipped (``out`` then the read-off set's)."""
    for attempt in range(2):
        H, J, g = _kkt_blocks(sol)
        active, held = _classify(sol.nlp, sol.x, g, lbx, ubx, sol.lam_x, sol.lam_g)
        outs, before = [], None
        for _ in range((FLIPS if attempt == 0 else flips_refined) + 1):
            out, bad_rows, bad_vars, crossed = evaluate(sol, H, J, g, active, held)
            bad = int(bad_rows.sum() + bad_vars.sum())
            if not bad:
                return sol, out, None
            if before is not None and bad >= before:  # flipping spreads: not a cure
                break
            outs.append(out)
            if crossed and bad > FLIP_AT_MOST:  # an unsettled solve: refine it, not guess
                break
            before = bad
            active, held = active ^ bad_rows, held ^ bad_vars
        refined = _refined(sol, lbx, ubx) if attempt == 0 else None
        if refined is None:
            break
        sol = refined
    return sol, outs[0], outs[1] if len(outs) > 1 else None


def _confirmed(sol, lbx, ubx):
    """(sol, H, J, g, active, held): ``sol`` or its refined solve, its KKT blocks
    (``_kkt_blocks``) and the masks of its active rows and held variables, on a set the Newton
    step onto it does not contradict where one is found (``_settle``)."""

    def evaluate(sol, H, J, g, active, held):
        return (H, J, g, active, held), *_checked_solve(sol, H, J, g, lbx, ubx, active,
                                                        held)[4:]

    # a fit asks for many: no flips at a refined solve (each a factorisation; a set still
    # contradicted there is degenerate, its multipliers split, the step the same)
    sol, out, _ = _settle(sol, lbx, ubx, evaluate, flips_refined=0)
    return (sol, *out)


def _checked_solve(sol, H, J, g, lbx, ubx, active, held, rhs_x=None):
    """(rows, free, fixed, z, bad_rows, bad_vars, crossed): the KKT system of the active set
    (``active``, ``held``; ``_sides``) solved for the columns ``rhs_x`` (nx, k) on the free
    variables (the active rows' part zero; None: none) and, in the same factorisation, for the
    Newton step onto the set (``_polish_rhs``), z holding the former; and what that step
    contradicts (``_contradicted``)."""
    rows, free, fixed = _sides(J, active, held)
    grad = _objective_gradient(sol)
    k = 0 if rhs_x is None else rhs_x.shape[1]
    rhs = np.zeros((len(free) + len(rows), k + 1))
    if k:
        rhs[: len(free), :k] = rhs_x[free]
    rhs[:, k] = _polish_rhs(sol, grad, H, J, g, lbx, ubx, rows, free, fixed)
    z = _kkt_solve(H, J, rows, free, rhs)
    return (rows, free, fixed, z[:, :k],
            *_contradicted(sol, grad, H, J, g, lbx, ubx, active, held, rows, free, fixed,
                           z[:, k]))


def _refined(sol, lbx, ubx):
    """The solution of ``sol``'s NLP refined from its own primal-dual point (REFINE_IPOPT), or
    None where IPOPT does not converge."""
    nlp = sol.nlp
    r, stats = ipopt.call(nlp, sol.x, sol.p, lbx, ubx, nlp.lbg, nlp.ubg, REFINE_IPOPT,
                          lam_x0=sol.lam_x, lam_g0=sol.lam_g)
    if not stats.get("success", False):
        return None
    return OCPSolution(nlp=nlp, x=np.asarray(r["x"]).ravel(),
                       lam_x=np.asarray(r["lam_x"]).ravel(),
                       lam_g=np.asarray(r["lam_g"]).ravel(), p=sol.p, limit=sol.limit)


def _adjoint_derivatives(sol, terms, H, J, g, lbx, ubx, dbounds, active, held):
    """(dT, dE, bad_rows, bad_vars, crossed): dT, dE (np,) with the masks of active rows and
    held variables ``active``, ``held`` (``lap_gradients``' formula), and what the Newton step
    onto that set contradicts (``_contradicted``, from the same factorisation)."""
    rows, free, fixed, adj, *contradicted = _checked_solve(
        sol, H, J, g, lbx, ubx, active, held, np.column_stack([terms.gradT, terms.gradE]))
    dxB = _held_bound_derivatives(sol.x, lbx, ubx, dbounds, fixed)
    # adj . R, R = (L_xp + H_FB dx_B/dp, g_p + J_AB dx_B/dp) on the free variables and the
    # active rows: the L_xp, g_p part contracted segment by segment (``_contract``)
    wx = np.zeros((len(sol.x), 2))
    wx[free] = adj[: len(free)]
    wr = np.zeros((len(sol.lam_g), 2))
    wr[rows] = adj[len(free):]
    adjR = _contract(sol, wx, wr) + adj.T @ np.vstack([H[free][:, fixed] @ dxB,
                                                       J[rows][:, fixed] @ dxB])  # (2, np)
    dT = terms.gradT[fixed] @ dxB - adjR[0]
    dE = terms.dEdp + terms.gradE[fixed] @ dxB - adjR[1]
    return (dT, dE, *contradicted)


def _toward(values, lo, hi):
    """Whether each constraint's side is its upper bound: the nearer finite bound (also of a
    constraint a flip put on a bound: the one the Newton step crossed)."""
    with np.errstate(invalid="ignore"):
        return np.abs(hi - values) <= np.abs(values - lo)


def _bound_values(values, lo, hi):
    """The bound each constraint is held at (``_toward``)."""
    return np.where(_toward(values, lo, hi), hi, lo)


def _objective_gradient(sol) -> np.ndarray:
    """The NLP objective's gradient (nx,) at the solution."""
    nlp = sol.nlp
    return _sparse_out(nlp, "grad_f", 1, _evaluate(nlp.derivatives["grad_f"], sol.x,
                                                   sol.p)[1]).toarray().ravel()


def _polish_rhs(sol, grad, H, J, g, lbx, ubx, rows, free, fixed):
    """The right-hand side of the Newton step onto the active set (``_contradicted``): the
    free variables' stationarity -(grad f + H_FB dx_B) and the active rows' distance to their
    bounds (b_A - g_A - J_AB dx_B), dx_B the held variables' distance to their bounds; ``grad``
    the objective's gradient (``_objective_gradient``)."""
    nlp = sol.nlp
    dxB = _bound_values(sol.x, lbx, ubx)[fixed] - sol.x[fixed]
    bA = _bound_values(g, nlp.lbg, nlp.ubg)[rows]
    return np.concatenate([-grad[free] - H[free][:, fixed] @ dxB,
                           bA - g[rows] - J[rows][:, fixed] @ dxB])


def _contradicted(sol, grad, H, J, g, lbx, ubx, active, held, rows, free, fixed, step):
    """(bad_rows, bad_vars, crossed): masks of the constraints whose side the Newton step onto
    the active set contradicts, and whether the step crossed a bound (else only multipliers
    have the wrong sign): one step (dx_F, lambda_A) of the KKT conditions with the active rows at
    their bounds and the held variables at theirs, from the same factorisation as the
    adjoints. A consistent active set leaves every active row's and held bound's new
    multiplier of its sign and every other row and variable within its bounds (to CONSISTENT);
    a row or bound that breaks this is on the other side at the optimum."""
    nlp = sol.nlp
    nF = len(free)
    dx = np.zeros(len(sol.x))
    dx[free] = step[:nF]
    dx[fixed] = _bound_values(sol.x, lbx, ubx)[fixed] - sol.x[fixed]
    lam_g = np.zeros(len(g))
    lam_g[rows] = step[nF:]
    lam_x = -(grad + H @ dx + J.T @ lam_g)  # the bound multipliers (zero where free)
    eq = nlp.lbg == nlp.ubg
    up_g, up_x = _toward(g, nlp.lbg, nlp.ubg), _toward(sol.x, lbx, ubx)
    sign_g = np.where(up_g, lam_g, -lam_g)
    sign_x = np.where(up_x, lam_x, -lam_x)
    g_new, x_new = g + J @ dx, sol.x + dx
    tol_g = CONSISTENT * (1 + np.abs(np.where(np.isfinite(nlp.ubg), nlp.ubg, 0)))
    tol_x = CONSISTENT * (1 + np.abs(np.where(np.isfinite(ubx), ubx, 0)))
    in_rows = np.zeros(len(g), dtype=bool)
    in_rows[rows] = True
    # an active row of held variables only (left out of the step, ``_sides``) shares their
    # bound multipliers in a way the step does not know: their signs are not tested
    shared = np.zeros(len(sol.x), dtype=bool)
    shared[J[np.nonzero(active & ~in_rows)[0]].tocsr().indices] = True
    crossed_g = ~active & ((g_new > nlp.ubg + tol_g) | (g_new < nlp.lbg - tol_g))
    crossed_x = ~held & ((x_new > ubx + tol_x) | (x_new < lbx - tol_x))
    bad_rows = (in_rows & ~eq & (sign_g < -CONSISTENT)) | crossed_g
    bad_vars = (held & ~shared & (lbx != ubx) & (sign_x < -CONSISTENT)) | crossed_x
    return bad_rows, bad_vars, bool(crossed_g.any() or crossed_x.any())


@dataclass(frozen=True)
class LapSensitivity:
    """How the optimal lap moves with vehicle parameters: d(node speed)/dp [m/s per SI unit
    of p] at the lap's nodes (N + 1, the closing node repeating the first), d(lateral offset)/dp
    [m per unit] (zeros on the fixed line), dT/dp [s] and dE/dp [J of store energy], from one
    forward solve of the same KKT system as ``lap_gradients`` (active set held)."""

    parameters: tuple
    values: dict
    dv: np.ndarray
    dn: np.ndarray
    dT: np.ndarray
    dE: np.ndarray


def lap_sensitivity(lap, parameters) -> LapSensitivity:
    """The first-order change of the whole optimal lap with ``parameters`` (the parametric
    sensitivity dx*/dp of the NLP's KKT conditions, Fiacco 1976; here
    dx_F = -K^-1 (L_xp + H_FB dx_B/dp; g_p + J_AB dx_B/dp), dx_B from the moving bounds), for
    Jacobians of fits to a measured lap. dT and dE agree with ``lap_gradients``' adjoints; as
    there, a solve whose active set is contradicted is refined first (``_confirmed``)."""
    sol = getattr(lap, "solution", None)
    if sol is None or not lap.success:
        raise SolverError("sensitivities need a converged OCP lap solved in this process "
                          "(Lap.solution)")
    nlp, vehicle, track = sol.nlp, lap.vehicle, lap.track
    names = list(nlp.param_names)
    parameters = resolve_parameters(vehicle, parameters)
    lbx, ubx = _solved_bounds(sol, track, vehicle)
    sol, H, J, g, active, held = _confirmed(sol, lbx, ubx)
    terms = _segment_terms(sol)
    rows, free, fixed = _sides(J, active, held)
    dxB = _held_bound_derivatives(sol.x, lbx, ubx, _bound_derivatives(sol, track, vehicle, lbx,
                                                                     ubx), fixed)
    R = np.vstack([terms.Lxp[free] + H[free][:, fixed] @ dxB,
                   terms.Gp[rows] + J[rows][:, fixed] @ dxB])
    step = _kkt_solve(H, J, rows, free, -R)
    dx = np.zeros((len(sol.x), len(names)))
    dx[free] = step[: len(free)]
    dx[fixed] = dxB
    idx = [names.index(n) for n in parameters]
    lay = nlp.layout

    def nodes(name, scale):
        if name not in lay:
            return np.zeros((len(lap.s), len(idx)))
        a = dx[lay[name]][:, idx] * scale
        return np.vstack([a, a[:1]]) if lay.closed else a

    return LapSensitivity(parameters=parameters,
                          values={n: float(sol.p[i]) for n, i in zip(parameters, idx)},
                          dv=nodes("v", V_SCALE), dn=nodes("n", 1.0),
                          dT=(terms.gradT @ dx)[idx], dE=(terms.dEdp + terms.gradE @ dx)[idx])


def _kkt_solve(H, J, rows, free, rhs):
    """Solve the KKT system of the free variables and the active rows,
    [[H_FF + r I, J_AF^T], [J_AF, -r I]] z = rhs (rhs: free rows then active rows, one column
    a right-hand side), r = KKT_REG (degenerate active sets, dependent constraints at apexes,
    make it singular; the tiny primal-dual regularisation picks the least-change solution)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    JAF, nA = J[rows][:, free], len(rows)
    K = sp.bmat([[H[free][:, free] + KKT_REG * sp.eye(len(free)), JAF.T],
                 [JAF, -KKT_REG * sp.eye(nA)]], format="csc")
    return splu(K).solve(np.asarray(rhs, float))


def _solved_bounds(sol, track, vehicle):
    """(lbx, ubx) the solution was solved within (its energy budget or time cap included)."""
    return variable_bounds(sol.nlp, track, vehicle, sol.limit)


def _held(values, lo, hi, lam):
    """Where the multiplier ``lam`` (CasADi's sign: > 0 at an upper bound, < 0 at a lower)
    exceeds the slack to the bound it pushes against (finite bounds only)."""
    with np.errstate(invalid="ignore"):
        up = (lam > 0) & np.isfinite(hi) & (lam > np.abs(hi - values))
        down = (lam < 0) & np.isfinite(lo) & (-lam > np.abs(values - lo))
    return up | down


def _met(values, bounds):
    """Where ``values`` meet finite ``bounds`` to ACTIVE_TOL (relative)."""
    finite = np.isfinite(bounds)
    out = np.zeros(len(values), dtype=bool)
    out[finite] = np.abs(values[finite] - bounds[finite]) <= ACTIVE_TOL * (1 + np.abs(
        bounds[finite]))
    return out


def gradients(track, vehicle=None, *, parameters=None, line: str | None = None, warm_start=None,
              ipopt: dict | None = None, progress=None) -> Gradients:
    """Solve the minimum-time OCP of ``vehicle`` on ``track`` and return dT/dp, dE/dp for
    ``parameters`` (names as ``resolve_parameters`` takes them; default: the car's
    ``default_gradient_parameters()``: mass, cda, cla, frr, pdx1, pdx2, pdy1, pdy2 and the power
    parameter; a two-track car: its chassis and tyre figures). ``warm_start``: the lap the solve
    starts from (default: the OCP's own, ``LapOCP.solve``); ``line``: "fixed" (default) or
    "free"; ``ipopt``: IPOPT options.

    ``gradients(lap, parameters=...)``: those of a lap ``LapOCP.solve`` returned (its
    ``solution``), as it was solved: an energy budget or a time cap is held (dT/dp at a fixed
    budget). The active set is read off the solution by slack and multiplier: a lap solved at
    the OCP's default tolerance (1e-6) serves, as the solve here (``GRADIENT_TOL``).
    ``progress(step)``: called with "solve" and "sensitivities" as each step ends.
    ``olap.problem.Problem.gradients`` takes a problem file's [solver] line and IPOPT options."""
    if isinstance(track, Lap):
        if vehicle is not None or line is not None or warm_start is not None or ipopt is not None:
            raise TypeError("gradients(lap, parameters=...): a solved lap takes no more "
                            "arguments (its track, car, line and solve are its own)")
        lap = track
        names = lap.vehicle.default_gradient_parameters() if parameters is None else parameters
        return lap_gradients(lap, resolve_parameters(lap.vehicle, names, figures=True))
    if vehicle is None:
        raise TypeError("gradients(track, vehicle, ...) or gradients(lap, ...)")
    if parameters is None:
        parameters = vehicle.default_gradient_parameters()
    parameters = resolve_parameters(vehicle, parameters, figures=True)  # before the solve
    ocp = LapOCP(track, vehicle, line=line or "fixed")
    # the active set is told by slack and multiplier (``_classify``): the OCP's own
    # tolerance serves (GRADIENT_TOL None), one solve as ``solve_ocp`` would do
    tight = {} if GRADIENT_TOL is None else {"tol": GRADIENT_TOL}
    lap = ocp.solve(vehicle, warm_start=warm_start, ipopt=dict(tight, **(ipopt or {})))
    if not lap.success:
        raise SolverError(f"the OCP did not converge: {lap.message}")
    if progress:
        progress("solve")
    out = lap_gradients(lap, parameters)
    if progress:
        progress("sensitivities")
    return out


__all__ = ["ACTIVE_TOL", "AGREE", "CONSISTENT", "GRADIENT_TOL", "Gradients", "KKT_REG",
           "LapSensitivity", "REFINE_IPOPT", "gradients", "lap_gradients", "lap_sensitivity"]
