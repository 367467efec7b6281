"""The OCP's store energy through the powertrain's loss chain (``olap.vehicle.chain``).

A segment of the transcription (constant acceleration: v linear in time) carries the drive
force fd and the braking force fb [N], fb's share fr that the powertrain takes, over its time
dt [s] from speed v0 to v1. Its store energy is

    E = store_power(p_hub = fd vm, p_brake = fr vm, rpm(vm)) dt,    vm = (v0 + v1) / 2,

``LossChain.store_power`` of the car's own chain. vm is the segment's mean speed in time (v
linear in t), so p dt = F L, the work of the force over the segment's length L = ds sigma,
exactly: a chain of constant efficiencies gives the seed paper's row, W / tank_to_wheel -
eta_r W_r (eq. 14-15), and its NLP. (The powertrain envelope takes vbar = sqrt(mean v^2);
fd vbar dt would overstate the work where the car accelerates hard.)

The chain's operating point is piecewise in v (the gear with the most power, ``ICE.gear``): its
engine speed is a sawtooth that drops at every upshift, and a per-gear driveline efficiency
steps. The OCP needs smooth functions of v: each is a cubic B-spline over v (``speed_spline``)
through the exact values averaged over SHIFT_SMOOTH (``smoothed``), built once per powertrain
shape and cached. A Willans engine's friction power is its own P_f(n) at that engine speed.

**A Willans engine with fuel cut on overrun** (``overrun = "cut"``) burns its friction P_f
while it fires and nothing on overrun, where it stays in gear and the car motors it: the
engine brakes the car by its friction at no fuel, and a car that asks less braking than that
fires just enough (the Willans line's negative branch, down to -P_f at zero fuel). So the
powertrain takes a share of the braking force, as an electric car's regeneration does
(``takes_braking``; the NLP's BRAKE_SHARES fb = fbm + fr), up to the motored engine's power at
the wheels, fr vm <= P_f / eta_d (``braking_power_cap``), and

    P_fuel = (fd vm / eta_d + P_f - fr vm eta_d) / eta_i,

linear in the forces. A smooth firing factor fd^2 / (fd^2 + f0^2) on the friction instead
makes a fixed cost, not convex, which IPOPT needed 180-430 iterations for where the constant
chain needs 23 (LMP3, Estoril 5 m, 90 % budget; f0 1 % of the weight). Coasting at zero
wheel force, free for a constant engine, costs this engine its friction; a lift into engine
braking costs nothing. With overrun "idle" the engine fires always (firing 1, no share).

An engine map table (``EngineMap``) becomes a smooth 2D cubic B-spline of its efficiency over
engine speed and torque (``SmoothMap``): fuel = P_b / eta(n, T), zero without brake power (the
map's fuel cut) and continuous through it, but with the same fixed cost at zero torque.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..util.numeric import is_symbolic
from ..vehicle.chain import RPM, Driveline

# m/s: the window of the operating point's smoothing (``smoothed``). The engine speed in the
# gear with the most power is a sawtooth in v (on the LMP3 it climbs to 6800 rpm and drops by
# 13-25 % at each upshift, ~10 m/s apart); a spline through it makes the fuel per metre of a
# Willans engine rise and fall with speed and IPOPT wander: LMP3 at Estoril, 5 m, 90 %
# budget, overrun "idle": 101 iterations on the exact sawtooth (ramped at the shifts), 23 on
# a constant engine speed. Averaged over 6 m/s (twice) the teeth go and the trend stays.
SHIFT_SMOOTH = 6.0
SPEED_GRID = 601  # points of the splines over 0 ... 1.2 max_speed (0.15 m/s on the LMP3)


def mean_speed(v0, v1):
    """The segment's mean speed in time [m/s]: v is linear in t under constant acceleration."""
    return 0.5 * (v0 + v1)


def has_friction(engine) -> bool:
    """Whether ``engine`` burns a friction power of its own while it fires (a Willans line:
    ``friction_power``), by what it can do (the stage's kind is the chain's business)."""
    return hasattr(engine, "friction_power")


def is_table(engine) -> bool:
    """Whether ``engine`` is an efficiency table over speed and torque (``brake_efficiency``)."""
    return hasattr(engine, "brake_efficiency")


def fuel_cut(engine) -> bool:
    """Whether ``engine`` is a Willans engine that cuts its fuel on overrun (and is motored
    then: module docstring)."""
    return has_friction(engine) and engine.overrun == "cut"


def takes_braking(powertrain) -> bool:
    """Whether the powertrain takes a share of the braking force (the NLP's BRAKE_SHARES): an
    electric car's regeneration, a fuel-cut Willans engine's motoring (module docstring)."""
    return powertrain.kind == "electric" or fuel_cut(powertrain.chain.engine)


