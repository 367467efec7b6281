"""Quasi-steady-state lap simulation: forward/reverse passes with the friction ellipse
(seed paper sections 2.2-2.3, eq. 7-13).

1. Apex speeds: the pure-lateral limit at every node, in closed form (``Vehicle.apex_speed``).
2. Forward pass (eq. 8, 13): over segment i the acceleration is constant and the tractive force
   is min(drive envelope at the segment's mean speed (v^2 = mean of its nodes' v^2), the
   trapezoidal mean over its two nodes of the grip left by the lateral force,
   Fx_max sqrt(1 - (Fy/Fy_max)^2) at each node's own speed), and the resistance kd v^2 + c is
   taken at the mean v^2:
   M (v_i+1^2 - v_i^2) / (2 ds_i) = Fx - kd (v_i^2 + v_i+1^2)/2 - c,  M = m + m_f,
   solved for v_i+1 within [0, apex speed] (fixed-point iterations, else a bracketing root
   finder, Illinois), always on the side where the force available covers the force needed.
3. Reverse pass (eq. 12, 13): the same from each segment's end node backwards, with the braking
   force of the ellipse, drag, rolling and grade all decelerating.
4. The profile is the node-wise minimum. A closed lap starts both passes at the slowest apex and
   repeats them until the speed at the start node is periodic (the segment into it feasible to
   SEAM_FORCE).

Evaluating the limits at the segment's mean speed makes the scheme second-order accurate in ds
(on Spa: 0.10 % between ds = 5 m and 1 m, 0.02 % between 2 m and 1 m).
Constant acceleration per segment makes v^2 linear in s; the segment time is
2 ds_i / (v_i + v_i+1), ds_i = s_i+1 - s_i the segment's own length (segment tables have a
non-uniform mesh, ``olap.track``).
The same discretisation, with the same evaluation points, is the fixed-line OCP's (``olap.ocp``),
so a QSS lap is a feasible point of the OCP and its warm start: the force F the final profile
implies on every segment (``olap.lap.make_lap``'s), also where the two passes meet, is within
the trapezoidal grip of its nodes and the drive envelope at its mean v^2 to round-off, since
each step ends on its feasible side (``_step``, ``_passes``) and the point mass's tables lie
below the vehicle's limits (``vehicle_tables``). A two-track car meets its envelope tables the
same way (they are within ~1e-4 m g of its exact envelope).

The sequential passes run in a numba-compiled kernel (cached on disk); without numba (or with
``OLAP_NO_NUMBA=1``) the same Python function runs, with identical results.
"""
from __future__ import annotations

import math
import os
import time as _time
import types

import numpy as np

from ._num import table_from_below
from .lap import Lap, make_lap, segment_grade
from .two_track import table_grip

TABLE_DV = 0.05  # m/s, speed step of the tabulated vehicle limits used by the kernel
MAX_LAPS = 200  # passes of a closed lap that no corner limits, until its profile is periodic
SEAM_FORCE = 1e-9  # N/kg (1e-10 g): the force a closed lap's start node may be short of periodic


def _table(tab, v, dv):
    """Linear interpolation of a table on the uniform speed grid 0, dv, 2 dv, ..."""
    x = v / dv
    k = int(x)
    if k >= tab.shape[0] - 1:
        return tab[tab.shape[0] - 1]
    f = x - k
    return tab[k] * (1.0 - f) + tab[k + 1] * f


def _grip_ellipse(w, kappa, m, grip, forward):
    """Longitudinal tyre force left at a node by its lateral demand m v^2 kappa, at the node's
    own speed: the point-mass friction ellipse Fx_max sqrt(1 - (Fy/Fy_max)^2) (eq. 13), the same
    for driving and braking; grip = (dv, FX, FY), tables of Fx_max(v), Fy_max(v). 0 at or beyond
    the lateral limit."""
    v = math.sqrt(w)
    fxm = _table(grip[1], v, grip[0])
    fym = _table(grip[2], v, grip[0])
    fy = abs(m * w * kappa)
    if fym <= fy or fxm <= 0.0:
        return 0.0
    r = fy / fym
    return fxm * math.sqrt(1.0 - r * r)


def _grip_envelope(w, kappa, m, grip, forward):
    """The same from a two-track envelope, for driving (``forward``) or braking; grip =
    (dv, dt, AY, XD, XB) of ``olap.two_track.qss_tables``."""
    return table_grip(w, kappa, grip[0], grip[1], grip[2], grip[3] if forward else grip[4])


_node_grip = _grip_ellipse  # rebound per vehicle model in _kernels()


