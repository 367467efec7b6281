"""Energy at the wheels, through the tyres and the loss chain, from the store: seed paper eq.
1-2 and 14-15, and the balance of every loss between the store and the road.

For every segment of a lap (path length L, constant acceleration a, v^2 linear in distance):

    F L = (m + m_f) a L                       inertia  (eq. 1, last term)
        + 1/2 rho cda mean(v^2) L             aero     (eq. 6a)
        + frr (m g cos(zeta) + F_L) L         rolling  (eq. 8c, Fz incl. downforce)
        + m g sin(zeta) L                     grade
        + F_tyre L                            tyre     (a dynamic car's cornering drag)

The tyre term is the drag of the tyres' slip in corners (the lateral forces' component
against the path, the steered wheels' turned drive): a lap of the dynamic car's OCP has it
from its own solve (its channel ``tyre_drag_N``). A dynamic car may also brake while it
drives (yaw control): its traction and braking energy are then its own drive and brake
forces' work (fd L, fb L), and its traction split adds ``brakes``, the brakes' work on the
segments where it drives.

*Traction* energy counts the segments with F > 0 (the paper's 73/25/2 % split is of this);
*net* energy counts all segments (on a closed lap its inertia term is ~0).

**From the wheels to the store.** Per segment the hubs deliver the wheel work plus the tyres'
losses, which the wheel force does not carry:

* *cornering drag* of a lap without ``tyre_drag_N`` (the point mass, the two-track car, any
  QSS lap): the lateral force F_y = m a_y, shared by the four tyres in proportion to their
  grip, runs each at the slip angle alpha of the lateral Magic Formula at F_y / (mu_y F_z)
  (``LATERAL_SHAPE``, or a dynamic car's own front/rear shape), and drags the car by
  F_y alpha [N] (small angles; a linear tyre: alpha = F_y / C_alpha, drag F_y^2 / C_alpha).
  The drive force to hold the speed profile grows by it: the loss is max(F L + D L, 0) -
  max(F L, 0). **This is a post-processed loss**: the QSS and OCP dynamics of the point mass
  and the two-track car do not carry it (their laps are as fast as without it; only the
  dynamic car's OCP lap has it in its dynamics);
* *tyre slip*: the hub force F_x over the driven tyres (in proportion to their grip) runs
  them at the longitudinal slip kappa of ``LONGITUDINAL_SHAPE`` at F_x / (mu_x F_z)
  (``olap.vehicle.chain.slip_from_force``), and the contact patches slide: F_x v kappa
  (``slip_loss``). Braking slip comes out of the kinetic energy, not the store: not counted.

The hub power then goes through the powertrain's loss chain (``powertrain.chain``,
``olap.vehicle.chain.LossChain``) at the segment's operating point (gear, rpm at its mean
speed): driveline, engine or electric machine, battery, and back for regeneration. The
result reads as a balance (``Energy.balance``):

    store = wheel work + cornering drag + tyre slip + driveline + engine | machine + battery
            - regenerated braking energy

to round-off. With constant efficiencies and ``tyre_losses=False`` the store is today's eq.
14-15 exactly: fuel = traction / (driveline_efficiency engine_efficiency), a battery's =
traction / drive_efficiency - regen_efficiency (braking energy, its power capped at
``regen_power``), a power-limited car's traction / drive_efficiency.

All energies in J; the ``*_kwh`` properties convert at the edge.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model import VehicleModel
from ..vehicle import G
from ..vehicle.operating_point import chain_at
from ..vehicle.powertrain_states import is_counter, node_channel
from ..vehicle.tyre_losses import cornering_drag as tyre_cornering_drag
from ..vehicle.tyre_losses import driven_rows, grip_rows, lateral_shapes
from ..vehicle.tyre_losses import slip_power as tyre_slip_power

KWH = 3.6e6  # J per kWh
TERMS = ("inertia", "aero", "rolling", "grade")  # every lap's; a dynamic car's adds "tyre"
# the balance's rows, store side last (``Energy.balance``)
LOSSES = ("cornering drag", "tyre slip", "driveline", "engine", "machine", "battery")
WHEELS = ("fr", "fl", "rr", "rl")  # the two-track car's wheel channels (fz_<pos>_N)


@dataclass(frozen=True)
class Balance:
    """A lap's energy balance [J]: ``rows`` ((item, energy), ...) from the wheel work through
    every loss to the regenerated braking energy (negative), which sum to ``store``."""

    rows: tuple
    store: float

    @property
    def residual(self) -> float:
        """store - sum of the rows [J] (round-off)."""
        return self.store - sum(e for _, e in self.rows)

    def shares(self) -> dict:
        """{item: its share of the store}."""
        return {k: (e / self.store if self.store else 0.0) for k, e in self.rows}

    def table(self) -> list:
        """[(item, kWh, % of store)], the store last."""
        out = [(k, e / KWH, 100.0 * s) for (k, e), s in zip(self.rows, self.shares().values())]
        return out + [("store", self.store / KWH, 100.0 if self.store else 0.0)]


@dataclass(frozen=True)
class Energy:
    """Energy of one lap [J]; see the module docstring. ``losses``: {LOSSES item: J};
    ``recovered``: the braking energy the chain takes back at the wheels; ``wheel``: the
    wheel work of the balance (traction without a dynamic car's cornering drag, which is
    its row); ``powers``: per-segment powers [W] (``chain_powers``)."""

    traction: float
    net: float
    braking: float
    regen: float
    store: float
    traction_split: dict
    net_split: dict
    store_kind: str
    fuel_litres: float | None = None
    losses: dict = field(default_factory=dict)
    recovered: float = 0.0
    wheel: float | None = None
    powers: dict = field(default_factory=dict, repr=False)
    electric: float = 0.0  # a hybrid's hub work from its electric machine [J] (not fuel)

    @property
    def traction_kwh(self):
        return self.traction / KWH

    @property
    def net_kwh(self):
        return self.net / KWH

    @property
    def store_kwh(self):
        return self.store / KWH

    @property
    def regen_kwh(self):
        return self.regen / KWH

    def fractions(self, which="traction"):
        """Split as fractions of the total (traction or net)."""
        split = self.traction_split if which == "traction" else self.net_split
        total = sum(split.values())
        return {k: (v / total if total else 0.0) for k, v in split.items()}

    def balance(self) -> Balance:
        """The balance: wheel work, every loss, minus the recovered braking energy, = store."""
        wheel = self.traction if self.wheel is None else self.wheel
        rows = (("wheel work", wheel),) + tuple((k, self.losses.get(k, 0.0)) for k in LOSSES)
        if self.recovered:  # a motored fuel-cut engine's braking, or regeneration
            label = "engine braking" if self.store_kind == "fuel" else "regenerated"
            rows = rows + ((label, -self.recovered),)
        if self.electric:  # a hybrid: what its machine drove, from the battery, not the tank
            rows = rows + (("electric drive", -self.electric),)
        return Balance(rows=rows, store=self.store)


def segment_terms(vehicle, v0, v1, length, grade):
    """Eq. 1 times the segment length for segments from speed v0 to v1 over ``length`` [m] at
    ``grade`` [rad]: a dict of the inertia, aero, rolling and grade work [J]. The resistance is
    the vehicle's own (``resistance_coeffs``: drag + rolling of weight and downforce + grade),
    so any vehicle model gives the same split; arithmetic only."""
    v2m = 0.5 * (v0 * v0 + v1 * v1)
    kd, c = vehicle.resistance_coeffs(grade)
    drag = 0.5 * vehicle.aero.rho * vehicle.aero.cda
    grade_force = vehicle.mass * G * np.sin(grade)
    return {
        "inertia": vehicle.mass_long * 0.5 * (v1 * v1 - v0 * v0),
        "aero": drag * v2m * length,
        "rolling": ((kd - drag) * v2m + (c - grade_force)) * length,
        "grade": grade_force * length,
    }


def store_energy(powertrain, traction_work, regen_work=0.0):
    """Energy drawn from the store for wheel traction work and regenerated braking work [J]:
    traction / tank_to_wheel - regen_efficiency * regen (eq. 14-15). Arithmetic only (the OCP's
    energy row uses it on CasADi expressions)."""
    out = traction_work / powertrain.tank_to_wheel
    if powertrain.kind == "electric":
        out = out - powertrain.regen_efficiency * regen_work
    return out


def lap_segments(lap):
    """(v0, v1, length, grade, dt) per segment of a lap; length from the lap's own times, so
    that it is the driven path length on a free line too."""
    v = np.asarray(lap.v, float)
    dt = np.diff(lap.t)
    length = dt * 0.5 * (v[:-1] + v[1:])
    grade = 0.5 * (lap.grade[:-1] + lap.grade[1:])
    return v[:-1], v[1:], length, grade, dt


def _dynamic_terms(lap, terms, drag, length):
    """A dynamic car's segments: eq. 1's terms plus ``tyre`` (its tyres' cornering drag times
    L), and its drive and brake work from its own forces fd L, fb L (channels fd_N, fb_N): it
    may brake while it drives (its yaw control), which a net force cannot show. A segment with
    fd > fb is a traction segment; the traction split adds ``brakes``, the drive work the
    brakes take, min(fd, fb) L over all segments, so that it sums to the drive work. Returns
    (terms, traction split, drive work, brake work), the work per segment [J]."""
    fd = np.asarray(lap.channels["fd_N"], float)[:-1]
    fb = np.asarray(lap.channels["fb_N"], float)[:-1]
    terms = dict(terms, tyre=np.asarray(drag, float)[:-1] * length)
    pos = fd > fb
    t_split = {k: float(terms[k][pos].sum()) for k in terms}
    t_split["brakes"] = float(np.sum(np.minimum(fd, fb) * length))
    return terms, t_split, fd * length, fb * length


def segment_mean(x):
    """Node values to segment means."""
    x = np.asarray(x, float)
    return 0.5 * (x[:-1] + x[1:])


def wheel_grips(lap, vehicle, vm):
    """(mu_x Fz, mu_y Fz) per wheel and segment [N], shape (4, n_seg), wheels fr, fl, rr, rl,
    for a lap that has its loads per wheel (a two-track or dynamic car's ``fz_<pos>_N``
    channels); else shape (1, n_seg), the whole car's grip at its normal load at the segment's
    speed (the point mass: its one tyre carries the car, eq. 3-4). ``olap.vehicle.tyre_losses
    .grip_rows``."""
    ch = getattr(lap, "channels", None) or {}
    if not all(f"fz_{p}_N" in ch for p in WHEELS):
        loads = [np.asarray(vehicle.normal_load(vm), float)]
    else:
        loads = [segment_mean(ch[f"fz_{p}_N"]) for p in WHEELS]
    gx, gy = grip_rows(vehicle, loads)
    return (np.stack([np.asarray(g, float) + 0.0 * vm for g in gx]),
            np.stack([np.asarray(g, float) + 0.0 * vm for g in gy]))


def cornering_drag(fy, grip_y, shapes):
    """Cornering drag [N] of a lateral force ``fy`` [N] shared by the wheels in proportion to
    their lateral grip ``grip_y`` (rows of ``wheel_grips``) [N]:
    ``olap.vehicle.tyre_losses.cornering_drag``."""
    return np.asarray(tyre_cornering_drag(fy, list(grip_y), shapes), float)


def tyre_losses(lap, vehicle, work, length, grips, drive_force=None, cornering=True):
    """(cornering drag work, hub force [N], braking work [J]) per segment of a lap whose wheel
    work per segment is ``work`` [J] (module docstring); ``grips``: ``wheel_grips``.
    ``drive_force``: a dynamic car's own drive force per segment (its OCP carries the drag:
    none is added); ``cornering`` False: no drag. With the drag D the wheels deliver
    max(F + D, 0) L and brake max(-(F + D), 0) L: the drag does part of the braking."""
    brake = np.maximum(-work, 0.0)
    if drive_force is not None:
        return np.zeros_like(work), np.asarray(drive_force, float), brake
    ay = getattr(lap, "ay", None)
    if ay is None or not cornering:
        return (np.zeros_like(work), np.maximum(work, 0.0) / np.maximum(length, 1e-300),
                brake)
    fy = vehicle.mass * np.abs(segment_mean(ay))
    drag = cornering_drag(fy, grips[1], lateral_shapes(vehicle))
    with_drag = np.maximum(work + drag * length, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        force = np.where(length > 0, with_drag / length, 0.0)
    return (with_drag - np.maximum(work, 0.0), force,
            np.maximum(-(work + drag * length), 0.0))


def slip_power(vehicle, force, speed, grips):
    """Slip power [W] of the driven tyres delivering ``force`` [N] (>= 0) at ``speed`` per
    segment (``olap.vehicle.tyre_losses.slip_power``; ``grips``: ``wheel_grips``)."""
    grip_x = grips[0]
    grip = grip_x[np.array(driven_rows(vehicle, len(grip_x)))].sum(axis=0)
    return tyre_slip_power(force, speed, grip)


def needs_operating_point(chain) -> bool:
    """Whether a chain's stages depend on the gear or the engine speed (an engine map, a
    Willans line, a driveline efficiency per gear): else the operating point is not computed."""
    return (chain.engine is not None and getattr(chain.engine, "model", "") != "constant") or \
        isinstance(chain.driveline.efficiency, tuple)


def chain_powers(lap, vehicle, drive, brake, work, dt, length, drive_force=None,
                 with_tyres=True) -> dict:
    """Per-segment powers [W] from the wheels to the store: ``hub``, ``brake``, ``cornering
    drag``, ``tyre slip``, the chain's ``loss_powers``, ``recovered`` and ``store`` (the
    balance store = drive + every loss - recovered holds per segment); ``drive``, ``brake``
    the segments' wheel drive and brake work [J]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        def per_time(x):
            return np.where(dt > 0, x / dt, 0.0)

        speed = per_time(length)
        if with_tyres:
            grips = wheel_grips(lap, vehicle, segment_mean(np.asarray(lap.v, float)))
            corner, force, braked = tyre_losses(lap, vehicle, work, length, grips,
                                                drive_force, cornering=with_tyres != "slip")
            brake = brake if drive_force is not None else braked  # (the drag brakes too)
            p_corner = per_time(corner)
            p_slip = slip_power(vehicle, force, speed, grips)
        else:
            p_corner = p_slip = np.zeros_like(dt)
        p_drive, p_brake = per_time(drive), per_time(brake)
    p_hub = p_drive + p_corner + p_slip
    p_elec = electric_hub_power(lap, speed, p_hub)
    p_hub = p_hub - p_elec  # (a hybrid: its engine's share of the hub power)
    p_chain = p_brake - electric_brake_power(lap, speed, p_brake)  # (a hybrid: the braking
    # its machine does not harvest is what motors its engine)
    pt = vehicle.powertrain
    chain = pt.chain
    gear = rpm = None
    if needs_operating_point(chain):  # the smooth operating point, the OCP row's too
        chain, rpm = chain_at(pt, speed)
    out = {"drive": p_drive, "hub": p_hub, "brake": p_brake, "cornering drag": p_corner,
           "tyre slip": p_slip, "electric drive": p_elec}
    cap = chain.motoring_cap(rpm, gear)
    if cap is not None:  # a fuel-cut Willans engine, motored on overrun (the OCP's row too)
        return out | motored_engine_powers(chain, p_hub, p_chain, cap, rpm, gear)
    out.update(chain.loss_powers(p_hub, p_chain, rpm, gear))
    out["recovered"] = np.asarray(chain.recovered(p_chain), float) + 0.0 * p_hub
    out["regenerated"] = np.asarray(chain.regenerated(p_chain, gear), float) + 0.0 * p_hub
    out["store"] = np.asarray(chain.store_power(p_hub, p_chain, rpm, gear), float)
    states = vehicle.powertrain_states()
    if chain.store == "battery" and states is not None and states.battery is not None:
        out.update(state_battery_powers(lap, states, chain, p_hub, p_chain, dt))
    return out