def braking_power_cap(powertrain, vm):
    """The braking power [W] at the wheels the powertrain takes at mean speed ``vm`` [m/s]:
    an electric car's ``regen_power``; a fuel-cut Willans engine's friction through the
    driveline, P_f(rpm(vm)) / eta_d (CasADi or numpy)."""
    if powertrain.kind == "electric":
        return powertrain.regen_power
    chain, rpm_of, eta_of = ocp_chain(powertrain)
    eta = chain.driveline.eta() if eta_of is None else eta_of(vm)
    return chain.engine.friction_power(rpm_of(vm)) / eta


def smoothed(v, values, width=SHIFT_SMOOTH):
    """``values`` at the evenly spaced speeds ``v`` [m/s] averaged twice over a window
    ``width`` m/s wide (a triangular kernel 2 width wide; held at the ends): the steps at gear
    changes and the sawtooth between them become a smooth trend for a spline."""
    step = v[1] - v[0]
    k = max(int(round(width / step)) | 1, 1)
    out = np.asarray(values, float)
    for _ in range(2):
        padded = np.pad(out, k // 2, mode="edge")
        out = np.convolve(padded, np.ones(k) / k, mode="valid")
    return out


@lru_cache(maxsize=32)
def speed_spline(shape, quantity):
    """A CasADi cubic B-spline over v [m/s] of ``quantity`` ("rpm": the engine speed [rpm];
    "eta": the driveline's efficiency in the engaged gear) of the ICE of ``shape``
    (``ice_shape``), averaged over SHIFT_SMOOTH (``smoothed``); held beyond max_speed. Cached
    per shape."""
    import casadi

    from ..vehicle.powertrain import ICE

    fields, eff = dict(shape), shape_efficiency(shape)
    ice = ICE(**dict(fields, driveline_efficiency=1.0))
    vmax = ice.max_speed
    grid = np.linspace(0.0, 1.2 * vmax, SPEED_GRID)
    gear, rpm = ice.operating_point(np.minimum(grid, vmax * (1 - 1e-12)))
    values = rpm if quantity == "rpm" else Driveline(eff).eta(gear)
    return casadi.interpolant(f"chain_{quantity}", "bspline", [grid], smoothed(grid, values))


def ice_shape(powertrain) -> tuple:
    """The fields of an ICE that decide its operating point (hashable, for ``speed_spline``)."""
    return tuple((k, getattr(powertrain, k)) for k in
                 ("rpm", "torque", "gear_ratios", "final_drive", "wheel_radius", "rpm_limit",
                  "driveline_efficiency"))


def shape_efficiency(shape):
    """The driveline efficiency of an ``ice_shape`` (one number or one per gear)."""
    return dict(shape)["driveline_efficiency"]


def spline_at(spline, v):
    """A CasADi spline at ``v`` (CasADi, or numpy: an array back)."""
    if is_symbolic(v):
        return spline(v)
    v = np.asarray(v, float)
    return np.asarray(spline(v.ravel())).reshape(v.shape)


@dataclass(frozen=True)
class SmoothMap:
    """An ``EngineMap`` as the OCP sees it: its efficiency a cubic B-spline over engine speed
    and brake torque (``map_spline``); fuel = P_b / eta(n, P_b / (n 2 pi / 60)), 0 at P_b = 0."""

    engine: object

    def fuel_power(self, brake_power, rpm, firing=None):
        """Fuel power [W] of ``brake_power`` >= 0 [W] at ``rpm`` (CasADi or numpy)."""
        n = rpm_floor(rpm, self.engine.rpm[0])
        eta = spline_at2(map_spline(self.engine), n, brake_power / (n * RPM))
        return brake_power / eta


def rpm_floor(rpm, low):
    """max(rpm, low): the torque of a map at standstill is the clutch's, at its lowest speed."""
    if is_symbolic(rpm):
        import casadi

        return casadi.fmax(rpm, low)
    return np.maximum(rpm, low)


@lru_cache(maxsize=16)
def map_spline(engine):
    """A CasADi cubic B-spline of ``engine``'s efficiency table over (rpm, torque), the table
    padded by two points beyond each edge that hold the edge's values (flat there, C2 at the
    edges, where a full-load operating point sits)."""
    import casadi

    def pad(axis):
        a = np.asarray(axis, float)
        lo, hi = a[1] - a[0], a[-1] - a[-2]
        return np.concatenate([[a[0] - 2 * lo, a[0] - lo], a, [a[-1] + hi, a[-1] + 2 * hi]])

    eta = np.pad(np.asarray(engine.efficiency, float), 2, mode="edge")
    return casadi.interpolant("chain_map", "bspline", [pad(engine.rpm), pad(engine.torque)],
                              eta.ravel(order="F"))


def spline_at2(spline, x, y):
    """A 2D CasADi spline at (x, y) (CasADi, or numpy arrays)."""
    if is_symbolic(x) or is_symbolic(y):
        import casadi

        return spline(casadi.vertcat(x, y))
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    out = np.asarray(spline(np.vstack([x.ravel(), y.ravel()]))).ravel()
    return out.reshape(x.shape)


def ocp_chain(powertrain, cap_regen=True):
    """(chain, rpm of v or None): the powertrain's ``chain`` as the OCP evaluates it: a
    per-gear driveline efficiency as its smooth function of v, an engine map table as its
    ``SmoothMap``; and the smooth engine speed of v (``speed_spline``) where the engine needs
    it (a Willans engine, a map). ``cap_regen=False``: no cap on the recovered power (the
    NLP's own row bounds it, fr vm <= regen_power; a second cap would be a kink where that row
    is active)."""
    chain = powertrain.chain
    if not cap_regen:
        chain = replace(chain, regen_power=math.inf)
    engine = chain.engine
    needs_rpm = has_friction(engine) or is_table(engine)
    shape = ice_shape(powertrain) if powertrain.kind == "ice" else None
    if is_table(engine):
        chain = replace(chain, engine=SmoothMap(engine))
    rpm = (lambda v: spline_at(speed_spline(shape, "rpm"), v)) if needs_rpm else None
    per_gear = isinstance(chain.driveline.efficiency, tuple)
    return chain, rpm, (lambda v: spline_at(speed_spline(shape, "eta"), v)) if per_gear \
        else None


def segment_store_energy(powertrain, fd, fr, v0, v1, dt, cap_regen=True):
    """The store energy [J] of a segment (module docstring): drive force ``fd`` and the
    braking force the powertrain takes ``fr`` [N] (regenerated, or motoring a fuel-cut
    engine), speeds ``v0``, ``v1`` [m/s], time ``dt`` [s]; CasADi or numpy alike.
    ``cap_regen``: see ``ocp_chain``."""
    chain, rpm_of, eta_of = ocp_chain(powertrain, cap_regen)
    vm = mean_speed(v0, v1)
    if eta_of is not None:
        chain = replace(chain, driveline=Driveline(eta_of(vm)))
    rpm = None if rpm_of is None else rpm_of(vm)
    firing = 1.0 if has_friction(chain.engine) else None
    store = chain.store_power(fd * vm, fr * vm, rpm, None, firing)
    if fuel_cut(chain.engine):  # the motored engine: its friction, braked by the car, unfuelled
        store = store - fr * vm * chain.driveline.eta() / chain.engine.indicated_efficiency
    return store * dt


def lap_store_energy(lap, vehicle=None) -> float:
    """The store energy [J] of an OCP ``lap`` as its energy row counts it
    (``segment_store_energy`` on its force channels fd_N and regen_N, or without regen_N, a
    minimum-time lap, its net force fd - fb with the braking within ``braking_power_cap``, as
    ``net_wheel_forces`` takes it, over its segments' times), for ``vehicle`` (default: the
    lap's own). The tyres' losses are not in it (``olap.lap.energy`` adds them)."""
    vehicle = vehicle or lap.vehicle
    v, dt = np.asarray(lap.v, float), np.diff(lap.t)
    fd = np.asarray(lap.channels["fd_N"], float)[:-1]
    vm = np.maximum(mean_speed(v[:-1], v[1:]), 1e-3)
    if "regen_N" in lap.channels:
        fr = np.asarray(lap.channels["regen_N"], float)[:-1]
    else:  # a minimum-time lap: its net force (drive and brake together are degenerate there,
        # as ``net_wheel_forces`` takes it), its braking within the powertrain's cap
        fb = np.asarray(lap.channels.get("fb_N", 0.0 * lap.v), float)[:-1]
        fd, fb = np.maximum(fd - fb, 0.0), np.maximum(fb - fd, 0.0)
        fr = np.minimum(fb, braking_power_cap(vehicle.powertrain, vm) / vm) \
            if takes_braking(vehicle.powertrain) else 0.0 * fd
    return float(np.sum(segment_store_energy(vehicle.powertrain, fd, fr, v[:-1], v[1:], dt,
                                             cap_regen=False)))


__all__ = ["SHIFT_SMOOTH", "SmoothMap", "braking_power_cap", "fuel_cut", "lap_store_energy",
           "mean_speed", "ocp_chain", "segment_store_energy", "speed_spline", "takes_braking"]