def _rhs(x, w, g_known, ka, kb, c, forward, p, ds, me, m, dv, grip, FD):
    """The segment equation solved for its unknown end x (speed^2): forward, the end speed^2
    reached from the start w; reverse, the start speed^2 from which the car brakes to the end w.
    The force is the trapezoidal mean of the grip its two nodes leave (eq. 13; g_known: the
    known node's), which integrates the force over the segment and stays accurate where the grip
    falls to zero at an apex; forward it is also capped by the powertrain at the segment's mean
    speed (eq. 8e)."""
    if forward:
        f = 0.5 * (g_known + _node_grip(x, kb, m, grip, True))
        fd = _table(FD, math.sqrt(0.5 * (w + x)), dv)
        if fd < f:
            f = fd
        return (w * (1.0 - p) + 2.0 * ds * (f - c) / me) / (1.0 + p)
    f = 0.5 * (_node_grip(x, ka, m, grip, False) + g_known)
    return (w * (1.0 + p) + 2.0 * ds * (f + c) / me) / (1.0 - p)


def _step(w, guess, cap, ka, kb, c, forward, p, ds, me, m, dv, grip, FD):
    """Root of h(x) = rhs(x) - x on [0, cap] (h decreases: more speed, less grip left), from
    its feasible side: h(x) >= 0 is exactly "the force the segment's equation needs between
    w and x is within the force its nodes and the powertrain give there" (``_rhs``: forward
    h = 2 ds (f - F) / (M (1 + p)), reverse h = 2 ds (f + F) / (M (1 - p)), F the force the
    two speeds imply), so every returned x but 0 (a stall) makes the segment feasible.
    Returns cap when the car reaches it; else fixed-point iterations from ``guess`` (the
    passes extrapolate the last step's d(v^2)/ds), which converge in 2-3 steps where rhs is
    flat and stop at an iterate that rhs maps above itself, and where they
    do not (near the lateral limit sqrt(1 - r^2) is steep and they can cycle) the Illinois
    variant of regula falsi, which keeps a bracket and returns its feasible side."""
    g_known = _node_grip(w, ka if forward else kb, m, grip, forward)
    x = guess if guess < cap else cap  # the first iterate: guess, within [0, cap]
    if x < 0.0:
        x = 0.0
    for _it in range(7):  # clamped to [0, cap]: at the cap it stops once rhs(cap) >= cap
        xn = _rhs(x, w, g_known, ka, kb, c, forward, p, ds, me, m, dv, grip, FD)
        if xn >= x and (x >= cap or xn - x <= 1e-10 * (1.0 + x)):
            return x  # h(x) = xn - x >= 0: feasible, and converged (or at the cap)
        if xn < 0.0:
            xn = 0.0
        elif xn > cap:
            xn = cap
        x = xn
    hb = _rhs(cap, w, g_known, ka, kb, c, forward, p, ds, me, m, dv, grip, FD) - cap
    if hb >= 0.0:
        return cap
    ha = _rhs(0.0, w, g_known, ka, kb, c, forward, p, ds, me, m, dv, grip, FD)
    if ha <= 0.0:
        return 0.0
    a, b = 0.0, cap
    side = 0
    for _it in range(100):
        x = b - hb * (b - a) / (hb - ha)
        hx = _rhs(x, w, g_known, ka, kb, c, forward, p, ds, me, m, dv, grip, FD) - x
        if hx > 0.0:
            a, ha = x, hx
            if side == 1:
                hb *= 0.5
            side = 1
        else:
            b, hb = x, hx
            if side == -1:
                ha *= 0.5
            side = -1
        if 0.0 <= hx <= 1e-12 * (1.0 + x):
            return x
        if b - a <= 1e-12 * (1.0 + b):
            break
    return a  # the bracket's feasible side: the force available there covers the need


