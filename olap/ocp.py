"""Minimum-time optimal control of a car on a discretised track (IPOPT via CasADi).

The problem, in the spatial domain (arc length s of the centre line as independent variable):

    minimise    T = sum_i 2 ds sigma_i / (v_i + v_i+1)                     (lap time)
    states      v (speed); free line also n (lateral offset), xi (heading error)
    controls    fd, fb >= 0 (tyre drive / brake force, constant per segment); free line ay;
                with energy planning on an electric car also fr (regenerative share of fb)
    dynamics    M (v_i+1^2 - v_i^2) / (2 ds sigma_i) = fd_i - fb_i - kd vbar_i^2 - c_i
                n'  = sigma sin(xi),  xi' = sigma ay / v^2 - kappa        (trapezoidal)
                sigma = (1 - n kappa) / cos(xi), per segment the mean of its two nodes
    path        node:    (a_i / Fx_max(v_i))^2 + (m ay_i / Fy_max(v_i))^2 <= 1, a_i >= 0
                         (a: the grip the lateral force leaves, eq. 13; eq. 9-10 at a = 0)
                segment: fd_i + fb_i <= (a_i + a_i+1) / 2 (trapezoidal grip over the segment)
                         powertrain envelope at vbar (eq. 5, 8b)
                bounds:  -w_right + w/2 <= n <= w_left - w/2, 1 - n kappa >= 0.1
    boundary    closed lap: periodic; sprint: v_0 = start speed
    planning    E = sum_i (fd_i L_i / eta - eta_regen fr_i L_i) <= budget (olap.energy's
                definition), fr <= fb, fr (v_i + v_i+1)/2 <= regen_power; or minimise E with
                T <= cap (``objective="energy"``)

with M = m + m_f, vbar^2 the mean of the segment's nodes' v^2, L_i = ds sigma_i, and on the fixed
line n = xi = 0, ay = v^2 kappa. This is the QSS's discretisation (``olap.qss``)
exactly, so the QSS lap is a feasible point and the warm start, and the OCP lap time is <= the
QSS's.

A two-track car (``olap.two_track``) drives on its own envelope, in closed form: each node has
a drive grip a_i and a braking grip ab_i (with ideal brakes also the front axle's part abf_i),
and the rows of ``TwoTrackVehicle.envelope_rows`` hold at (v_i, ay_i, a_i) and
(v_i, ay_i, -ab_i): every loaded wheel inside its own friction ellipse under the load transfer
its force causes, each axle holding its yaw-balanced share of m ay. The segment rows become
fd_i <= (a_i + a_i+1)/2 and fb_i <= (ab_i + ab_i+1)/2. The QSS reads the same envelope from
exactly solved tables, so its lap is feasible here to their interpolation (~1e-4 of the load).

The scheme is second-order in ds (trapezoidal grip, resistance and powertrain at the segment's
mean v^2; trapezoidal n, xi).

The NLP is built once per problem shape: one SX function of a segment and its exact derivatives,
mapped over all segments (``Function.map``), with the global gradient, Jacobian and Hessian
assembled from the mapped blocks by constant sparse index maps. Vehicle parameters are NLP
parameters, so ``LapOCP.solve(vehicle=...)`` re-solves a changed car without rebuilding.
"""
from __future__ import annotations

import time as _time
from contextlib import contextmanager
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
SLOWER_TOL = 1e-4  # a converged OCP slower than its QSS warm start by more than this fails

PARAMS = ("mass", "rotating_mass", "aero.cda", "aero.cla", "aero.rho", "tyre.frr", "tyre.fz0",
          "tyre.pdx1", "tyre.pdx2", "tyre.pdy1", "tyre.pdy2", "tyre.pdy3", "tyre.gamma",
          "tyre.lambda_mux", "tyre.lambda_muy")
POWERTRAIN_PARAMS = {
    "power": ("powertrain.max_power", "powertrain.drive_efficiency"),
    "electric": ("powertrain.max_power", "powertrain.max_torque",
                 "powertrain.drive_efficiency", "powertrain.regen_power",
                 "powertrain.regen_efficiency"),
    "ice": ("powertrain.torque_factor", "powertrain.engine_efficiency"),
}
PLANNING = (None, "budget", "min_energy")  # what the cumulative variable q counts (see _build)
REGEN_INCENTIVE = 1e-4  # objective credit per unit of scaled regen force (see _segment_function)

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


_TYRE = ("frr", "fz0", "pdx1", "pdx2", "pdy1", "pdy2", "pdy3", "gamma", "lambda_mux",
         "lambda_muy")
TWO_TRACK_PARAMS = (("mass", "rotating_mass", "aero.cda", "aero.cla", "aero.rho")
                    + tuple(f"chassis.{k}" for k in (
                        "cog_height", "wheelbase", "front_weight_fraction", "track_front",
                        "track_rear", "roll_stiffness_front_fraction"))
                    + tuple(f"tyre_{axle}.{k}" for axle in ("front", "rear") for k in _TYRE))


def _is_two_track(vehicle) -> bool:
    return getattr(vehicle, "model", "point_mass") == "two_track"


