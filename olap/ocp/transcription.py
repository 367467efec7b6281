"""The transcription: one segment of the minimum-time problem as CasADi SX expressions of its
local variables, in the order of CasADi's race_car.py example (the problem itself: the
``olap.ocp`` docstring). Built once per problem shape, mapped over all segments by
``olap.ocp.assembly``.

1. decision variables: ``segment_variables`` (the local vector y by name, the data d, the
   vehicle parameters p) and ``segment_state`` (the physical quantities of the segment);
2. objective: ``lap_time_term``, ``store_energy_term``, ``objective``;
3. dynamics: ``dynamics``;
4. path constraints: ``path_constraints`` (the car's own rows, ``vehicle.ocp_path_rows``, the
   powertrain envelope, regeneration) and ``planning_rows``.

Boundary conditions, the initial guess, the solve and the post-processing are per problem, not
per segment: ``olap.ocp.lap_ocp``.

A row is added with its bounds in one call: ``rows.add(expr, lo, hi)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..vehicle import G
from . import road_frame
from .chain_terms import (braking_power_cap, hub_drive, mean_speed, net_hub_forces,
                          segment_store_energy)
from .layout import BRAKE_SHARES, HUB, V_SCALE, Local, Vars, data_names

REGEN_INCENTIVE = 1e-4  # objective credit per unit of scaled regen force (see ``objective``)
# objective cost per unit of scaled friction-brake force where the hub force is an epigraph
# (``layout.HUB``): its row sees the drive and the friction brakes only as fd - fbm, so
# driving and braking at once by the same amount would cost nothing; this makes it cost
# (fd fb = 0 at the optimum, as the min-time laps have it), as REGEN_INCENTIVE does for fr
BRAKE_COST = 1e-4


class Rows:
    """Constraint rows of a segment with their bounds, in order: ``rows.add(expr, lo, hi)``
    (lo <= expr <= hi; -inf or inf for a one-sided row)."""

    def __init__(self):
        self.exprs, self.lo, self.hi = [], [], []

    def add(self, expr, lo=-math.inf, hi=0.0):
        self.exprs.append(expr)
        self.lo.append(float(lo))
        self.hi.append(float(hi))

    def extend(self, rows):
        """Rows (expr, lo, hi), e.g. a vehicle's ``ocp_path_rows``."""
        for expr, lo, hi in rows:
            self.add(expr, lo, hi)

    @property
    def g(self):
        return ca.vertcat(*self.exprs)

    @property
    def bounds(self) -> np.ndarray:
        """(rows, 2): each row's (lower, upper) bound."""
        return np.array([self.lo, self.hi], dtype=float).T.reshape(-1, 2)


@dataclass(frozen=True)
class SegmentState:
    """A segment's physical quantities: its nodes (``Vars``: v [m/s], w = v^2, ay [m/s^2],
    kappa [1/m], the free line's n [m], xi [rad] and sigma = (1 - n kappa) / cos(xi), and the
    car's node variables in SI units), its drive and braking forces fd, fb [N] and fb's
    regenerative share fr [N] (fr = 0.0 without regeneration; with it fb = fbm + fr), the
    car's own segment controls (``own``, SI units), sigma (the mean of its nodes' sigma; 1 on
    the fixed line), wbar (mean v^2), vbar = sqrt(wbar), its tangential
    acceleration accel = (w1 - w0) / (2 ds sigma) [m/s^2], its time dt = 2 ds sigma / (v0 +
    v1) [s], its data ds, ds_ref, nseg, grade, and mg [N] of the car; ``road``: whether it
    is a 3D road's (its nodes' gz and ay_tyre then the road frame's, ``olap.ocp.road_frame``).

    In a net-force layout (``Layout.net``) fd and fb are None and ``force`` is the net force
    the dynamics ask; the rows bound ``drive`` (F there, fd else) and ``brake`` (-F, fb)."""

    node0: Vars
    node1: Vars
    fd: object
    fb: object
    fr: object
    sigma: object
    wbar: object
    vbar: object
    ds: object
    ds_ref: object
    nseg: object
    grade: object
    mg: object
    own: Vars = field(default_factory=lambda: Vars({}))
    net_force: object = None  # a net-force layout's F [N] (``Layout.net``), else None
    fh: object = None  # the hub force [N] of a planning NLP (``layout.HUB``), else None
    road: bool = False  # a 3D road's segment: its nodes' gz, ay_tyre are the road frame's

    @property
    def net(self) -> bool:
        """Whether the segment's only force is its net force (``Layout.net``)."""
        return self.net_force is not None

    @property
    def force(self):
        """The net wheel force F = fd - fb [N] (a net-force layout: the dynamics' F)."""
        return self.net_force if self.net else self.fd - self.fb

    @property
    def drive(self):
        """The drive force the rows bound [N]: fd, or in a net-force layout F (a row drive <=
        limit then holds only where F > 0, as fd <= limit with fd = max(F, 0))."""
        return self.net_force if self.net else self.fd

    @property
    def brake(self):
        """The braking force the rows bound [N]: fb, or in a net-force layout -F."""
        return -self.net_force if self.net else self.fb

    @property
    def accel(self):
        """The constant tangential acceleration (w1 - w0) / (2 ds sigma) [m/s^2]."""
        return (self.node1.w - self.node0.w) / (2.0 * self.ds * self.sigma)

    @property
    def dt(self):
        """The segment's time 2 ds sigma / (v0 + v1) [s]."""
        return 2.0 * self.ds * self.sigma / (self.node0.v + self.node1.v)