def lap_state_start(lap, states) -> dict:
    """{state: SI value} at the lap's first point: its own channels where it has them (an
    OCP lap's, a stint's lap starting where the last ended), else the car's start values
    (a hybrid's energy counters start every lap at 0)."""
    from ..vehicle.battery_state import CELSIUS

    ch = getattr(lap, "channels", None) or {}
    start = states.start()
    for name in states.names:
        key = node_channel(name)
        if key in ch and not is_counter(name):
            start[name] = float(ch[key][0]) + (0.0 if name == "soc" else CELSIUS)
    return start


def state_battery_powers(lap, states, chain, p_hub, p_brake, dt) -> dict:
    """The battery stage of a car with a battery state [W per segment]: its loss and the
    store's (chemical) power from the state's own model (V_oc(SOC), R(T) of its cells,
    ``PowertrainStates.battery_stage``) along the balance's terminal power, from the lap's
    start values (``lap_state_start``), in place of the chain's constant-voltage stage: the
    balance's battery loss is the state's sum of R I^2 dt, its store Q times the integral of
    V_oc over the SOC drawn."""
    flows = chain.electric_flows(p_hub, p_brake)
    flows = {k: np.asarray(v, float) + 0.0 * dt for k, v in flows.items()}
    loss, chemical = states.battery_stage(flows, dt, lap_state_start(lap, states))
    return {"battery": loss, "store": chemical}