def parameter_names(vehicle) -> tuple:
    """The vehicle parameters that are NLP parameters (re-solve without rebuilding)."""
    if _is_two_track(vehicle):
        base = TWO_TRACK_PARAMS
        if vehicle.front_downforce_fraction is not None:
            base += ("front_downforce_fraction",)
        if not isinstance(vehicle.brake_front_fraction, str) \
                and 0 < vehicle.brake_front_fraction < 1:
            base += ("brake_front_fraction",)
    else:
        base = PARAMS
    return base + POWERTRAIN_PARAMS[vehicle.powertrain.kind]


def _structure_key(vehicle):
    """What the NLP's shape depends on, beyond the parameter values."""
    pt = vehicle.powertrain
    if pt.kind == "ice":
        key = ("ice", pt.rpm, pt.torque, pt.gear_ratios, pt.final_drive, pt.wheel_radius,
               pt.rpm_limit, pt.driveline_efficiency)
    else:
        key = (pt.kind,)
    if _is_two_track(vehicle):  # which wheels drive and brake, and what is a parameter
        bf = vehicle.brake_front_fraction
        brakes = bf if isinstance(bf, str) or bf in (0, 1) else "fixed"
        key += ("two_track", vehicle.driven, brakes, vehicle.front_downforce_fraction is None,
                vehicle.inner_wheel_limits, vehicle.slides_before_lift)
    return key


def _serves(built, key) -> bool:
    """Whether an NLP built for structure ``built`` solves a vehicle of structure ``key``: the
    same, or a two-track NLP with rows the vehicle does not need (both wheels' rows serve a car
    whose inner wheel limits; load rows serve a car that slides before a wheel lifts)."""
    if built == key:
        return True
    if "two_track" not in built or len(built) != len(key):
        return False
    *b, b_inner, b_slides = built
    *k, k_inner, k_slides = key
    return b == k and (k_inner or not b_inner) and (k_slides or not b_slides)


@dataclass(eq=False)
class _NLP:
    """A built NLP: the IPOPT solver, its symbolic problem and the variable layout."""

    solver: object
    problem: dict  # {"x", "p", "f", "g"}: MX expressions
    derivatives: dict  # grad_f, jac_g, hess_lag: CasADi Functions
    lbg: np.ndarray
    ubg: np.ndarray
    nx: int
    layout: dict  # name -> index array into x
    M: int
    nseg: int
    line: str
    closed: bool
    planning: str | None
    regen: bool
    param_names: tuple
    build_time: float
    segment: object = None  # the symbolic _Segment (for sensitivities)
    powertrain: object = None
    vehicle: object = None  # a two-track car: the template the segment was built from
    local: np.ndarray = None  # (nseg, ny): where each segment's local variables live in x
    data: object = None  # (5, nseg) DM: the segments' data d
    variants: dict = field(default_factory=dict)  # solvers with other IPOPT options


