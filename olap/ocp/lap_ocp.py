"""The minimum-time problem of one track, line and car structure (``LapOCP``), in the order of
CasADi's race_car.py example after the transcription (``olap.ocp.transcription``: decision
variables, objective, dynamics, path constraints):

5. boundary conditions and bounds: ``variable_bounds`` (``boundary_conditions``: a closed lap
   is periodic by its layout, a sprint starts at its given speed);
6. initial guess: ``initial_guess``;
7. solve: ``LapOCP.solve`` (IPOPT with a retry, ``olap.ocp.ipopt``);
8. post-processing: ``to_lap``.

The car decides its own rows, bounds and guess (``vehicle.ocp_node_bounds``,
``vehicle.ocp_node_guess``) and which lap it starts from (``vehicle.ocp_warm_start_from``,
which ``default_warm_start`` solves); nothing here asks which model it has.
"""
from __future__ import annotations

import time as _time

import numpy as np

from ..errors import SolverError, TrackError
from ..lap import Lap, make_lap, road_frame_terms
from ..model import VehicleModel
from ..vehicle import G
from . import ipopt
from .chain_terms import braking_power_cap
from .layout import V_SCALE
from .nlp import MAP_THREADS, PLANNING, NLPKey, OCPSolution, cached_build

XI_MAX = 1.2  # rad, bound on the heading error
SIGMA_MIN = 0.1  # lower bound on 1 - n kappa (the curvilinear singularity)
V_FLOOR = 1.0  # m/s, lowest speed on a free line (ay / v^2 is singular at v = 0)
SLOWER_TOL = 1e-4  # a converged OCP slower than its QSS warm start by more than this fails


def parameter_names(vehicle) -> tuple:
    """The vehicle parameters that are NLP parameters (re-solve without rebuilding)."""
    return tuple(vehicle.parameter_names())


def energy_scale(vehicle, track) -> float:
    """Energy unit of the NLP's energy row [J]: m g ds, ds the nominal step (length / nseg)."""
    return vehicle.mass * G * track.ds


def time_scale(track) -> float:
    """Time unit of the NLP's objective and time row [s]: ds / V_SCALE, ds the nominal step."""
    return track.ds / V_SCALE