@dataclass(frozen=True)
class Segment:
    """The symbolic segment: local variables y, data d, parameters p, the objective term and
    the constraint rows with their bounds, and the pieces they are built of: the symbolic car
    (``car``), the physical quantities (``state``), the local variables by name (``local``) and
    the lap-time and store-energy terms in the NLP's units (``time``, ``energy``; a net-force
    layout has no energy term) and the per-segment channels of the lap ({name: expression}:
    the car's, ``vehicle.ocp_channels``, and a net-force layout's fd_N, fb_N)."""

    y: object
    d: object
    p: object
    obj: object
    g: object
    bounds: np.ndarray
    car: object
    state: SegmentState
    local: Local
    time: object
    energy: object
    channels: dict = field(default_factory=dict)


# ---------------------------------------------------------------------- 1. decision variables
def segment_variables(layout, vehicle, road=False):
    """(y, d, p, local, car): the SX symbols of a segment's local variables (``layout.unpack``
    names them), its data (``DATA``; on a 3D road, ``road``, also ``ROAD_DATA``) and the
    vehicle parameters (``vehicle.parameter_names()``), and ``vehicle`` with those symbols for
    its parameters."""
    y = ca.SX.sym("y", layout.ny)
    d = ca.SX.sym("d", len(data_names(road)))
    names = vehicle.parameter_names()
    p = ca.SX.sym("p", len(names))
    car = vehicle.with_params({n: p[k] for k, n in enumerate(names)})
    return y, d, p, layout.unpack(y), car


