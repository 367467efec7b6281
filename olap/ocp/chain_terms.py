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
from ..vehicle.operating_point import has_friction, is_table, smooth_chain
from ..vehicle.tyre_losses import hub_tyre_terms, slip_power

def mean_speed(v0, v1):
    """The segment's mean speed in time [m/s]: v is linear in t under constant acceleration."""
    return 0.5 * (v0 + v1)


def fuel_cut(engine) -> bool:
    """Whether ``engine`` is a Willans engine that cuts its fuel on overrun (and is motored
    then: module docstring)."""
    return has_friction(engine) and engine.overrun == "cut"


def takes_braking(powertrain) -> bool:
    """Whether the powertrain takes a share of the braking force (the NLP's BRAKE_SHARES): an
    electric car's regeneration, a fuel-cut Willans engine's motoring (module docstring)."""
    return powertrain.kind in ("electric", "hybrid") or fuel_cut(powertrain.chain.engine)


def braking_power_cap(powertrain, vm):
    """The braking power [W] at the wheels the powertrain takes at mean speed ``vm`` [m/s]:
    an electric car's ``regen_power``; a fuel-cut Willans engine's friction through the
    driveline, P_f(rpm(vm)) / eta_d (CasADi or numpy)."""
    if powertrain.kind in ("electric", "hybrid"):  # a hybrid's machine harvests
        return powertrain.regen_power
    chain, rpm_of, eta_of = ocp_chain(powertrain)
    eta = chain.driveline.eta() if eta_of is None else eta_of(vm)
    return chain.engine.friction_power(rpm_of(vm)) / eta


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
    """(chain, rpm of v or None, driveline efficiency of v or None): the powertrain's chain
    at its smooth operating point (``olap.vehicle.operating_point.smooth_chain``, the energy
    functional's too), an engine map table as its ``SmoothMap``. ``cap_regen=False``: no cap
    on the recovered power (the NLP's own row bounds it, fr vm <= regen_power; a second cap
    would be a kink where that row is active)."""
    chain, rpm, eta = smooth_chain(powertrain)
    if not cap_regen:
        chain = replace(chain, regen_power=math.inf)
    if is_table(chain.engine):
        chain = replace(chain, engine=SmoothMap(chain.engine))
    return chain, rpm, eta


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


def hub_drive(vehicle, fd, fb, vm, ay, fh=None):
    """(drive [N], cornering drag [N] or None) of a segment for its energy: the force whose
    work at mean speed ``vm`` [m/s] the hubs deliver, the hub force h plus its tyres' slip
    h kappa(h / driven grip) (slip power / vm), and the cornering drag D the car's dynamics
    leave to the energy (``olap.vehicle.tyre_losses.hub_tyre_terms`` at ``vm``, the segment's
    mean lateral acceleration ``ay`` [m/s^2] and its net force fd - fb). h: ``fh`` (the NLP's
    epigraph variable, ``layout.HUB``) if given; else max(fd - fb + D, 0) (olap.lap.energy's
    hub force), or a dynamic car's own ``fd`` (its dynamics carry D). numpy or CasADi."""
    drag, grip_x = hub_tyre_terms(vehicle, vm, ay, fd - fb)
    if fh is None:
        fh = fd if drag is None else (
            _fmax0(fd - fb + drag))
    if grip_x is None:  # the car's dynamics carry its tyres' slip
        return fh, drag
    return fh + slip_power(fh, 1.0, grip_x), drag


def _fmax0(x):
    if is_symbolic(x):
        import casadi

        return casadi.fmax(x, 0.0)
    return np.maximum(x, 0.0)


def lap_store_energy(lap, vehicle=None) -> float:
    """The store energy [J] of an OCP ``lap`` as its energy row counts it, for ``vehicle``
    (default: the lap's own): ``segment_store_energy`` of its hub force with the tyres' slip
    (``hub_drive``) over its segments' times. A lap with the NLP's braking share (regen_N):
    its force channels fd_N, fb_N, regen_N, the hub force as the row's epigraph has it,
    max(fd - fbm + D, 0) (``layout.HUB``); a minimum-time lap: its net force as
    ``net_wheel_forces`` and olap.lap.energy take it (``net_hub_forces``)."""
    vehicle = vehicle or lap.vehicle
    v, dt = np.asarray(lap.v, float), np.diff(lap.t)
    fd = np.asarray(lap.channels["fd_N"], float)[:-1]
    vm = np.maximum(mean_speed(v[:-1], v[1:]), 1e-3)
    fb = np.asarray(lap.channels.get("fb_N", 0.0 * lap.v), float)[:-1]
    ay = np.asarray(lap.ay, float)
    am = 0.5 * (ay[:-1] + ay[1:])
    if "regen_N" in lap.channels:
        fr = np.asarray(lap.channels["regen_N"], float)[:-1]
        drag, _ = hub_tyre_terms(vehicle, vm, am, fd - fb)
        fh = None if drag is None else np.maximum(fd - fb + fr + drag, 0.0)
        drive, _ = hub_drive(vehicle, fd, fb, vm, am, fh)
    else:  # a minimum-time lap: its net force (drive and brake together are degenerate there)
        drive, fr = net_hub_forces(vehicle, fd - fb, vm, am)
    return float(np.sum(segment_store_energy(vehicle.powertrain, drive, fr, v[:-1], v[1:], dt,
                                             cap_regen=False)))


def net_hub_forces(vehicle, force, vm, ay):
    """(drive [N], taken braking [N]) of a segment of net wheel force ``force`` = fd - fb [N]
    as olap.lap.energy counts it: with the cornering drag D a quasi-static car's dynamics leave
    to the energy, the wheels deliver max(F + D, 0) (plus the tyres' slip, ``hub_drive``) and
    brake max(-(F + D), 0), of which the powertrain takes what ``braking_power_cap`` allows
    (``takes_braking``), else 0. numpy or CasADi (non-smooth at F + D = 0: for a lap's energy
    and its sensitivities, never a row)."""
    drag, _ = hub_tyre_terms(vehicle, vm, ay, force)
    net = force if drag is None else force + drag
    drive, _ = hub_drive(vehicle, _fmax0(net), _fmax0(-net), vm, ay, _fmax0(net))
    taken = 0.0 * net
    if takes_braking(vehicle.powertrain):
        cap = braking_power_cap(vehicle.powertrain, vm) / vm
        taken = _fmin(_fmax0(-net), cap)
    return drive, taken


def _fmin(a, b):
    if is_symbolic(a) or is_symbolic(b):
        import casadi

        return casadi.fmin(a, b)
    return np.minimum(a, b)


__all__ = ["SmoothMap", "braking_power_cap", "fuel_cut", "hub_drive", "lap_store_energy", "net_hub_forces",
           "mean_speed", "ocp_chain", "segment_store_energy", "takes_braking"]
