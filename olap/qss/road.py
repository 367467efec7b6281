"""The QSS on a 3D road (``olap.track.road``): a car's "road_ellipse" grip tabulated per node,
and the apex speeds it implies.

On a road of slope theta, banking phi, in-plane curvature kappa_g and normal curvature kappa_n
(the quasi-steady balances in the road frame, as in Lovato & Massaro 2022), a car at
speed v on the centre line has

* normal load    Fz = m (g cos theta cos phi + v^2 kappa_n) + k v^2    (downforce k v^2);
* lateral force  Fy = m (v^2 kappa_g + g cos theta sin phi)            (banking's gravity);
* along the road the slope's gravity m g sin theta, as the grade on a flat road
  (``resistance_coeffs(grade)``, with grade = theta);

and its tyres' friction ellipse at that load: the longitudinal force left is
Fx_max(Fz) sqrt(1 - (Fy / Fy_max(Fz))^2) (seed paper eq. 13), Fx_max, Fy_max quadratic in Fz
(``RoadEllipseGrip.road_grip_coeffs``). Per node i both are affine in w = v^2:
Fz = A_i + B_i w, Fy = P_i w + Q_i: the kernel's ``_grip_road`` evaluates the ellipse exactly
(no speed table), with its derivative in w for the Newton steps.

The apex speed of a node is the largest v up to the car's cap from which every slower speed
keeps the lateral force within the ellipse (|Fy| <= Fy_max(Fz), Fz > 0): the first root of
Fy_max(A + B w) - |P w + Q| above w = 0 (``road_apex_speeds``, in closed form). Where even standstill is beyond it (the banking steeper
than the friction holds: tan|phi| > mu) the QSS cannot start the node and says so.

Rolling resistance stays that of the flat road's model (m g frr cos theta + the downforce's):
the banking's cos phi and the v^2 kappa_n load change it by frr times them, < 3e-4 of the
weight on the fastest-lap circuits (frr 0.015, |phi| < 10 deg, |kappa_n| v^2 < 0.3 g).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import SolverError
from ..vehicle import G

def road_grip(car, track, nodes: int) -> tuple:
    """The kernel's "road_ellipse" grip of ``car`` (a ``RoadEllipseGrip``) on the first
    ``nodes`` nodes of ``track``: (cx0, cx1, cy0, cy1, LOAD, LAT), LOAD (nodes, 2) = (A, B)
    and LAT (nodes, 2) = (P, Q) of the module docstring."""
    k, cx0, cx1, cy0, cy1 = car.road_grip_coeffs()
    theta, phi, kn = (np.asarray(a[:nodes], dtype=float) for a in track.road_arrays())
    m = float(car.mass)
    tilt = np.cos(theta)
    load = np.column_stack([m * G * tilt * np.cos(phi), m * kn + k])
    lat = np.column_stack([m * np.asarray(track.kappa[:nodes], float),
                           m * G * tilt * np.sin(phi)])
    return (float(cx0), float(cx1), float(cy0), float(cy1), np.ascontiguousarray(load),
            np.ascontiguousarray(lat))


def lateral_margin(grip, w, rows=slice(None)):
    """Fy_max(Fz) - |Fy| [N] at speed^2 w (numpy, one column per node of ``rows``), -inf where
    the load Fz <= 0 (the car leaves the road)."""
    cx0, cx1, cy0, cy1, load, lat = grip
    fz = load[rows, 0] + load[rows, 1] * w
    margin = cy0 * fz + cy1 * fz * fz - np.abs(lat[rows, 0] * w + lat[rows, 1])
    return np.where(fz > 0, margin, -np.inf)


def road_apex_speeds(track, grip, cap: float) -> np.ndarray:
    """Apex speeds [m/s] of the nodes of ``grip`` (``road_grip``): the largest v <= cap up to
    which the lateral margin Fy_max(Fz) - |Fy| stays >= 0 and the load Fz > 0 (module
    docstring), in closed form. The margin is min(g+, g-), g+-(w) = Fy_max(A + B w) -+ (P w +
    Q), two quadratics in w, both >= 0 at w = 0: the apex is the first w > 0 where one of
    them falls below 0 (a concave one's positive root, a convex one's smaller root where its
    roots are real and positive), or where the load vanishes (w = -A / B, B < 0). SolverError
    naming the node where the car cannot stand (the margin < 0 at v = 0)."""
    cx0, cx1, cy0, cy1, load, lat = grip
    n = load.shape[0]
    _standing(track, lateral_margin(grip, np.zeros(n)))
    A, B, P, Q = load[:, 0], load[:, 1], lat[:, 0], lat[:, 1]
    wcap = cap * cap
    apex = np.where(B < 0, -A / np.where(B < 0, B, -1.0), np.inf)
    for sign in (1.0, -1.0):
        a = cy1 * B * B
        b = 2.0 * cy1 * A * B + cy0 * B - sign * P
        c = cy0 * A + cy1 * A * A - sign * Q  # >= 0 (standing checked)
        apex = np.minimum(apex, _first_fall(a, b, c))
    return np.minimum(np.sqrt(np.minimum(apex, wcap)), cap)


def _first_fall(a, b, c):
    """The first w > 0 where a w^2 + b w + c (>= 0 at w = 0) falls below 0, inf where it never
    does; the roots in the cancellation-free form 2 c / (-b +- sqrt(b^2 - 4 a c))."""
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        # a < 0: one positive root, 2 c / (-b + root) if b <= 0 else (-b - root) / (2 a)
        concave = np.where(b <= 0, 2.0 * c / (-b + root), (-b - root) / (2.0 * a))
        # a > 0 with b < 0 and real roots: the smaller, 2 c / (-b + root)
        convex = np.where((b < 0) & (disc >= 0), 2.0 * c / (-b + root), np.inf)
        linear = np.where(b < 0, -c / b, np.inf)
    out = np.where(a < 0, concave, np.where(a > 0, convex, linear))
    return np.where(np.isnan(out) | (out < 0), np.inf, out)


def road_usage(grip, v, fx):
    """The friction-ellipse usage (Fx / Fx_max)^2 + (Fy / Fy_max)^2 at the road's load, per
    node of ``grip`` at speeds v [m/s] and tyre force fx [N] (drive > 0; the mean of the
    constant forces of the two segments that meet at the node, as on a flat road: <= 1 to the
    discretisation): a 3D lap's ``usage`` channel."""
    cx0, cx1, cy0, cy1, load, lat = grip
    w = np.asarray(v, float) ** 2
    fz = load[:, 0] + load[:, 1] * w
    fy = lat[:, 0] * w + lat[:, 1]
    return (fx / (cx0 * fz + cx1 * fz * fz)) ** 2 + (fy / (cy0 * fz + cy1 * fz * fz)) ** 2