def segment_state(layout, car, loc, d, line, regen, road=False) -> SegmentState:
    """The physical quantities of a segment from its scaled variables: v = V_SCALE z.v, the
    car's own variables = scale z.<name> (``Layout.scale``: forces m g z); a free line's ay =
    g z.ay and sigma = (1 - n kappa) / cos(xi) per node, the fixed line's ay = v^2 kappa and
    sigma = 1. Each node's road frame: its apparent vertical acceleration gz and the lateral
    acceleration its tyres hold ay_tyre [m/s^2], G and ay on a flat road, the road-frame
    terms of a 3D one (``road``: ``olap.ocp.road_frame.node_terms``, where a free line's
    segment grade is its path's, ``road_frame.segment_grade``)."""
    data = Vars({n: d[k] for k, n in enumerate(data_names(road))})
    mg = car.mass * G
    own = [n for n in layout.node if n not in ("v", "n", "xi", "ay")]  # the car's
    own_u = [n for n in layout.control if n not in ("fd", "fb") + BRAKE_SHARES + HUB]

    def node(z, kappa):
        v = V_SCALE * z.v
        out = {"v": v, "kappa": kappa}
        if line == "free":
            out.update(n=z.n, xi=z.xi, ay=G * z.ay, sigma=(1.0 - z.n * kappa) / ca.cos(z.xi))
        else:
            out.update(ay=v * v * kappa)
        out["w"] = v * v
        out.update(gz=G, ay_tyre=out["ay"])  # a flat road's (the numbers of before the 3D road)
        out.update({n: layout.scale(n, mg) * z[n] for n in own})
        return out

    node0, node1 = node(loc.z0, data.kappa0), node(loc.z1, data.kappa1)
    grade = data.grade
    if road:
        node0.update(road_frame.node_terms(data, 0, node0, line))
        node1.update(road_frame.node_terms(data, 1, node1, line))
    node0, node1 = Vars(node0), Vars(node1)
    if road and line == "free":
        grade = road_frame.segment_grade(node0, node1)
    sigma = 0.5 * (node0.sigma + node1.sigma) if line == "free" else 1.0
    wbar = 0.5 * (node0.w + node1.w)
    fd = fb = None
    if not layout.net:
        fd = mg * loc.u.fd
        fb = mg * (loc.u.fbm + loc.u.fr) if regen else mg * loc.u.fb  # BRAKE_SHARES
    st = SegmentState(node0=node0, node1=node1, fd=fd, fb=fb,
                      fr=mg * loc.u.fr if regen else 0.0, sigma=sigma, wbar=wbar,
                      vbar=ca.sqrt(wbar), ds=data.ds, ds_ref=data.ds_ref, nseg=data.nseg,
                      grade=grade, mg=mg, fh=mg * loc.u.fh if "fh" in loc.u else None,
                      own=Vars({n: layout.scale(n, mg) * loc.u[n] for n in own_u}),
                      road=bool(road))
    if layout.net:  # the force the dynamics ask (eq. 1), no variable
        st = replace(st, net_force=net_force_of(car, st.accel, st.wbar, st.grade))
    return st


def net_force_of(car, accel, wbar, grade):
    """The net force [N] a segment's tangential acceleration ``accel`` [m/s^2] at mean v^2
    ``wbar`` [m^2/s^2] on ``grade`` [rad] asks, eq. 1 solved for F: M accel + kd wbar + c."""
    kd, c = car.resistance_coeffs(grade)
    return car.mass_long * accel + kd * wbar + c


# ---------------------------------------------------------------------- 2. objective
def lap_time_term(st: SegmentState):
    """The segment's time 2 L / (v0 + v1), L = ds sigma (v^2 linear in distance), in units of
    ds_ref / V_SCALE so that a node's gradient is O(1) (IPOPT's absolute tolerances then mean
    the same on every mesh); ds / ds_ref: non-uniform meshes."""
    return 2.0 * st.sigma / (st.node0.v + st.node1.v) * V_SCALE * (st.ds / st.ds_ref)


def store_energy_term(car, st: SegmentState, drive, regen):
    """The store energy of the segment through the car's loss chain
    (``olap.ocp.chain_terms.segment_store_energy``: the chain's store power at the hub power
    drive vm and the recovered braking power regen vm, vm = (v0 + v1) / 2, times the segment's
    time dt, the lap-time term's) for a drive force ``drive`` and a regenerated braking force
    ``regen`` [N] (the braking share the powertrain takes: regenerated, or motoring a
    fuel-cut engine), in units of m g ds_ref. The NLP's energy row takes its force variables
    (fd, fr: the row fr vm <= ``braking_power_cap`` caps the power taken, the chain adds no
    cap of its own); the lap's own energy its net force (``net_wheel_forces``, capped there
    alike). A chain of constant efficiencies gives (drive L / eta - eta_regen regen L),
    L = ds sigma (seed paper eq. 14-15)."""
    return segment_store_energy(car.powertrain, drive, regen, st.node0.v, st.node1.v, st.dt,
                                cap_regen=False) / (st.mg * st.ds_ref)


def segment_hub_drive(car, st: SegmentState, fd, fb, fh=None):
    """(drive [N], cornering drag [N] or None) of the segment for its energy row:
    ``olap.ocp.chain_terms.hub_drive`` at its mean speed and mean lateral acceleration."""
    vm = 0.5 * (st.node0.v + st.node1.v)
    ay = 0.5 * (st.node0.ay_tyre + st.node1.ay_tyre)  # the tyres' (a 3D road's banking)
    return hub_drive(car, fd, fb, vm, ay, fh)


