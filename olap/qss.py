"""Quasi-steady-state lap simulation: forward/reverse passes with the friction ellipse
(seed paper sections 2.2-2.3, eq. 7-13).

1. Apex speeds: the pure-lateral limit at every node, in closed form (``Vehicle.apex_speed``).
2. Forward pass (eq. 8, 13): over segment i the acceleration is constant and the tractive force
   is min(drive envelope at the segment's mean speed (v^2 = mean of its nodes' v^2), the
   trapezoidal mean over its two nodes of the grip left by the lateral force,
   Fx_max sqrt(1 - (Fy/Fy_max)^2) at each node's own speed), and the resistance kd v^2 + c is
   taken at the mean v^2:
   M (v_i+1^2 - v_i^2) / (2 ds_i) = Fx - kd (v_i^2 + v_i+1^2)/2 - c,  M = m + m_f,
   solved for v_i+1 within [0, apex speed] (Newton steps, else a bracketing root finder,
   Illinois), always on the side where the force available covers the force needed.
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

Each segment's equation is solved by Newton steps on its exact derivative (the grip tables
are linear in v per cell), from the last step's d(v^2)/ds: 1.9 evaluations a step on Spa
against 4.1 of the former fixed-point iterations, to 1e-13 of the root instead of 1e-10. The
step hands its end node's grip to the next step, and the first forward and reverse passes run
interleaved (``_passes``).

The sequential passes run in a numba-compiled kernel (cached on disk); without numba (or with
``OLAP_NO_NUMBA=1``) the same Python functions run, with identical results to ~1e-12. Loading
the compiled kernel costs a process ~0.6 s, so a process's first laps run in Python until
they have cost about as much (``PYTHON_BUDGET``; ``solve_qss(use_numba=...)`` decides).
"""
from __future__ import annotations

import math
import os
import time as _time
import types
from functools import lru_cache

import numpy as np

from .util.numeric import table_from_below
from .lap import Lap, make_lap, segment_grade
from .vehicle.two_track.tables import table_grip_d

TABLE_DV = 0.05  # m/s, speed step of the tabulated vehicle limits used by the kernel
MAX_LAPS = 200  # passes of a closed lap that no corner limits, until its profile is periodic
SEAM_FORCE = 1e-9  # N/kg (1e-10 g): the force a closed lap's start node may be short of periodic
STEP_TOL = 1e-13  # a step's end x (speed^2) is accepted at 0 <= h(x) <= STEP_TOL (1 + x)
NEWTON_TARGET = 0.25 * STEP_TOL  # the Newton steps aim at h = this x (1 + x), inside the band
NEWTON_STEPS = 8  # Newton steps of a segment solve before the bracketing fallback


def _table(tab, v, dv):
    """Linear interpolation of a table on the uniform speed grid 0, dv, 2 dv, ...; returns
    (value, slope d value / d v), the slope 0 beyond the table's end."""
    x = v / dv
    k = int(x)
    if k >= tab.shape[0] - 1:
        return tab[tab.shape[0] - 1], 0.0
    f = x - k
    return tab[k] * (1.0 - f) + tab[k + 1] * f, (tab[k + 1] - tab[k]) / dv


def _grip_ellipse(w, kappa, m, grip, forward):
    """Longitudinal tyre force left at a node by its lateral demand m v^2 kappa, at the node's
    own speed: the point-mass friction ellipse Fx_max sqrt(1 - (Fy/Fy_max)^2) (eq. 13), the same
    for driving and braking; grip = (dv, FX, FY), tables of Fx_max(v), Fy_max(v). Returns
    (force [N], d force / d w [N s^2/m^2]), w = v^2; (0, 0) at or beyond the lateral limit."""
    v = math.sqrt(w)
    fxm, sx = _table(grip[1], v, grip[0])
    fym, sy = _table(grip[2], v, grip[0])
    mk = abs(m * kappa)
    fy = mk * w
    if fym <= fy or fxm <= 0.0:
        return 0.0, 0.0
    r = fy / fym
    q = math.sqrt(1.0 - r * r)
    if v <= 0.0:
        return fxm * q, 0.0
    dvdw = 0.5 / v
    drdw = (mk - r * sy * dvdw) / fym
    return fxm * q, sx * dvdw * q - fxm * r * drdw / q


