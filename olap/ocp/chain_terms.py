"""The OCP's store energy through the powertrain's loss chain (``olap.vehicle.chain``).

A segment of the transcription (constant acceleration: v linear in time) carries the drive
force fd, the braking force fb and its recoverable share fr [N] over its time dt [s] from
speed v0 to v1. Its store energy is

    E = store_power(p_hub = fd vm, p_brake = fr vm, rpm(vm), firing) dt,
    vm = (v0 + v1) / 2,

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

A Willans engine with fuel cut on overrun (``overrun = "cut"``) burns nothing when it is not
asked for power, and its friction while it fires: a fixed cost per second that a smooth
firing factor fd^2 / (fd^2 + f0^2) makes a bump in the marginal cost of drive force (at f0 = 1
% of the weight, P_f sigma'(fd) is ~10x the linear cost vm / eta), and IPOPT then needs 240-430
iterations where the constant chain needs 23 (LMP3, Estoril 5 m, 90 % budget; 98 at f0 = 10
%, which undercharges part throttle by 7 % of the lap's fuel). The same physics is written
here convexly (``fuel_cut``): an engine on overrun stays in gear, cut, and is motored by the
car, braking it with its friction P_f; a car that asks less braking than that fires just
enough. With the braking power fb vm eta_d that reaches the crank taken by the motored
engine first (up to its friction, the brakes the rest):

    P_fuel = (fd vm / eta_d + max(0, P_f - fb vm eta_d)) / eta_i,

(the Willans line with the engine braking as its negative branch), convex in the forces and
not degenerate in them (driving and braking at once costs the driveline's loss), made smooth
by 0.5 (x + sqrt(x^2 + eps^2)) with eps the fuel power of FIRING_FORCE m g of drive force
(eps / 2 the largest error, where the brakes just take over from the engine). Full throttle costs P_f as before; a
lift costs nothing once the car decelerates at least by the engine's braking; part throttle
pays the friction for little work: the map's reason to lift and coast. With overrun "idle"
the engine fires always, firing = 1. An engine map table (``EngineMap``) becomes a smooth
2D cubic B-spline of its efficiency over engine speed and torque (``SmoothMap``): fuel =
P_b / eta(n, T), zero without brake power (the map's fuel cut) and smooth through it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..util.numeric import is_symbolic
from ..vehicle.chain import RPM, Driveline

# The smoothing of a fuel-cut engine's max(0, P + P_f) (``smooth_positive``), as drive force
# / (m g): 5 % of the car's weight (~500 N on the LMP3, a quarter of its resistance at 50
# m/s). The error is at most half of it, and only where the engine just balances its friction.
# LMP3 at Estoril, 5 m, Willans engine, 90 % budget from the QSS lap: 1 %: 180 iterations,
# unconstrained lap 17.005 kWh; 5 %: 47 it, 17.034 kWh (+0.17 %); 20 %: 34 it, 17.460 kWh.
FIRING_FORCE = 0.05
# m/s: the window of the operating point's smoothing (``smoothed``). The engine speed in the
# gear with the most power is a sawtooth in v (on the LMP3 it climbs to 6800 rpm and drops by
# 15-25 % at each upshift, ~10 m/s apart); a spline through it makes the fuel per metre of a
# Willans engine rise and fall with speed and IPOPT wander: LMP3 at Estoril, 5 m, 90 %
# budget, overrun "idle": 101 iterations on the exact sawtooth (ramped at the shifts), 23 on
# a constant engine speed. Averaged over 6 m/s (twice) the teeth go and the trend stays.
SHIFT_SMOOTH = 6.0
SPEED_GRID = 601  # points of the splines over 0 ... 1.2 max_speed (0.15 m/s on the LMP3)


def mean_speed(v0, v1):
    """The segment's mean speed in time [m/s]: v is linear in t under constant acceleration."""
    return 0.5 * (v0 + v1)


