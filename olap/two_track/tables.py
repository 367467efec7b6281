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
from .solve import _max_force

if TYPE_CHECKING:
    from .model import TwoTrackVehicle


def qss_tables(car: TwoTrackVehicle, v_max: float, dv: float = 0.4, nt: int = 161) -> dict:
    """Tables of the exact envelope for the QSS kernel: speeds 0, dv, 2 dv, ... up to v_max
    (+ 2 dv); the lateral coordinate t = 0 .. 1 uniform in nt points, s = s_of_t(t) (clustered
    at the limit like the envelope grid). Keys: dv, dt, AY (nv,) [m/s^2] (the closed-form
    lateral limit), XD, XB (nv, nt) [N]: the drive / brake force capacities, each solved
    exactly at its table point (the force solve of ``build_envelope``). Bilinear in t is
    accurate up to the limit (docs/two_track.md); ~1e-4 of the normal load from the OCP's rows
    on the bundled cars. About 0.3 s per car; cached by the solver."""
    v = np.arange(0.0, float(v_max) + 2 * dv, dv)
    t = np.linspace(0.0, 1.0, nt)
    aymax = car.lateral_limit(v)
    V = np.repeat(v[:, None], nt, axis=1)
    AY = s_of_t(t)[None, :] * aymax[:, None]
    tables = {"dv": float(dv), "dt": float(t[1] - t[0]), "AY": np.ascontiguousarray(aymax)}
    for key, sign in (("XD", 1.0), ("XB", -1.0)):
        tables[key] = np.ascontiguousarray(_max_force(car, V, AY, sign))
    return tables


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


@lru_cache(maxsize=16)
def kernel_tables(car: TwoTrackVehicle, v_max: float) -> tuple:
    """The car's exact envelope tabulated for the QSS kernel's "envelope" grip, once per car
    and speed range: (dv, dt, AY, XD, XB) of ``qss_tables``."""
    tab = qss_tables(car, v_max)
    return (float(tab["dv"]), float(tab["dt"]), tab["AY"], tab["XD"], tab["XB"])
