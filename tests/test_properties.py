"""Property-based checks on point tracks (issue 7): random smooth closed centre lines from a few
Fourier modes, random widths and cars. Loading and solving raise nothing but OlapError, and every
QSS lap keeps its invariants, within the car's limits on every segment. (tests/test_qss_kernel.py
does the same for segment tables.)"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import olap
from olap import Track, Vehicle
from olap.vehicle.powertrain import ICE, Electric, PowerLimited
from olap.vehicle.tyre import Tyre
from olap.vehicle import G, Aero

from conftest import LIMIT_TOL, LMP3_ICE, segment_usage

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def point_tracks(draw):
    """Polar curves r(t) = R0 (1 + sum a_k cos(k t + phi_k)), k = 2..5: closed, smooth, and
    simple (r > 0 on every ray) when sum |a_k| < 1; sampled at 30-300 points with widths that
    vary smoothly along the lap; returned as the arguments of Track.from_points."""
    r0 = draw(st.floats(150.0, 900.0))
    modes = draw(st.lists(st.tuples(st.integers(2, 5), st.floats(0.0, 0.3),
                                    st.floats(0.0, 2 * math.pi)), min_size=1, max_size=3))
    scale = min(1.0, 0.8 / max(sum(a for _, a, _ in modes), 1e-9))
    n = draw(st.integers(30, 300))
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    r = r0 * (1.0 + sum(scale * a * np.cos(k * t + ph) for k, a, ph in modes))
    x, y = r * np.cos(t), r * np.sin(t)
    if draw(st.booleans()):  # clockwise
        x = -x
    w0, dw = draw(st.floats(3.0, 10.0)), draw(st.floats(0.0, 0.5))
    wl = w0 * (1.0 + dw * np.sin(3 * t))
    wr = w0 * (1.0 + dw * np.cos(2 * t))
    z = None
    if draw(st.booleans()):  # a hill: elevation is a smooth function of the angle
        z = draw(st.floats(0.0, 30.0)) * np.sin(t + draw(st.floats(0.0, 6.0)))
    return dict(x=x, y=y, w_left=wl, w_right=wr, z=z,
                ds=draw(st.sampled_from([1.0, 2.0, 5.0])),
                smoothing=draw(st.sampled_from([0.0, 0.5, 2.0])))


@st.composite
def car_params(draw):
    """Keyword arguments of a Vehicle; building it may raise VehicleError (a proper error)."""
    mass = draw(st.floats(300.0, 2000.0))
    kind = draw(st.sampled_from(["power", "electric", "ice"]))
    if kind == "power":
        pt = dict(cls=PowerLimited, max_power=draw(st.floats(30e3, 600e3)))
    elif kind == "electric":
        pt = dict(cls=Electric, max_power=draw(st.floats(30e3, 500e3)),
                  max_torque=draw(st.floats(150.0, 1000.0)),
                  gear_ratio=draw(st.floats(5.0, 12.0)),
                  max_rpm=draw(st.sampled_from([math.inf, 12000.0, 20000.0])))
    else:
        pt = dict(cls=ICE, **LMP3_ICE, torque_factor=draw(st.floats(0.4, 1.5)))
    tyre = dict(frr=draw(st.floats(0.0, 0.03)), fz0=mass * G / 4 * draw(st.floats(0.7, 1.4)),
                pdx1=draw(st.floats(0.9, 2.0)), pdx2=draw(st.floats(-0.2, 0.05)),
                pdy1=draw(st.floats(0.9, 2.0)), pdy2=draw(st.floats(-0.2, 0.05)))
    aero = dict(cda=draw(st.floats(0.2, 1.5)), cla=draw(st.floats(-0.5, 4.0)))
    return dict(mass=mass, rotating_mass=draw(st.floats(0.0, 50.0)), pt=pt, tyre=tyre,
                aero=aero)


def _vehicle(p):
    pt = dict(p["pt"])
    cls = pt.pop("cls")
    return Vehicle(mass=p["mass"], rotating_mass=p["rotating_mass"], aero=Aero(**p["aero"]),
                   tyre=Tyre(**p["tyre"]), powertrain=cls(**pt))


def _build(spec, params):
    """Track and car, or None where either is a proper OlapError."""
    try:
        return Track.from_points(**spec), _vehicle(params)
    except olap.OlapError:
        return None


@SETTINGS
@given(spec=point_tracks(), params=car_params())
def test_random_point_tracks_and_cars(spec, params):
    built = _build(spec, params)
    if built is None:
        return
    track, car = built
    assert track.closed and np.all(np.isfinite(track.kappa))
    assert np.all(track.w_left > 0) and np.all(track.w_right > 0)
    assert abs(abs(track.heading[-1] - track.heading[0]) - 2 * math.pi) < 1e-6
    assert "crossings" not in track.info  # a star-shaped curve never crosses itself
    try:
        lap = olap.solve_qss(track, car)
    except olap.OlapError:
        return
    assert lap.status in ("ok", "not_periodic", "stalled")
    assert lap.success == (lap.status == "ok")
    if not lap.success:
        return
    v = lap.v
    assert np.all(np.isfinite(v)) and np.all(v > 0)
    assert np.all(v <= lap.channels["v_apex_mps"] + 1e-9)
    assert np.all(v <= car.speed_cap + 1e-9)
    ds = np.diff(track.s)
    assert lap.time == np.float64(lap.t[-1])
    assert math.isclose(lap.time, float(np.sum(2.0 * ds / (v[:-1] + v[1:]))), rel_tol=1e-9)
    assert v[-1] == v[0]  # a closed lap is periodic
    # every segment within the car's grip and drive envelope, the OCP's rows, to round-off
    usage, drive = segment_usage(lap, track, car)
    assert usage.max() <= 1 + LIMIT_TOL and drive.max() <= 1 + LIMIT_TOL


@SETTINGS
@given(spec=point_tracks(), dx=st.floats(-6e6, 6e6), dy=st.floats(-6e6, 6e6))
def test_translation_changes_nothing(spec, dx, dy):
    """Coordinates far from the origin (UTM: ~5e6 m) are recentred before the fit. Interpolating
    (smoothing = 0, no elevation), the fit is a continuous function of the points: the same
    track and lap to round-off. (A smoothing fit on sparse points is not: see the xfail.)"""
    spec = dict(spec, smoothing=0.0, z=None)  # the elevation fit smooths: see the xfail
    try:
        here = Track.from_points(**spec)
    except olap.OlapError:
        return
    far = Track.from_points(**dict(spec, x=spec["x"] + dx, y=spec["y"] + dy))
    assert far.n_segments == here.n_segments
    assert math.isclose(far.length, here.length, rel_tol=1e-9)
    scale = np.abs(here.kappa).max()
    np.testing.assert_allclose(far.kappa, here.kappa, rtol=0, atol=1e-6 * scale)
    np.testing.assert_allclose(far.x - dx, here.x, rtol=0, atol=1e-6)
    car = Vehicle()
    t0, t1 = olap.solve_qss(here, car).time, olap.solve_qss(far, car).time
    assert math.isclose(t0, t1, rel_tol=1e-6)


KNOT_FLIP_BUG = (
    "olap/track/geometry.py Track.from_points fits point data with scipy splprep(s = m smoothing^2), "
    "whose FITPACK knot selection is discontinuous in the data: on a sparse point set (30 points "
    "here) a round-off-level change of the recentred coordinates (translating by 5.2e6 m) flips "
    "the number of knots and moves the QSS lap by ~2 % at smoothing = 2 m (up to 4e-4 at the "
    "0.5 m default in random examples); on the 25 real circuits (hundreds of knots) the change "
    "is < 1e-10. The elevation fit (splrep, s = m 0.05^2) flips the same way, even with "
    "smoothing = 0 for x, y: a grade change of 1.3e-3 rad, 5e-5 of the lap, seen. Expected: a "
    "fit that depends continuously on the points (e.g. a penalised spline on a fixed knot grid)")


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=KNOT_FLIP_BUG)
def test_smoothing_fit_is_stable_under_translation():
    t = np.linspace(0.0, 2 * math.pi, 30, endpoint=False)
    rng = np.random.default_rng(9)
    r = 300.0 * (1 + 0.3 * np.cos(2 * t + rng.uniform(0, 6))
                 + 0.2 * np.cos(4 * t + rng.uniform(0, 6)))
    x, y, w = r * np.cos(t), r * np.sin(t), np.full(t.size, 6.0)
    car = Vehicle()
    here = olap.solve_qss(Track.from_points(x, y, w, w, smoothing=2.0), car).time
    far = olap.solve_qss(Track.from_points(x, y + 5.2e6, w, w, smoothing=2.0), car).time
    assert math.isclose(far, here, rel_tol=1e-6)