def hub_rows(rows: Rows, st: SegmentState, drag):
    """The hub force's epigraph (``layout.HUB``): fh >= fd - fbm + D (and fh >= 0 by its
    bound), D the cornering drag the car's dynamics leave to the energy, fbm = fb - fr the
    friction brakes' share (``BRAKE_SHARES``): the powertrain's own braking share fr is not
    netted against the drive, or driving and regenerating (or motoring an engine) at once
    would earn the row fr twice; where fd fb = 0, as at an optimum, fh = max(F + D, 0) while
    driving."""
    if st.fh is not None:
        rows.add((st.fh - (st.fd - st.fb + st.fr) - drag) / st.mg, 0.0, math.inf)


def net_wheel_forces(car, st: SegmentState):
    """(drive, regen) [N] of the segment's net wheel force F = fd - fb (= M a + kd wbar + c by
    the dynamics) as olap.lap.energy counts it (``olap.ocp.chain_terms.net_hub_forces``: the
    hub force max(F + D, 0) with the tyres' slip, D the cornering drag a quasi-static car's
    dynamics leave to the energy, and the powertrain's share of max(-(F + D), 0) within
    ``braking_power_cap``). Non-smooth at F + D = 0: for the sensitivities of a lap's energy,
    never a row (the NLP's force variables bound it from above: ``hub_rows``)."""
    vm = 0.5 * (st.node0.v + st.node1.v)
    ay = 0.5 * (st.node0.ay_tyre + st.node1.ay_tyre)
    return net_hub_forces(car, st.force, vm, ay)


def objective(loc: Local, time, energy, planning, reg, line, own=0.0):
    """The segment's objective term: its time (its store energy with
    ``planning="min_energy"``); with regeneration a tiny credit REGEN_INCENTIVE fr / (m g) (fr
    would be free where the budget is slack); with a hub force (``layout.HUB``) a tiny cost
    BRAKE_COST of the friction brakes' force; on a free line the control-rate regularisation
    reg (ay1 - ay0)^2 / g^2 (stops trapezoidal ringing); the car's own terms ``own``
    (``vehicle.ocp_objective_terms``, e.g. a steering-rate regularisation)."""
    obj = (energy if planning == "min_energy" else time) + own
    if "fr" in loc.u:
        obj -= REGEN_INCENTIVE * loc.u.fr
    if "fh" in loc.u:
        obj += BRAKE_COST * (loc.u.fbm if "fbm" in loc.u else loc.u.fb)
    if line == "free" and reg > 0:
        obj += reg * (loc.z1.ay - loc.z0.ay) ** 2
    return obj


# ---------------------------------------------------------------------- 3. dynamics
def dynamics(rows: Rows, vehicle, car, st: SegmentState, line):
    """Constant acceleration over the segment (v^2 linear in distance), eq. 1:
    (M (w1 - w0) / (2 ds sigma) - (F - kd wbar - c)) / (m g) = 0, M = m + m_f, F the net tyre
    force along the path (``vehicle.ocp_tangential_force``: fd - fb for a quasi-static car;
    a net-force layout has no row: F is the force this asks, ``net_force_of``); on a free
    line the trapezoidal n' = sigma sin(xi), xi' = sigma ay / v^2 - kappa."""
    n0, n1 = st.node0, st.node1
    if not st.net:
        force = vehicle.ocp_tangential_force(car, st, line)
        rows.add((net_force_of(car, st.accel, st.wbar, st.grade) - force) / st.mg, 0.0, 0.0)
    if line == "free":
        dn0, dn1 = n0.sigma * ca.sin(n0.xi), n1.sigma * ca.sin(n1.xi)
        dxi0 = n0.sigma * n0.ay / n0.w - n0.kappa
        dxi1 = n1.sigma * n1.ay / n1.w - n1.kappa
        rows.add(n1.n - n0.n - 0.5 * st.ds * (dn0 + dn1), 0.0, 0.0)
        rows.add(n1.xi - n0.xi - 0.5 * st.ds * (dxi0 + dxi1), 0.0, 0.0)