class LapOCP:
    """The minimum-time problem of one track, line and vehicle structure, built once.

    ``solve(vehicle, warm_start)`` solves it for any vehicle with the same structure (same
    powertrain kind and curves), updating the NLP parameters only. ``planning="budget"`` adds the
    lap's store energy as a constraint row (``solve(energy_budget=...)``); ``"min_energy"``
    minimises that energy with the lap time as a row (``solve(time_cap=...)``).
    """

    def __init__(self, track, vehicle, line: str = "fixed", regularisation: float = 1e-3,
                 planning: str | None = None, threads: int = MAP_THREADS):
        if line not in ("fixed", "free"):
            raise SolverError(f"line = {line!r}: allowed: 'fixed', 'free'")
        if planning not in PLANNING:
            raise SolverError(f"planning = {planning!r}: allowed: None, 'budget', 'min_energy'")
        self.track = track
        self.vehicle = vehicle
        self.line = line
        self.regularisation = float(regularisation)
        self.planning = planning
        self.nlp = _build(track, line, _structure_key(vehicle), vehicle.powertrain,
                          self.regularisation, planning,
                          vehicle if _is_two_track(vehicle) else None, int(threads))

    # ------------------------------------------------------------------ solve
    def solve(self, vehicle=None, warm_start: Lap | None = None, ipopt: dict | None = None,
              retry: bool = True, energy_budget: float | None = None,
              time_cap: float | None = None) -> Lap:
        """Solve. energy_budget [J of store energy] needs ``planning="budget"``; time_cap [s]
        needs ``planning="min_energy"``. A warm start that is a solution of this same NLP also
        hands over its multipliers (IPOPT warm start): neighbouring solves take few
        iterations."""
        from .qss import solve_qss

        vehicle = vehicle or self.vehicle
        if not _serves(_structure_key(self.vehicle), _structure_key(vehicle)):
            raise SolverError("this OCP was built for another vehicle structure (powertrain; for "
                              "a two-track car also the driven wheels, the brakes, and whether "
                              "a wheel can lift); build a new LapOCP")
        nlp = self.nlp
        if energy_budget is not None and nlp.planning != "budget":
            raise SolverError("energy_budget needs LapOCP(..., planning='budget')")
        if time_cap is not None and nlp.planning != "min_energy":
            raise SolverError("time_cap needs LapOCP(..., planning='min_energy')")
        t0 = _time.perf_counter()
        if warm_start is None:
            warm_start = solve_qss(self.track, vehicle)
        lbx, ubx = self._bounds(vehicle)
        p = np.array([float(vehicle.get(n)) for n in nlp.param_names])
        lbg, ubg = nlp.lbg, nlp.ubg
        opts = dict(ipopt or {})
        if nlp.planning == "budget":
            ubx[nlp.layout["q"][-1]] = np.inf if energy_budget is None else \
                energy_budget / (_energy_scale(vehicle, self.track) * nlp.nseg)
        elif nlp.planning == "min_energy":
            ubx[nlp.layout["q"][-1]] = np.inf if time_cap is None else \
                time_cap / (_time_scale(self.track) * nlp.nseg)
        raw = warm_start.info.get("_solution")
        if raw is not None and raw[0] is nlp:  # a solution of this same NLP: reuse it as is
            x0 = raw[1]
        else:
            x0 = self._initial_guess(vehicle, warm_start, ubx[nlp.layout["v"]] * V_SCALE)
        x0 = np.clip(x0, lbx, ubx)
        attempts = [opts]
        if retry:
            attempts.append(dict(opts, mu_strategy="adaptive", mu_init=1e-1))
        messages = []
        for k, extra in enumerate(attempts):
            sol, stats = _call(nlp, x0, p, lbx, ubx, lbg, ubg, extra)
            status = stats.get("return_status", "unknown")
            ok = bool(stats.get("success", False))
            messages.append(f"attempt {k + 1}: {status} after {stats.get('iter_count', 0)} it")
            if ok:
                break
        x = np.asarray(sol["x"]).ravel()
        info = {"planning": nlp.planning,
                "_solution": (nlp, x, np.asarray(sol["lam_x"]).ravel(),
                              np.asarray(sol["lam_g"]).ravel(), p)}
        if nlp.planning == "budget":
            # d(lap time)/d(budget) [s/J]: the multiplier of the budget bound
            lam_x = np.asarray(sol["lam_x"]).ravel()
            info["dT_dE"] = -lam_x[nlp.layout["q"][-1]] * _time_scale(self.track) / \
                (_energy_scale(vehicle, self.track) * nlp.nseg)
            info["energy_budget"] = energy_budget
        elif nlp.planning == "min_energy":
            info["time_cap"] = time_cap
        return self._to_lap(vehicle, x, ok, status, stats, messages, warm_start,
                            _time.perf_counter() - t0, info)

    # ------------------------------------------------------------------ pieces
    def _initial_guess(self, vehicle, lap: Lap, v_max: np.ndarray) -> np.ndarray:
        """Decision variables from a lap (QSS or OCP), interpolated to this track's nodes, the
        speeds within their bounds v_max [m/s]. A two-track car's grips for its own QSS lap
        come from the QSS's tables: the lap is consistent with them, and it can sit a hair
        beyond a node's exact lateral limit, where the exact grips are zero (a guess with
        those took Estoril's fixed line 24 IPOPT iterations instead of 20)."""
        nlp, s = self.nlp, self.track.s
        M, nseg = nlp.M, nlp.nseg
        x = np.zeros(nlp.nx)
        v = np.interp(s, lap.s, lap.v)
        v[:M] = np.minimum(v[:M], v_max)
        x[nlp.layout["v"]] = v[:M] / V_SCALE
        mg = vehicle.mass * G
        drive = np.interp(s, lap.s, lap.drive)[:nseg]
        brake = np.interp(s, lap.s, lap.brake)[:nseg]
        x[nlp.layout["fd"]] = drive / mg
        x[nlp.layout["fb"]] = brake / mg
        if nlp.regen:
            vm = 0.5 * (v[:-1] + v[1:])[:nseg]
            pt = vehicle.powertrain
            x[nlp.layout["fr"]] = np.minimum(brake, pt.regen_power / np.maximum(vm, 1.0)) / mg
        ay = np.interp(s, lap.s, lap.ay)[:M]
        if nlp.line == "free":
            xi = lap.channels.get("xi_rad", np.zeros_like(lap.s))
            x[nlp.layout["n"]] = np.interp(s, lap.s, lap.n)[:M]
            x[nlp.layout["xi"]] = np.interp(s, lap.s, xi)[:M]
            x[nlp.layout["ay"]] = ay / G
        else:
            ay = v[:M] ** 2 * self.track.kappa[:M]
        if "ab" in nlp.layout:  # two-track: drive and brake grip apart
            if lap.method == "qss" and lap.vehicle == vehicle:  # the grips of the QSS lap:
                # from the tables it drove on (cached), |ay| held within their lateral limit
                from .qss import _envelope_tables
                from .two_track import table_grips

                tables = _envelope_tables(vehicle, vehicle.speed_cap)
                a, ab = (table_grips(tables, v[:M], ay, key) for key in ("XD", "XB"))
            else:  # exact, at |ay| within the lateral limit (beyond it the grips are 0)
                lim = vehicle.lateral_limit(v[:M])
                fy = vehicle.mass * np.clip(ay, -lim, lim)
                a, ab = vehicle.drive_limit(v[:M], fy), vehicle.brake_limit(v[:M], fy)
            x[nlp.layout["a"]] = a / mg
            x[nlp.layout["ab"]] = ab / mg
            if "abf" in nlp.layout:
                x[nlp.layout["abf"]] = vehicle.brake_split(v[:M], vehicle.mass * ay, ab) / mg
        else:
            x[nlp.layout["a"]] = vehicle.longitudinal_limit(v[:M], vehicle.mass * ay) / mg
        if nlp.planning is not None:  # the running sum of the guess
            from .energy import store_energy

            if nlp.planning == "budget":
                fr = x[nlp.layout["fr"]] * mg if nlp.regen else 0.0
                term = store_energy(vehicle.powertrain, drive, fr) / mg
            else:
                term = 2.0 / (v[:-1] + v[1:])[:nseg] * V_SCALE
            term = term * (np.diff(self.track.s)[:nseg] / self.track.ds)  # ds / ds_ref
            x[nlp.layout["q"]] = np.cumsum(term) / nseg
        return x

    def _bounds(self, vehicle):
        nlp, track = self.nlp, self.track
        M = nlp.M
        lbx = np.full(nlp.nx, -np.inf)
        ubx = np.full(nlp.nx, np.inf)
        lo = V_FLOOR if nlp.line == "free" else 0.0
        lbx[nlp.layout["v"]] = lo / V_SCALE
        if nlp.line == "fixed" and "ab" in nlp.layout:  # two-track: no node faster than its
            # pure-lateral limit (on the fixed line the bound is that row of the envelope,
            # envelope_rows(lateral_row=False); it also keeps the loads physical)
            ubx[nlp.layout["v"]] = vehicle.apex_speed(track.kappa[:M]) / V_SCALE
        else:
            ubx[nlp.layout["v"]] = vehicle.speed_cap / V_SCALE
        if not track.closed:  # the start node: given speed, and its grip (no segment ends there)
            v0 = max(track.start_speed or 0.0, lo)
            i0 = nlp.layout["v"][0]
            lbx[i0] = ubx[i0] = v0 / V_SCALE
            fy0 = vehicle.mass * v0 * v0 * track.kappa[0]
            if "ab" in nlp.layout:
                ubx[nlp.layout["a"][0]] = float(vehicle.drive_limit(v0, fy0)) / (vehicle.mass * G)
                ubx[nlp.layout["ab"][0]] = float(vehicle.brake_limit(v0, fy0)) / (
                    vehicle.mass * G)
                if "abf" in nlp.layout:  # no segment ends here: bound it by ab
                    ubx[nlp.layout["abf"][0]] = ubx[nlp.layout["ab"][0]]
            else:
                grip0 = vehicle.longitudinal_limit(v0, fy0)
                ubx[nlp.layout["a"][0]] = float(grip0) / (vehicle.mass * G)
        for key in ("fd", "fb", "fr", "a", "ab", "abf"):
            if key in nlp.layout:
                lbx[nlp.layout[key]] = 0.0
        if "q_init" in nlp.layout:
            lbx[nlp.layout["q_init"]] = ubx[nlp.layout["q_init"]] = 0.0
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
            if "ab" in nlp.layout:  # two-track: |ay| far from the rows' spurious region
                lim = vehicle.ay_bound / G
                lbx[nlp.layout["ay"]], ubx[nlp.layout["ay"]] = -lim, lim
        return lbx, ubx

    def _to_lap(self, vehicle, x, ok, status, stats, messages, warm, wall, info) -> Lap:
        nlp, track = self.nlp, self.track

        def nodes(a):
            a = np.asarray(a, float)
            return np.concatenate([a, a[:1]]) if nlp.closed else a

        def segs(a):
            a = np.asarray(a, float)
            return np.concatenate([a, a[:1] if nlp.closed else a[-1:]])

        v = nodes(x[nlp.layout["v"]] * V_SCALE)
        kw, channels = {}, {}
        mg = vehicle.mass * G
        channels["fd_N"] = segs(x[nlp.layout["fd"]] * mg)
        channels["fb_N"] = segs(x[nlp.layout["fb"]] * mg)
        if nlp.regen:
            channels["regen_N"] = segs(x[nlp.layout["fr"]] * mg)
        if nlp.line == "free":
            kw = dict(n=nodes(x[nlp.layout["n"]]), xi=nodes(x[nlp.layout["xi"]]),
                      ay=nodes(x[nlp.layout["ay"]] * G))
            channels["xi_rad"] = kw["xi"]
        msg = f"IPOPT: {status}"
        if len(messages) > 1:
            msg += " (" + "; ".join(messages) + ")"
        if not ok and warm.status == "infeasible":
            msg = f"{warm.message}; {msg}"

        info.update(line=nlp.line, build_time=nlp.build_time, attempts=len(messages))
        lap = make_lap(track, vehicle, v, method="ocp", success=ok, status=status,
                       message=msg, iterations=int(stats.get("iter_count", 0)),
                       solve_time=wall, channels=channels, info=info, **kw)
        if lap.success and nlp.planning is None and warm.method == "qss" and warm.success \
                and warm.track is track and warm.vehicle == vehicle \
                and lap.time > warm.time * (1 + SLOWER_TOL):
            # the QSS lap is a feasible point of this NLP (on either line): a "converged" OCP
            # slower than it is a false convergence, never a result
            from dataclasses import replace

            lap = replace(lap, success=False, status="slower_than_qss",
                          message=f"IPOPT reported {status}, but the lap ({lap.time:.3f} s) is "
                                  f"slower than the QSS lap it started from ({warm.time:.3f} s)")
        return lap


