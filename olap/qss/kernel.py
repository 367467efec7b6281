"""The QSS kernel: the sequential forward and reverse passes of ``olap.qss`` (seed paper eq.
7-13; the scheme: ``olap.qss``'s docstring), in plain Python on floats and numpy arrays, with the
grip lookups they read (``_grip_ellipse`` of a point mass's tables, ``_grip_envelope`` of a
two-track car's, ``olap.qss.tables``).

The same functions are the pure-Python kernel (``passes``) and, compiled by numba, the fast one
(``compiled_passes``): numba compiles an instance of this module of its own, whose functions
it has replaced by their compiled versions, so that every call between them resolves at
compile time (and the small ones are inlined).
"""
from __future__ import annotations

import importlib.util
import math

import numpy as np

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


def _grip_road(w, key, m, grip, forward):
    """The same on a 3D road (``olap.qss.road``): the friction ellipse at node ``int(key)``'s
    own load, grip = (cx0, cx1, cy0, cy1, LOAD, LAT) with Fz = A + B w, Fy = P w + Q (LOAD
    row (A, B), LAT row (P, Q); Fx_max = cx0 Fz + cx1 Fz^2, Fy_max likewise): exact, no speed
    table. The kernel hands a 3D road's grip the node's index where a flat one gets its
    curvature (``olap.qss.solve_qss``). Returns (force [N], d force / d w); (0, 0) at or
    beyond the lateral limit or where the load vanishes."""
    i = int(key)
    a, b = grip[4][i, 0], grip[4][i, 1]
    fz = a + b * w
    if fz <= 0.0:
        return 0.0, 0.0
    fxm = grip[0] * fz + grip[1] * fz * fz
    fym = grip[2] * fz + grip[3] * fz * fz
    fy = grip[5][i, 0] * w + grip[5][i, 1]
    dfy = grip[5][i, 0]
    if fy < 0.0:
        fy = -fy
        dfy = -dfy
    if fym <= fy or fxm <= 0.0:
        return 0.0, 0.0
    r = fy / fym
    q = math.sqrt(1.0 - r * r)
    dfxm = (grip[0] + 2.0 * grip[1] * fz) * b
    dfym = (grip[2] + 2.0 * grip[3] * fz) * b
    drdw = (dfy - r * dfym) / fym
    return fxm * q, dfxm * q - fxm * r * drdw / q


def _grip_envelope(w, kappa, m, grip, forward):
    """The same from a car's envelope, for driving (``forward``) or braking; grip =
    (dv, dt, AY, XD, XB) of ``olap.qss.tables.kernel_tables``."""
    return table_grip_d(w, kappa, grip[0], grip[1], grip[2], grip[3] if forward else grip[4])


def table_grip(w, kappa, dv, dt, AY, X):
    """Longitudinal tyre force left [N] at a node with speed^2 w [m^2/s^2] and curvature kappa
    [1/m], from the tables of ``olap.qss.tables.qss_tables`` (X: XD for drive, XB for
    braking): bilinear in (v, t), s = w |kappa| / ay_limit(v), t = 1 - sqrt(1 - s) (the grid
    of ``olap.qss.tables.grid_s``); 0 at or beyond the lateral limit. Plain Python on floats
    and arrays, for numba too (the kernel's grip of an "envelope" car is ``table_grip_d``, the
    same value)."""
    v = math.sqrt(w)
    x = v / dv
    k = int(x)
    n = AY.shape[0]
    if k >= n - 1:
        k = n - 2
        f = 1.0
    else:
        f = x - k
    aylim = AY[k] * (1.0 - f) + AY[k + 1] * f
    ay = w * abs(kappa)
    if ay >= aylim:
        return 0.0
    y = (1.0 - math.sqrt(1.0 - ay / aylim)) / dt
    j = int(y)
    ns = X.shape[1]
    if j >= ns - 1:
        j = ns - 2
    g = y - j
    return ((X[k, j] * (1.0 - g) + X[k, j + 1] * g) * (1.0 - f)
            + (X[k + 1, j] * (1.0 - g) + X[k + 1, j + 1] * g) * f)