class LapOCP:
    """The minimum-time problem of one track, line and vehicle structure, built once.

    ``solve(vehicle, warm_start)`` solves it for any vehicle the built structure serves
    (``vehicle.serves``: the same powertrain kind and curves, for a two-track car also the
    driven wheels and brakes), updating the NLP parameters only. ``planning="budget"`` adds the
    lap's store energy as a constraint row (``solve(energy_budget=...)``); ``"min_energy"``
    minimises that energy with the lap time as a row (``solve(time_cap=...)``). ``speed_cap``
    [m/s]: an upper bound on the speed at every node (a number), or at each point of
    ``track.s`` (an array, ``np.inf`` where there is none; a closed lap's closing point is its
    first): a pit lane, a slow zone; a bound of the variables, on the same built NLP.
    """

    def __init__(self, track, vehicle, line: str = "fixed", regularisation: float = 1e-3,
                 planning: str | None = None, threads: int = MAP_THREADS, speed_cap=None):
        if getattr(track, "is_3d", False) and not vehicle.road_frame:  # before the build
            raise SolverError(f"{track.name}: a 3D road (banking, crests) is not yet supported "
                              f"by the OCP for {vehicle.name!r}; allowed: a car whose rows "
                              f"read the road frame (every shipped model's), the QSS, or "
                              f"the track flat (Track.from_xml(..., flatten=True), [track] "
                              f"flatten = true)")
        if line not in ("fixed", "free"):
            raise SolverError(f"line = {line!r}: allowed: 'fixed', 'free'")
        if planning not in PLANNING:
            raise SolverError(f"planning = {planning!r}: allowed: None, 'budget', 'min_energy'")
        self.track = track
        self.vehicle = vehicle
        self.line = line
        self.regularisation = float(regularisation)
        self.planning = planning
        self.nlp = cached_build(NLPKey.of(track, vehicle, line, self.regularisation, planning,
                                          threads))
        self.speed_cap = node_speed_cap(track, speed_cap, self.nlp.layout.M)

    # ------------------------------------------------------------------ 5.-6.
    def bounds(self, vehicle, limit: float | None = None):
        """(lbx, ubx) of ``vehicle`` on this problem (``variable_bounds``), the speeds within
        the ``speed_cap`` (``speed_cap_bounds``)."""
        lbx, ubx = variable_bounds(self.nlp, self.track, vehicle, limit)
        if self.speed_cap is not None:
            speed_cap_bounds(self.nlp.layout, self.speed_cap, lbx, ubx)
        return lbx, ubx

    def initial_guess(self, vehicle, lap: Lap, v_max) -> np.ndarray:
        """x from a lap (``initial_guess``)."""
        return initial_guess(self.nlp, self.track, vehicle, lap, v_max)

    # ------------------------------------------------------------------ 7. solve
    def solve(self, vehicle=None, warm_start: Lap | None = None, ipopt: dict | None = None,
              retry: bool = True, energy_budget: float | None = None,
              time_cap: float | None = None, budget_of: str = "lap") -> Lap:
        """Solve. energy_budget [J of store energy] needs ``planning="budget"``; time_cap [s]
        needs ``planning="min_energy"``. A warm start that is a solution of this same NLP
        (its ``solution``) is reused as it is, its primal variables only (the multipliers
        made IPOPT slower: ``warm_start_point``); any other lap is interpolated
        (``initial_guess``). ``budget_of``: what energy_budget bounds, "lap" the lap's store
        energy as ``olap.lap.energy`` counts it (``_meet_budget``), "row" the NLP's energy row
        itself (the same tyres' losses and chain, at the segments' mean states: the limit the
        sensitivities hold)."""
        if budget_of not in ("lap", "row"):
            raise SolverError(f"budget_of = {budget_of!r}: allowed: 'lap', 'row'")

        vehicle = vehicle or self.vehicle
        if not self.vehicle.serves(vehicle.structure_key()):
            raise SolverError("this OCP was built for another vehicle structure (powertrain; for "
                              "a two-track car also the driven wheels, the brakes, and whether "
                              "a wheel can lift); build a new LapOCP")
        nlp = self.nlp
        if energy_budget is not None and nlp.planning != "budget":
            raise SolverError("energy_budget needs LapOCP(..., planning='budget')")
        if time_cap is not None and nlp.planning != "min_energy":
            raise SolverError("time_cap needs LapOCP(..., planning='min_energy')")
        limit = {"budget": energy_budget, "min_energy": time_cap}.get(nlp.planning)
        t0 = _time.perf_counter()
        if warm_start is None:
            warm_start = default_warm_start(self.track, vehicle, self.line)
        if energy_budget is not None and budget_of == "lap":
            limit = row_limit_guess(warm_start, vehicle, energy_budget)
        lbx, ubx = self.bounds(vehicle, limit)
        p = nlp.parameters(vehicle)
        x0 = warm_start_point(self, vehicle, warm_start, lbx, ubx)
        sol, stats, ok, status, messages = _attempts(nlp, x0, p, lbx, ubx, ipopt, retry)
        solution = OCPSolution(nlp=nlp, x=np.asarray(sol["x"]).ravel(),
                               lam_x=np.asarray(sol["lam_x"]).ravel(),
                               lam_g=np.asarray(sol["lam_g"]).ravel(), p=p, limit=limit)
        info = planning_info(nlp, self.track, vehicle, solution)
        lap = to_lap(self.track, vehicle, solution, ok, status, stats, messages, warm_start,
                     _time.perf_counter() - t0, info)
        if nlp.planning == "budget" and energy_budget is not None and lap.success \
                and budget_of == "lap":
            lap = self._meet_budget(vehicle, lap, energy_budget, limit, ipopt, warm_start, t0)
        return lap

    def _meet_budget(self, vehicle, lap: Lap, budget: float, limit, ipopt, warm, t0) -> Lap:
        """The lap whose store energy as ``olap.lap.energy`` counts it meets ``budget`` [J]:
        the row counts the same tyres' losses and chain (``row_limit_guess``), but at the
        segments' mean states where the lap's energy takes a two-track car's wheel loads at its
        nodes, and a solved lap sits within IPOPT's tolerance of its row; where the lap's
        energy is outside [B (1 - BUDGET_TOL), B] the row's limit is moved by what they differ
        and the NLP solved again from its own solution (secant steps on the row's limit,
        ``BUDGET_ROUNDS`` at most, never above the budget; a step starts from the limit where
        the row binds, else from the row's energy). A lap within its budget by the row's slack
        stays as it is. The lap's iterations are those of every round; its info has the
        rounds and the row's last limit."""
        from dataclasses import replace

        from ..lap.energy import energy
        from .chain_terms import lap_store_energy

        rounds, iterations = 0, lap.iterations
        last = None  # (row limit, lap energy) of the round before: the secant's other point
        for _ in range(BUDGET_ROUNDS):
            e_post = energy(lap, vehicle).store
            row = lap_store_energy(lap, vehicle)  # = limit where the row binds
            binding = row >= limit * (1.0 - 1e-3)  # within IPOPT's slack of it (tol)
            if e_post <= budget and (not binding or e_post >= budget * (1.0 - BUDGET_TOL)):
                break
            miss = e_post - budget * (1.0 - 0.5 * BUDGET_TOL)  # aim inside [1 - tol, 1]
            slope = 1.0  # d(lap energy) / d(row limit): 1 when the two differ by a constant
            base = limit if binding else row  # (a binding row sits within IPOPT's tol of it)
            if last is not None and base != last[0]:
                slope = (e_post - last[1]) / (base - last[0])
                slope = slope if 0.2 < slope < 5.0 else 1.0
            last = (base, e_post)
            limit, rounds = base - miss / slope, rounds + 1
            lbx, ubx = self.bounds(vehicle, limit)
            p = self.nlp.parameters(vehicle)
            x0 = np.clip(lap.solution.x, lbx, ubx)
            sol, stats, ok, status, messages = _attempts(
                self.nlp, x0, p, lbx, ubx, ipopt, True,
                warm=dict(lam_x0=lap.solution.lam_x, lam_g0=lap.solution.lam_g))
            solution = OCPSolution(nlp=self.nlp, x=np.asarray(sol["x"]).ravel(),
                                   lam_x=np.asarray(sol["lam_x"]).ravel(),
                                   lam_g=np.asarray(sol["lam_g"]).ravel(), p=p, limit=limit)
            info = planning_info(self.nlp, self.track, vehicle, solution)
            lap = to_lap(self.track, vehicle, solution, ok, status, stats, messages, warm,
                         _time.perf_counter() - t0, info)
            iterations += lap.iterations
            if not lap.success or lap.solution is None:
                break
        info = dict(lap.info, energy_budget=budget, row_limit=limit, budget_rounds=rounds)
        if "dT_dE" in info and lap.success:  # d(lap time)/d(budget): the row's multiplier
            info["dT_dE_row"] = info["dT_dE"]  # over d(lap energy)/d(row energy), the secant's
            e_post, row = energy(lap, vehicle).store, lap_store_energy(lap, vehicle)
            # what the lap's energy and the row differ on, in proportion (the secant of the rounds is
            # too short a step to measure the slope at IPOPT's tolerance)
            slope = e_post / row if row > 0 else 1.0
            info["dT_dE"] = info["dT_dE_row"] / slope
        return replace(lap, iterations=iterations, info=info)