def electric_hub_power(lap, speed, p_hub):
    """The hub power [W] per segment a hybrid's electric machine delivers (its lap's channel
    ``deploy_N``, the OCP's control fe, at the segment's mean speed), at most the hub power;
    0 for any other lap: the engine's chain gets the rest (the battery's side is the lap's
    states, ``olap.lap.states``)."""
    ch = getattr(lap, "channels", None) or {}
    if "deploy_N" not in ch:
        return 0.0 * p_hub
    fe = np.maximum(np.asarray(ch["deploy_N"], float)[:-1], 0.0)
    return np.minimum(fe * speed, np.maximum(p_hub, 0.0))


def electric_brake_power(lap, speed, p_brake):
    """The braking power [W] per segment a hybrid's machine harvests (its lap's ``regen_N``
    beside its split ``deploy_N``: the OCP's fr, a QSS lap's deployment strategy), at most
    the braking power; 0 for any other lap (an electric car's chain regenerates itself)."""
    ch = getattr(lap, "channels", None) or {}
    if "deploy_N" not in ch or "regen_N" not in ch:
        return 0.0 * p_brake
    fr = np.maximum(np.asarray(ch["regen_N"], float)[:-1], 0.0)
    return np.minimum(fr * speed, np.maximum(p_brake, 0.0))