def fuel_cut(engine) -> bool:
    """Whether ``engine`` is a Willans engine that cuts its fuel on overrun (``fuel_cut``'s
    form of the store power, module docstring)."""
    return getattr(engine, "model", None) == "willans" and engine.overrun == "cut"


def smooth_positive(x, eps):
    """0.5 (x + sqrt(x^2 + eps^2)): max(x, 0) within eps / 2, smooth and convex."""
    if is_symbolic(x):
        import casadi

        return 0.5 * (x + casadi.sqrt(x * x + eps * eps))
    return 0.5 * (x + np.sqrt(x * x + eps * eps))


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
    "eta": the driveline's efficiency in the engaged gear) of the ICE of ``shape`` (``ice_shape``),
    ramped at gear changes (``ramped``); held beyond max_speed. Cached per shape."""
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
    model = "table"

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
    needs_rpm = getattr(engine, "model", None) in ("willans", "table")
    shape = ice_shape(powertrain) if powertrain.kind == "ice" else None
    if getattr(engine, "model", None) == "table":
        chain = replace(chain, engine=SmoothMap(engine))
    rpm = (lambda v: spline_at(speed_spline(shape, "rpm"), v)) if needs_rpm else None
    per_gear = isinstance(chain.driveline.efficiency, tuple)
    return chain, rpm, (lambda v: spline_at(speed_spline(shape, "eta"), v)) if per_gear \
        else None


def segment_store_energy(powertrain, fd, fr, fb, v0, v1, dt, mg, cap_regen=True):
    """The store energy [J] of a segment (module docstring): drive force ``fd``, the braking
    force the chain may recover ``fr`` and the whole braking force ``fb`` [N] (a fuel-cut
    Willans engine's braking on overrun), speeds ``v0``, ``v1`` [m/s], time ``dt`` [s], weight
    ``mg`` [N] (the smoothing's scale); CasADi or numpy alike. ``cap_regen``: see
    ``ocp_chain``."""
    chain, rpm_of, eta_of = ocp_chain(powertrain, cap_regen)
    vm = mean_speed(v0, v1)
    if eta_of is not None:
        chain = replace(chain, driveline=Driveline(eta_of(vm)))
    rpm = None if rpm_of is None else rpm_of(vm)
    if not fuel_cut(chain.engine):
        firing = 1.0 if getattr(chain.engine, "model", None) == "willans" else None
        return chain.store_power(fd * vm, fr * vm, rpm, None, firing) * dt
    drive = chain.store_power(fd * vm, 0.0, rpm, None, 0.0)  # P_b / eta_i, no friction
    friction = chain.store_power(0.0 * fd, 0.0, rpm, None, 1.0)  # P_f / eta_i
    motored = fb * vm * chain.driveline.eta() / chain.engine.indicated_efficiency
    eps = chain.store_power(FIRING_FORCE * mg * vm, 0.0, rpm, None, 0.0)
    return (drive + smooth_positive(friction - motored, eps)) * dt


def lap_store_energy(lap, vehicle=None) -> float:
    """The store energy [J] of an OCP ``lap`` as its energy row counts it
    (``segment_store_energy`` on its force channels fd_N, fb_N and regen_N, over its segments' times), for ``vehicle`` (default: the lap's own)."""
    from ..vehicle import G

    vehicle = vehicle or lap.vehicle
    v, dt = np.asarray(lap.v, float), np.diff(lap.t)
    fd = np.asarray(lap.channels["fd_N"], float)[:-1]
    fb = np.asarray(lap.channels["fb_N"], float)[:-1]
    fr = np.asarray(lap.channels.get("regen_N", np.zeros(len(lap.v))), float)[:-1]
    return float(np.sum(segment_store_energy(vehicle.powertrain, fd, fr, fb, v[:-1], v[1:], dt,
                                             vehicle.mass * G, cap_regen=False)))


__all__ = ["FIRING_FORCE", "SHIFT_SMOOTH", "SmoothMap", "fuel_cut", "lap_store_energy", "mean_speed",
           "ocp_chain", "segment_store_energy", "speed_spline"]