def row_limit_guess(warm: Lap, vehicle, budget: float) -> float:
    """The energy row's first limit for a ``budget`` [J] of store energy as
    ``olap.lap.energy`` counts it: the row counts what the lap's energy counts (the hub force
    with the cornering drag, the tyres' slip, the chain at the smooth operating point,
    ``olap.vehicle.operating_point``), so the budget itself, aimed inside the window
    [B (1 - BUDGET_TOL), B]: a solved lap's energy sits 0.3-1 x 1e-5 below its row's limit
    (IPOPT's tolerance; the regeneration's credit, the friction brakes' cost; the row's hub
    force where a car brakes in a corner) on the LMP3 and the electric prototype, Spa 2 m and
    Estoril 5 m, so the limit is B (1 - tol / 4). What is left (a two-track or dynamic car's
    wheel loads, which the row takes at the segment's mean state and the lap at its nodes)
    ``LapOCP._meet_budget`` corrects."""
    return budget * (1.0 - 0.25 * BUDGET_TOL)


BUDGET_ROUNDS = 6  # re-solves at most (secant steps) moving the row until the lap meets a budget
BUDGET_TOL = 2e-5  # relative: a lap meets its budget B with a store energy in [B (1 - tol), B]
# (the energy of a solved lap moves by ~1e-5 with IPOPT's tolerance: tighter chases noise)