# ---------------------------------------------------------------------- the two-track car
GZ_STEP = 0.1 * G  # m/s^2: the g-g-g-v tables' step in the apparent vertical acceleration
GZ_RANGE = (0.3 * G, 2.5 * G)  # the levels tabulated at most (beyond: the end levels' line)
SPEED_MARGIN = 1.25  # the speeds a node's levels cover, x its load-proportional apex speed


def envelope_levels(car, track, nodes: int, cap: float) -> np.ndarray:
    """The apparent vertical accelerations gz [m/s^2] at which a two-track ``car``'s envelope
    is tabulated for ``track``: multiples of GZ_STEP covering every node's g cos theta cos phi +
    v^2 kappa_n at the speeds it can reach, within GZ_RANGE (at least two levels). A node's
    speeds are bounded by SPEED_MARGIN x its apex speed were the car's lateral limit
    proportional to its load (``car.lateral_limit(v)`` gz / g, the first crossing on a grid
    of the speeds up to ``cap``), plus 5 m/s: the tables need not reach loads no lap sees
    (beyond the end levels the grip follows their line)."""
    theta, phi, kn = (np.asarray(a[:nodes], dtype=float) for a in track.road_arrays())
    kappa = np.asarray(track.kappa[:nodes], float)
    gz0, gy = G * np.cos(theta) * np.cos(phi), G * np.cos(theta) * np.sin(phi)
    v = np.linspace(0.0, cap, 201)
    lim = np.asarray(car.lateral_limit(v), float)
    w = v[:, None] ** 2
    gz = gz0 + w * kn
    over = np.abs(w * kappa + gy) > lim[:, None] * np.maximum(gz, 0.0) / G
    first = np.where(over.any(axis=0), np.argmax(over, axis=0), len(v) - 1)
    vmax = np.minimum(SPEED_MARGIN * v[first] + 5.0, cap)
    reach = v[:, None] <= vmax
    lo = float(np.min(np.where(reach, gz, np.inf)))
    hi = float(np.max(np.where(reach, gz, -np.inf)))
    lo, hi = max(lo, GZ_RANGE[0]), min(hi, GZ_RANGE[1])
    k0 = int(np.floor(lo / GZ_STEP))
    k1 = max(int(np.ceil(hi / GZ_STEP)), k0 + 1)
    return GZ_STEP * np.arange(k0, k1 + 1)