def table_grip_d(w, kappa, dv, dt, AY, X):
    """``table_grip`` and its derivative in w: (grip [N], d grip / d w [N s^2/m^2]), the same
    value to the last bit. Within a table cell the lookup is smooth: bilinear in (v, t),
    v = sqrt(w), t = 1 - sqrt(1 - s), s = w |kappa| / ay_limit(v); the QSS kernel's Newton steps
    use the derivative (0 at w = 0 and beyond the lateral limit)."""
    akappa = abs(kappa)
    return table_grip_at(w, w * akappa, akappa, dv, dt, AY, X)


def table_grip_at(w, ay, day, dv, dt, AY, X):
    """``table_grip_d`` at a lateral acceleration ay >= 0 [m/s^2] given with its derivative
    day = d ay / d w [1/m] (``table_grip_d``: ay = w |kappa|, day = |kappa|; a 3D road's
    ``_grip_road_envelope``: the tyres' |w kappa + g cos theta sin phi|)."""
    v = math.sqrt(w)
    x = v / dv
    k = int(x)
    n = AY.shape[0]
    dfdv = 1.0 / dv
    if k >= n - 1:
        k = n - 2
        f = 1.0
        dfdv = 0.0
    else:
        f = x - k
    aylim = AY[k] * (1.0 - f) + AY[k + 1] * f
    if ay >= aylim:
        return 0.0, 0.0
    sq = math.sqrt(1.0 - ay / aylim)
    y = (1.0 - sq) / dt
    j = int(y)
    ns = X.shape[1]
    if j >= ns - 1:
        j = ns - 2
    g = y - j
    lo = X[k, j] * (1.0 - g) + X[k, j + 1] * g
    hi = X[k + 1, j] * (1.0 - g) + X[k + 1, j + 1] * g
    val = lo * (1.0 - f) + hi * f
    if v <= 0.0:
        return val, 0.0
    dvdw = 0.5 / v
    dlim = (AY[k + 1] - AY[k]) * dfdv * dvdw  # d ay_limit / d w
    dsdw = (day - ay / aylim * dlim) / aylim
    dval_dy = (X[k, j + 1] - X[k, j]) * (1.0 - f) + (X[k + 1, j + 1] - X[k + 1, j]) * f
    return val, (hi - lo) * dfdv * dvdw + dval_dy * 0.5 / sq * dsdw / dt


def _grip_road_envelope(w, key, m, grip, forward):
    """A two-track car's envelope on a 3D road (``olap.qss.road``, its g-g-g-v tables): grip
    = (dv, dt, GZ, AY, XD, XB, NODE), the envelope tabulated at the apparent vertical
    accelerations GZ (nz,) [m/s^2] (AY (nz, nv) its lateral limit in the tyres' lateral
    acceleration, XD, XB (nz, nv, nt)), NODE (nodes, 4) = (gz, kappa_n, kappa, gy) of each
    node: at node ``int(key)`` the car's gz = gz + w kappa_n and its tyres' lateral
    acceleration ay = |w kappa + gy|. The lateral limit L is linear in gz between the two
    levels around it (beyond the end levels, their line continued); each level is looked up
    at the same fraction s = ay / L of its own limit and the grips are linear in gz: near the
    lateral limit every level's grip vanishes with s -> 1 (the same ay at both levels would
    let the chord of a level past its limit and one short of it overstate the grip). None
    where gz <= 0 or s >= 1. Returns (force [N], d force / d w)."""
    i = int(key)
    dv, GZ, AY, NODE = grip[0], grip[2], grip[3], grip[6]
    X = grip[4] if forward else grip[5]
    kn = NODE[i, 1]
    gz = NODE[i, 0] + w * kn
    if gz <= 0.0:
        return 0.0, 0.0
    ay = w * NODE[i, 2] + NODE[i, 3]
    day = NODE[i, 2]
    if ay < 0.0:
        ay = -ay
        day = -day
    hz = GZ[1] - GZ[0]
    y = (gz - GZ[0]) / hz
    k = int(math.floor(y))
    if k < 0:
        k = 0
    if k > GZ.shape[0] - 2:
        k = GZ.shape[0] - 2
    lam = y - k
    v = math.sqrt(w)
    dvdw = 0.5 / v if v > 0.0 else 0.0
    a0, s0 = _table(AY[k], v, dv)
    a1, s1 = _table(AY[k + 1], v, dv)
    lim = a0 * (1.0 - lam) + a1 * lam
    if lim <= 0.0 or ay >= lim:
        return 0.0, 0.0
    dlim = (s0 * (1.0 - lam) + s1 * lam) * dvdw + (a1 - a0) * kn / hz
    frac = ay / lim
    dfrac = (day - frac * dlim) / lim
    g0, d0 = table_grip_at(w, frac * a0, dfrac * a0 + frac * s0 * dvdw, dv, grip[1], AY[k],
                           X[k])
    g1, d1 = table_grip_at(w, frac * a1, dfrac * a1 + frac * s1 * dvdw, dv, grip[1],
                           AY[k + 1], X[k + 1])
    val = g0 * (1.0 - lam) + g1 * lam
    if val <= 0.0:
        return 0.0, 0.0
    return val, d0 * (1.0 - lam) + d1 * lam + (g1 - g0) * kn / hz