# a budget round's re-solve (``LapOCP._meet_budget``) from the last round's primal-dual
# solution: its row's limit moves by ~1e-5 of the budget, so the solution is within IPOPT's
# tolerance of the new one where a primal start pushed off its bounds (PLANNING_IPOPT's 0.1)
# solved it again from the start (Spa 2 m, electric prototype, 95 % budget from the minimum-
# time lap: 35 + 35 -> 35 + 4 iterations; its lap 139.595899 -> 139.595848 s, its energy
# 1.0e-5 -> 1.5e-6 below the budget, both within BUDGET_TOL)
ROUND_IPOPT = {"warm_start_init_point": "yes", "mu_init": 1e-6,
               "warm_start_bound_push": 1e-9, "warm_start_bound_frac": 1e-9,
               "warm_start_slack_bound_push": 1e-9, "warm_start_slack_bound_frac": 1e-9,
               "warm_start_mult_bound_push": 1e-9}


def _attempts(nlp, x0, p, lbx, ubx, options, retry, warm=None):
    """IPOPT with the given options, then (``retry``) once more with an adaptive barrier
    (``ipopt.RETRY_IPOPT``) if it did not converge. ``warm``: the multipliers (lam_x0, lam_g0)
    of a solution x0 of a nearby problem, for the first attempt (with ``ROUND_IPOPT``; the
    retry starts from x0 alone). Returns (sol, stats, ok, status, messages: one line per
    attempt)."""
    opts = dict(options or {})
    attempts = [dict(opts, **ROUND_IPOPT) if warm else opts] + \
        ([dict(opts, **ipopt.RETRY_IPOPT)] if retry else [])
    messages = []
    for k, extra in enumerate(attempts):
        multipliers = warm if (warm and k == 0) else {}
        sol, stats = ipopt.call(nlp, x0, p, lbx, ubx, nlp.lbg, nlp.ubg, extra, **multipliers)
        status = stats.get("return_status", "unknown")
        ok = bool(stats.get("success", False))
        messages.append(f"attempt {k + 1}: {status} after {stats.get('iter_count', 0)} it")
        if ok:
            break
    return sol, stats, ok, status, messages


def default_warm_start(track, vehicle: VehicleModel, line: str) -> Lap:
    """The lap an OCP of ``vehicle`` on ``line`` starts from when given none, as the car
    declares it (``vehicle.ocp_warm_start_from(line)``) and solved here: ("qss", car) the
    car's QSS lap (``olap.qss.solve_qss``); ("ocp", car) that car's optimal lap on the same
    line (a ``LapOCP`` with the default options, started from that car's own default), or
    that car's own default if the solve fails (a dynamic car: its quasi-static twin's optimal
    lap, else the twin's QSS lap)."""
    from ..qss import solve_qss

    method, car = vehicle.ocp_warm_start_from(line)
    if method == "qss":
        return solve_qss(track, car)
    if method != "ocp":
        raise SolverError(f"{type(vehicle).__name__}.ocp_warm_start_from({line!r}) = "
                          f"{method!r}: allowed: 'qss', 'ocp'")
    base = default_warm_start(track, car, line)
    lap = LapOCP(track, car, line=line).solve(car, warm_start=base)
    return lap if lap.success else base


# ---------------------------------------------------------------------- 5. boundary conditions
def variable_bounds(nlp, track, vehicle, limit=None):
    """(lbx, ubx) of ``vehicle`` on ``nlp`` (built for ``track``), in the scaled variables:
    the car's node bounds (``vehicle.ocp_node_bounds``: its speed cap, its grips >= 0, ...),
    a free line's floor V_FLOOR on v, the controls >= 0, the track limits of a free line
    (``track_limits``), the boundary conditions and the planning bound (``limit``: the energy
    budget [J] or the time cap [s] on the last running sum; None: unbounded)."""
    lay = nlp.layout
    lbx = np.full(lay.nx, -np.inf)
    ubx = np.full(lay.nx, np.inf)
    floor = V_FLOOR if nlp.line == "free" else 0.0
    start = sprint_start(track, vehicle, floor)
    mg = vehicle.mass * G
    road = {}  # a 3D road's node terms for the car's bounds (olap.track.road.node_road)
    if getattr(track, "is_3d", False):
        from ..track.road import node_road

        road = dict(road=node_road(track, G))
    for name, (lo, hi) in vehicle.ocp_node_bounds(nlp.line, track.kappa[:lay.M], start,
                                                  **road).items():
        scale = lay.scale(name, mg)
        lbx[lay[name]], ubx[lay[name]] = np.divide(lo, scale), np.divide(hi, scale)
    lbx[lay["v"]] = np.maximum(lbx[lay["v"]], floor / V_SCALE)
    # forces (BRAKE_SHARES, HUB, the powertrain's own: a hybrid's fe) >= 0
    for name in ("fd", "fb", "fbm", "fr", "fh") + tuple(vehicle.powertrain.controls):
        if name in lay:
            lbx[lay[name]] = 0.0
    if nlp.line == "free":
        track_limits(lay, track, vehicle, lbx, ubx)
    boundary_conditions(lay, start, lbx, ubx)
    if nlp.planning is not None:
        planning_bounds(nlp, track, vehicle, limit, lbx, ubx)
    if lay.states:  # the SOC window, the temperature limits, the start values
        from .powertrain_states import state_bounds

        state_bounds(lay, vehicle.powertrain_states(), lbx, ubx)
    return lbx, ubx