def _energy_scale(vehicle, track):
    """Energy unit of the NLP's energy row [J]: m g ds, ds the nominal step (length / nseg)."""
    return vehicle.mass * G * track.ds


def _time_scale(track):
    """Time unit of the NLP's objective and time row [s]: ds / V_SCALE, ds the nominal step."""
    return track.ds / V_SCALE


def solve_ocp(track, vehicle, *, line: str = "fixed", warm_start: Lap | None = None,
              regularisation: float = 1e-3, ipopt: dict | None = None, retry: bool = True,
              max_iter: int | None = None, tol: float | None = None,
              print_level: int | None = None, energy_budget: float | None = None,
              **unknown) -> Lap:
    """Minimum-time lap of ``vehicle`` on ``track`` (see the module docstring).

    line: "fixed" (centre line) or "free" (racing line inside the track width, with the car's
    half width as margin). warm_start: a Lap to start from (default: ``solve_qss``).
    energy_budget: store energy allowed per lap [J] (fuel for ICE, battery for electric).
    The Lap carries IPOPT's return status and iteration count; an unconverged solve has
    ``success=False``. A budget below what finishing the lap needs raises ``InfeasibleError``
    stating the minimum (see ``olap.planning``).
    """
    if unknown:
        raise SolverError(f"solve_ocp: unknown option(s) {', '.join(sorted(unknown))}; allowed: "
                          f"line, warm_start, regularisation, ipopt, retry, max_iter, tol, "
                          f"print_level, energy_budget")
    opts = dict(ipopt or {})
    for key, val in (("max_iter", max_iter), ("tol", tol), ("print_level", print_level)):
        if val is not None:
            opts[key] = val
    if energy_budget is not None:
        from .planning import solve_with_budget

        return solve_with_budget(track, vehicle, energy_budget, line=line,
                                 warm_start=warm_start, regularisation=regularisation,
                                 ipopt=opts, retry=retry)
    ocp = LapOCP(track, vehicle, line=line, regularisation=regularisation)
    return ocp.solve(vehicle, warm_start=warm_start, ipopt=opts, retry=retry)


