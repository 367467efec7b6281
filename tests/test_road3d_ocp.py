"""The OCP on a 3D road (olap.ocp.road_frame) against closed forms, the references computed
here independently of olap (scipy's brentq on the banked-curve balance, an ODE integration):
a banked skidpad with and without downforce (fixed and free line), a crest and a dip of
constant normal curvature, a constant slope; a flat track's NLP unchanged by the 3D road."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from olap import Track, Vehicle, solve_qss
from olap.ocp import LapOCP, solve_ocp
from olap.vehicle.aero import Aero
from olap.vehicle.powertrain import PowerLimited
from olap.vehicle.tyre import Tyre

G = 9.81
MU = 1.2
M = 800.0
RHO = 1.2


def _car(cla=0.0, cda=0.0, frr=0.0, pdx2=0.0, width=2.0):
    """A point mass of constant friction (mu independent of the load: the closed forms'
    flat-friction car), no drag or rolling resistance unless asked (a circle is then driven at
    its apex speed with no force along the path)."""
    return Vehicle(mass=M, width=width, aero=Aero(cda=cda, cla=cla, rho=RHO),
                   tyre=Tyre(frr=frr, pdy1=MU, pdy2=0.0, pdx1=1.3, pdx2=pdx2),
                   powertrain=PowerLimited(400000.0))


def _banked_circle(bank_deg, R=100.0, ds=2.0, normal_curvature=0.0, width=10.0):
    arc = {"type": "arc", "length": 2 * math.pi * R, "radius": R, "direction": "left",
           "banking": bank_deg, "normal_curvature": normal_curvature}
    return Track.from_segments([arc], ds=ds, width=width)


def banked_speed2(R, a, k=0.0, m=M):
    """v^2 of the banked curve of horizontal radius R [m], banked by a [rad] toward its
    centre, mass m [kg], flat friction MU, downforce k v^2: the root of the balance along and across the
    road, m v^2 / R (cos a - MU sin a) - MU k v^2 = m g (sin a + MU cos a) (the textbook
    v^2 = g R (sin a + mu cos a) / (cos a - mu sin a) at k = 0), by brentq."""
    def f(w):
        return m * w / R * (math.cos(a) - MU * math.sin(a)) - MU * k * w \
            - m * G * (math.sin(a) + MU * math.cos(a))

    return brentq(f, 0.0, 1e5, xtol=1e-14, rtol=1e-15)


@pytest.mark.parametrize("cla", [0.0, 3.0])
@pytest.mark.parametrize("bank_deg", [-15.0, 8.0])
def test_banked_skidpad_fixed_line(bank_deg, cla):
    """A left-hand circle banked toward its centre (phi < 0) or away (> 0): the fixed-line
    OCP drives the banked curve's speed. The lateral limit is an active row of the NLP, met to
    IPOPT's tolerance: 1e-8 relative as on the flat skidpad (tests/test_ocp.py), the QSS's
    speed (the same balance, bisected to 1e-12) to the same."""
    tr = _banked_circle(bank_deg)
    car = _car(cla=cla)
    lap = solve_ocp(tr, car)
    assert lap.success, lap.message
    v2 = banked_speed2(100.0, math.radians(-bank_deg), 0.5 * RHO * cla)
    np.testing.assert_allclose(lap.v, math.sqrt(v2), rtol=1e-8)
    np.testing.assert_allclose(lap.v, solve_qss(tr, car).v, rtol=1e-8)
    a = math.radians(-bank_deg)  # the load: m (g cos a + v^2 sin a / R) + k v^2, the channel's
    np.testing.assert_allclose(lap.fz, M * (G * math.cos(a) + v2 * math.sin(a) / 100.0)
                               + 0.5 * RHO * cla * v2, rtol=1e-7)
    np.testing.assert_allclose(lap.channels["usage"], 1.0, atol=1e-7)


@pytest.mark.parametrize("cla", [0.0, 3.0])
def test_banked_skidpad_free_line_takes_the_inside(cla):
    """The free line on a banked circle (centre line radius 100 m, 12 deg toward the centre,
    10 m wide, a car 2 m wide): lap time grows with the radius (sqrt(R') without downforce,
    faster still with it), so the optimum hugs the inner edge, n = 4 m, a circle of
    horizontal radius R' = R - n cos(phi) on the same cone (the ribbon's geometry at the
    offset: in-plane curvature cos(phi) / R', normal -sin(phi) / R'), at the banked curve's
    speed of R'. The offset is a bound held to IPOPT's bound push (within 5e-5 m on the flat
    circle, tests/test_ocp.py; 8.6e-5 m measured here with downforce, whose flatter time
    gradient in R' lets the barrier hold the line further off: 2e-4 m allowed); the speed the
    banked curve's at the lap's own offset to 1e-6 (the flat circle's tolerance: IPOPT's)."""
    phi = math.radians(-12.0)
    tr = _banked_circle(-12.0, ds=1.0)
    car = _car(cla=cla)
    lap = solve_ocp(tr, car, line="free")
    assert lap.success, lap.message
    np.testing.assert_allclose(lap.n, 5.0 - 1.0, atol=2e-4)
    r_in = 100.0 - float(np.mean(lap.n)) * math.cos(phi)
    v2 = banked_speed2(r_in, -phi, 0.5 * RHO * cla)
    np.testing.assert_allclose(lap.v, math.sqrt(v2), rtol=1e-6)


@pytest.mark.parametrize("kn", [-1.0 / 400.0, 1.0 / 400.0])
def test_crest_and_dip(kn):
    """A circle of radius R over a crest (kappa_n < 0) or through a dip (> 0) of constant
    normal curvature, with downforce: Fz = m (g + v^2 kappa_n) + k v^2 and the top cornering
    speed v^2 = mu g / (1 / R - mu kappa_n - mu k / m), the OCP's on both lines (fixed: 1e-8,
    the skidpad's; free: the line at the inner edge, within 2e-4 m as on the banked circle,
    at R' = R - n, whose normal curvature is kappa_n / (1 - n / R) (a surface of revolution's
    ring: the ribbon's geometry), 1e-6 as there)."""
    car = _car(cla=2.0)
    k, R = 0.5 * RHO * 2.0, 100.0
    tr = _banked_circle(0.0, normal_curvature=kn)
    lap = solve_ocp(tr, car)
    assert lap.success, lap.message
    v2 = MU * G / (1.0 / R - MU * kn - MU * k / M)
    np.testing.assert_allclose(lap.v, math.sqrt(v2), rtol=1e-8)
    np.testing.assert_allclose(lap.fz, M * (G + v2 * kn) + k * v2, rtol=1e-7)
    free = solve_ocp(_banked_circle(0.0, normal_curvature=kn, ds=1.0), car, line="free")
    assert free.success, free.message
    np.testing.assert_allclose(free.n, 4.0, atol=2e-4)
    r_in = R - float(np.mean(free.n))
    v2 = MU * G / (1.0 / r_in - MU * kn * R / r_in - MU * k / M)
    np.testing.assert_allclose(free.v, math.sqrt(v2), rtol=1e-6)


def _sloped(theta, length=300.0, ds=0.5):
    tr = Track.straight(length, ds=ds, grade=theta)
    zero = np.zeros_like(tr.s)
    return replace(tr, banking=zero, kappa_n=zero, torsion=zero)


def test_constant_slope_against_ode():
    """A standing start up a constant 6 deg slope on a 3D road, fixed line: the OCP's speed
    against the ODE M v dv/ds = min(F_drive(v), Fx_max(Fz)) - kd v^2 - m g (frr cos theta +
    sin theta), Fz = m g cos theta + k v^2 (DOP853 to 1e-12), beyond the first 20 m (v ~
    sqrt(s) at the standing start). The OCP's segments are the QSS's (constant force, v^2
    linear in s, the grip's trapezoidal mean; the power limit at the segment's mean speed):
    the QSS's tolerance 2e-5 at 0.5 m (tests/test_road3d_qss.py, ~4x its measured error)."""
    from scipy.integrate import solve_ivp

    theta = math.radians(6.0)
    car = _car(cla=2.0, cda=0.8, frr=0.012, pdx2=-0.1)
    tr = _sloped(theta)
    lap = solve_ocp(tr, car)
    assert lap.success, lap.message
    kd, c = car.resistance_coeffs(theta)
    k, cx0, cx1 = car.road_grip_coeffs()[:3]

    def rhs(s, y):
        v = math.sqrt(max(y[0], 1e-12))
        fz = M * G * math.cos(theta) + k * y[0]
        force = min(float(car.drive_force(v)), cx0 * fz + cx1 * fz * fz)
        return [2.0 * (force - kd * y[0] - c) / car.mass_long]

    sol = solve_ivp(rhs, (0.0, tr.length), [0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    far = tr.s > 20.0
    np.testing.assert_allclose(lap.v[far], np.sqrt(sol.sol(tr.s[far])[0]), rtol=2e-5)


def test_flat_track_nlp_is_unchanged():
    """On a flat track the 3D road adds nothing to the NLP: the segment's data are DATA alone
    and the point mass's ellipse row is the expression it was before the 3D road
    (friction_usage(v1, a1, m ay1) at the load m g + downforce), the same SX graph; a 3D road
    has the road-frame data."""
    from olap.ocp.layout import DATA
    from olap.ocp.road_frame import ROAD_DATA

    car = _car(cla=2.0)
    for line in ("fixed", "free"):
        nlp = LapOCP(Track.circle(60.0, ds=5.0), car, line=line).nlp
        seg = nlp.segment
        assert seg.d.numel() == len(DATA)
        n1, sym = seg.state.node1, seg.car
        fz = sym.mass * G + 0.5 * sym.aero.rho * sym.aero.cla * n1.v * n1.v
        old = (n1.a / (sym.tyre.mu_x(fz) * fz)) ** 2 + \
            (sym.mass * n1.ay / (sym.tyre.mu_y(fz) * fz)) ** 2
        rows = [str(seg.g[i]) for i in range(seg.g.numel())]
        assert str(old) in rows
        road = LapOCP(_banked_circle(-5.0, ds=5.0), car, line=line).nlp
        assert road.segment.d.numel() == len(DATA) + len(ROAD_DATA)


def test_catalunya_3d_fixed_and_free():
    """fastest-lap's Catalunya (3D), an LMP3 point mass: the fixed-line OCP starts from the
    QSS lap (a feasible point of it on the 3D road as on a flat one) and is not slower than it
    (0.4 % faster at most, as on flat tracks: tests/test_ocp.py), the free line faster still;
    both differ from the flat twin's laps."""
    from conftest import ROOT, shared_file
    from olap.vehicle import load_vehicle

    path = shared_file("tracks/fastest-lap/catalunya_3d.xml")
    car = load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")
    tr = Track.from_xml(path, ds=5.0)
    qss = solve_qss(tr, car)
    fixed = solve_ocp(tr, car)
    assert fixed.success, fixed.message
    assert qss.time * (1 - 0.004) <= fixed.time <= qss.time * (1 + 1e-6)
    free = solve_ocp(tr, car, line="free")
    assert free.success, free.message and free.time < fixed.time
    flat = solve_ocp(Track.from_xml(path, ds=5.0, flatten=True), car, line="free")
    assert abs(free.time - flat.time) > 0.1
    # the free lap's grade (its path's slope, olap.track.road.path_terms) integrates to the
    # elevation of its own points on the ribbon, z + n cos(theta) sin(phi): within 2.2 cm over
    # the lap (measured; the centre line's own 1.9 cm, the file's elevation and pitch fitted
    # apart: test_road3d.py), 5 cm allowed; the closed lap's grade work then ~0
    from olap.lap.energy import lap_segments

    for lap in (fixed, free):
        *_, length, grade, _ = lap_segments(lap)
        rise = np.concatenate([[0.0], np.cumsum(np.sin(grade) * length)])
        z = tr.z + lap.n * np.cos(tr.grade) * np.sin(tr.banking)
        assert np.abs(rise - (z - z[0])).max() < 0.05
