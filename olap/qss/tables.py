"""The grip tables the QSS kernel reads: a car's grip tabulated on the kernel's grids, and
their lookups.

A car gives its grip through the vehicle-model interface (``qss_grip()``, ``olap.model``):

* "ellipse" (the point mass): its pure longitudinal and lateral tyre forces
  ``tyre_limits(v)`` (seed paper eq. 3-4), tabulated every TABLE_DV from below
  (``ellipse_tables``); the kernel's friction ellipse between them is eq. 13;
* "envelope" (a two-track car): its exact drive and brake force capacities
  ``force_capacity(v, ay, sign)`` over (v, |ay|) within its lateral limit ``lateral_limit(v)``,
  tabulated on a (v, t) grid clustered at the lateral limit (``qss_tables``,
  docs/two_track.md "The QSS tables"), cached in the process and on disk (``kernel_tables``).

``vehicle_tables`` gives the kernel a car's tables, ``apex_speeds`` the apex speeds consistent
with them, ``node_grips`` the grips they give at a lap's nodes (the OCP's warm start from the
car's own QSS lap). ``table_grips`` looks an envelope's tables up over arrays; the kernel's own
lookups are ``olap.qss.kernel.table_grip`` and ``table_grip_d``.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import SolverError
from ..model import EllipseGrip, EnvelopeGrip, VehicleModel
from ..util.numeric import apex_from_table, table_from_below

TABLE_DV = 0.05  # m/s, speed step of the ellipse tables and of the powertrain envelope
ENVELOPE_DV = 0.4  # m/s, speed step of the envelope tables
ENVELOPE_NT = 161  # points of the envelope tables' lateral coordinate t in [0, 1]
TABLE_MODULES = ("olap.qss.tables",)  # the code of the envelope tables (with the car's own)


def grid_s(t):
    """The envelope tables' lateral coordinate: t in [0, 1] (uniform) -> s = |ay| / ay_limit =
    1 - (1 - t)^2, clustered at s = 1 where the limiting axle and the driven / braked wheels
    change (kinks in the envelope); the lookups invert it, t = 1 - sqrt(1 - s)."""
    return 1.0 - (1.0 - np.asarray(t, dtype=float)) ** 2.0


def ellipse_tables(car: EllipseGrip, vmax: float, dv: float = TABLE_DV) -> tuple:
    """The "ellipse" grip of ``car`` for the kernel: (dv, FX, FY), Fx_max(v) and Fy_max(v) [N]
    (``car.tyre_limits``, eq. 3-4) every dv [m/s] from 0 up to vmax (+ 2 dv), from below
    (``olap.util.numeric.table_from_below``: the kernel never finds more grip than the car
    has)."""
    grid = np.arange(0.0, vmax + 2 * dv, dv)
    fx, fy = car.tyre_limits(grid)
    return float(dv), table_from_below(fx), table_from_below(fy)


def qss_tables(car: EnvelopeGrip, v_max: float, dv: float = ENVELOPE_DV,
               nt: int = ENVELOPE_NT) -> dict:
    """Tables of a car's exact envelope for the QSS kernel: speeds 0, dv, 2 dv, ... up to v_max
    (+ 2 dv) [m/s]; the lateral coordinate t = 0 .. 1 uniform in nt points, s = grid_s(t).
    Keys: dv, dt, AY (nv,) [m/s^2] (the car's ``lateral_limit``), XD, XB (nv, nt) [N]: the
    drive / brake force capacities (``car.force_capacity``, exact at each table point).
    Bilinear in t is accurate up to the limit (docs/two_track.md); ~1e-4 of the normal load
    from the OCP's rows on the bundled cars. 0.1-0.5 s per car (a few seconds with all-wheel
    drive and a differential that is not open: its split is a golden-section search); the
    solver caches them, in the process and on disk (``kernel_tables``: keyed on every field of
    the car, its differential's too)."""
    v = np.arange(0.0, float(v_max) + 2 * dv, dv)
    t = np.linspace(0.0, 1.0, nt)
    aymax = car.lateral_limit(v)
    V = np.repeat(v[:, None], nt, axis=1)
    AY = grid_s(t)[None, :] * aymax[:, None]
    tables = {"dv": float(dv), "dt": float(t[1] - t[0]), "AY": np.ascontiguousarray(aymax)}
    for key, sign in (("XD", 1.0), ("XB", -1.0)):
        tables[key] = np.ascontiguousarray(car.force_capacity(V, AY, sign))
    return tables



@lru_cache(maxsize=16)
def kernel_tables(car: EnvelopeGrip, v_max: float) -> tuple:
    """A car's exact envelope tabulated for the QSS kernel's "envelope" grip, once per car and
    speed range: (dv, dt, AY, XD, XB) of ``qss_tables``. In the process by the car, and on
    disk (``olap.util.diskcache``) by a hash of the car's figures, the speed range, the table
    resolution and the code of ``TABLE_MODULES`` and of the car's ``envelope_code``, so that a
    new process reads them (~1 ms)."""
    from ..util import diskcache

    dv, nt = ENVELOPE_DV, ENVELOPE_NT
    key = diskcache.key("qss.envelope_tables", car, float(v_max), dv, nt,
                        diskcache.source_digest(*TABLE_MODULES, *car.envelope_code))
    tab = diskcache.cached("qss_tables", key, ("dv", "dt", "AY", "XD", "XB"),
                           lambda: qss_tables(car, v_max, dv, nt))
    return (float(tab["dv"]), float(tab["dt"]), np.ascontiguousarray(tab["AY"]),
            np.ascontiguousarray(tab["XD"]), np.ascontiguousarray(tab["XB"]))


def vehicle_tables(vehicle: VehicleModel, vmax: float, dv: float = TABLE_DV):
    """``_vehicle_tables``, computed once per car, speed range and step (the cars are frozen
    dataclasses; one that cannot be hashed is tabulated on every call)."""
    try:
        return _cached_tables(vehicle, float(vmax), float(dv))
    except TypeError:  # unhashable: not cached
        return _vehicle_tables(vehicle, vmax, dv)


def drive_table(powertrain, vmax: float, dv: float = TABLE_DV) -> np.ndarray:
    """The powertrain's envelope FD [N] on the kernel's speed grid 0..vmax (+ 2 dv, held
    beyond vmax), tabulated from below (``olap.util.numeric.table_from_below``)."""
    grid = np.arange(0.0, vmax + 2 * dv, dv)
    return table_from_below(powertrain.drive_force(np.minimum(grid, vmax)), skip_first=True)


def _vehicle_tables(vehicle: VehicleModel, vmax: float, dv: float = TABLE_DV):
    """The vehicle's limits for the kernel, on a uniform speed grid 0..vmax: (model, grip, FD),
    grip as the kernel's ``_grip_ellipse`` / ``_grip_envelope`` read it (``ellipse_tables``,
    ``kernel_tables`` of the car ``vehicle.qss_grip()`` names) and FD the powertrain envelope
    [N], held beyond vmax (no speed exceeds it). The point mass's Fx_max, Fy_max and the
    envelope FD are tabulated from below (``olap.util.numeric.table_from_below``), so the
    kernel's grip and drive force never exceed the vehicle's own and a QSS lap meets them (the
    OCP's rows) to round-off: a chord of Fy_max above it by ~1e-7 would leave ~sqrt(2e-7)
    Fx_max of grip at the pure lateral limit."""
    fd = drive_table(vehicle.powertrain, vmax, dv)
    kind, car = vehicle.qss_grip()
    if kind == "ellipse":
        return kind, ellipse_tables(car, float(vmax), float(dv)), fd
    if kind == "envelope":
        return kind, kernel_tables(car, float(vmax)), fd
    raise SolverError(f"{type(vehicle).__name__}.qss_grip(): kind {kind!r}; allowed: "
                      f"'ellipse', 'envelope'")


_cached_tables = lru_cache(maxsize=32)(_vehicle_tables)


def apex_speeds(vehicle: VehicleModel, kappa, kind: str, grip, cap: float):
    """Apex speeds [m/s] at curvatures kappa [1/m] consistent with the tables the kernel reads:
    the car's closed-form pure-lateral limit ``apex_speed`` (eq. 9-10) with an "ellipse" grip;
    with an "envelope" the largest v <= cap with v^2 |kappa| within the tabulated lateral limit
    (``olap.util.numeric.apex_from_table``)."""
    if kind == "ellipse":
        return vehicle.apex_speed(kappa)
    return apex_from_table(kappa, grip[0], grip[2], cap)


def node_grips(vehicle: VehicleModel, v, ay) -> tuple:
    """(drive, brake) [N]: the longitudinal tyre force the kernel's tables of ``vehicle`` leave
    at speeds v [m/s] and lateral accelerations ay [m/s^2] (numpy), |ay| held within their
    lateral limit: an "ellipse" grip's Fx_max sqrt(1 - (m ay / Fy_max)^2) (eq. 13), the same
    both ways; an "envelope"'s ``table_grips``. The grips a car's own QSS lap drove on, for an
    OCP's warm start from it."""
    kind, grip, _ = vehicle_tables(vehicle, vehicle.speed_cap)
    if kind == "envelope":
        return table_grips(grip, v, ay, "XD"), table_grips(grip, v, ay, "XB")
    dv, FX, FY = grip
    grid = np.arange(FX.shape[0]) * dv
    v = np.asarray(v, dtype=float)
    fxm, fym = np.interp(v, grid, FX), np.interp(v, grid, FY)
    r = np.minimum(vehicle.mass * np.abs(np.asarray(ay, dtype=float)) / fym, 1.0)
    left = fxm * np.sqrt(1.0 - r * r)
    return left, left


def table_grips(tables, v, ay, key):
    """``olap.qss.kernel.table_grip`` over arrays (numpy), with |ay| held at the tabulated
    lateral limit:
    tables = (dv, dt, AY, XD, XB) as the QSS caches them, v [m/s], ay [m/s^2], key "XD"
    (drive) or "XB" (braking). The OCP's warm start from a car's own QSS lap takes its grips
    from here (``node_grips``): the grips the lap drove on, 100x faster than the exact solve."""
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
