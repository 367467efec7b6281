"""The tyres' losses between the hubs and the road, numpy or CasADi alike: the one definition
the energy functional (``olap.lap.energy``) and the OCP's energy row (``olap.ocp``) share, so
that an energy budget bounds in the NLP what the lap's balance counts after it.

* *Cornering drag*: a lateral force F_y shared by the tyres in proportion to their lateral grip
  (every tyre at the same usage u = F_y / sum mu_y F_z) runs each at the slip angle alpha of
  its lateral Magic Formula at u (``slip_from_force``: the inverse of Pacejka's
  F = D sin(C atan(B alpha)), Tyre and Vehicle Dynamics, 2012, eq. 4.49) and drags the car by
  sum_i F_y,i alpha_i [N] (small angles: the lateral force's component against the path). An
  even, smooth function of F_y (alpha is odd in u): ~F_y^2 / C_alpha for a small force.
* *Tyre slip*: the hub force F_x of the driven tyres (in proportion to their longitudinal
  grip) runs them at the longitudinal slip kappa of ``LONGITUDINAL_SHAPE`` at
  F_x / sum mu_x F_z, and the contact patches slide: F_x v kappa [W].

Grips per tyre: the point mass's one tyre carries the whole car (eq. 3-4); a two-track car's
four wheels (fr, fl, rr, rl) each mu(4 F_z,i) F_z,i (``Tyre.mu_*`` take the load of a car of
four equal tyres), from its quasi-static wheel loads (``tyre_loss_loads``).
"""
from __future__ import annotations

import numpy as np

from ..util.numeric import is_symbolic
from .chain import slip_from_force
from .tyre import LATERAL_SHAPE, LONGITUDINAL_SHAPE

EDGE = 1.0 - 1e-9  # |usage| below 1: the Magic Formula's inverse is finite up to its peak


def _clip(x, lo, hi):
    if is_symbolic(x):
        import casadi

        return casadi.fmin(casadi.fmax(x, lo), hi)
    return np.clip(x, lo, hi)


def _positive(x):
    if is_symbolic(x):
        import casadi

        return casadi.fmax(x, 0.0)
    return np.maximum(x, 0.0)


def _ratio(num, den):
    """num / den, 0 where den <= 0 (numpy); CasADi: the plain ratio (grips are > 0 there)."""
    if is_symbolic(num) or is_symbolic(den):
        return num / den
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def slip_angle(usage, shape):
    """The slip angle [rad] of a tyre at lateral ``usage`` u = F_y / (mu_y F_z) (any sign,
    clipped to |u| < 1) of the lateral Magic Formula ``shape`` (B, C, E): odd in u."""
    return slip_from_force(_clip(usage, -EDGE, EDGE), shape)


def lateral_shapes(vehicle) -> tuple:
    """(front, rear) lateral Magic Formula shapes (B, C, E): a dynamic car's own
    (``mf_front``, ``mf_rear``), else ``LATERAL_SHAPE``."""
    out = []
    for axle in ("mf_front", "mf_rear"):
        mf = getattr(vehicle, axle, None)
        out.append(LATERAL_SHAPE if mf is None else (mf.b, mf.c, mf.e))
    return tuple(out)


def grip_rows(vehicle, loads) -> tuple:
    """(mu_x F_z rows, mu_y F_z rows) [N] of the tyres at normal ``loads`` (one row: the whole
    car's one tyre; four: fr, fl, rr, rl, each mu(4 F_z) F_z of its axle's tyre, a lifted
    wheel's load taken as 0)."""
    if len(loads) == 1:
        fz = loads[0]
        return [vehicle.tyre.mu_x(fz) * fz], [vehicle.tyre.mu_y(fz) * fz]
    front = getattr(vehicle, "tyre_front", None) or vehicle.tyre
    rear = getattr(vehicle, "tyre_rear", None) or vehicle.tyre
    gx, gy = [], []
    for k, f in enumerate(loads):
        tyre = front if k < 2 else rear
        f = _positive(f)
        gx.append(tyre.mu_x(4.0 * f) * f)
        gy.append(tyre.mu_y(4.0 * f) * f)
    return gx, gy


def driven_rows(vehicle, rows: int) -> tuple:
    """Which rows of ``grip_rows`` drive: a two-track car's ``driven`` axle (fr, fl, rr, rl);
    the point mass's one row."""
    if rows == 1:
        return (True,)
    driven = getattr(vehicle, "driven", "all")
    return tuple(bool(k) for k in
                 {"rear": (0, 0, 1, 1), "front": (1, 1, 0, 0)}.get(driven, (1, 1, 1, 1)))


def cornering_drag(fy, grip_y, shapes):
    """Cornering drag [N] (>= 0) of a lateral force ``fy`` [N] (any sign) shared by the tyres
    of lateral grips ``grip_y`` (rows, ``grip_rows``) [N] at one usage (module docstring);
    the front rows (the first two of four) at ``shapes[0]``, the rear at ``shapes[1]``; one
    row at the front's."""
    total = sum(grip_y)
    usage = _ratio(fy, total)
    if len(grip_y) == 1 or shapes[0] == shapes[1]:
        return fy * slip_angle(usage, shapes[0])
    front = grip_y[0] + grip_y[1]
    return usage * (front * slip_angle(usage, shapes[0])
                    + (total - front) * slip_angle(usage, shapes[1]))


def slip_power(force, speed, grip_x):
    """Slip power [W] of the driven tyres of longitudinal grip ``grip_x`` [N] (their sum)
    delivering ``force`` [N] (>= 0) at ``speed`` [m/s]: F_x v kappa (module docstring)."""
    kappa = slip_from_force(_clip(_ratio(force, grip_x), 0.0, EDGE), LONGITUDINAL_SHAPE)
    return force * speed * kappa


def hub_tyre_terms(vehicle, v, ay, fx) -> tuple:
    """(cornering drag [N], driven longitudinal grip [N]) of ``vehicle`` at speed ``v``
    [m/s], lateral acceleration ``ay`` [m/s^2] and net longitudinal tyre force ``fx`` [N]
    (its load transfer), its tyres at the loads ``vehicle.tyre_loss_loads``; numpy or CasADi.
    A car whose dynamics carry the cornering drag (``cornering_drag_in_dynamics``) has none
    here (None), one whose dynamics carry its tyres' slip (``tyre_slip_in_dynamics``) no grip
    (None: no slip to add)."""
    gx, gy = grip_rows(vehicle, vehicle.tyre_loss_loads(v, ay, fx))
    driven = [g for g, d in zip(gx, driven_rows(vehicle, len(gx))) if d]
    drag = None if vehicle.cornering_drag_in_dynamics else \
        cornering_drag(vehicle.mass * ay, gy, lateral_shapes(vehicle))
    return drag, None if vehicle.tyre_slip_in_dynamics else sum(driven)


__all__ = ["EDGE", "cornering_drag", "driven_rows", "grip_rows", "hub_tyre_terms",
           "lateral_shapes", "slip_angle", "slip_power"]
