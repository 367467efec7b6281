"""A lap's GPS trace (``Track.from_gps``): WGS84 to local metres and back, the lap's period
from the trace's ends, and the smoothing in time (a Whittaker smoother with a jerk penalty)."""
from __future__ import annotations

import math

import numpy as np

from ..errors import TrackError
from .shape import number_column


# GPS traces (Track.from_gps)
WGS84_A = 6378137.0  # m, semi-major axis of the WGS84 ellipsoid
WGS84_F = 1.0 / 298.257223563  # its flattening
DEFAULT_GPS_NOISE = 1.5  # m, standard deviation of a logger's GPS fix, east and north each
DEFAULT_GPS_ACCEL_NOISE = 1.5  # m/s^2 RMS: the acceleration noise the GPS fit may leave
GPS_MIN_POINTS = 20  # fixes a lap's trace needs at least
GPS_END_WINDOW = 1.0  # s: the ends of a trace fitted to find where the lap closes
GPS_PENALTY_ORDER = 3  # the GPS fit penalises the q-th time derivative of the position


# ---------------------------------------------------------------------- GPS traces
def _wgs84_radii(lat0_rad: float):
    """Meridian (M) and prime-vertical (N) radii of curvature [m] of the WGS84 ellipsoid at
    latitude lat0 [rad]: a (1 - e^2) / w^3 and a / w, w = sqrt(1 - e^2 sin^2 lat0)."""
    e2 = WGS84_F * (2.0 - WGS84_F)
    w = math.sqrt(1.0 - e2 * math.sin(lat0_rad) ** 2)
    return WGS84_A * (1.0 - e2) / w**3, WGS84_A / w


def wgs84_to_local(lat, lon, origin=None):
    """WGS84 latitude / longitude [deg] to local east / north metres (x, y) about ``origin`` =
    (lat0, lon0) [deg] (default: the mean of the points; longitudes across the antimeridian
    are unwrapped): x = N(lat0) cos(lat0) (lon - lon0), y = M(lat0) (lat - lat0), the
    equirectangular projection on the ellipsoid's local radii (``_wgs84_radii``). Exact at
    lat0; the east-west scale is off by tan(lat0) (lat - lat0) elsewhere (1.3e-4 per km
    north or south of lat0 at 38.75 deg). Returns (x, y, (lat0, lon0))."""
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    if origin is None:
        ref = float(lon.flat[0]) if lon.size else 0.0
        lat0 = float(np.mean(lat))
        lon0 = ref + float(np.mean((lon - ref + 180.0) % 360.0 - 180.0))
    else:
        lat0, lon0 = float(origin[0]), float(origin[1])
    m_rad, n_rad = _wgs84_radii(math.radians(lat0))
    dlon = (lon - lon0 + 180.0) % 360.0 - 180.0
    x = n_rad * math.cos(math.radians(lat0)) * np.radians(dlon)
    y = m_rad * np.radians(lat - lat0)
    return x, y, (lat0, lon0)


def local_to_wgs84(x, y, origin):
    """The inverse of ``wgs84_to_local`` about ``origin`` = (lat0, lon0) [deg]: (lat, lon)
    [deg] of local east / north metres x, y."""
    lat0, lon0 = float(origin[0]), float(origin[1])
    m_rad, n_rad = _wgs84_radii(math.radians(lat0))
    lat = lat0 + np.degrees(np.asarray(y, float) / m_rad)
    lon = lon0 + np.degrees(np.asarray(x, float) / (n_rad * math.cos(math.radians(lat0))))
    return lat, (lon + 180.0) % 360.0 - 180.0


def gps_column(values, key, where):
    """``values`` (a GPS trace's column ``key``) as a 1-D float array (``number_column``)."""
    return number_column(values, key, where, each="fix")