def road_envelope_grip(car, track, nodes: int, cap: float) -> tuple:
    """The kernel's "road_envelope" grip of a two-track ``car`` (a ``RoadEnvelopeGrip``) on
    the first ``nodes`` nodes of ``track``, its g-g-g-v tables: (dv, dt, GZ, AY, XD, XB,
    NODE). At each level gz of ``envelope_levels`` the envelope of ``car.at_load(gz)`` (the
    car of mass m gz / g: its weight m gz, every other force the same; its lateral limit, in
    units of its own mass, turned into the tyres' lateral acceleration of this car, times
    gz / g), from the QSS's tables (``olap.qss.tables.kernel_tables``, cached per level);
    NODE (nodes, 4) = (g cos theta cos phi, kappa_n, kappa_g, g cos theta sin phi) per node
    (``olap.qss.kernel._grip_road_envelope``)."""
    levels = envelope_levels(car, track, nodes, cap)
    dv, dt, AY, XD, XB = level_tables(car, tuple(float(gz) for gz in levels), float(cap))
    theta, phi, kn = (np.asarray(a[:nodes], dtype=float) for a in track.road_arrays())
    node = np.column_stack([G * np.cos(theta) * np.cos(phi), kn,
                            np.asarray(track.kappa[:nodes], float),
                            G * np.cos(theta) * np.sin(phi)])
    return (float(dv), float(dt), np.ascontiguousarray(levels), np.ascontiguousarray(AY), XD,
            XB, np.ascontiguousarray(node))


@lru_cache(maxsize=8)
def level_tables(car, levels: tuple, cap: float) -> tuple:
    """(dv, dt, AY, XD, XB) of a two-track ``car``'s envelope at the apparent vertical
    accelerations ``levels`` [m/s^2] (``road_envelope_grip``), stacked, once per car, levels
    and speed range in the process (each level's tables on disk: ``kernel_tables``)."""
    from .tables import kernel_tables

    tabs = [kernel_tables(car.at_load(gz), cap) for gz in levels]
    AY = np.stack([t[2] * (gz / G) for t, gz in zip(tabs, levels)])
    XD, XB = (np.ascontiguousarray(np.stack([t[k] for t in tabs])) for k in (3, 4))
    return tabs[0][0], tabs[0][1], np.ascontiguousarray(AY), XD, XB


def envelope_lateral_margin(grip, w, rows=slice(None)):
    """The lateral limit at the node's gz (the levels' limits linear in gz, as the kernel's
    grip) minus the tyres' |w kappa + gy| [m/s^2] at speed^2 w, per node of ``rows``; -inf where
    gz <= 0."""
    dv, _, GZ, AY, _, _, node = grip
    node = node[rows]
    gz = node[:, 0] + w * node[:, 1]
    y = (gz - GZ[0]) / (GZ[1] - GZ[0])
    k = np.clip(np.floor(y).astype(int), 0, len(GZ) - 2)
    lam = y - k
    x = np.sqrt(w) / dv
    j = np.minimum(x.astype(int), AY.shape[1] - 2)
    f = np.minimum(x - j, 1.0)

    def at(level):
        return AY[level, j] * (1.0 - f) + AY[level, j + 1] * f

    lim = at(k) * (1.0 - lam) + at(k + 1) * lam
    margin = lim - np.abs(w * node[:, 2] + node[:, 3])
    return np.where(gz > 0, margin, -np.inf)


def road_envelope_apex(track, grip, cap: float) -> np.ndarray:
    """Apex speeds [m/s] of a "road_envelope" grip's nodes: the largest v <= cap up to which
    ``envelope_lateral_margin`` stays >= 0 (from standstill: the first crossing on the
    tables' speed grid, then 60 bisections in its cell, ~1e-18 of the cell). SolverError
    naming the node where the car cannot stand (as ``road_apex_speeds``)."""
    n = grip[6].shape[0]
    _standing(track, envelope_lateral_margin(grip, np.zeros(n)))
    dv = grip[0]
    grid = np.append(np.arange(0.0, cap, dv), cap)
    first = np.full(n, len(grid))
    for idx in range(len(grid) - 1, -1, -1):  # the first grid speed beyond the limit
        bad = envelope_lateral_margin(grip, np.full(n, grid[idx] ** 2)) < 0
        first = np.where(bad, idx, first)
    out = np.full(n, float(cap))
    cut = first < len(grid)
    lo, hi = grid[np.maximum(first[cut] - 1, 0)], grid[np.minimum(first[cut], len(grid) - 1)]
    rows = np.nonzero(cut)[0]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = envelope_lateral_margin(grip, mid * mid, rows) >= 0
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    out[cut] = lo
    return out


def _standing(track, stand):
    """SolverError naming the first node where the lateral margin ``stand`` at v = 0 is < 0:
    the car slides off the road at standstill (banking beyond its friction angle)."""
    bad = np.nonzero(stand < 0)[0]
    if len(bad):
        i = int(bad[0])
        theta, phi, _ = track.road_arrays()
        raise SolverError(f"{track.name}: at s = {track.s[i]:.0f} m the car slides off the "
                          f"road at standstill: banking {np.degrees(phi[i]):.1f} deg and "
                          f"slope {np.degrees(theta[i]):.1f} deg need more lateral grip than "
                          f"its tyres have; allowed: banking within the friction angle "
                          f"(tan|phi| < mu)")
