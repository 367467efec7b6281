"""The two-track and dynamic cars on a 3D road (QSS: olap.qss.road's g-g-g-v tables; OCP:
olap.ocp.road_frame through the cars' rows), against closed forms computed here (brentq on
the banked-curve balance, an ODE integration): a banked skidpad with and without downforce, a
crest and a dip of constant normal curvature, a constant slope."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from olap import Track, solve_ocp, solve_qss
from olap.vehicle.aero import Aero
from olap.vehicle.powertrain import Electric, PowerLimited
from olap.vehicle.tyre import Tyre

from conftest import ROOT
from test_road3d_ocp import banked_speed2, _banked_circle, _sloped
from test_two_track import symmetric_car

G = 9.81
MU = 1.2  # the closed forms' flat friction (test_road3d_ocp.MU)
M = 1000.0  # symmetric_car's mass


def _flat_friction_car(cla=0.0):
    """The two-track car that is the point mass (zero CoG height, 50/50 weight and downforce,
    identical tyres) with load-independent friction mu_y = MU, rear drive, a fixed brake
    balance, an electric machine of 60 m/s top speed (the tables stop there); no drag or
    rolling resistance, so a circle is driven at its pure lateral limit."""
    tyre = Tyre(frr=0.0, pdy1=MU, pdy2=0.0, pdx1=1.3, pdx2=0.0)
    return symmetric_car(tyre_front=tyre, tyre_rear=tyre, aero=Aero(cda=0.0, cla=cla),
                         driven="rear", brake_front_fraction=0.5,
                         powertrain=Electric(max_rpm=60.0 / 0.33 * 9.0 * 60 / (2 * math.pi)))


@pytest.mark.parametrize("cla", [0.0, 3.0])
def test_two_track_banked_skidpad(cla):
    """A left-hand circle (R = 100 m) banked 15 deg toward its centre: the banked curve's
    speed (brentq). QSS: the envelope tables' interpolation (in (v, ay) and, on a 3D road,
    linear in gz between levels 0.1 g apart), 2.7e-6 measured (the flat symmetric car's QSS
    agrees with its point mass to 2.4e-6, tests/test_two_track_solvers.py): 1e-5. OCP: its
    rows are exact, the lateral limit an active row met to IPOPT's tolerance: 2.6e-8
    measured, 1e-7 allowed."""
    tr = _banked_circle(-15.0)
    car = _flat_friction_car(cla)
    v = math.sqrt(banked_speed2(100.0, math.radians(15.0), 0.5 * 1.2 * cla, m=M))
    qss = solve_qss(tr, car)
    np.testing.assert_allclose(qss.v, v, rtol=1e-5)
    ocp = solve_ocp(tr, car)
    assert ocp.success, ocp.message
    np.testing.assert_allclose(ocp.v, v, rtol=1e-7)
    a = math.radians(15.0)  # the wheels' loads add up to m (g cos a + v^2 sin a / R) + k v^2
    fz = sum(ocp.channels[f"fz_{p}_N"] for p in ("fr", "fl", "rr", "rl"))
    np.testing.assert_allclose(fz, M * (G * math.cos(a) + v * v * math.sin(a) / 100.0)
                               + 0.5 * 1.2 * cla * v * v, rtol=1e-7)


@pytest.mark.parametrize("kn", [-1.0 / 400.0, 1.0 / 400.0])
def test_two_track_crest_and_dip(kn):
    """A circle of radius 100 m over a crest or through a dip of constant normal curvature,
    with downforce: v^2 = mu g / (1 / R - mu kappa_n - mu k / m) on both solvers (tolerances
    as the banked skidpad's)."""
    car = _flat_friction_car(2.0)
    k = 0.5 * 1.2 * 2.0
    tr = _banked_circle(0.0, normal_curvature=kn)
    v = math.sqrt(MU * G / (1.0 / 100.0 - MU * kn - MU * k / M))
    np.testing.assert_allclose(solve_qss(tr, car).v, v, rtol=1e-5)
    ocp = solve_ocp(tr, car)
    assert ocp.success, ocp.message
    np.testing.assert_allclose(ocp.v, v, rtol=1e-7)


def _slope_ode(theta, car, k, mux, rear, h_over_l, length):
    """The speed of a standing start up a constant slope theta, v dv/ds = (F - kd v^2 - c) /
    M, the tyres' drive F = min(F_drive(v), mu_x Z_rear) with Z_rear = rear (m g cos theta +
    k v^2) + F h / L (the rear axle's share of the weight and downforce and the longitudinal
    load transfer; mu_x load-independent), DOP853 to 1e-12."""
    kd, c = car.resistance_coeffs(theta)
    m = car.mass

    def rhs(s, y):
        v = math.sqrt(max(y[0], 1e-12))
        grip = mux * rear * (m * G * math.cos(theta) + k * y[0]) / (1.0 - mux * h_over_l)
        force = min(float(car.drive_force(v)), grip)
        return [2.0 * (force - kd * y[0] - c) / car.mass_long]

    return solve_ivp(rhs, (0.0, length), [0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                     dense_output=True)


def test_two_track_constant_slope_against_ode():
    """A standing start up a 6 deg slope, the flat-friction car with drag, rear drive (its
    rear axle's load: half of m g cos theta + k v^2, no transfer at zero CoG height): QSS and
    OCP against the ODE beyond the first 20 m (the point mass's test, tests/test_road3d_qss.py:
    2e-5 at 0.5 m; the envelope tables' interpolation adds < 1e-5 here: 3e-5 for the QSS)."""
    theta = math.radians(6.0)
    car = replace(_flat_friction_car(2.0), aero=Aero(cda=0.8, cla=2.0))
    tr = _sloped(theta)
    sol = _slope_ode(theta, car, 0.5 * 1.2 * 2.0, 1.3, 0.5, 0.0, tr.length)
    far = tr.s > 20.0
    ref = np.sqrt(sol.sol(tr.s[far])[0])
    np.testing.assert_allclose(solve_qss(tr, car).v[far], ref, rtol=3e-5)
    ocp = solve_ocp(tr, car)
    assert ocp.success, ocp.message
    np.testing.assert_allclose(ocp.v[far], ref, rtol=2e-5)


@pytest.fixture(scope="module")
def dynamic_car():
    """The LMP3 dynamic car with load-independent friction (pdx2 = pdy2 = 0) on both axles and
    a constant-power powertrain (310 kW at the wheels: the ODE's drive force P / v exactly;
    an engine's gears make the OCP's envelope, at a segment's mean speed, lift between them)."""
    from olap.vehicle import load_vehicle

    car = load_vehicle(ROOT / "problems" / "vehicles" / "lmp3_dynamic.toml")
    tyres = {k: replace(getattr(car, k), pdx2=0.0, pdy2=0.0)
             for k in ("tyre_front", "tyre_rear")}
    return replace(car, powertrain=PowerLimited(310000.0), **tyres)


def test_dynamic_constant_slope_against_ode(dynamic_car):
    """The dynamic car straight up a 6 deg slope (no slip angles on a straight: its balances
    are the ODE's): the speed against the ODE with its rear axle's load, weight and downforce
    shares and the load transfer F h / L (mu_x load-independent: F = mu_x Z_rear in closed
    form), beyond the first 20 m; 2e-5 as the point mass's (its segments' forces at their
    midpoints, the same second order)."""
    car = dynamic_car
    theta = math.radians(6.0)
    tr = _sloped(theta, length=200.0)
    ch = car.chassis
    rear = 1.0 - ch.front_weight_fraction
    k = 0.5 * car.aero.rho * car.aero.cla
    mux = float(car.tyre_rear.pdx1) * float(car.tyre_rear.lambda_mux)
    kd, c = car.resistance_coeffs(theta)

    def rhs(s, y):
        v = math.sqrt(max(y[0], 1e-12))
        z = rear * car.mass * G * math.cos(theta) + (1.0 - car.aero_front_fraction) * k * y[0]
        grip = mux * z / (1.0 - mux * ch.cog_height / ch.wheelbase)
        force = min(float(car.drive_force(v)), grip)
        return [2.0 * (force - kd * y[0] - c) / car.mass_long]

    sol = solve_ivp(rhs, (0.0, tr.length), [0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    lap = solve_ocp(tr, car)
    assert lap.success, lap.message
    far = tr.s > 20.0
    np.testing.assert_allclose(lap.v[far], np.sqrt(sol.sol(tr.s[far])[0]), rtol=2e-5)


@pytest.mark.parametrize("bank_deg, kn", [(-10.0, 0.0), (0.0, -1 / 400.0), (0.0, 1 / 400.0)])
def test_dynamic_banked_skidpad_crest_and_dip_stiff_tyre_limit(dynamic_car, bank_deg, kn):
    """A circle of 100 m banked 10 deg toward its centre, or over a crest / through a dip,
    the dynamic car made the closed forms' car (zero CoG height, 50/50 weight and downforce,
    flat friction MU, no drag or rolling resistance) with stiff tyres (Magic Formula b = 100:
    the slip angles, and the cornering drag the drive must make up inside the ellipse, ~10x
    smaller than the LMP3's): its speed is the closed form's less what that drag costs, never
    more: measured -4.3e-4, -2.6e-4, -5.7e-4 of it (with b = 10: -1.1e-2 .. -0.6e-2); within
    [-1e-3, 1e-7] allowed."""
    car = dynamic_car
    tyre = replace(car.tyre_front, frr=0.0, pdy1=MU, pdy2=0.0, pdx1=1.3, pdx2=0.0,
                   lambda_muy=1.0, lambda_mux=1.0)
    car = replace(car, tyre_front=tyre, tyre_rear=tyre, aero=Aero(cda=0.0, cla=3.0),
                  chassis=replace(car.chassis, cog_height=0.0, front_weight_fraction=0.5),
                  front_downforce_fraction=0.5, mf_front=replace(car.mf_front, b=100.0),
                  mf_rear=replace(car.mf_rear, b=100.0))
    k = 0.5 * 1.2 * 3.0
    if kn == 0.0:
        v2 = banked_speed2(100.0, math.radians(-bank_deg), k, m=car.mass)
    else:
        v2 = MU * G / (1.0 / 100.0 - MU * kn - MU * k / car.mass)
    lap = solve_ocp(_banked_circle(bank_deg, normal_curvature=kn, width=12.0), car)
    assert lap.success, lap.message
    err = lap.v / math.sqrt(v2) - 1.0
    assert np.all(err <= 1e-7) and np.all(err >= -1e-3)


def test_dynamic_warm_start_over_a_crest_and_on_a_banked_bend():
    """The dynamic car's warm-start states on a 3D road (``ocp_node_guess``): the yaw rate is
    the path's, r = ay_path / v exactly (the sideslip row's steady state; the tyres' ay_tyre
    carries banking's gravity), and where the apparent vertical acceleration gz (without the
    downforce) is below GZ_GUESS_FLOOR, 0 or negative over a crest at speed, the states are
    those at the floor: finite and inside their bounds (at the car of mass m gz / g the lateral
    limit was meaningless there and the states sat at their bounds: Catalunya 3D, 128 IPOPT
    iterations against 39). Exact: the same arithmetic."""
    from olap.vehicle import load_vehicle
    from olap.vehicle.dynamic.rows import BETA_MAX, GZ_GUESS_FLOOR, YAW_RATE_MAX

    car = load_vehicle(ROOT / "problems" / "vehicles" / "f1_limebeer2014.toml")
    v = np.full(4, 85.0)
    ay_tyre = np.array([-20.0, -5.0, 5.0, 20.0])
    ay_path = ay_tyre - np.array([0.9, -0.9, 0.9, 0.0])  # banking's gravity gy taken off
    gz = np.array([-3.65, 0.0, 0.5, 12.0])
    out = car.ocp_node_guess(None, v, ay_tyre, None, gz=gz, ay_path=ay_path)
    np.testing.assert_array_equal(out["r"], ay_path / v)
    floor = car.ocp_node_guess(None, v, ay_tyre, None, gz=np.maximum(gz, GZ_GUESS_FLOOR),
                               ay_path=ay_path)
    for key in ("beta", "r", "delta"):
        np.testing.assert_array_equal(out[key], floor[key])
    assert np.all(np.isfinite(out["beta"])) and np.all(np.abs(out["beta"]) < BETA_MAX)
    assert np.all(np.abs(out["r"]) < YAW_RATE_MAX)
    assert np.all(np.abs(out["delta"]) < car.steering.max_angle)
    flat = car.ocp_node_guess(None, v, ay_tyre, None)  # a flat road's guess: r = ay / v
    np.testing.assert_array_equal(flat["r"], ay_tyre / v)


def test_a_3d_road_starts_ipopt_multipliers_at_zero():
    """A 3D road's NLP is built with ``ROAD_IPOPT`` over its line's options (the rows' first
    multipliers 0, not IPOPT's least-squares estimate: docs/performance.md, "A 3D road"); a
    flat road's keeps its line's options alone (its solves as before the 3D road)."""
    from olap.ocp import LapOCP
    from olap.ocp.ipopt import LINE_IPOPT, ROAD_IPOPT
    from olap.vehicle import load_vehicle

    car = load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")
    road = _banked_circle(8.0, ds=5.0)
    flat = Track.from_segments([{"type": "arc", "length": 2 * math.pi * 100.0, "radius": 100.0,
                                 "direction": "left"}], ds=5.0, width=10.0)
    assert road.is_3d and not flat.is_3d
    assert LapOCP(road, car).nlp.ipopt_defaults == {**LINE_IPOPT["fixed"], **ROAD_IPOPT}
    assert LapOCP(flat, car, line="free").nlp.ipopt_defaults == LINE_IPOPT["free"]