# ---------------------------------------------------------------------- 4. path constraints
def path_constraints(rows: Rows, vehicle, car, st: SegmentState, line, regen) -> dict:
    """The car's own rows (``vehicle.ocp_path_rows``: its grip at the end node and the
    trapezoidal grip over the segment), the powertrain envelope at the segment's mean speed
    vbar (eq. 5, 8b: ``drive_constraints(vbar, fd) <= 0``) and with a braking share fr
    (regeneration, a fuel-cut engine's motoring) fr (v0 + v1) / 2 <= ``braking_power_cap``
    (regen_power; a motored engine's friction at the wheels); fr <= fb holds by the bounds of
    the braking force's shares, fb = fbm + fr: ``layout.BRAKE_SHARES``; the powertrain's own
    rows (``split_rows``: a hybrid's split of fd between its engine and its machine, its
    caps). Returns the powertrain's channels ({name: expression})."""
    rows.extend(vehicle.ocp_path_rows(car, st, line))
    for row in car.drive_constraints(st.vbar, st.drive):
        rows.add(row, -math.inf, 0.0)
    split, channels = car.powertrain.split_rows(st, mean_speed(st.node0.v, st.node1.v))
    rows.extend(split)  # a hybrid's split of fd (``olap.vehicle.hybrid``), else none
    if regen:  # the powertrain's share of the braking force, within its power
        vm = 0.5 * (st.node0.v + st.node1.v)
        rows.add((st.fr * 0.5 * (st.node0.v + st.node1.v) -
                  braking_power_cap(car.powertrain, vm)) / (st.mg * V_SCALE), -math.inf, 0.0)
    return channels


def planning_rows(rows: Rows, loc: Local, st: SegmentState, term):
    """The running sum: (q - q_prev) nseg = this segment's energy (or time) ``term``, so that
    the last q is the lap's (in units of the term's unit x nseg) and the KKT matrix stays
    banded."""
    rows.add((loc.u.q - loc.q_prev) * st.nseg - term, 0.0, 0.0)


# ---------------------------------------------------------------------- the segment
def segment(vehicle, layout, line, reg, planning=None, road=False) -> Segment:
    """One segment of the transcription (sections 1-4). ``vehicle``: the template car (its
    numbers that are not NLP parameters, and what decides its rows); ``planning``: None
    (minimum time), "budget" (minimum time, q counts the store energy) or "min_energy"
    (minimum store energy, q counts the time); ``road``: a 3D road's segment (its data has
    ``ROAD_DATA``: ``olap.ocp.road_frame``). The planning row comes last."""
    regen = "fr" in layout.control
    y, d, p, loc, car = segment_variables(layout, vehicle, road)
    st = segment_state(layout, car, loc, d, line, regen, road)
    time = lap_time_term(st)
    drive, drag = (None, None) if layout.net else segment_hub_drive(car, st, st.fd, st.fb,
                                                                     st.fh)
    energy = None if layout.net else store_energy_term(car, st, drive, st.fr)
    obj = objective(loc, time, energy, planning, reg, line,
                    vehicle.ocp_objective_terms(car, st, line))
    rows = Rows()
    dynamics(rows, vehicle, car, st, line)
    split_channels = path_constraints(rows, vehicle, car, st, line, regen)
    hub_rows(rows, st, drag)
    channels = dict(vehicle.ocp_channels(car, st, line), **split_channels)
    if layout.states:  # the powertrain's states (olap.ocp.powertrain_states)
        from .powertrain_states import state_rows

        channels.update(state_rows(rows, vehicle.powertrain_states(), car, st, loc))
    if planning is not None:
        planning_rows(rows, loc, st, energy if planning == "budget" else time)
    if st.net:  # the lap's drive and braking force channels from its net force
        channels.update(fd_N=ca.fmax(st.force, 0.0), fb_N=ca.fmax(-st.force, 0.0))
    return Segment(y=y, d=d, p=p, obj=obj, g=rows.g, bounds=rows.bounds, car=car, state=st,
                   local=loc, time=time, energy=energy, channels=channels)