def motored_engine_powers(chain, p_hub, p_brake, cap, rpm, gear) -> dict:
    """The chain's powers [W] of a fuel-cut Willans engine that stays in gear on overrun
    (``LossChain.motoring_cap``): the car's braking motors it up to ``cap`` (``recovered``,
    taken from the brakes' work), and its fuel is (P_hub / eta_d + P_f - taken eta_d) / eta_i
    >= 0 (the same function as the OCP's energy row, ``olap.ocp.chain_terms``): coasting at
    zero wheel force costs its friction, a lift into engine braking nothing. The balance
    store = hub - recovered + losses holds per segment (the driveline loses taken (1 - eta_d)
    on the way back, the engine the rest)."""
    eta_d = chain.driveline.eta(gear)
    eta_i = chain.engine.indicated_efficiency
    taken = np.minimum(p_brake, cap)
    losses = chain.loss_powers(p_hub, 0.0 * p_brake, rpm, gear, 1.0)
    back = taken * eta_d / eta_i  # the fuel the motoring saves
    store = np.asarray(chain.store_power(p_hub, 0.0 * p_brake, rpm, gear, 1.0), float) - back
    losses["driveline"] = losses["driveline"] + taken * (1.0 - eta_d)
    losses["engine"] = losses["engine"] + taken * eta_d - back
    return {**losses, "recovered": taken + 0.0 * p_hub, "regenerated": 0.0 * p_hub,
            "store": store}