def node_speed_cap(track, cap, nodes: int):
    """The speed cap of each of the first ``nodes`` points of ``track.s`` [m/s] (``LapOCP``'s
    ``speed_cap``: None, a number for every point, or an array of one per point, ``np.inf``
    where there is none)."""
    if cap is None:
        return None
    points = len(track.s)
    arr = np.full(points, float(cap)) if np.ndim(cap) == 0 else np.asarray(cap, dtype=float)
    if arr.shape != (points,) or np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise SolverError(f"speed_cap = {cap if np.ndim(cap) == 0 else np.shape(cap)}: must be "
                          f"a positive speed [m/s], or an array of one per point of track.s "
                          f"({points}; np.inf where there is none)")
    return arr[:nodes]


def speed_cap_bounds(lay, cap, lbx, ubx):
    """The node speeds at most ``cap`` [m/s] (one per node), in place: the upper bound lowered
    to the cap, the lower bound to at most the upper."""
    idx = np.asarray(lay["v"])
    ubx[idx] = np.minimum(ubx[idx], cap / V_SCALE)
    lbx[idx] = np.minimum(lbx[idx], ubx[idx])


def sprint_start(track, vehicle, floor):
    """A sprint's start (v0 [m/s], its lateral force fy0 = m v0^2 kappa0 [N]) with v0 the
    start speed, at least ``floor``; None on a closed lap. On a 3D road (v0, fy0, gz0): the
    tyres' lateral force with banking's gravity and the apparent vertical acceleration gz0
    [m/s^2] on the centre line (``olap.lap.road_frame_terms``)."""
    if track.closed:
        return None
    v0 = max(track.start_speed or 0.0, floor)
    if not getattr(track, "is_3d", False):
        return v0, vehicle.mass * v0 * v0 * track.kappa[0]
    from ..lap import road_frame_terms

    road = road_frame_terms(track, np.full(len(track.s), v0))
    return v0, vehicle.mass * road["ay_tyre"][0], road["gz"][0]


def boundary_conditions(lay, start, lbx, ubx):
    """A closed lap is periodic: its last segment ends at node 0 (``Layout.local``), nothing to
    bound. A sprint starts at its given speed, v_0 = v0 (the car's grips there are bounded by
    its ``ocp_node_bounds(start=...)``: no segment ends at node 0)."""
    if start is not None:
        i0 = lay["v"][0]
        lbx[i0] = ubx[i0] = start[0] / V_SCALE


def track_limits(lay, track, vehicle, lbx, ubx):
    """A free line's bounds: -w_right + w/2 <= n <= w_left - w/2 (w the car's width),
    1 - n kappa >= SIGMA_MIN, |xi| <= XI_MAX; a track with no room for the car is a
    TrackError."""
    M = lay.M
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
    lbx[lay["n"]] = nmin
    ubx[lay["n"]] = nmax
    lbx[lay["xi"]] = -XI_MAX
    ubx[lay["xi"]] = XI_MAX


def planning_bounds(nlp, track, vehicle, limit, lbx, ubx):
    """The running sum starts at q_init = 0; its last value (the lap's store energy, or its
    time) is at most ``limit`` [J or s] in the NLP's units (unit x nseg)."""
    lay = nlp.layout
    lbx[lay["q_init"]] = ubx[lay["q_init"]] = 0.0
    unit = energy_scale(vehicle, track) if nlp.planning == "budget" else time_scale(track)
    ubx[lay["q"][-1]] = np.inf if limit is None else limit / (unit * lay.nseg)