def _grip_envelope(w, kappa, m, grip, forward):
    """The same from a two-track envelope, for driving (``forward``) or braking; grip =
    (dv, dt, AY, XD, XB) of ``olap.vehicle.two_track.qss_tables``."""
    return table_grip_d(w, kappa, grip[0], grip[1], grip[2], grip[3] if forward else grip[4])


_node_grip = _grip_ellipse  # rebound per vehicle model in _kernels()


def _rhs(x, w, g_known, kn, c, forward, p, ds, me, m, dv, grip, FD):
    """The segment equation solved for its unknown end x (speed^2): forward, the end speed^2
    reached from the start w; reverse, the start speed^2 from which the car brakes to the end w.
    The force is the trapezoidal mean of the grip its two nodes leave (eq. 13; g_known: the
    known node's, kn: the unknown node's curvature), which integrates the force over the segment
    and stays accurate where the grip falls to zero at an apex; forward it is also capped by the
    powertrain at the segment's mean speed (eq. 8e). Returns (rhs(x), d rhs / d x, the unknown
    node's grip at x)."""
    g, dg = _node_grip(x, kn, m, grip, forward)
    if forward:
        f = 0.5 * (g_known + g)
        df = 0.5 * dg
        u = math.sqrt(0.5 * (w + x))
        fd, sfd = _table(FD, u, dv)
        if fd < f:
            f = fd
            df = 0.25 * sfd / u if u > 0.0 else 0.0
        return (w * (1.0 - p) + 2.0 * ds * (f - c) / me) / (1.0 + p), \
            2.0 * ds * df / (me * (1.0 + p)), g
    f = 0.5 * (g + g_known)
    return (w * (1.0 + p) + 2.0 * ds * (f + c) / me) / (1.0 - p), \
        ds * dg / (me * (1.0 - p)), g


def _step(w, g_known, guess, cap, kn, c, forward, p, ds, me, m, dv, grip, FD):
    """Root of h(x) = rhs(x) - x on [0, cap] (h decreases: more speed, less grip left), from
    its feasible side: h(x) >= 0 is exactly "the force the segment's equation needs between
    w and x is within the force its nodes and the powertrain give there" (``_rhs``: forward
    h = 2 ds (f - F) / (M (1 + p)), reverse h = 2 ds (f + F) / (M (1 - p)), F the force the
    two speeds imply), so every returned x but 0 (a stall) makes the segment feasible.
    Returns (x, the unknown node's grip at x: the next step's g_known).

    Returns cap when the car reaches it; else Newton steps on h from ``guess`` (the passes
    extrapolate the last step's d(v^2)/ds), each aiming at h = NEWTON_TARGET (1 + x), inside
    the accepted band 0 <= h <= STEP_TOL (1 + x): h is concave (the grip's sqrt(1 - r^2), the
    powertrain's P / v), so a Newton step from below lands above the root and the next comes
    back into the band; two evaluations where the guess is good, three usually. Where they do
    not converge (near the lateral limit the slope of sqrt(1 - r^2) is unbounded), the Illinois
    variant of regula falsi on [0, cap], which keeps a bracket and returns its feasible side.
    One loop with one evaluation of rhs (phase 0: Newton, 1: at the cap, 2: at 0, 3: Illinois),
    so that the compiled kernel inlines it once."""
    x = guess if guess < cap else cap  # the first iterate: guess, within [0, cap]
    if x < 0.0:
        x = 0.0
    phase = 0
    a = ha = ga = b = hb = 0.0
    side = 0
    for it in range(NEWTON_STEPS + 102):
        r, d, g = _rhs(x, w, g_known, kn, c, forward, p, ds, me, m, dv, grip, FD)
        h = r - x
        if phase == 0:  # Newton
            if h >= 0.0 and (x >= cap or h <= STEP_TOL * (1.0 + x)):
                return x, g  # feasible, and converged (or at the cap)
            if d < 1.0:
                xn = x + (h - NEWTON_TARGET * (1.0 + x)) / (1.0 - d)
            else:  # h not decreasing here (never for a car's grip and powertrain): fixed point
                xn = r
            if xn < 0.0:
                xn = 0.0
            elif xn > cap:
                xn = cap
            if xn != x and it < NEWTON_STEPS - 1:
                x = xn
                continue
            phase = 1
            x = cap
            continue
        if phase == 1:  # at the cap
            if h >= 0.0:
                return cap, g
            b, hb = cap, h
            phase = 2
            x = 0.0
            continue
        if phase == 2:  # at 0
            if h <= 0.0:
                return 0.0, g
            a, ha, ga = 0.0, h, g
            phase = 3
        else:  # Illinois
            if h > 0.0:
                a, ha, ga = x, h, g
                if side == 1:
                    hb *= 0.5
                side = 1
            else:
                b, hb = x, h
                if side == -1:
                    ha *= 0.5
                side = -1
            if 0.0 <= h <= STEP_TOL * (1.0 + x):
                return x, g
            if b - a <= STEP_TOL * (1.0 + b):
                break
        x = b - hb * (b - a) / (hb - ha)
    return a, ga  # the bracket's feasible side: the force available there covers the need


