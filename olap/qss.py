"""Quasi-steady-state lap simulation: forward/reverse passes with the friction ellipse
(seed paper sections 2.2-2.3, eq. 7-13).

1. Apex speeds: the pure-lateral limit at every node, in closed form (``Vehicle.apex_speed``).
2. Forward pass (eq. 8, 13): over segment i the acceleration is constant and the tractive force
   is min(drive envelope, Fx_max sqrt(1 - (Fy/Fy_max)^2)), with the limits at the segment's mean
   speed (v^2 = mean of its nodes' v^2), the lateral force the mean of its nodes' m v^2 kappa,
   and the resistance kd v^2 + c at the mean v^2:
   M (v_i+1^2 - v_i^2) / (2 ds) = Fx - kd (v_i^2 + v_i+1^2)/2 - c,  M = m + m_f,
   solved for v_i+1 by a few fixed-point iterations, then capped by the apex speed.
3. Reverse pass (eq. 12, 13): the same from each segment's end node backwards, with the braking
   force of the ellipse, drag, rolling and grade all decelerating.
4. The profile is the node-wise minimum. A closed lap starts both passes at the slowest apex and
   repeats them until the speed at the start node is periodic.

Evaluating the limits at the segment's mean speed makes the scheme second-order accurate in ds
(on Spa: 0.10 % between ds = 5 m and 1 m, 0.02 % between 2 m and 1 m).
Constant acceleration per segment makes v^2 linear in s; the segment time is 2 ds/(v_i + v_i+1).
The same discretisation, with the same evaluation points, is the fixed-line OCP's (``olap.ocp``),
so a QSS lap is a feasible point of the OCP and its warm start.

The sequential passes run in a numba-compiled kernel (cached on disk); without numba (or with
``OLAP_NO_NUMBA=1``) the same Python function runs, with identical results.
"""
from __future__ import annotations

import math
import os
import time as _time
import types

import numpy as np

from .lap import Lap, make_lap, segment_grade

TABLE_DV = 0.05  # m/s, speed step of the tabulated vehicle limits used by the kernel
N_FIXED = 4  # fixed-point iterations of each implicit step (residual < 1e-9 relative)


def _long_force(w0, w1, k0, k1, m, dv, FX, FY, FD, drive):
    """Tyre force left on a segment by its lateral demand (eq. 13), with ``drive`` also capped by
    the powertrain (eq. 8e). Everything at the segment's mean speed, v^2 = (w0 + w1)/2, with the
    segment's lateral force m (w0 k0 + w1 k1)/2 (w = v^2 at its nodes, k = curvature)."""
    v = math.sqrt(0.5 * (w0 + w1))
    x = v / dv
    k = int(x)
    if k >= FX.shape[0] - 1:
        k = FX.shape[0] - 2
        f = 1.0
    else:
        f = x - k
    fxm = FX[k] * (1.0 - f) + FX[k + 1] * f
    fym = FY[k] * (1.0 - f) + FY[k + 1] * f
    r = abs(0.5 * m * (w0 * k0 + w1 * k1)) / fym
    avail = 0.0 if r >= 1.0 else fxm * math.sqrt(1.0 - r * r)
    if drive:
        fd = FD[k] * (1.0 - f) + FD[k + 1] * f
        if fd < avail:
            return fd
    return avail


