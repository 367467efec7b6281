"""The QSS's view of the two-track envelope: tables of the exact force solve on a (v, t) grid
and their bilinear lookup (docs/two_track.md, "The QSS tables"). ``table_grip`` is compiled by
numba in the QSS kernel (``olap.qss`` imports it at import time): plain Python on floats and
arrays, no imports of its own but ``math``."""
from __future__ import annotations

from functools import lru_cache

import math
from typing import TYPE_CHECKING

import numpy as np

from .envelope import s_of_t
from .solve import BISECT, SCAN, SOLVE_MODULES
from .wheels import _mu_x

if TYPE_CHECKING:
    from .model import TwoTrackVehicle


def qss_tables(car: TwoTrackVehicle, v_max: float, dv: float = 0.4, nt: int = 161) -> dict:
    """Tables of the exact envelope for the QSS kernel: speeds 0, dv, 2 dv, ... up to v_max
    (+ 2 dv); the lateral coordinate t = 0 .. 1 uniform in nt points, s = s_of_t(t) (clustered
    at the limit like the envelope grid). Keys: dv, dt, AY (nv,) [m/s^2] (the closed-form
    lateral limit), XD, XB (nv, nt) [N]: the drive / brake force capacities, each solved
    exactly at its table point (the force solve of ``build_envelope``, ``_max_force``, to the
    last bit: ``table_force``). Bilinear in t is accurate up to the limit (docs/two_track.md);
    ~1e-4 of the normal load from the OCP's rows on the bundled cars. 0.1-0.5 s per car
    (a few seconds with all-wheel drive and a differential that is not open: its split is a
    golden-section search, ``olap.vehicle.two_track.solve._drive_split``); the solver caches them, in
    the process and on disk (``kernel_tables``: keyed on every field of the car, its
    differential's too)."""
    v = np.arange(0.0, float(v_max) + 2 * dv, dv)
    t = np.linspace(0.0, 1.0, nt)
    aymax = car.lateral_limit(v)
    V = np.repeat(v[:, None], nt, axis=1)
    AY = s_of_t(t)[None, :] * aymax[:, None]
    tables = {"dv": float(dv), "dt": float(t[1] - t[0]), "AY": np.ascontiguousarray(aymax)}
    for key, sign in (("XD", 1.0), ("XB", -1.0)):
        tables[key] = np.ascontiguousarray(table_force(car, V, AY, sign))
    return tables