def energy(lap, vehicle: VehicleModel | None = None, tyre_losses: bool | str = True) -> Energy:
    """Energy of ``lap`` for ``vehicle`` (default: the lap's own vehicle): eq. 1-2, the tyres'
    losses (``tyre_losses``: True both, "slip" the longitudinal slip alone, False none: today's
    eq. 14-15 with constant efficiencies) and the powertrain's loss chain (module docstring)."""
    if tyre_losses not in (True, False, "slip"):
        raise ValueError(f"energy: tyre_losses = {tyre_losses!r}: allowed: True, False, 'slip'")
    vehicle = vehicle or lap.vehicle
    v0, v1, length, grade, dt = lap_segments(lap)
    terms = segment_terms(vehicle, v0, v1, length, grade)
    drag = (getattr(lap, "channels", None) or {}).get("tyre_drag_N")
    drive_force = None
    if drag is None:
        work = sum(terms.values())  # F L per segment
        pos = work > 0
        drive, brake = np.maximum(work, 0.0), np.maximum(-work, 0.0)
        t_split = {k: float(terms[k][pos].sum()) for k in TERMS}
    else:  # a dynamic car's lap: its tyres' drag, and its own drive and brake forces
        terms, t_split, drive, brake = _dynamic_terms(lap, terms, drag, length)
        work = sum(terms.values())
        drive_force = np.asarray(lap.channels["fd_N"], float)[:-1]
    traction = float(drive.sum())
    braking = float(brake.sum())
    n_split = {k: float(terms[k].sum()) for k in terms}
    own_slip = (getattr(lap, "channels", None) or {}).get("slip_drag_N") if drag is not None \
        else None  # a lap whose tyres' slip ratios are its own (the OCP's): no modelled slip
    pw = chain_powers(lap, vehicle, drive, brake, work, dt, length, drive_force,
                      tyre_losses if own_slip is None else False)
    losses = {k: float(np.sum(pw[k] * dt)) for k in LOSSES}
    wheel = traction
    if drag is not None:  # the dynamic car's own cornering drag is its traction's tyre term
        losses["cornering drag"] = t_split["tyre"]
        wheel = traction - t_split["tyre"]
    if own_slip is not None:  # of which its drive's own slip
        slip = float(np.sum(np.asarray(own_slip, float)[:-1] * length))
        losses["tyre slip"] = slip
        losses["cornering drag"] = t_split["tyre"] - slip
    chain = vehicle.powertrain.chain
    store = float(np.sum(pw["store"] * dt))
    litres = chain.fuel.litres(store) if chain.fuel is not None else None
    kind = chain.store
    return Energy(traction=traction, net=float(work.sum()), braking=braking,
                  regen=float(np.sum(pw["regenerated"] * dt)), store=store,
                  traction_split=t_split, net_split=n_split, store_kind=kind,
                  fuel_litres=litres, losses=losses,
                  recovered=float(np.sum(pw["recovered"] * dt)), wheel=wheel, powers=pw,
                  electric=float(np.sum(pw["electric drive"] * dt)))