# ---------------------------------------------------------------------- 6. initial guess
def warm_start_point(ocp, vehicle, lap, lbx, ubx) -> np.ndarray:
    """x0 to start IPOPT from, within the bounds: a solution of this same NLP as it is (its
    primal variables; its multipliers do not come with it: an IPOPT primal-dual warm start,
    warm_start_init_point with bound pushes of 1e-9 and mu_init 1e-6, halved the iterations
    of 1 % mass steps but tripled those of 10 % mass, 0.05 cda or 1 cm CoG-height steps,
    1392 against 859 iterations over Estoril's sweeps and Pareto front), any other lap
    interpolated by ``initial_guess``, its speeds within their bounds."""
    sol = lap.solution
    if sol is not None and sol.nlp is ocp.nlp:
        x0 = sol.x
    else:
        x0 = ocp.initial_guess(vehicle, lap, ubx[ocp.nlp.layout["v"]] * V_SCALE)
    return np.clip(x0, lbx, ubx)


def initial_guess(nlp, track, vehicle, lap: Lap, v_max) -> np.ndarray:
    """Decision variables from a lap (QSS or OCP), interpolated to this track's nodes, the
    speeds within their bounds v_max [m/s]: the lap's speeds, drive and brake forces (with
    regeneration the braking force's shares: regenerative min(fb, P_regen / vm), mechanical
    the rest; a net-force layout has none), a free line's n, xi, ay, the car's node
    variables (``vehicle.ocp_node_guess``) and the running sum of the guess."""
    lay, s = nlp.layout, track.s
    M, nseg = lay.M, lay.nseg
    x = np.zeros(lay.nx)
    v = np.interp(s, lap.s, lap.v)
    v[:M] = np.minimum(v[:M], v_max)
    x[lay["v"]] = v[:M] / V_SCALE
    mg = vehicle.mass * G
    drive = np.interp(s, lap.s, lap.drive)[:nseg]
    brake = np.interp(s, lap.s, lap.brake)[:nseg]
    if "fd" in lay:  # (a net-force layout has no force variables: the speeds decide F)
        x[lay["fd"]] = drive / mg
    if nlp.regen:  # the braking force's shares (BRAKE_SHARES)
        vm = 0.5 * (v[:-1] + v[1:])[:nseg]
        vm = np.maximum(vm, 1.0)
        regen = np.minimum(brake, braking_power_cap(vehicle.powertrain, vm) / vm)
        x[lay["fr"]] = regen / mg
        x[lay["fbm"]] = (brake - regen) / mg
    elif "fb" in lay:
        x[lay["fb"]] = brake / mg
    if "fe" in lay:  # a hybrid's machine share: deploy first (``electric_hub_power``)
        vm = np.maximum(0.5 * (v[:-1] + v[1:])[:nseg], 1.0)
        x[lay["fe"]] = vehicle.powertrain.electric_hub_power(drive * vm, vm) / (vm * mg)
    ay = np.interp(s, lap.s, lap.ay)[:M]
    if nlp.line == "free":
        xi = lap.channels.get("xi_rad", np.zeros_like(lap.s))
        x[lay["n"]] = np.interp(s, lap.s, lap.n)[:M]
        x[lay["xi"]] = np.interp(s, lap.s, xi)[:M]
        x[lay["ay"]] = ay / G
    else:
        ay = v[:M] ** 2 * track.kappa[:M]
    if "fh" in lay:  # the hub force (layout.HUB): its value at the guess's forces
        x[lay["fh"]] = hub_force_guess(vehicle, drive, brake, v, ay, lay) / mg
    grips = own_qss_grips(lap, vehicle, v[:M], ay)
    if getattr(track, "is_3d", False):  # the tyres' lateral acceleration and the road's load
        line = (np.interp(s, lap.s, lap.n), np.interp(s, lap.s, xi), np.interp(s, lap.s, lap.ay)) \
            if nlp.line == "free" else (None, None, None)
        road = road_frame_terms(track, v, *line)
        guess = vehicle.ocp_node_guess(lap, v[:M], road["ay_tyre"][:M], grips,
                                       gz=road["gz"][:M], ay_path=ay)
    else:
        guess = vehicle.ocp_node_guess(lap, v[:M], ay, grips)
    for name, value in guess.items():
        x[lay[name]] = value / lay.scale(name, mg)
    if nlp.planning is not None:
        x[lay["q"]] = running_sum_guess(nlp, track, vehicle, x, v, drive, brake, ay)
    if lay.states:  # the lap's states integrated forward
        from .powertrain_states import state_guess

        state_guess(x, lay, track, vehicle, lap)
    return x