def _passes(kappa, cseg, vapex, ds, kd, me, m, dv, FX, FY, FD, closed, v_start, n_fixed):
    """Forward and reverse passes; returns (v_forward, v_reverse) at the nodes.

    kappa, vapex: per node (M nodes; closed: M = N segments wrapping, open: M = N + 1);
    cseg: grade/rolling constant per segment. Each step solves the segment equation implicitly
    (the limits depend on the segment's mean speed) by ``n_fixed`` fixed-point iterations from
    the explicit estimate.
    """
    M = kappa.shape[0]
    nseg = M if closed else M - 1
    p = ds * kd / me
    fw = np.empty(M)
    rv = np.empty(M)
    start = 0
    if closed:
        for i in range(M):
            if vapex[i] < vapex[start]:
                start = i
    # forward
    v0 = vapex[start] if closed else v_start
    for _rep in range(5):
        fw[start] = v0
        w = v0 * v0
        for j in range(nseg):
            i = (start + j) % M
            nxt = (i + 1) % M
            wn = w
            for _it in range(n_fixed):
                fx = _long_force(w, wn, kappa[i], kappa[nxt], m, dv, FX, FY, FD, True)
                wn = (w * (1.0 - p) + 2.0 * ds * (fx - cseg[i]) / me) / (1.0 + p)
                if wn < 0.0:
                    wn = 0.0
            cap = vapex[nxt] * vapex[nxt]
            w = wn if wn < cap else cap
            if j < nseg - 1 or not closed:
                fw[nxt] = math.sqrt(w)
        v = math.sqrt(w)
        if not closed or v >= v0 - 1e-9:
            break
        v0 = v
    # reverse
    end = start if closed else M - 1
    v0 = vapex[end]
    for _rep in range(5):
        rv[end] = v0
        w = v0 * v0
        for j in range(nseg):
            nxt = (end - j) % M          # node we come from (the segment's end)
            i = (nxt - 1) % M            # the segment and its start node
            wp = w
            for _it in range(n_fixed):
                fb = _long_force(wp, w, kappa[i], kappa[nxt], m, dv, FX, FY, FD, False)
                wp = (w * (1.0 + p) + 2.0 * ds * (fb + cseg[i]) / me) / (1.0 - p)
                if wp < 0.0:
                    wp = 0.0
            cap = vapex[i] * vapex[i]
            w = wp if wp < cap else cap
            if j < nseg - 1 or not closed:
                rv[i] = math.sqrt(w)
        v = math.sqrt(w)
        if not closed or v >= v0 - 1e-9:
            break
        v0 = v
    return fw, rv


def _compile():
    """The kernel compiled by numba (cache=True: once per install), or None without numba."""
    if os.environ.get("OLAP_NO_NUMBA"):
        return None
    try:
        import numba
    except Exception:  # pragma: no cover - numba missing or broken: pure Python
        return None
    long_force = numba.njit(cache=True)(_long_force)
    scope = dict(_passes.__globals__, _long_force=long_force)
    passes = types.FunctionType(_passes.__code__, scope, "_passes")
    return numba.njit(cache=True)(passes)


_passes_jit = _compile()


def _kernel(use_numba: bool | None):
    if use_numba is False or _passes_jit is None:
        return _passes
    return _passes_jit


def vehicle_tables(vehicle, vmax: float, dv: float = TABLE_DV):
    """Vehicle limits tabulated on a uniform speed grid 0..vmax: (Fx_max, Fy_max, drive) [N]."""
    grid = np.arange(0.0, vmax + 2 * dv, dv)
    fx, fy = vehicle.tyre_limits(grid)
    return (np.ascontiguousarray(fx, dtype=float), np.ascontiguousarray(fy, dtype=float),
            np.ascontiguousarray(vehicle.drive_force(grid), dtype=float))


def solve_qss(track, vehicle, use_numba: bool | None = None) -> Lap:
    """Quasi-steady-state lap of ``vehicle`` on ``track`` (eq. 7-13); see the module docstring.

    A sprint whose start speed is above what the car can brake down to before the first
    corner comes back with ``success=False`` and status ``'infeasible'``.
    """
    t0 = _time.perf_counter()
    closed = track.closed
    M = track.n_segments if closed else track.n_segments + 1
    kappa = np.ascontiguousarray(track.kappa[:M], dtype=float)
    cap = vehicle.speed_cap
    vapex = np.ascontiguousarray(vehicle.apex_speed(kappa), dtype=float)
    kd, cseg = vehicle.resistance_coeffs(segment_grade(track))
    cseg = np.ascontiguousarray(cseg, dtype=float)
    FX, FY, FD = vehicle_tables(vehicle, cap)
    v_start = float(track.start_speed or 0.0) if not closed else 0.0
    fw, rv = _kernel(use_numba)(kappa, cseg, vapex, float(track.ds), float(kd),
                                float(vehicle.mass_long), float(vehicle.mass), TABLE_DV,
                                FX, FY, FD, closed, v_start, N_FIXED)
    v = np.minimum(fw, rv)
    if closed:
        v = np.concatenate([v, v[:1]])
    success, status, message = True, "ok", "QSS forward/reverse passes"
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
