"""The point mass's QSS on a 3D road (olap.qss.road) against closed forms: a banked skidpad
(with and without downforce), a crest and a dip of constant normal curvature, a constant
slope against an ODE integration; and the models that cannot drive a 3D road yet."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from olap import Track, Vehicle, solve_qss
from olap.errors import SolverError, VehicleError
from olap.qss.road import road_grip, road_usage
from olap.vehicle.aero import Aero
from olap.vehicle.tyre import Tyre

G = 9.81
MU = 1.2


def _car(cla=0.0, pdy2=0.0, cda=0.0, frr=0.0, pdx2=0.0):
    """A point mass of constant friction (pdx2 = pdy2 = 0: mu independent of the load) unless
    asked; no drag or rolling resistance unless asked, so that a circle is driven at its apex
    speed (no grip is left there to overcome a resistance)."""
    return Vehicle(mass=800.0, aero=Aero(cda=cda, cla=cla),
                   tyre=Tyre(frr=frr, pdy1=MU, pdy2=pdy2, pdx1=1.3, pdx2=pdx2))


def _banked_circle(bank_deg, R=100.0, ds=2.0, normal_curvature=0.0):
    arc = {"type": "arc", "length": 2 * math.pi * R, "radius": R, "direction": "left",
           "banking": bank_deg, "normal_curvature": normal_curvature}
    return Track.from_segments([arc], ds=ds)


@pytest.mark.parametrize("use_numba", [False, True])
@pytest.mark.parametrize("bank_deg", [-20.0, -8.0, 15.0])
def test_banked_skidpad(bank_deg, use_numba):
    """A left-hand circle of horizontal radius R banked by phi (< 0: outer edge up, the good
    side; > 0 the wrong side): v^2 = g R (sin a + mu cos a) / (cos a - mu sin a), a = -phi
    (the classic banked curve with friction). The QSS drives the apex speed, found by
    bisection to 1e-13 of v^2 on its feasible side: 1e-12 relative; the normal load is
    m (g cos a + v^2 sin a / R) and the friction ellipse is used to 1e-12."""
    tr = _banked_circle(bank_deg)
    lap = solve_qss(tr, _car(), use_numba=use_numba)
    a = math.radians(-bank_deg)
    v2 = G * 100.0 * (math.sin(a) + MU * math.cos(a)) / (math.cos(a) - MU * math.sin(a))
    np.testing.assert_allclose(lap.v, math.sqrt(v2), rtol=1e-12)
    np.testing.assert_allclose(lap.fz, 800.0 * (G * math.cos(a) + v2 * math.sin(a) / 100.0),
                               rtol=1e-12)
    np.testing.assert_allclose(lap.channels["usage"], 1.0, atol=1e-12)


def test_banked_skidpad_with_downforce():
    """With downforce k v^2 (k = 1/2 rho cla) and constant mu, the banked balance stays
    closed-form: v^2 = g (sin a + mu cos a) / ((cos a - mu sin a) / R - mu k / m)."""
    car = _car(cla=3.0)
    k, m, a, R = 0.5 * 1.2 * 3.0, 800.0, math.radians(12.0), 100.0
    lap = solve_qss(_banked_circle(-12.0), car)
    v2 = G * (math.sin(a) + MU * math.cos(a)) / ((math.cos(a) - MU * math.sin(a)) / R
                                                   - MU * k / m)
    np.testing.assert_allclose(lap.v, math.sqrt(v2), rtol=1e-12)


def test_banked_skidpad_load_dependent_friction():
    """With downforce and friction falling with load (pdy2 < 0, the seed paper's tyre), no
    closed form: the speed where the lateral balance meets mu_y(Fz) Fz, found by a fixed-point
    iteration of the balance written with the tyre's own mu_y (Tyre.mu_y, not the QSS's
    quadratic coefficients): v^2 = (mu_y(Fz) Fz / m + g sin a) R / cos a,
    Fz = m (g cos a + v^2 sin a / R) + k v^2; converged to 1e-15. The QSS within 1e-12."""
    car = _car(cla=2.0, pdy2=-0.15)
    k, m, a, R = 0.5 * 1.2 * 2.0, 800.0, math.radians(10.0), 100.0
    v2 = 500.0
    for _ in range(200):
        fz = m * (G * math.cos(a) + v2 * math.sin(a) / R) + k * v2
        new = (float(car.tyre.mu_y(fz)) * fz / m + G * math.sin(a)) * R / math.cos(a)
        if abs(new - v2) <= 1e-15 * v2:
            break
        v2 = new
    lap = solve_qss(_banked_circle(-10.0), car)
    np.testing.assert_allclose(lap.v, math.sqrt(v2), rtol=1e-12)


@pytest.mark.parametrize("kn", [-1.0 / 400.0, 1.0 / 400.0])
def test_crest_and_dip(kn):
    """A circle of radius R over a crest (kappa_n < 0) or through a dip (> 0) of constant
    normal curvature: Fz = m (g + v^2 kappa_n) + k v^2 and the top cornering speed
    v^2 = mu g / (1 / R - mu kappa_n - mu k / m): slower over the crest, faster in the dip;
    1e-12 as the skidpad."""
    car = _car(cla=2.0)
    k, m, R = 0.5 * 1.2 * 2.0, 800.0, 100.0
    lap = solve_qss(_banked_circle(0.0, normal_curvature=kn), car)
    v2 = MU * G / (1.0 / R - MU * kn - MU * k / m)
    np.testing.assert_allclose(lap.v, math.sqrt(v2), rtol=1e-12)
    np.testing.assert_allclose(lap.fz, m * (G + v2 * kn) + k * v2, rtol=1e-12)
    flat = solve_qss(Track.circle(R, ds=2.0), car)
    assert (lap.v[0] < flat.v[0]) == (kn < 0)


def test_crest_unloads_a_straight():
    """A straight sprint over a crest of radius 400 m: the load there is m (g - v^2 / 400)
    + k v^2 at the lap's speed (the QSS's ``fz``), less than on the flat."""
    car = _car(cla=2.0, cda=0.8, frr=0.01)
    tr = Track.from_segments([{"type": "straight", "length": 150.0},
                              {"type": "straight", "length": 40.0,
                               "normal_curvature": -1 / 400},
                              {"type": "straight", "length": 100.0}], closed=False, ds=1.0)
    lap = solve_qss(tr, car)
    on = tr.kappa_n < 0
    np.testing.assert_allclose(lap.fz[on], 800.0 * (G - lap.v[on] ** 2 / 400.0)
                               + 1.2 * lap.v[on] ** 2, rtol=1e-12)
    assert np.all(lap.fz[on] < car.normal_load(lap.v[on]))


def _sloped(theta, length=300.0, ds=0.5):
    tr = Track.straight(length, ds=ds, grade=theta)
    zero = np.zeros_like(tr.s)
    return replace(tr, banking=zero, kappa_n=zero, torsion=zero)


def test_constant_slope_against_ode():
    """A standing start up a constant 6 deg slope on a 3D road: the QSS's speed against the
    ODE M v dv/ds = min(F_drive(v), Fx_max(Fz)) - kd v^2 - m g (frr cos theta + sin theta),
    Fz = m g cos theta + k v^2 (the slope's gravity along the road, its cosine in the load),
    integrated by scipy's DOP853 to 1e-12. Beyond the first 20 m (v ~ sqrt(s) at the
    standing start, where no scheme in s is second order) the QSS converges at second order
    (measured max relative error 2.1e-5, 5.5e-6, 1.3e-6 at ds = 1, 0.5, 0.25 m): at 0.5 m the
    tolerance 2e-5 is ~4x the measured error."""
    from scipy.integrate import solve_ivp

    theta = math.radians(6.0)
    car = _car(cla=2.0, cda=0.8, frr=0.012, pdx2=-0.1)
    tr = _sloped(theta)
    lap = solve_qss(tr, car)
    kd, c = car.resistance_coeffs(theta)
    k, cx0, cx1 = car.road_grip_coeffs()[:3]
    me = car.mass_long

    def rhs(s, y):
        v = math.sqrt(max(y[0], 1e-12))
        fz = car.mass * G * math.cos(theta) + k * y[0]
        force = min(float(car.drive_force(v)), cx0 * fz + cx1 * fz * fz)
        return [2.0 * (force - kd * y[0] - c) / me]

    sol = solve_ivp(rhs, (0.0, tr.length), [0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    far = tr.s > 20.0
    ref = np.sqrt(sol.sol(tr.s[far])[0])
    np.testing.assert_allclose(lap.v[far], ref, rtol=2e-5)


def test_flat_3d_road_is_the_flat_lap():
    """A 3D road of zero banking and normal curvature drives the flat road's lap, but for the
    slope's cosine in the load (none here): the same speeds to 1e-6 relative (the flat
    kernel's speed tables, every 0.05 m/s from below, against the road grip's exact
    ellipse)."""
    car = Vehicle()
    circle = Track.circle(60.0, ds=2.0)
    zero = np.zeros_like(circle.s)
    road = replace(circle, banking=zero, kappa_n=zero, torsion=zero)
    assert road.is_3d
    np.testing.assert_allclose(solve_qss(road, car).v, solve_qss(circle, car).v, rtol=1e-6)


def test_a_model_without_a_3d_grip_refuses_a_3d_road():
    """A model with no 3D grip (``VehicleBase.qss_road_grip``, the default) is one clear
    VehicleError on a 3D road, never the flat road's grip."""
    import types

    from olap.vehicle.base import VehicleBase

    tr = _banked_circle(-10.0)
    car = _car()
    object.__setattr__(car, "qss_road_grip", types.MethodType(VehicleBase.qss_road_grip, car))
    with pytest.raises(VehicleError, match="3D road .* not yet supported for the point_mass"):
        solve_qss(tr, car)