# ---------------------------------------------------------------------- transcription
@dataclass(frozen=True)
class _Segment:
    """The symbolic segment: local variables, data, parameters, objective term and its
    constraint rows with their bounds; ``nz``/``nu``: node-state and control counts."""

    y: object
    d: object
    p: object
    obj: object
    g: object
    bounds: np.ndarray
    nz: int
    nu: int


def _node_slots(line, two_track) -> tuple:
    """The scaled variables of a node, in order: v/V_SCALE; free line n [m], xi [rad], ay/g;
    a two-track car with ideal brakes abf/(m g), the front axle's part of the braking grip,
    and ab/(m g), the braking grip; last a/(m g), the grip left at the node (a two-track car:
    for driving)."""
    slots = ["v"]
    if line == "free":
        slots += ["n", "xi", "ay"]
    if two_track is not None:
        if isinstance(two_track.brake_front_fraction, str):
            slots.append("abf")
        slots.append("ab")
    return tuple(slots + ["a"])


def _segment_function(powertrain, line, names, reg, planning=None, two_track=None) -> _Segment:
    """One segment of the transcription as CasADi SX expressions of its local variables.

    y: the scaled variables of its start node z0, end node z1 (v/V_SCALE; free line also
    n [m], xi [rad], ay/g; then a/(m g), the longitudinal grip the lateral force leaves) and its
    controls u = (fd, fb[, fr])/(m g); d = (kappa0, kappa1, grade,
    ds, nseg, ds_ref): ds the segment's length, ds_ref = track.ds the nominal step (length /
    nseg, the unit of the time and energy terms); p: vehicle parameters. ``planning``: None
    (minimum time); "budget" (minimum time; u ends with q, the lap's store energy so far in
    units of m g ds_ref nseg, and y with the previous segment's q); "min_energy" (minimum store
    energy; q counts the time instead).
    """
    import casadi as ca

    from .energy import store_energy
    from .vehicle import Vehicle

    slots = _node_slots(line, two_track)
    nz = len(slots)
    regen = planning is not None and powertrain.kind == "electric"
    nu = 2 + int(regen) + int(planning is not None)
    y = ca.SX.sym("y", 2 * nz + nu + int(planning is not None))
    z0 = {name: y[k] for k, name in enumerate(slots)}  # the segment's start node
    z1 = {name: y[nz + k] for k, name in enumerate(slots)}  # and its end node
    d = ca.SX.sym("d", 6)
    p = ca.SX.sym("p", len(names))
    base = two_track if two_track is not None else Vehicle(powertrain=powertrain)
    car = base.with_params({n: p[k] for k, n in enumerate(names)})
    k0, k1, grade, ds = d[0], d[1], d[2], d[3]
    mg = car.mass * G
    v0, v1 = V_SCALE * y[0], V_SCALE * y[nz]
    a0, a1 = mg * y[nz - 1], mg * y[2 * nz - 1]
    fd, fb = mg * y[2 * nz], mg * y[2 * nz + 1]
    fr = mg * y[2 * nz + 2] if regen else 0.0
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
    # segment time, in units of ds_ref / V_SCALE so that a node's gradient is O(1) (IPOPT's
    # absolute tolerances then mean the same on every mesh); ds / ds_ref: non-uniform meshes
    t_term = 2.0 * sigma / (v0 + v1) * V_SCALE * (ds / d[5])
    # store energy of the segment (olap.energy's definition), in units of m g ds_ref
    e_term = store_energy(car.powertrain, fd * sigma, fr * sigma) / mg * (ds / d[5])
    obj = e_term if planning == "min_energy" else t_term
    if regen:  # a tiny credit for regenerating: fr would be free when the budget is slack
        obj -= REGEN_INCENTIVE * y[2 * nz + 2]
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
    # path constraints: the friction ellipse at the end node bounds the grip a left by the
    # lateral force (eq. 13; with a >= 0 it is also the pure lateral limit, eq. 9-10); the
    # segment's force is within the trapezoidal mean of its nodes' grip; powertrain envelope at
    # the segment's mean speed (eq. 5, 8b)
    if two_track is None:
        rows += [car.friction_usage(v1, a1, car.mass * ay1), (fd + fb - 0.5 * (a0 + a1)) / mg]
        bounds += [(-ca.inf, 1.0), (-ca.inf, 0.0)]
    else:  # the two-track envelope (exact): the end node's drive grip a and braking grip ab
        ab0, ab1 = mg * z0["ab"], mg * z1["ab"]
        abf1 = mg * z1["abf"] if "abf" in z1 else None
        # the fixed line knows |ay| = v^2 |kappa| (kappa is data): one row for an axle's inner
        # wheel; a free line's ay changes sign: both wheels get their rows (the kink where
        # the inner wheel changes side stays out of the expressions)
        fixed = line == "fixed"
        ay_abs = w1 * ca.fabs(k1) if fixed else None
        # load rows only for a car that could lift a wheel before sliding; beyond the lateral
        # limit the rows' formulas turn over (spurious feasible points at absurd ay): the
        # bounds keep ay off them (_bounds: the fixed line's speed at each node's lateral
        # limit, the free line's |ay| within the car's ay_bound)
        lift = not two_track.slides_before_lift
        env = car.envelope_rows(v1, ay1, a1, ab1, abf1, fixed and two_track.inner_wheel_limits,
                                lift, ay_abs, lateral_row=not fixed)
        rows += env + [(fd - 0.5 * (a0 + a1)) / mg, (fb - 0.5 * (ab0 + ab1)) / mg]
        bounds += [(-ca.inf, 0.0)] * (len(env) + 2)
    for gd in car.drive_constraints(vbar, fd):
        rows.append(gd)
        bounds.append((-ca.inf, 0.0))
    if regen:  # regeneration: a share of the braking force, within the regen power
        rows += [(fr - fb) / mg,
                 (fr * 0.5 * (v0 + v1) - car.powertrain.regen_power) / (mg * V_SCALE)]
        bounds += [(-ca.inf, 0.0), (-ca.inf, 0.0)]
    if planning is not None:  # running sum: q - q_prev = this segment's energy (or time)
        q, q_prev, nseg = y[2 * nz + nu - 1], y[2 * nz + nu], d[4]
        rows.append((q - q_prev) * nseg - (e_term if planning == "budget" else t_term))
        bounds.append((0.0, 0.0))
    return _Segment(y=y, d=d, p=p, obj=obj, g=ca.vertcat(*rows),
                    bounds=np.array(bounds, dtype=float), nz=nz, nu=nu)