def _pass(out, forward, first, v0, rep, kappa, cseg, vapex, dseg, kd, me, m, dv, grip, FD,
          closed):
    """One forward (or reverse) pass from node ``first`` at speed v0 into ``out``; returns the
    speed it arrives with back at ``first`` (a closed lap; a sprint: at its last node) and
    whether it met the previous pass (``rep`` > 0: a node's speed unchanged, so the rest of the
    pass and its arrival are the previous pass's)."""
    M = kappa.shape[0]
    nseg = M if closed else M - 1
    out[first] = v0
    w = v0 * v0
    g = _node_grip(w, kappa[first], m, grip, forward)[0]
    slope = 0.0  # d(v^2)/ds of the last step: the next one's first guess
    node = first
    for j in range(nseg):
        if forward:
            i = node  # the segment, from its start node (known) to nxt
            nxt = node + 1 if node + 1 < M else 0
        else:
            nxt = node - 1 if node > 0 else M - 1  # the segment's start node (unknown)
            i = nxt
        h = dseg[i]
        wn, g = _step(w, g, w + slope * h, vapex[nxt] * vapex[nxt], kappa[nxt], cseg[i],
                      forward, h * kd / me, h, me, m, dv, grip, FD)
        slope = (wn - w) / h
        w = wn
        node = nxt
        if j < nseg - 1 or not closed:
            vn = math.sqrt(w)
            if rep > 0 and vn == out[nxt]:
                return vn, True  # the previous pass from here on, and its arrival
            out[nxt] = vn
    return math.sqrt(w), False