def test_banking_beyond_friction_at_standstill():
    """Banking steeper than the friction angle (tan 45 deg = 1 > mu = 0.8): the car slides
    down at rest; the QSS says where, one line."""
    car = Vehicle(mass=800.0, tyre=Tyre(pdy1=0.8, pdy2=0.0))
    with pytest.raises(SolverError, match=r"at s = 0 m the car slides off the road"):
        solve_qss(_banked_circle(-44.0), car)


def test_ocp_refuses_a_3d_road_for_a_car_without_road_frame_rows():
    """A lap of a solver that does not drive a 3D road is one SolverError, never a flat road's
    lap on a banked track; the OCP refuses a car whose rows do not read the road frame
    (``road_frame`` false) before it builds anything."""
    from olap.lap import make_lap
    from olap.ocp import solve_ocp

    tr = _banked_circle(-10.0)
    with pytest.raises(SolverError, match="3D road .* not yet supported by the replay solver"):
        make_lap(tr, _car(), np.full(len(tr.s), 30.0), method="replay")
    car = _car()
    object.__setattr__(car, "road_frame", False)  # a car whose rows ignore the road frame
    with pytest.raises(SolverError, match="3D road .* not yet supported by the OCP"):
        solve_ocp(tr, car)


def test_catalunya_3d_compiled_and_python_kernels_agree():
    """fastest-lap's Catalunya, a point mass: the compiled and pure-Python kernels drive the
    same 3D lap (the same functions; ~1e-12 allowed as on flat tracks), every node within its
    lateral limit at the road's load ((Fy / Fy_max)^2 <= 1 + 1e-12), and the 3D road differs
    from its flat twin."""
    from conftest import ROOT, shared_file
    from olap.vehicle import load_vehicle

    path = shared_file("tracks/fastest-lap/catalunya_3d.xml")
    car = load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")
    tr = Track.from_xml(path, ds=4.0)
    a, b = solve_qss(tr, car, use_numba=True), solve_qss(tr, car, use_numba=False)
    np.testing.assert_allclose(a.v, b.v, rtol=1e-12)
    lateral = road_usage(road_grip(car, tr, len(tr.s)), a.v, 0.0)
    assert lateral.max() <= 1.0 + 1e-12 and lateral.max() > 0.99
    flat = solve_qss(Track.from_xml(path, ds=4.0, flatten=True), car)
    assert abs(a.time - flat.time) > 0.1