def _derivatives(seg: _Segment):
    """SX functions of a segment: objective term, constraint rows (with the planning rows
    last), objective gradient, constraint Jacobian, Lagrangian Hessian; and the local sparsity
    (row, col) of the Jacobian and of the Hessian's lower triangle."""
    import casadi as ca

    y, d, p = seg.y, seg.d, seg.p
    g = seg.g
    sigma = ca.SX.sym("sigma")
    lam = ca.SX.sym("lam", g.numel())
    jac = ca.jacobian(g, y)
    hess = ca.tril(ca.hessian(sigma * seg.obj + ca.dot(lam, g), y)[0])
    cse = {"cse": True}  # IPOPT asks for values with derivatives: one pass computes both
    fns = {
        "f": ca.Function("segment_f", [y, d, p], [seg.obj], cse),
        "g": ca.Function("segment_g", [y, d, p], [g], cse),
        "f_grad": ca.Function("segment_f_grad", [y, d, p], [seg.obj, ca.gradient(seg.obj, y)],
                              cse),
        "g_jac": ca.Function("segment_g_jac", [y, d, p], [g, ca.vertcat(*jac.nonzeros())], cse),
        "hess": ca.Function("segment_hess", [y, d, p, sigma, lam],
                            [ca.vertcat(*hess.nonzeros())], cse),
    }
    return fns, jac.sparsity().get_triplet(), hess.sparsity().get_triplet()