def gps_period(t, x, y, sigma, where):
    """The lap time [s] of a trace from t = 0 (its first fix) to t[-1], and how far [m RMS]
    its ends stay from one smooth path: the fixes of the first and last GPS_END_WINDOW s, the
    last ones shifted back by the lap time span + tau, are fitted by one cubic in time each
    axis, tau in [-W/2, W/2] minimising the misfit (``Track.from_gps``, step 2). TrackError
    when the ends do not join."""
    from scipy.optimize import minimize_scalar

    win = GPS_END_WINDOW
    span = float(t[-1])
    a = np.nonzero(t <= win)[0]
    b = np.nonzero(t >= span - win)[0]
    if len(a) < 4:
        a = np.arange(4)
    if len(b) < 4:
        b = np.arange(len(t) - 4, len(t))
    pts = np.column_stack([np.concatenate([x[a], x[b]]), np.concatenate([y[a], y[b]])])

    def misfit(tau):
        tj = np.concatenate([t[a], t[b] - span - tau])
        basis = np.vander(tj / win, 4)
        coef = np.linalg.lstsq(basis, pts, rcond=None)[0]
        return float(np.mean(np.sum((basis @ coef - pts) ** 2, axis=1)))

    res = minimize_scalar(misfit, bounds=(-0.5 * win, 0.5 * win), method="bounded",
                          options={"xatol": 1e-6})
    gap = math.sqrt(res.fun)
    limit = 3.0 + 2.0 * sigma
    if gap > limit or abs(res.x) > 0.5 * win - 1e-3:
        start = (float(x[0]), float(y[0]))
        end = (float(x[-1]), float(y[-1]))
        raise TrackError(f"{where}: the GPS trace does not close: its ends are {gap:.0f} m "
                         f"RMS off one path (first fix at {start[0]:.0f}, {start[1]:.0f} m, "
                         f"last at {end[0]:.0f}, {end[1]:.0f} m from their mean); allowed: "
                         f"one lap, from a crossing of the line to the next (ends within "
                         f"{limit:.0f} m), or give period = the lap time")
    return span + float(res.x), gap


def _noise_integral(q):
    """int_0^inf w^4 / (1 + w^(2q))^2 dw = B(5/(2q), 2 - 5/(2q)) / (2q) (pi/18 for q = 3)."""
    a = 5.0 / (2 * q)
    return math.gamma(a) * math.gamma(2.0 - a) / (2 * q)


