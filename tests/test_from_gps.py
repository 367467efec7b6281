"""Track.from_gps: a closed track from one lap's GPS trace (olap.track, issue 15).

Traces are made from known tracks: the car's QSS lap gives the sample times (15 Hz), a
periodic spline of the track's nodes the positions, then white noise of 1.5 m in east and
north, and the WGS84 projection's inverse gives the fixes. The fit's stated noise level
(``accel_noise`` / v^2 of curvature, ``Track.from_gps`` step 3) is checked in closed form, the
tracks against the clean ones: length, curvature, lap time."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline

import olap
from olap import Track
from olap.errors import OlapWarning, TrackError
from olap.vehicle.powertrain import PowerLimited
from olap.track import (DEFAULT_GPS_ACCEL_NOISE, WGS84_A, WGS84_F, local_to_wgs84,
                        wgs84_to_local)
from olap.vehicle.tyre import Tyre
from olap.vehicle import Aero, Vehicle

from conftest import shared_file

ORIGIN = (38.75, -9.39)  # deg, Estoril
SIGMA = 1.5  # m, the GPS noise of the issue: 1-2 m
RATE = 15.0  # Hz
# a car defined here, so that the figures below do not move with the shipped vehicle files
CAR = Vehicle(mass=1000.0, aero=Aero(cda=1.0, cla=3.0),
              tyre=Tyre(frr=0.012, pdx1=1.6, pdx2=-0.1, pdy1=1.7, pdy2=-0.1),
              powertrain=PowerLimited(300e3))


def trace(track, sigma=SIGMA, seed=0, rate=RATE, end=True, lap=None):
    """(t, lat, lon) of a lap of ``track`` at the QSS lap's timing, sampled at ``rate``, the
    last fix at the lap's end (the first place again) when ``end``, with white noise sigma
    [m] per axis."""
    lap = lap or olap.solve_qss(track, CAR)
    t = np.arange(0.0, lap.time, 1.0 / rate)
    if end:
        t = np.append(t[t < lap.time - 1e-9], lap.time)
    s = np.interp(t, lap.t, lap.s) % track.length
    fx = CubicSpline(track.s, np.append(track.x[:-1], track.x[0]), bc_type="periodic")
    fy = CubicSpline(track.s, np.append(track.y[:-1], track.y[0]), bc_type="periodic")
    rng = np.random.default_rng(seed)
    x = fx(s) + rng.normal(0.0, sigma, len(s))
    y = fy(s) + rng.normal(0.0, sigma, len(s))
    lat, lon = local_to_wgs84(x, y, ORIGIN)
    return t, lat, lon


def fit(t, lat, lon, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OlapWarning)  # noise-free traces: "stated noise too large"
        return Track.from_gps(lat, lon, t, **kw)


def kappa_error(ref, tr, shift=10.0):
    """RMS of the curvature difference over the lap [1/m], at equal fractions of the two
    lengths, after the best shift of up to +-``shift`` m (the start of a GPS track is its first
    fix, within the noise of the reference's start)."""
    u = np.linspace(0.0, 1.0, 4000, endpoint=False)
    k_ref = np.interp(u * ref.length, ref.s, ref.kappa)
    return min(float(np.sqrt(np.mean((k_ref - np.interp((u * tr.length + d) % tr.length, tr.s,
                                                           tr.kappa)) ** 2)))
               for d in np.linspace(-shift, shift, 81))


def predicted_kappa_noise(track, lap, accel_noise=DEFAULT_GPS_ACCEL_NOISE):
    """The curvature noise the fit leaves, RMS over distance: accel_noise / v(s)^2."""
    v = np.interp(track.s, lap.s, lap.v)
    return accel_noise * math.sqrt(float(np.mean(v ** -4.0)))


def star_track():
    """A smooth closed test circuit (polar curve, 2.9 km, corners of 160-900 m radius)."""
    th = np.linspace(0.0, 2 * math.pi, 400, endpoint=False)
    r = 400.0 * (1 + 0.25 * np.cos(3 * th) + 0.1 * np.sin(2 * th))
    w = np.full(th.size, 6.0)
    return Track.from_points(r * np.cos(th), r * np.sin(th), w, w, ds=2.0, smoothing=0.0)


# ---------------------------------------------------------------------- projection
def test_projection_against_the_ellipsoid():
    """North: 0.02 deg of latitude maps to the meridian arc int M(phi) dphi to 1e-6 (M is
    taken at the mean latitude; its change over 0.02 deg is 3e-6 of it, second order in the
    arc). East: along the parallels 0.01 deg north and south of the mean latitude the true
    length is N(phi) cos(phi) dlon; the projection gives N(phi0) cos(phi0) dlon, long by
    tan(phi0) dphi to first order (+-1.4e-4 at Estoril), as the docstring states."""
    e2 = WGS84_F * (2 - WGS84_F)
    lat0 = ORIGIN[0]

    def m_rad(phi):
        return WGS84_A * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5

    def n_rad(phi):
        return WGS84_A / math.sqrt(1 - e2 * math.sin(phi) ** 2)

    lat = np.array([lat0 - 0.01, lat0 + 0.01])
    x, y, origin = wgs84_to_local(lat, np.full(2, ORIGIN[1]))
    assert origin[0] == pytest.approx(lat0)
    arc = quad(m_rad, math.radians(lat[0]), math.radians(lat[1]))[0]
    assert (y[1] - y[0]) / arc == pytest.approx(1.0, abs=1e-6)
    dlon = 0.02
    for dphi in (-0.01, 0.01):
        lats = np.full(2, lat0 + dphi)
        xs, _, _ = wgs84_to_local(lats, np.array([ORIGIN[1], ORIGIN[1] + dlon]), origin=origin)
        phi = math.radians(lat0 + dphi)
        true = n_rad(phi) * math.cos(phi) * math.radians(dlon)
        err = (xs[1] - xs[0]) / true - 1.0
        first_order = math.tan(math.radians(lat0)) * math.radians(dphi)
        assert err == pytest.approx(first_order, rel=0.02)
    # the inverse is the inverse to round-off, also across the antimeridian
    for o in (ORIGIN, (-33.9, 179.999)):
        xx = np.array([-1500.0, 0.0, 2500.0])
        la, lo = local_to_wgs84(xx, -xx, o)
        x2, y2, _ = wgs84_to_local(la, lo, origin=o)
        np.testing.assert_allclose(x2, xx, atol=1e-6)
        np.testing.assert_allclose(y2, -xx, atol=1e-6)
    _, lo = local_to_wgs84(np.array([0.0, 500.0]), np.zeros(2), (-33.9, 179.999))
    assert lo[1] < -179.99  # wrapped into [-180, 180)
    x3, _, (_, lon0) = wgs84_to_local(np.full(2, -33.9), lo)
    assert abs(x3[1] - x3[0]) == pytest.approx(500.0, rel=1e-9)  # mean taken across the wrap


# ---------------------------------------------------------------------- the smoother's noise
@pytest.mark.parametrize("accel_noise", [0.75, 1.5, 3.0])
def test_noise_left_is_the_stated_acceleration_noise(accel_noise):
    """A 600 m circle at 50 m/s, 15 Hz, 1.5 m noise: the fit leaves a curvature noise of
    accel_noise / v^2 RMS (step 3 of from_gps: the normal component of the acceleration
    noise, sigma sqrt(dt omega_c^5 / 18)). Tolerance 15 % on the mean of 3 seeds: the noise
    is correlated over ~1 / omega_c, so a 75 s lap holds ~70 independent samples, a 5 %
    relative spread of the RMS over 3 laps. The mean curvature is 2 pi / L exactly (the
    closed curve turns once) and the length 2 pi R to 0.05 % (the noise's slope adds
    mean(theta^2) / 2 ~ 1e-5)."""
    R, v = 600.0, 50.0
    T = 2 * math.pi * R / v
    t = np.append(np.arange(0.0, T, 1 / RATE), T)
    rms = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        x = R * np.cos(v * t / R) + rng.normal(0, SIGMA, t.size)
        y = R * np.sin(v * t / R) + rng.normal(0, SIGMA, t.size)
        lat, lon = local_to_wgs84(x, y, ORIGIN)
        tr = Track.from_gps(lat, lon, t, accel_noise=accel_noise)
        k = tr.kappa[:-1]
        assert float(np.sum(k * np.diff(tr.s))) == pytest.approx(2 * math.pi, rel=1e-3)
        assert tr.length == pytest.approx(2 * math.pi * R, rel=5e-4)
        rms.append(float(np.sqrt(np.mean((k - 1 / R) ** 2))))
        # the residual is the noise: sigma sqrt(1 - edf / m), edf / m ~ omega_c dt / 2 < 0.2
        assert tr.info["gps"]["residual_m"] == pytest.approx(SIGMA, rel=0.12)
    assert np.mean(rms) == pytest.approx(accel_noise / v ** 2, rel=0.15)


# ---------------------------------------------------------------------- known tracks
def check_track(clean, seeds=(0,), time_tol=None):
    """Length within 0.3 % (the issue's bound; measured < 0.06 %); curvature RMS error below
    1.3 sqrt(bias^2 + noise^2): bias = the noise-free fit's own error (the smoothing's), noise
    = accel_noise / v^2 over the lap (closed form; independent of the bias, so the two add in
    quadrature; 1.3 for the spread of an RMS over one lap and the tangential noise's second-
    order share); no curvature spike: v^2 |kappa error| < 6 accel_noise everywhere (6 sigma
    of a Gaussian process with ~100 independent samples a lap); QSS lap within time_tol."""
    lap = olap.solve_qss(clean, CAR)
    t, lat, lon = trace(clean, sigma=0.0, lap=lap)
    bias = kappa_error(clean, fit(t, lat, lon))
    noise = predicted_kappa_noise(clean, lap)
    out = []
    for seed in seeds:
        t, lat, lon = trace(clean, seed=seed, lap=lap)
        tr = Track.from_gps(lat, lon, t, width=12.0, name="gps")
        assert tr.closed and tr.ds == pytest.approx(2.0, rel=1e-3)
        assert tr.length == pytest.approx(clean.length, rel=3e-3)
        err = kappa_error(clean, tr)
        assert err < 1.3 * math.hypot(bias, noise), (err, bias, noise)
        u = np.linspace(0, 1, 3000, endpoint=False)
        v = np.interp(u * clean.length, lap.s, lap.v)
        dk = np.abs(np.interp(u * tr.length, tr.s, tr.kappa)
                    - np.interp(u * clean.length, clean.s, clean.kappa))
        smooth = fit(*trace(clean, sigma=0.0, lap=lap))
        dk0 = np.abs(np.interp(u * smooth.length, smooth.s, smooth.kappa)
                     - np.interp(u * clean.length, clean.s, clean.kappa))
        assert np.max(v ** 2 * np.maximum(dk - dk0, 0.0)) < 6 * DEFAULT_GPS_ACCEL_NOISE
        dt = olap.solve_qss(tr, CAR).time / lap.time - 1.0
        out.append(dt)
        if time_tol is not None:
            assert abs(dt) < time_tol, dt
    return out


def test_smooth_test_circuit():
    """Always run (no shared data): a smooth 2.9 km circuit of sweepers. Lap time within 1.5 %:
    1.5 m of noise costs most on such a lap, all at the lateral limit at speed (measured
    +0.7 +- 0.2 % over 3 seeds with this car), see from_gps."""
    check_track(star_track(), seeds=(0, 1), time_tol=0.015)


@pytest.mark.parametrize("name", ["Hockenheim", "Spa"])
def test_real_circuit_from_its_gps_trace(name):
    """A racetrack-database centre line (skipped without ../shared): the issue's test. QSS
    lap within 1 % of the clean track's (measured -0.4 +- 0.3 % over 3 seeds; Norisring's
    right angles, rounded, -1.4 %)."""
    clean = Track.from_csv(shared_file(f"tracks/{name}.csv"), ds=2.0)
    check_track(clean, seeds=(0,), time_tol=0.01)


# ---------------------------------------------------------------------- options and closing
def test_closing_the_loop_with_or_without_the_last_fix():
    """A trace ending at its start and one ending a sample short close the same way: the lap
    time from the ends' fit within 0.05 s of the truth (~1.5 m / v of noise in the ends'
    windows), the tracks within 0.02 % in length; a given period is taken as it is."""
    clean = star_track()
    lap = olap.solve_qss(clean, CAR)
    a = Track.from_gps(*reversed_args(trace(clean, lap=lap, end=True)))
    b = Track.from_gps(*reversed_args(trace(clean, lap=lap, end=False)))
    for tr in (a, b):
        assert tr.info["gps"]["period_from"] == "from the trace's ends"
        assert tr.info["gps"]["period_s"] == pytest.approx(lap.time, abs=0.05)
    assert a.length == pytest.approx(b.length, rel=2e-4)
    t, lat, lon = trace(clean, lap=lap)
    c = Track.from_gps(lat, lon, t, period=lap.time)
    assert c.info["gps"]["period_s"] == lap.time and c.info["gps"]["period_from"] == "given"
    assert c.length == pytest.approx(a.length, rel=2e-4)


def reversed_args(tla):
    t, lat, lon = tla
    return lat, lon, t


def test_rate_hz_missing_fixes_and_resampling():
    """rate_hz gives the same track as its times; NaN fixes and (0, 0) "no fix" samples are
    skipped (counted in info); resampled() rebuilds the same line at another step."""
    clean = star_track()
    t, lat, lon = trace(clean)
    ref = Track.from_gps(lat, lon, t)
    by_rate = Track.from_gps(lat[:-1], lon[:-1], rate_hz=RATE)  # uniform: drop the end fix
    assert by_rate.length == pytest.approx(ref.length, rel=2e-4)
    lat2, lon2 = lat.copy(), lon.copy()
    lat2[[100, 300, 301]] = np.nan
    lat2[[400, 500]], lon2[[400, 500]] = 0.0, 0.0
    gaps = Track.from_gps(lat2, lon2, t)
    assert gaps.info["gps"]["skipped_fixes"] == 5 and gaps.info["gps"]["fixes"] == t.size - 5
    assert gaps.length == pytest.approx(ref.length, rel=2e-4)
    coarse = ref.resampled(5.0)
    assert coarse.ds == pytest.approx(5.0, rel=2e-3)
    assert coarse.length == pytest.approx(ref.length, rel=1e-5)
    assert coarse.smoothing == "GPS 1.5 m" and "gps" in coarse.info


def test_fit_is_continuous_in_the_fixes():
    """No knot selection (the trap of tests/test_properties.py's xfail): a 1 mm change of one
    fix moves the track by less than 1 mm and the QSS lap by round-off."""
    clean = star_track()
    t, lat, lon = trace(clean)
    a = Track.from_gps(lat, lon, t)
    lat2 = lat.copy()
    lat2[333] += 1e-3 / 111e3  # 1 mm north
    b = Track.from_gps(lat2, lon, t)
    assert b.n_segments == a.n_segments
    assert np.max(np.hypot(b.x - a.x, b.y - a.y)) < 1e-3
    ta, tb = olap.solve_qss(a, CAR).time, olap.solve_qss(b, CAR).time
    assert tb == pytest.approx(ta, rel=1e-6)


def test_noise_free_trace_with_smoothing_zero_is_interpolated():
    """smoothing = 0: every fix kept (an interpolating spline): length to 0.02 % of the clean
    track (the chords of 15 Hz samples are longer than 5 m only on straights)."""
    clean = star_track()
    t, lat, lon = trace(clean, sigma=0.0)
    tr = Track.from_gps(lat, lon, t, smoothing=0.0)
    assert tr.length == pytest.approx(clean.length, rel=2e-4)
    assert tr.info["gps"]["cutoff_rad_s"] == math.inf


def test_a_stated_noise_far_from_the_residual_warns():
    clean = star_track()
    t, lat, lon = trace(clean)  # 1.5 m of noise
    with pytest.warns(OlapWarning, match=r"too small.*give smoothing ~ 1\.[3-6] m"):
        Track.from_gps(lat, lon, t, smoothing=0.3)
    t, lat, lon = trace(clean, sigma=0.02)  # RTK
    with pytest.warns(OlapWarning, match="too large"):
        Track.from_gps(lat, lon, t)


@pytest.fixture(scope="module")
def good():
    return trace(star_track())


@pytest.mark.parametrize("change, needles", [
    (lambda t, la, lo: dict(lat=la, lon=lo[:-1], t=t), ["lat has", "lon has"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t[:-1]), ["t has", "fixes"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=np.where(np.arange(t.size) == 50, t[48], t)),
     ["t does not increase at sample 51", "increasing"]),
    (lambda t, la, lo: dict(lat=la, lon=lo), ["give the sample times t", "rate_hz"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t, rate_hz=15.0), ["t or rate_hz, not both"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, rate_hz=0.0), ["rate_hz = 0.0", "> 0 Hz"]),
    (lambda t, la, lo: dict(lat=np.where(np.arange(t.size) == 9, 95.0, la), lon=lo, t=t),
     ["fix 10", "lat 95", "[-90, 90]"]),
    (lambda t, la, lo: dict(lat=la[:10], lon=lo[:10], t=t[:10]), ["10 GPS fixes", "20"]),
    (lambda t, la, lo: dict(lat=la[: t.size // 2], lon=lo[: t.size // 2], t=t[: t.size // 2]),
     ["does not close", "one lap", "period"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t, width=0.0), ["width = 0.0", "> 0 m"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t, width=np.ones(5)), ["width has 5 values"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t, smoothing=-1.0), ["smoothing = -1.0", ">= 0"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t, accel_noise=0.0), ["accel_noise = 0.0"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t, period=t[-1] / 2),
     ["shorter than the trace", "lap time"]),
    (lambda t, la, lo: dict(lat=la, lon=lo, t=t, ds=0.0), ["ds = 0.0", "[0.05, 50] m"]),
])
def test_bad_input_is_a_track_error_naming_what_is_allowed(good, change, needles):
    with pytest.raises(TrackError) as exc:
        Track.from_gps(**change(*good), name="mylap")
    msg = str(exc.value)
    assert msg.startswith("mylap: ") and "\n" not in msg
    for needle in needles:
        assert needle in msg, msg