def _passes(kappa, cseg, vapex, dseg, kd, me, m, dv, grip, FD, closed, v_start, max_laps):
    """Forward and reverse passes; returns (v_forward, v_reverse, laps) at the nodes.

    kappa, vapex: per node (M nodes; closed: M = N segments wrapping, open: M = N + 1);
    cseg: grade/rolling constant per segment; dseg: segment lengths [m] (segment i runs from
    node i to node i + 1; the mesh may be non-uniform). Each step solves the segment equation
    for its unknown end (``_step``), so every segment of a pass is feasible. A closed lap starts
    at the slowest apex; where the car arrives there slower than it left (no corner limits the
    lap), the pass is repeated from the arrival speed until the segment into the start node,
    which ends at the start speed, not the arrival, is feasible to SEAM_FORCE (``_seam_closed``;
    a relative 1e-9 between the two, the criterion before, was 4e-5 of the drive force on a
    3 cm segment). A repeated pass stops where it meets the previous one (a node's speed
    unchanged: the rest of the pass, and its arrival, are the same). ``laps`` is the number of
    passes (max_laps + 1: not periodic).

    Where the two passes meet, a segment's start comes from one and its end from the other;
    it is feasible too, since h decreases (``_step``): a braking point's segment (forward start
    v0 <= the reverse pass's, reverse end v1 < the forward pass's) needs less drive than the
    forward step from v0, whose h is >= 0 at its larger end, and less braking than the reverse
    step into v1, whose h is >= 0 at its larger start; and the other mix (reverse start, forward
    end) cannot occur: from a faster start the forward step, with a force >= 0 >= the reverse
    step's, ends faster.
    """
    M = kappa.shape[0]
    nseg = M if closed else M - 1
    fw = np.empty(M)
    rv = np.empty(M)
    start = 0
    if closed:
        for i in range(M):
            if vapex[i] < vapex[start]:
                start = i
    laps = 0
    # forward
    v0 = vapex[start] if closed else v_start
    arrival = v0
    for rep in range(max_laps + 1):
        laps = rep + 1
        fw[start] = v0
        w = v0 * v0
        slope = 0.0  # d(v^2)/ds of the last step: the next one's first guess
        merged = False
        for j in range(nseg):
            i = (start + j) % M
            nxt = (i + 1) % M
            h = dseg[i]
            wn = _step(w, w + slope * h, vapex[nxt] * vapex[nxt], kappa[i], kappa[nxt],
                       cseg[i], True, h * kd / me, h, me, m, dv, grip, FD)
            slope = (wn - w) / h
            w = wn
            if j < nseg - 1 or not closed:
                vn = math.sqrt(w)
                if rep > 0 and vn == fw[nxt]:
                    merged = True  # the previous pass from here on, and its arrival
                    break
                fw[nxt] = vn
        if not merged:
            arrival = math.sqrt(w)
        if not closed or arrival >= v0 or _seam_closed(v0, arrival, dseg[(start - 1) % M],
                                                        kd, me, m):
            break
        v0 = arrival
    # reverse
    end = start if closed else M - 1
    v0 = vapex[end]
    arrival = v0
    for rep in range(max_laps + 1):
        laps = max(laps, rep + 1)
        rv[end] = v0
        w = v0 * v0
        slope = 0.0  # d(v^2)/ds of the last step: the next one's first guess
        merged = False
        for j in range(nseg):
            nxt = (end - j) % M          # node we come from (the segment's end)
            i = (nxt - 1) % M            # the segment and its start node
            h = dseg[i]
            wn = _step(w, w + slope * h, vapex[i] * vapex[i], kappa[i], kappa[nxt], cseg[i],
                       False, h * kd / me, h, me, m, dv, grip, FD)
            slope = (wn - w) / h
            w = wn
            if j < nseg - 1 or not closed:
                vn = math.sqrt(w)
                if rep > 0 and vn == rv[i]:
                    merged = True
                    break
                rv[i] = vn
        if not merged:
            arrival = math.sqrt(w)
        if not closed or arrival >= v0 or _seam_closed(v0, arrival, dseg[start], kd, me, m):
            break
        v0 = arrival
    return fw, rv, laps


def _seam_closed(v0, arrival, L, kd, me, m):
    """Whether a closed lap's pass that left its start node at v0 and came back at arrival < v0
    is periodic enough: the segment of length L into the start node (reverse: out of it) then
    needs (M / (2 L) + kd / 2)(v0^2 - arrival^2) more force than the tyres and powertrain give,
    within SEAM_FORCE per kg of the car. (Repeating until arrival >= v0 exactly would take
    many more passes where no corner limits the lap: the arrival's last digits do not converge.)"""
    return (0.5 * me / L + 0.5 * kd) * (v0 * v0 - arrival * arrival) <= SEAM_FORCE * m


def _kernels():
    """The passes for each grip model ("ellipse", "envelope"), numba-compiled (cache=True: once
    per install) unless numba is missing or OLAP_NO_NUMBA is set, and in pure Python. Each model
    gets its own copy of the functions with ``_node_grip`` bound to its grip, so the compiled
    point-mass kernel carries no branch for the other model."""
    try:
        import numba

        jit = None if os.environ.get("OLAP_NO_NUMBA") else numba.njit(cache=True)
    except Exception:  # pragma: no cover - numba missing or broken: pure Python
        jit = None
    out = {}
    for model, grip_fn in (("ellipse", _grip_ellipse), ("envelope", _grip_envelope)):
        for compiled in ((False, True) if jit else (False,)):
            scope = dict(_passes.__globals__)
            wrap = jit if compiled else (lambda f: f)
            scope["table_grip"] = wrap(table_grip)
            scope["_table"] = wrap(types.FunctionType(_table.__code__, scope, "_table"))
            scope["_node_grip"] = wrap(types.FunctionType(grip_fn.__code__, scope,
                                                          grip_fn.__name__))
            for fn in (_rhs, _step, _seam_closed, _passes):
                scope[fn.__name__] = wrap(types.FunctionType(fn.__code__, scope, fn.__name__))
            out[(model, compiled)] = scope["_passes"]
    return out