@lru_cache(maxsize=16)
def _build(track, line, structure, powertrain, reg, planning=None, two_track=None,
           threads=MAP_THREADS) -> _NLP:
    """Build the NLP once per (track, line, powertrain structure, regularisation, planning).

    The segment function and its derivatives are mapped over all segments; the global
    gradient, constraint Jacobian and Lagrangian Hessian are assembled from the mapped blocks
    with constant sparse scatter matrices and handed to IPOPT. Building therefore costs the same
    on any mesh, and evaluation runs compiled SX code per segment. With ``planning`` a running
    sum q of the segments' store energy ("budget") or time ("min_energy") keeps the KKT matrix
    banded: the budget or cap is a bound on the last q.
    """
    import casadi as ca

    t0 = _time.perf_counter()
    closed = track.closed
    nseg = track.n_segments
    M = nseg if closed else nseg + 1
    names = parameter_names(two_track) if two_track is not None else \
        PARAMS + POWERTRAIN_PARAMS[powertrain.kind]
    seg = _segment_function(powertrain, line, names, reg, planning, two_track)
    fns, (jr, jc), (hr, hc) = _derivatives(seg)
    nz, nu, ny, ng = seg.nz, seg.nu, seg.y.numel(), seg.g.numel()
    regen = powertrain.kind == "electric" and planning is not None

    # decision variables: per node k its scaled state z_k, then segment k's controls u_k; with
    # planning one more variable at the end, q before the first segment (fixed at 0)
    block = nz + nu
    nx = block * nseg + (0 if closed else nz) + (planning is not None)
    node0 = np.arange(M) * block
    seg0 = np.arange(nseg) * block
    layout = {name: node0 + k for k, name in enumerate(_node_slots(line, two_track))}
    layout.update(fd=seg0 + nz, fb=seg0 + nz + 1)
    if regen:
        layout["fr"] = seg0 + nz + 2
    if planning is not None:
        layout["q"] = seg0 + nz + nu - 1
        layout["q_init"] = np.array([nx - 1])
    k = np.arange(nseg)
    start, end = node0[k], node0[(k + 1) % M]
    cols = [start[:, None] + np.arange(nz), end[:, None] + np.arange(nz),
            start[:, None] + nz + np.arange(nu)]
    if planning is not None:
        cols.append(np.concatenate([[nx - 1], layout["q"][:-1]])[:, None])
    local = np.concatenate(cols, axis=1)  # (nseg, ny): where each local variable lives in x

    X = ca.MX.sym("x", nx)
    P = ca.MX.sym("p", seg.p.numel())
    lam_f = ca.MX.sym("lam_f")
    nrow = ng * nseg
    lam_g = ca.MX.sym("lam_g", nrow)
    Y = ca.reshape(X[local.ravel().tolist()], ny, nseg)
    D = ca.DM(np.vstack([track.kappa[:nseg], track.kappa[1:nseg + 1], segment_grade(track),
                         np.diff(track.s), np.full(nseg, float(nseg)),
                         np.full(nseg, track.ds)]))

    def mapped(name, *args):  # the segment function over all segments, on both cores
        return fns[name].map(nseg, "thread", threads)(*args)

    f = ca.sum2(mapped("f", Y, D, P))
    gvec = ca.vec(mapped("g", Y, D, P))
    f_seg, grad_seg = mapped("f_grad", Y, D, P)
    g_seg, jac_seg = mapped("g_jac", Y, D, P)
    # gradient: scatter-add the segment gradients onto x
    grad = ca.mtimes(_scatter(local.ravel(), np.arange(ny * nseg), nx, ny * nseg),
                     ca.vec(grad_seg))
    # Jacobian: every block entry has its own place; only the CCS order differs
    jr, jc = np.asarray(jr), np.asarray(jc)
    rows_j = (k[:, None] * ng + jr[None, :]).ravel()
    cols_j = local[:, jc].ravel()
    sp_j, idx_j = _unique_entries(nrow, nx, rows_j, cols_j)
    A_j = _scatter(idx_j, np.arange(len(idx_j)), sp_j.nnz(), len(idx_j))
    jac = ca.MX(sp_j, ca.mtimes(A_j, ca.vec(jac_seg)))
    # Hessian (upper triangle for IPOPT): blocks overlap on shared nodes, so scatter-add
    lam_seg = ca.reshape(lam_g, ng, nseg)
    gi, gj = local[:, np.asarray(hr)].ravel(), local[:, np.asarray(hc)].ravel()
    sp_h, idx_h = _unique_entries(nx, nx, np.minimum(gi, gj), np.maximum(gi, gj))
    A_h = _scatter(idx_h, np.arange(len(idx_h)), sp_h.nnz(), len(idx_h))
    hess = ca.MX(sp_h, ca.mtimes(A_h, ca.vec(mapped("hess", Y, D, P, lam_f, lam_seg))))

    problem = {"x": X, "p": P, "f": f, "g": gvec}
    derivs = {
        "grad_f": ca.Function("grad_f", [X, P], [ca.sum2(f_seg), grad], ["x", "p"],
                              ["f", "grad_f_x"]),
        "jac_g": ca.Function("jac_g", [X, P], [ca.vec(g_seg), jac], ["x", "p"],
                             ["g", "jac_g_x"]),
        "hess_lag": ca.Function("hess_lag", [X, P, lam_f, lam_g], [hess],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
    lbg = np.tile(seg.bounds[:, 0], nseg)
    ubg = np.tile(seg.bounds[:, 1], nseg)
    return _NLP(solver=_ipopt(problem, derivs, {}), problem=problem, derivatives=derivs,
                lbg=lbg, ubg=ubg, nx=nx, layout=layout, M=M, nseg=nseg, line=line,
                closed=closed, planning=planning, regen=regen,
                param_names=names, build_time=_time.perf_counter() - t0, segment=seg,
                powertrain=powertrain, vehicle=two_track, local=local, data=D)


def _scatter(rows, cols, nrow, ncol):
    """Sparse 0/1 matrix (DM) with ones at (rows[i], cols[i]); duplicates add up."""
    import casadi as ca
    from scipy.sparse import coo_matrix

    m = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nrow, ncol)).tocsc()
    m.sum_duplicates()
    m.sort_indices()
    sp = ca.Sparsity(nrow, ncol, m.indptr.tolist(), m.indices.tolist())
    return ca.DM(sp, m.data.tolist())