def _node_grip(w, kappa, m, grip, forward):
    """The grip a node leaves, (force [N], d force / d w): ``_grip_ellipse`` of ellipse tables
    (dv, FX, FY), ``_grip_envelope`` of envelope tables (dv, dt, AY, XD, XB), ``_grip_road``
    of a 3D road's per-node grip (six entries), ``_grip_road_envelope`` of a two-track car's
    g-g-g-v tables on a 3D road (seven). Compiled, numba
    compiles it once per type of the tables, and its dead branch is pruned (``len`` of a
    tuple argument is a constant to numba): no branch per node there."""
    if len(grip) == 3:
        return _grip_ellipse(w, kappa, m, grip, forward)
    if len(grip) == 6:
        return _grip_road(w, kappa, m, grip, forward)
    if len(grip) == 7:
        return _grip_road_envelope(w, kappa, m, grip, forward)
    return _grip_envelope(w, kappa, m, grip, forward)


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


def passes(kappa, cseg, vapex, dseg, kd, me, m, dv, grip, FD, closed, v_start, max_laps):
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
    """A closed lap's pass repeated from its arrival speed until it is periodic (``passes``);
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


# what numba inlines into its callers (the segment equation and the grip lookups: 3x faster a
# step than called functions), and what it compiles as functions of their own
INLINE = ("_table", "_grip_ellipse", "table_grip_at", "table_grip_d", "_grip_envelope",
          "_grip_road", "_grip_road_envelope", "_rhs")
COMPILED = ("_step", "_seam_closed", "_pass", "_repeat", "passes")
GRIPS = {"ellipse": "_grip_ellipse", "envelope": "_grip_envelope",
         "road_ellipse": "_grip_road", "road_envelope": "_grip_road_envelope"}  # the lookups


def compiled_passes(model: str):
    """``passes`` of grip ``model`` ("ellipse", "envelope") compiled by numba (imported here, on
    first use). numba compiles a new instance of this module (its source, run once more):
    its functions ``INLINE`` and ``COMPILED`` replaced by ``numba.njit`` of themselves, and its
    ``_node_grip`` by the model's compiled lookup (``GRIPS``), so that numba resolves every
    call between them when it compiles them and the kernel of one model has no branch for the
    other. ``COMPILED`` are cached (cache=True: compiled once per install, per model);
    error_model="numpy": no zero-division checks, every divisor here is positive by
    construction."""
    import numba

    spec = importlib.util.find_spec(__name__)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name in INLINE:
        setattr(module, name, numba.njit(getattr(module, name), error_model="numpy",
                                         inline="always"))
    module._node_grip = getattr(module, GRIPS[model])
    for name in COMPILED:
        setattr(module, name, numba.njit(getattr(module, name), cache=True,
                                         error_model="numpy"))
    return module.passes