def hub_force_guess(vehicle, drive, brake, v, ay, lay) -> np.ndarray:
    """The hub force max(fd - fb + D, 0) [N] per segment of a guess (``layout.HUB``): drive
    and braking forces per segment, node speeds ``v`` (M + closing) and node ``ay`` (M)."""
    from .chain_terms import hub_drive

    nseg = lay.nseg
    ay_n = np.concatenate([ay, ay[:1]]) if lay.closed else ay
    vm = 0.5 * (v[:-1] + v[1:])[:nseg]
    am = 0.5 * (ay_n[:-1] + ay_n[1:])[:nseg]
    _, drag = hub_drive(vehicle, drive, brake, vm, am)
    return np.maximum(drive - brake + (0.0 if drag is None else drag), 0.0)  # fd fb = 0


def own_qss_grips(lap, vehicle, v, ay):
    """(drive, brake) [N]: the grips of the QSS tables ``lap`` drove on at node speeds v [m/s]
    and lateral accelerations ay [m/s^2] when it is ``vehicle``'s own QSS lap
    (``olap.qss.tables.node_grips``), for the car's guess (``ocp_node_guess``); else None."""
    if lap.method != "qss" or lap.vehicle != vehicle:
        return None
    from ..qss.tables import node_grips

    return node_grips(vehicle, v, ay)


def running_sum_guess(nlp, track, vehicle, x, v, drive, brake, ay) -> np.ndarray:
    """The running sum q of a guess: the cumulative store energy of its drive (and regen)
    forces through the car's loss chain (``olap.ocp.chain_terms.segment_store_energy``, the
    energy row's function, on the track's own segments), or its time, per segment at its own
    length (ds / ds_ref), / nseg."""
    from .chain_terms import hub_drive, mean_speed, segment_store_energy

    lay = nlp.layout
    nseg, mg = lay.nseg, vehicle.mass * G
    ds = np.diff(track.s)[:nseg]
    v0, v1 = v[:-1][:nseg], v[1:][:nseg]
    if nlp.planning == "budget":
        fr = x[lay["fr"]] * mg if nlp.regen else 0.0 * drive
        dt = ds / np.maximum(mean_speed(v0, v1), 1e-3)
        ay_n = np.concatenate([ay, ay[:1]]) if lay.closed else ay
        fh = x[lay["fh"]] * mg if "fh" in lay else None
        drive, _ = hub_drive(vehicle, drive, brake, mean_speed(v0, v1),
                             0.5 * (ay_n[:-1] + ay_n[1:])[:nseg], fh)
        term = segment_store_energy(vehicle.powertrain, drive, fr, v0, v1, dt,
                                    cap_regen=False) / (mg * track.ds)
    else:
        term = 2.0 / (v0 + v1) * V_SCALE * (ds / track.ds)
    return np.cumsum(term) / nseg


# ---------------------------------------------------------------------- 8. post-processing
def planning_info(nlp, track, vehicle, solution) -> dict:
    """The lap's ``info`` of the planning mode: with a budget d(lap time)/d(budget) [s/J],
    the multiplier of the budget bound (``dT_dE``), and the budget; with a time cap the cap."""
    info = {"planning": nlp.planning}
    if nlp.planning == "budget":
        info["dT_dE"] = -solution.lam_x[nlp.layout["q"][-1]] * time_scale(track) / \
            (energy_scale(vehicle, track) * nlp.layout.nseg)
        info["energy_budget"] = solution.limit
    elif nlp.planning == "min_energy":
        info["time_cap"] = solution.limit
    return info