def table_force(car: TwoTrackVehicle, v, ay, sign):
    """``olap.vehicle.two_track.solve._max_force`` (the largest |F| reached from 0 with the envelope
    feasible all the way: a scan of SCAN steps up to a bound of any tyre capacity, then BISECT
    halvings between the last feasible and the first infeasible step), the same numbers to the
    last bit at a fraction of the cost: each step asks only the points still scanning, and only
    the side of the envelope it solves (``_feasible`` evaluates both, and the braking side's
    ideal-brake split is most of its cost). Every operation is elementwise, so a subset gives
    the same bits."""
    v, ay = np.broadcast_arrays(np.asarray(v, dtype=float), np.asarray(ay, dtype=float))
    shape = v.shape
    v, ay = v.ravel(), ay.ravel()
    fz = car.normal_load(v)
    mu_peak = 0.0
    for tyre in (car.tyre_front, car.tyre_rear):  # mu is linear in the load: extreme at an end
        mu_peak = np.maximum(mu_peak, np.maximum(_mu_x(tyre, 0.0 * fz), _mu_x(tyre, fz)))
    fhi = 1.01 * np.maximum(mu_peak, 0.0) * fz  # sum of the 4 wheels' mu Fz: no force beyond

    def feasible(i, f):  # the side of car._feasible(v, ay, sign f) that f > 0 selects
        if sign > 0:
            return car._drive_ok(v[i], ay[i], f)
        return car._brake_ok(v[i], ay[i], f)

    lo = np.zeros_like(fz)
    hi = fhi.copy()
    scanning = np.arange(fz.size)
    for k in range(1, SCAN + 1):
        if scanning.size == 0:
            break
        fk = fhi[scanning] * (k / SCAN)
        bad = ~feasible(scanning, fk)
        hi[scanning[bad]] = fk[bad]
        lo[scanning[~bad]] = fk[~bad]
        scanning = scanning[~bad]
    every = np.arange(fz.size)
    for _ in range(BISECT):
        mid = 0.5 * (lo + hi)
        ok = feasible(every, mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo.reshape(shape)


def table_grips(tables, v, ay, key):
    """``table_grip`` over arrays (numpy), with |ay| held at the tabulated lateral limit:
    tables = (dv, dt, AY, XD, XB) as the QSS caches them, v [m/s], ay [m/s^2], key "XD"
    (drive) or "XB" (braking). The OCP's warm start takes a two-track car's grips from here:
    the grips of the QSS lap it starts from, 100x faster than the exact solve."""
    dv, dt, AY, XD, XB = tables
    X = XD if key == "XD" else XB
    v = np.asarray(v, dtype=float)
    x = v / dv
    n, ns = AY.shape[0], X.shape[1]
    k0 = x.astype(int)
    k = np.minimum(k0, n - 2)
    f = np.where(k0 >= n - 1, 1.0, x - k)
    aylim = AY[k] * (1.0 - f) + AY[k + 1] * f
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(aylim > 0, np.abs(np.asarray(ay, dtype=float)) / aylim, 1.0)
    y = (1.0 - np.sqrt(1.0 - np.minimum(s, 1.0))) / dt
    j = np.minimum(y.astype(int), ns - 2)
    g = y - j
    return ((X[k, j] * (1.0 - g) + X[k, j + 1] * g) * (1.0 - f)
            + (X[k + 1, j] * (1.0 - g) + X[k + 1, j + 1] * g) * f)


def table_grip(w, kappa, dv, dt, AY, X):
    """Longitudinal tyre force left [N] at a node with speed^2 w and curvature kappa, from the
    tables of ``qss_tables`` (X: XD for drive, XB for braking): bilinear in (v, t),
    s = w |kappa| / ay_limit(v), t = 1 - sqrt(1 - s) (S_POWER = 2); 0 at or beyond the lateral
    limit. Written for numba (the QSS kernel's ``_node_grip`` for a two-track car)."""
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
    akappa = abs(kappa)
    ay = w * akappa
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
    dsdw = (akappa - ay / aylim * dlim) / aylim
    dval_dy = (X[k, j + 1] - X[k, j]) * (1.0 - f) + (X[k + 1, j + 1] - X[k + 1, j]) * f
    return val, (hi - lo) * dfdv * dvdw + dval_dy * 0.5 / sq * dsdw / dt


TABLE_MODULES = ("olap.vehicle.two_track.tables",) + SOLVE_MODULES  # what the tables run


@lru_cache(maxsize=16)
def kernel_tables(car: TwoTrackVehicle, v_max: float) -> tuple:
    """The car's exact envelope tabulated for the QSS kernel's "envelope" grip, once per car
    and speed range: (dv, dt, AY, XD, XB) of ``qss_tables``. In the process by the car, and on
    disk (``olap.util.diskcache``) by a hash of the car's figures, the speed range, the default table
    resolution and the code of ``TABLE_MODULES``, so that a new process reads them (~1 ms)."""
    from ...util import diskcache

    dv, nt = 0.4, 161  # qss_tables' defaults
    key = diskcache.key("two_track.qss_tables", car, float(v_max), dv, nt,
                     diskcache.source_digest(*TABLE_MODULES))
    tab = diskcache.cached("qss_tables", key, ("dv", "dt", "AY", "XD", "XB"),
                        lambda: qss_tables(car, v_max, dv, nt))
    return (float(tab["dv"]), float(tab["dt"]), np.ascontiguousarray(tab["AY"]),
            np.ascontiguousarray(tab["XD"]), np.ascontiguousarray(tab["XB"]))