_KERNELS = _kernels()
_passes_jit = _KERNELS.get(("ellipse", True))


def _kernel(use_numba: bool | None, model: str = "ellipse"):
    compiled = use_numba is not False and (model, True) in _KERNELS
    return _KERNELS[(model, compiled)]


def vehicle_tables(vehicle, vmax: float, dv: float = TABLE_DV):
    """The vehicle's limits for the kernel, on a uniform speed grid 0..vmax: (model, grip, FD),
    grip as ``_grip_ellipse`` / ``_grip_envelope`` read it and FD the powertrain envelope [N],
    held beyond vmax (no speed exceeds it). The point mass's Fx_max, Fy_max and the envelope
    FD are tabulated from below (``olap._num.table_from_below``), so the kernel's grip and drive force never
    exceed the vehicle's own and a QSS lap meets them (the OCP's rows) to round-off: a chord of
    Fy_max above it by ~1e-7 would leave ~sqrt(2e-7) Fx_max of grip at the pure lateral limit."""
    grid = np.arange(0.0, vmax + 2 * dv, dv)
    fd = table_from_below(vehicle.drive_force(np.minimum(grid, vmax)), skip_first=True)
    kernel, grip = vehicle.qss_grip(float(vmax), float(dv))  # the car's own grip tables
    return kernel, grip, fd


def solve_qss(track, vehicle, *, use_numba: bool | None = None) -> Lap:
    """Quasi-steady-state lap of ``vehicle`` on ``track`` (eq. 7-13); see the module docstring.

    A sprint whose start speed is above what the car can brake down to before the first
    corner comes back with ``success=False`` and status ``'infeasible'``.
    """
    t0 = _time.perf_counter()
    closed = track.closed
    M = track.n_segments if closed else track.n_segments + 1
    kappa = np.ascontiguousarray(track.kappa[:M], dtype=float)
    cap = vehicle.speed_cap
    model, grip, FD = vehicle_tables(vehicle, cap)
    vapex = np.ascontiguousarray(vehicle.qss_apex_speed(kappa, grip, cap), dtype=float)
    kd, cseg = vehicle.resistance_coeffs(segment_grade(track))
    cseg = np.ascontiguousarray(cseg, dtype=float)
    v_start = float(track.start_speed or 0.0) if not closed else 0.0
    dseg = np.ascontiguousarray(np.diff(track.s), dtype=float)  # segment lengths [m]
    fw, rv, laps = _kernel(use_numba, model)(kappa, cseg, vapex, dseg, float(kd),
                                      float(vehicle.mass_long), float(vehicle.mass), TABLE_DV,
                                      grip, FD, closed, v_start, MAX_LAPS)
    v = np.minimum(fw, rv)
    if closed:
        v = np.concatenate([v, v[:1]])
    success, status, message = True, "ok", "QSS forward/reverse passes"
    if laps > MAX_LAPS:
        success, status = False, "not_periodic"
        message = (f"the closed-lap speed profile did not become periodic in {MAX_LAPS} passes "
                   f"(no corner limits the car)")
    if not closed and v_start > rv[0] + 1e-6:
        success, status = False, "infeasible"
        where = _first_limit(track, vehicle, vapex)
        message = (f"start speed {v_start:.2f} m/s ({v_start * 3.6:.1f} km/h) is above the "
                   f"{rv[0]:.2f} m/s ({rv[0] * 3.6:.1f} km/h) from which the car can still "
                   f"brake for {where}")
    lap = make_lap(track, vehicle, v, method="qss", success=success, status=status,
                   message=message, solve_time=_time.perf_counter() - t0,
                   channels={"v_apex_mps": np.concatenate([vapex, vapex[:1]]) if closed
                             else vapex})
    return lap


def _first_limit(track, vehicle, vapex):
    i = int(np.argmin(vapex[: max(2, len(vapex) // 2)]))
    return f"the corner at s = {track.s[i]:.0f} m (apex speed {vapex[i]:.1f} m/s)"