def to_lap(track, vehicle, solution, ok, status, stats, messages, warm, wall, info) -> Lap:
    """The Lap of a solve: the speeds (a free line's n, xi, ay) at the nodes, the forces fd,
    fb (regen) as channels (a net-force layout's from its segment channels), IPOPT's status
    and the ``solution`` (unless slower than its QSS warm start: ``_unless_slower_than_qss``)."""
    nlp, x = solution.nlp, solution.x
    lay = nlp.layout

    def nodes(a):
        a = np.asarray(a, float)
        return np.concatenate([a, a[:1]]) if lay.closed else a

    def segs(a):
        a = np.asarray(a, float)
        return np.concatenate([a, a[:1] if lay.closed else a[-1:]])

    v = nodes(x[lay["v"]] * V_SCALE)
    kw, channels = {}, {}
    mg = vehicle.mass * G
    if "fd" in lay:  # (a net-force layout's forces are segment channels: max(+-F, 0))
        channels["fd_N"] = segs(x[lay["fd"]] * mg)
    if nlp.regen:  # the braking force fb = fbm + fr (BRAKE_SHARES)
        channels["fb_N"] = segs((x[lay["fbm"]] + x[lay["fr"]]) * mg)
        channels["regen_N"] = segs(x[lay["fr"]] * mg)
    elif "fb" in lay:
        channels["fb_N"] = segs(x[lay["fb"]] * mg)
    if nlp.line == "free":
        kw = dict(n=nodes(x[lay["n"]]), xi=nodes(x[lay["xi"]]), ay=nodes(x[lay["ay"]] * G))
        channels["xi_rad"] = kw["xi"]
    channels.update({k: segs(a) for k, a in segment_channels(nlp, solution).items()})
    if lay.states:  # the powertrain states at the points
        from .powertrain_states import state_channels

        channels.update(state_channels(lay, vehicle.powertrain_states(), x))
    if "tyre_drag_N" in channels:
        kw["tyre_drag"] = channels["tyre_drag_N"][:-1]
    msg = _message(status, messages, ok, warm)
    if not ok:
        hint = vehicle.ocp_failure_hint(track, nlp.line)
        msg = f"{msg}; {hint}" if hint else msg
    info.update(line=nlp.line, build_time=nlp.build_time, attempts=len(messages))
    lap = make_lap(track, vehicle, v, method="ocp", success=ok, status=status,
                   message=msg, iterations=int(stats.get("iter_count", 0)),
                   solve_time=wall, channels=channels, info=info, solution=solution, **kw)
    return _unless_slower_than_qss(lap, nlp, track, vehicle, warm, status)


def segment_channels(nlp, solution) -> dict:
    """The car's per-segment channels (``vehicle.ocp_channels``) at the solution: {name:
    (nseg,) array}, from one mapped function of the segment built once per NLP."""
    names = tuple(nlp.segment.channels)
    if not names:
        return {}
    fn = nlp.derived.get("channels")
    if fn is None:
        import casadi as ca

        seg = nlp.segment
        one = ca.Function("segment_channels", [seg.y, seg.d, seg.p],
                          [ca.vertcat(*(seg.channels[k] for k in names))])
        fn = nlp.derived["channels"] = one.map(nlp.layout.nseg, "serial")
    Y = solution.x[nlp.layout.local].T
    out = np.asarray(fn(Y, nlp.data, solution.p))
    return {k: out[i] for i, k in enumerate(names)}


def _message(status, messages, ok, warm) -> str:
    """The lap's message: IPOPT's status, each attempt's when there were more, and an
    infeasible warm start's reason when the solve failed."""
    msg = f"IPOPT: {status}"
    if len(messages) > 1:
        msg += " (" + "; ".join(messages) + ")"
    if not ok and warm.status == "infeasible":
        msg = f"{warm.message}; {msg}"
    return msg


def _unless_slower_than_qss(lap, nlp, track, vehicle, warm, status) -> Lap:
    """The QSS lap is a feasible point of this NLP (on either line): a "converged" minimum-time
    lap slower than the QSS lap it started from by more than SLOWER_TOL is a false
    convergence, never a result (status "slower_than_qss"). Not with powertrain states: the
    QSS lap may break their limits, and the optimum is slower where it derates."""
    if lap.success and nlp.planning is None and not nlp.layout.states \
            and warm.method == "qss" and warm.success \
            and vehicle.qss_feasible_in_ocp \
            and warm.track is track and warm.vehicle == vehicle \
            and lap.time > warm.time * (1 + SLOWER_TOL):
        from dataclasses import replace

        lap = replace(lap, success=False, status="slower_than_qss",
                      message=f"IPOPT reported {status}, but the lap ({lap.time:.3f} s) is "
                              f"slower than the QSS lap it started from ({warm.time:.3f} s)")
    return lap