def _passes(kappa, cseg, vapex, dseg, kd, me, m, dv, grip, FD, closed, v_start, max_laps):
    """Forward and reverse passes; returns (v_forward, v_reverse, laps) at the nodes.

    kappa, vapex: per node (M nodes; closed: M = N segments wrapping, open: M = N + 1);
    cseg: grade/rolling constant per segment; dseg: segment lengths [m] (segment i runs from
    node i to node i + 1; the mesh may be non-uniform). Each step solves the segment equation
    for its unknown end (``_step``), so every segment of a pass is feasible; the first forward
    and reverse passes run in one loop, a step of each in turn (two independent chains of
    dependent floating-point work, which the processor overlaps). A closed lap starts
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
    start = np.argmin(vapex) if closed else M - M  # the slowest apex (int64 either way)
    end = start if closed else M - 1
    # the first passes, interleaved
    vf0 = vapex[start] if closed else v_start
    vr0 = vapex[end]
    fw[start] = vf0
    rv[end] = vr0
    wf, wr = vf0 * vf0, vr0 * vr0
    gf = _node_grip(wf, kappa[start], m, grip, True)[0]
    gr = _node_grip(wr, kappa[end], m, grip, False)[0]
    sf = sr = 0.0  # d(v^2)/ds of the last step: the next one's first guess
    nf, nr = start, end
    for j in range(nseg):
        last = j == nseg - 1 and closed  # the step into the start node: its arrival
        nxt = nf + 1 if nf + 1 < M else 0
        h = dseg[nf]
        wn, gf = _step(wf, gf, wf + sf * h, vapex[nxt] * vapex[nxt], kappa[nxt], cseg[nf],
                       True, h * kd / me, h, me, m, dv, grip, FD)
        sf = (wn - wf) / h
        wf = wn
        nf = nxt
        if not last:
            fw[nxt] = math.sqrt(wf)
        i = nr - 1 if nr > 0 else M - 1  # the reverse step's segment and its start node
        h = dseg[i]
        wn, gr = _step(wr, gr, wr + sr * h, vapex[i] * vapex[i], kappa[i], cseg[i],
                       False, h * kd / me, h, me, m, dv, grip, FD)
        sr = (wn - wr) / h
        wr = wn
        nr = i
        if not last:
            rv[i] = math.sqrt(wr)
    laps = 1
    if closed:  # repeat a pass until the lap is periodic (``forward`` literal in each call)
        laps = max(_repeat(fw, True, start, vf0, math.sqrt(wf), dseg[(start - 1) % M], kappa,
                           cseg, vapex, dseg, kd, me, m, dv, grip, FD, max_laps),
                   _repeat(rv, False, start, vr0, math.sqrt(wr), dseg[start], kappa, cseg,
                           vapex, dseg, kd, me, m, dv, grip, FD, max_laps))
    return fw, rv, laps


def _repeat(out, forward, start, v0, arrival, seam, kappa, cseg, vapex, dseg, kd, me, m, dv,
            grip, FD, max_laps):
    """A closed lap's pass repeated from its arrival speed until it is periodic (``_passes``);
    returns the number of passes (max_laps + 1: not periodic). ``seam``: the length of the
    segment into the start node (reverse: out of it)."""
    rep = 0
    done = arrival >= v0 or _seam_closed(v0, arrival, seam, kd, me, m)
    while not done and rep < max_laps:
        rep += 1
        v0 = arrival
        vn, merged = _pass(out, forward, start, v0, rep, kappa, cseg, vapex, dseg, kd, me, m,
                           dv, grip, FD, True)
        if not merged:
            arrival = vn
        done = arrival >= v0 or _seam_closed(v0, arrival, seam, kd, me, m)
    return rep + 1 if done and rep < max_laps else max_laps + 1


def _seam_closed(v0, arrival, L, kd, me, m):
    """Whether a closed lap's pass that left its start node at v0 and came back at arrival < v0
    is periodic enough: the segment of length L into the start node (reverse: out of it) then
    needs (M / (2 L) + kd / 2)(v0^2 - arrival^2) more force than the tyres and powertrain give,
    within SEAM_FORCE per kg of the car. (Repeating until arrival >= v0 exactly would take
    many more passes where no corner limits the lap: the arrival's last digits do not converge.)"""
    return (0.5 * me / L + 0.5 * kd) * (v0 * v0 - arrival * arrival) <= SEAM_FORCE * m


@lru_cache(maxsize=None)
def numba_available() -> bool:
    """Whether the compiled kernel can be had: numba installed and OLAP_NO_NUMBA unset (checked
    without importing numba)."""
    import importlib.util

    return not os.environ.get("OLAP_NO_NUMBA") and importlib.util.find_spec("numba") is not None


@lru_cache(maxsize=None)
def _kernels(compiled: bool) -> dict:
    """The passes for each grip model ("ellipse", "envelope"), numba-compiled (cache=True: once
    per install; numba is imported here, on first use) or in pure Python. Each model gets its
    own copy of the functions with ``_node_grip`` bound to its grip, so the compiled point-mass
    kernel carries no branch for the other model. The segment equation and the grip lookups
    are inlined into the step (numba's inline="always"), which is what makes a step cheap (3x
    against called functions); error_model="numpy": no zero-division checks, every divisor
    here is positive by construction."""
    if compiled:
        try:
            import numba
        except Exception:  # noqa: BLE001 - installed but broken: pure Python
            return _kernels(False)
        jit = numba.njit(cache=True, error_model="numpy")
        inline = numba.njit(cache=True, error_model="numpy", inline="always")
    out = {}
    for model, grip_fn in (("ellipse", _grip_ellipse), ("envelope", _grip_envelope)):
        scope = dict(_passes.__globals__)

        def copy(fn, wrap):
            glob = scope if fn.__globals__ is _passes.__globals__ else fn.__globals__
            f = types.FunctionType(fn.__code__, glob, fn.__name__)
            return wrap(f) if compiled else f

        scope["table_grip_d"] = copy(table_grip_d, inline if compiled else None)
        for name, fn in (("_table", _table), ("_node_grip", grip_fn), ("_rhs", _rhs)):
            scope[name] = copy(fn, inline if compiled else None)
        for fn in (_step, _seam_closed, _pass, _repeat, _passes):
            scope[fn.__name__] = copy(fn, jit if compiled else None)
        out[model] = scope["_passes"]
    return out


def _kernel(use_numba: bool | None, model: str = "ellipse"):
    """The passes of grip ``model``: compiled unless ``use_numba`` is False or numba is not
    available (``numba_available``)."""
    return _kernels(use_numba is not False and numba_available())[model]


# The first calls of a process run the pure-Python kernel: loading the compiled one costs
# ~0.6 s once per process (numba's import and start-up, the kernel read from numba's cache),
# ~100 QSS laps of a 4 km track in Python. Automatic (``use_numba=None``) runs Python until
# that much Python kernel time is spent (the next lap included, by its nodes), then numba: at
# most twice the cost of the better choice in hindsight, whatever the process does next.
PYTHON_BUDGET = 0.5  # s of pure-Python kernel time per process before the compiled kernel
PY_NODE_TIME = {"ellipse": 16e-6, "envelope": 35e-6}  # s per node, both passes (Spa, 1 m)


class _Tier:
    """The process's account of the automatic choice: Python kernel time spent [s], whether
    the compiled kernel has been loaded."""

    python_s = 0.0
    compiled = False


def _auto_compiled(use_numba: bool | None, model: str, nodes: int) -> bool:
    """Whether ``solve_qss`` runs the compiled kernel (see ``PYTHON_BUDGET``)."""
    if use_numba is False or not numba_available():
        return False
    if use_numba or _Tier.compiled:
        return True
    return _Tier.python_s + nodes * PY_NODE_TIME[model] > PYTHON_BUDGET


def vehicle_tables(vehicle, vmax: float, dv: float = TABLE_DV):
    """``_vehicle_tables``, computed once per car, speed range and step (the cars are frozen
    dataclasses; one that cannot be hashed is tabulated on every call)."""
    try:
        return _cached_tables(vehicle, float(vmax), float(dv))
    except TypeError:  # unhashable: not cached
        return _vehicle_tables(vehicle, vmax, dv)


def _vehicle_tables(vehicle, vmax: float, dv: float = TABLE_DV):
    """The vehicle's limits for the kernel, on a uniform speed grid 0..vmax: (model, grip, FD),
    grip as ``_grip_ellipse`` / ``_grip_envelope`` read it and FD the powertrain envelope [N],
    held beyond vmax (no speed exceeds it). The point mass's Fx_max, Fy_max and the envelope
    FD are tabulated from below (``olap.util.numeric.table_from_below``), so the kernel's grip and drive force never
    exceed the vehicle's own and a QSS lap meets them (the OCP's rows) to round-off: a chord of
    Fy_max above it by ~1e-7 would leave ~sqrt(2e-7) Fx_max of grip at the pure lateral limit."""
    grid = np.arange(0.0, vmax + 2 * dv, dv)
    fd = table_from_below(vehicle.drive_force(np.minimum(grid, vmax)), skip_first=True)
    kernel, grip = vehicle.qss_grip(float(vmax), float(dv))  # the car's own grip tables
    return kernel, grip, fd


_cached_tables = lru_cache(maxsize=32)(_vehicle_tables)


def solve_qss(track, vehicle, *, use_numba: bool | None = None) -> Lap:
    """Quasi-steady-state lap of ``vehicle`` on ``track`` (eq. 7-13); see the module docstring.

    A sprint whose start speed is above what the car can brake down to before the first
    corner comes back with ``success=False`` and status ``'infeasible'``.

    use_numba: True runs the compiled kernel, False the pure-Python one (the same laps to
    ~1e-12), None (default) chooses: Python for a process's first laps, until they have cost
    about what loading the compiled kernel does (``PYTHON_BUDGET``), then compiled.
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
    compiled = _auto_compiled(use_numba, model, M)
    t_kernel = _time.perf_counter()
    fw, rv, laps = _kernels(compiled)[model](kappa, cseg, vapex, dseg, float(kd),
                                             float(vehicle.mass_long), float(vehicle.mass),
                                             TABLE_DV, grip, FD, closed, v_start, MAX_LAPS)
    if compiled:
        _Tier.compiled = True
    else:
        _Tier.python_s += _time.perf_counter() - t_kernel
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