def gps_smooth(t, x, y, period, sigma, accel_noise):
    """The periodic jerk-penalised smoothing of a GPS trace (``Track.from_gps``, step 3): grid
    times [s], X, Y [m] on a grid of half the median sample interval, and a dict (dt,
    omega_c [rad/s], residual [m RMS per axis]). sigma = 0: the fixes themselves."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    u = np.mod(t, period)
    dt = float(np.median(np.diff(t)))
    if sigma == 0:
        order = np.argsort(u, kind="stable")
        return u[order], x[order], y[order], {"dt": dt, "omega_c": math.inf, "residual": 0.0}
    q = GPS_PENALTY_ORDER
    ck = _noise_integral(q)
    omega_c = (math.pi * accel_noise**2 / (ck * sigma**2 * dt)) ** 0.2
    lam = 1.0 / (dt * omega_c ** (2 * q))
    k = max(int(math.ceil(2.0 * period / dt)), 16)
    g = period / k
    pos = u / g
    j = np.floor(pos).astype(np.int64) % k
    f = pos - np.floor(pos)
    m = len(u)
    rows = np.concatenate([np.arange(m), np.arange(m)])
    w = sp.csr_matrix((np.concatenate([1.0 - f, f]), (rows, np.concatenate([j, (j + 1) % k]))),
                      shape=(m, k))
    i = np.arange(k)
    coef = [(-1) ** (q - r) * math.comb(q, r) for r in range(q + 1)]
    dq = sp.csr_matrix((np.repeat(coef, k), (np.tile(i, q + 1), np.concatenate(
        [(i + r - q // 2) % k for r in range(q + 1)]))), shape=(k, k))
    lu = splu((w.T @ w + (lam / g ** (2 * q - 1)) * (dq.T @ dq)).tocsc())
    xs, ys = lu.solve(w.T @ x), lu.solve(w.T @ y)
    res = math.sqrt(float(np.mean((w @ xs - x) ** 2 + (w @ ys - y) ** 2)) / 2.0)
    return np.arange(k) * g, xs, ys, {"dt": dt, "omega_c": omega_c, "residual": res}


def gps_fixes(lat, lon, t, rate_hz, width, where):
    """(t, lat, lon, width, m): a GPS trace's sample times [s] (``t``, or from ``rate_hz``),
    latitudes, longitudes [deg] and widths [m] (one number or one per fix) at its fixes, the
    samples without one dropped (NaN, or exactly 0, 0: some loggers' "no fix"), checked
    (``Track.from_gps``); m: the samples given. ``where``: the trace's name, for messages."""
    lat = gps_column(lat, "lat", where)
    lon = gps_column(lon, "lon", where)
    m = len(lat)
    if len(lon) != m:
        raise TrackError(f"{where}: lat has {m} values, lon has {len(lon)}; every fix "
                         f"needs both")
    if t is None:
        if rate_hz is None:
            raise TrackError(f"{where}: give the sample times t [s] (or rate_hz for a "
                             f"trace sampled at a constant rate): the GPS fit smooths in "
                             f"time")
        if isinstance(rate_hz, bool) or not (isinstance(rate_hz, (int, float))
                                             and math.isfinite(rate_hz) and rate_hz > 0):
            raise TrackError(f"{where}: rate_hz = {rate_hz!r}: must be > 0 Hz")
        t = np.arange(m) / float(rate_hz)
    else:
        if rate_hz is not None:
            raise TrackError(f"{where}: give t or rate_hz, not both")
        t = gps_column(t, "t", where)
        if len(t) != m:
            raise TrackError(f"{where}: t has {len(t)} values for {m} fixes; every fix "
                             f"needs its time")
        bad = np.nonzero(~np.isfinite(t))[0]
        if len(bad):
            raise TrackError(f"{where}: t at sample {bad[0] + 1} is {t[bad[0]]}: must be a "
                             f"finite time [s]")
        back = np.nonzero(np.diff(t) <= 0)[0]
        if len(back):
            k = int(back[0]) + 1
            raise TrackError(f"{where}: t does not increase at sample {k + 1} ({t[k - 1]:g} "
                             f"-> {t[k]:g} s); allowed: increasing sample times")
    if np.ndim(width) == 0:
        if isinstance(width, bool) or not (isinstance(width, (int, float, np.floating))
                                           and math.isfinite(width) and width > 0):
            raise TrackError(f"{where}: width = {width!r}: must be > 0 m")
        wid = np.full(m, float(width))
    else:
        wid = gps_column(width, "width", where)
        if len(wid) != m:
            raise TrackError(f"{where}: width has {len(wid)} values for {m} fixes; give "
                             f"one number or one per fix")
        bad = np.nonzero(~(np.isfinite(wid) & (wid > 0)))[0]
        if len(bad):
            raise TrackError(f"{where}: width at sample {bad[0] + 1} is {wid[bad[0]]:g}: "
                             f"must be > 0 m")
    fix = np.isfinite(lat) & np.isfinite(lon) & ~((lat == 0.0) & (lon == 0.0))
    bad = np.nonzero(fix & ((np.abs(lat) > 90) | (np.abs(lon) > 180)))[0]
    if len(bad):
        k = int(bad[0])
        raise TrackError(f"{where}: fix {k + 1} is lat {lat[k]:g}, lon {lon[k]:g}: not "
                         f"WGS84 degrees; allowed: lat in [-90, 90], lon in [-180, 180]")
    if fix.sum() < GPS_MIN_POINTS:
        raise TrackError(f"{where}: {int(fix.sum())} GPS fixes; a lap's trace needs at "
                         f"least {GPS_MIN_POINTS}")
    t, lat, lon, wid = t[fix], lat[fix], lon[fix], wid[fix]
    return t, lat, lon, wid, m


def lap_period(t, x, y, period, smoothing, where):
    """(period [s], closure gap [m] or None, how it was found) of a lap's GPS trace (times
    ``t`` from its first fix, positions x, y [m]): ``period`` checked when given, else from the
    trace's ends (``gps_period``)."""
    if period is None:
        period, gap = gps_period(t, x, y, smoothing, where)
        how = "from the trace's ends"
    else:
        if isinstance(period, bool) or not (isinstance(period, (int, float, np.floating))
                                            and math.isfinite(period) and period > 0):
            raise TrackError(f"{where}: period = {period!r}: must be the lap time > 0 s")
        period, gap, how = float(period), None, "given"
        span = float(t[-1])
        if span > period + 0.5 * GPS_END_WINDOW:
            raise TrackError(f"{where}: period = {period:g} s is shorter than the trace "
                             f"({span:g} s of fixes); allowed: the lap time, >= the trace")
    return period, gap, how