def _unique_entries(nrow, ncol, rows, cols):
    """Sparsity of the distinct (row, col) pairs and, for each input entry, the index of its
    nonzero (in CasADi's column-major order)."""
    import casadi as ca

    key = cols.astype(np.int64) * nrow + rows
    uniq, inverse = np.unique(key, return_inverse=True)
    r, c = uniq % nrow, uniq // nrow
    colptr = np.searchsorted(c, np.arange(ncol + 1))
    return ca.Sparsity(nrow, ncol, colptr.tolist(), r.tolist()), inverse


@lru_cache(maxsize=1)
def _single_thread_blas() -> bool:
    """Run CasADi's bundled OpenBLAS (MUMPS's dense kernels) on one thread, unless the user set
    OPENBLAS_NUM_THREADS. The KKT systems here are banded and their dense fronts tiny; OpenBLAS's
    worker threads only spin against the thread-mapped function evaluations (Spa at 2 m, fixed
    line: 1.59 -> 1.21 s on 2 cores). Only CasADi's private copy is touched, not numpy's. Once
    per process; True if it was applied."""
    import ctypes
    import os

    import casadi as ca

    if "OPENBLAS_NUM_THREADS" in os.environ:
        return False
    path = os.path.join(os.path.dirname(ca.__file__), "libcasadi-tp-openblas.so.0")
    try:
        ctypes.CDLL(path).openblas_set_num_threads(1)
    except (OSError, AttributeError):  # another platform or build: leave it as it is
        return False
    return True


def _ipopt(problem, derivatives, options):
    import casadi as ca

    _single_thread_blas()
    return ca.nlpsol("lap_ocp", "ipopt", problem,
                     {"ipopt": dict(DEFAULT_IPOPT, **options), "print_time": False,
                      "error_on_fail": False, **derivatives})


def _call(nlp, x0, p, lbx, ubx, lbg, ubg, ipopt_opts, **multipliers):
    """Run IPOPT; other options than the defaults use a solver variant built (once) from the
    same symbolic problem."""
    solver = nlp.solver
    if ipopt_opts:
        if not isinstance(ipopt_opts, dict):
            raise SolverError(f"ipopt options must be a table of IPOPT options, got "
                              f"{ipopt_opts!r}")
        key = tuple(sorted(ipopt_opts.items()))
        if key not in nlp.variants:
            try:
                nlp.variants[key] = _ipopt(nlp.problem, nlp.derivatives, ipopt_opts)
            except RuntimeError as exc:
                detail = str(exc).strip().splitlines()[-1]
                detail = detail.split(": ", 1)[-1] if ": " in detail else detail
                raise SolverError(f"[solver] ipopt: {detail} (see the IPOPT options "
                                  f"reference)") from None
        solver = nlp.variants[key]
    with _interrupts() as interrupted:
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **multipliers)
    if interrupted:  # CasADi turns Ctrl-C into an IPOPT failure: it is the user's stop
        raise KeyboardInterrupt
    return sol, solver.stats()


@contextmanager
def _interrupts():
    """Notice a Ctrl-C (SIGINT) during an IPOPT call. CasADi checks for signals between
    iterations, catches the KeyboardInterrupt and returns the solve as failed
    ("NonIpopt_Exception_Thrown"), which would read as an unconverged lap and be retried; the
    yielded list is non-empty after such an interrupt, so the caller re-raises it. Only the main
    thread can handle signals; elsewhere this does nothing."""
    import signal
    import threading

    hits = []
    if threading.current_thread() is not threading.main_thread():
        yield hits
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN or previous is None:  # Ctrl-C ignored here (or not Python's)
        yield hits
        return

    def handler(signum, frame):
        hits.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield hits
    finally:
        signal.signal(signal.SIGINT, previous)
