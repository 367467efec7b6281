"""QSS against closed forms and independent integrations of the point-mass equations.

Every reference here is computed independently of olap's own formulas (conftest's ``*_ref``
helpers, scipy root finding and ODE integration), never with ``Vehicle.apex_speed`` or the QSS.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from olap import Track, Vehicle, solve_qss
from olap.ocp import solve_ocp
from olap.vehicle.powertrain import PowerLimited
from olap.vehicle.tyre import Tyre
from olap.vehicle import G, Aero

from conftest import (fz_total, mu_x_ref, mu_y_ref, requires_shared, resistance_ref,
                      shared_file)


def _root(f, lo, hi):
    """brentq on [lo, hi] after checking the bracket (a missing root is a test-setup error)."""
    assert f(lo) < 0 < f(hi), "no sign change: the reference equation has no root here"
    return brentq(f, lo, hi, xtol=1e-14, rtol=1e-14)


# ---------------------------------------------------------------------- 1. skidpad
SKIDPAD_TYRES = {
    "pdy2<0": Tyre(frr=0.0, pdy1=1.7, pdy2=-0.1),
    "pdy2>0": Tyre(frr=0.0, pdy1=1.5, pdy2=0.08),
    "pdy2=0": Tyre(frr=0.0, pdy1=1.6, pdy2=0.0),
    # camber term and scaling factor: mu_y = (pdy1 + pdy2 dfz) / (1 + pdy3 gamma^2) lambda_muy
    "camber": Tyre(frr=0.0, pdy1=1.8, pdy2=-0.15, pdy3=4.0, gamma=0.1, lambda_muy=0.9,
                   fz0=2000.0),
}


def _skidpad_car(tyre, cla, mass=1000.0):
    # no drag and no rolling resistance: the steady state on a circle then needs no
    # longitudinal force, so the QSS speed must be the pure-lateral limit itself
    return Vehicle(mass=mass, aero=Aero(cda=0.0, cla=cla), tyre=tyre,
                   powertrain=PowerLimited(400000.0))


@pytest.mark.parametrize("tyre_name", list(SKIDPAD_TYRES))
@pytest.mark.parametrize("cla", [0.0, 3.3])
@pytest.mark.parametrize("radius", [15.0, 60.0, 150.0])
def test_skidpad_speed_is_root_of_lateral_balance(tyre_name, cla, radius):
    tyre = SKIDPAD_TYRES[tyre_name]
    car = _skidpad_car(tyre, cla)
    rho = car.aero.rho

    def balance(v):  # m v^2 / R - Fy_max(m g + k v^2)
        fz = fz_total(car.mass, rho, cla, v)
        return car.mass * v * v / radius - mu_y_ref(tyre, fz) * fz

    v_ref = _root(balance, 1.0, 140.0)
    assert v_ref < car.speed_cap  # the limit, not the cap, sets the speed
    lap = solve_qss(Track.circle(radius, ds=1.0), car)
    assert lap.success
    # without resistance nothing but round-off separates the QSS from the lateral limit (the
    # apex speed is a closed-form root, held exactly: 4.4e-16 measured over all 24 cases), so
    # 1e-12; ignoring the load sensitivity with downforce moves v by 0.16 / 0.9 / 5.6 % at
    # R = 15 / 60 / 150 m, a per-car instead of per-tyre fz0 by far more
    np.testing.assert_allclose(lap.v, v_ref, rtol=1e-12)


@pytest.mark.parametrize("radius", [10.0, 45.0, 200.0])
def test_skidpad_constant_mu_is_sqrt_mu_g_r(radius):
    mu = 1.45
    car = _skidpad_car(Tyre(frr=0.0, pdy1=mu, pdy2=0.0), cla=0.0, mass=720.0)
    lap = solve_qss(Track.circle(radius, ds=0.5), car)
    # constant mu, no downforce: v = sqrt(mu g R) exactly (bit-exact measured): 1e-12
    np.testing.assert_allclose(lap.v, math.sqrt(mu * G * radius), rtol=1e-12)
    # a_y = mu g: the lateral-acceleration channel agrees (2.2e-16 measured)
    np.testing.assert_allclose(lap.ay, mu * G, rtol=1e-12)


def _steady_circle_speed(car, radius):
    """Steady state on a circle with drag: the lateral demand uses all the grip the
    longitudinal force (= resistance, no acceleration) leaves on the friction ellipse:
    m v^2 / R = Fy_max sqrt(1 - (F_res / Fx_max)^2)."""
    a, t = car.aero, car.tyre

    def balance(v):
        fz = fz_total(car.mass, a.rho, a.cla, v)
        fx = mu_x_ref(t, fz) * fz
        ratio = resistance_ref(car, v) / fx
        return car.mass * v * v / radius - mu_y_ref(t, fz) * fz * math.sqrt(1.0 - ratio ** 2)

    return _root(balance, 1.0, 100.0)


FIXED_POINT_BUG = (
    "olap/qss.py _passes, forward step: the N_FIXED=4 fixed-point iterations of the implicit "
    "step are not a contraction near the lateral limit (d sqrt(1-r^2)/dw is unbounded as r->1); "
    "from the apex cap they 2-cycle (+-0.72 m^2/s^2 about it on R=20 m), end above the cap and "
    "are clamped to it, so the car is held at the pure-lateral apex speed although drag needs "
    "longitudinal grip: friction ellipse exceeded (usage 1.00046), v 0.012 % too high")


@pytest.mark.parametrize("radius", [
    20.0,
    60.0, 150.0])
def test_circle_with_drag_settles_on_the_friction_ellipse(lmp3, radius):
    car = Vehicle(name="lmp3-power", mass=lmp3.mass, aero=lmp3.aero, tyre=lmp3.tyre,
                  powertrain=PowerLimited(310000.0))
    v_ref = _steady_circle_speed(car, radius)
    lap = solve_qss(Track.circle(radius, ds=1.0), car)
    # On a constant circle every segment is identical, so the scheme has no discretisation
    # error; what is left is the linear interpolation of the 0.05 m/s limit tables (1.7e-7
    # relative measured, the worst of the three). 1e-6 separates the steady state from the
    # pure-lateral apex speed (1.2e-4 above it at R = 20 m, 7.6e-4 at 60 m, 5.5e-3 at 150 m)
    # and fails a 1e-6 error in the drag or the grip.
    np.testing.assert_allclose(lap.v, v_ref, rtol=1e-6)


# ---------------------------------------------------------------------- 2. constant power
SPRINT_POWER = 300000.0  # W
SPRINT_LENGTH, SPRINT_START = 1000.0, 10.0  # m, m/s


def _power_sprint(cla, grade=0.0):
    """The constant-power sprint: a 300 kW car with 30 kg of rotating mass, tyre-limited below
    ~22 m/s and power-limited above, and the ODE of its 1000 m sprint from 10 m/s on ``grade``
    (DOP853 to 1e-11): M v dv/ds = min(P / v, Fx_max(v)) - resistance(v, grade), dt/ds = 1/v.
    Returns (car, the ODE's dense solution of (v, t) in s)."""
    tyre = Tyre(pdx1=1.3, pdx2=-0.1)
    car = Vehicle(mass=1000.0, rotating_mass=30.0, aero=Aero(cda=0.8, cla=cla), tyre=tyre,
                  powertrain=PowerLimited(SPRINT_POWER))
    M = car.mass + car.rotating_mass

    def traction(v):
        fz = fz_total(car.mass, car.aero.rho, cla, v)
        return mu_x_ref(tyre, fz) * fz

    # the tyre limits the first part, the power the rest: both regimes count
    assert traction(SPRINT_START) < SPRINT_POWER / SPRINT_START
    assert traction(30.0) > SPRINT_POWER / 30.0

    def rhs(s, y):
        v = y[0]
        f = min(SPRINT_POWER / v, traction(v))
        return [(f - resistance_ref(car, v, grade)) / (M * v), 1.0 / v]

    sol = solve_ivp(rhs, (0.0, SPRINT_LENGTH), [SPRINT_START, 0.0], method="DOP853",
                    rtol=1e-11, atol=1e-12, dense_output=True)
    assert sol.success
    return car, sol


@pytest.mark.parametrize("cla", [0.0, 3.3])
def test_constant_power_acceleration_matches_ode(cla):
    car, sol = _power_sprint(cla)
    L, v0 = SPRINT_LENGTH, SPRINT_START
    lap = solve_qss(Track.straight(L, ds=1.0, start_speed=v0), car)
    assert lap.success and lap.v[0] == v0
    assert lap.top_speed < car.speed_cap  # no cap on this straight: the ODE is the whole story
    # the scheme is second order: the time is off by 3.4e-7 (cla = 0) and 4.3e-6 (cla = 3.3)
    # at ds = 1 m, by 1.4e-7 and 4.2e-7 at 0.5 m; the end speed by 1.5e-8 and 2.7e-7. 2e-5
    # and 2e-6 (a few times the worst): a rotating mass 25 % short (m + 0.75 m_f) is 1.8e-3
    # fast, no rolling resistance 0.6-1.1 % fast
    assert lap.time == pytest.approx(sol.y[1, -1], rel=2e-5)
    assert lap.v[-1] == pytest.approx(sol.y[0, -1], rel=2e-6)
    # and along the way: the speed within 2e-5 / 8e-5 (cla 0 / 3.3, at the switch from grip to
    # power, a kink the trapezoidal rule meets to first order locally), the time within
    # 8.5e-6 / 3.4e-5 (relative to the small times of the first metres): 2e-4 both
    np.testing.assert_allclose(lap.v, sol.sol(lap.s)[0], rtol=2e-4)
    np.testing.assert_allclose(lap.t, sol.sol(lap.s)[1], rtol=2e-4, atol=1e-6)


# ---------------------------------------------------------------------- 3. braking with drag
def test_braking_zone_matches_exponential_closed_form():
    """Braking on the straight before a 5 m hairpin, constant mu_x (pdx2 = 0).

    M d(v^2)/ds = -2 [mu (m g + k v^2) + 1/2 rho cda v^2 + frr (m g + k v^2)]
                = -2 (A + B v^2),  A = (mu + frr) m g,  B = (mu + frr) k + 1/2 rho cda,
    with k = 1/2 rho cla. Linear in u = v^2:  A + B u(s) = (A + B u(s_ref)) exp(2 B (s_ref - s)/M)
    going back from a reference point s_ref of the braking zone.
    """
    mu = 1.6
    tyre = Tyre(frr=0.012, pdx1=mu, pdx2=0.0)
    car = Vehicle(mass=1000.0, rotating_mass=40.0, aero=Aero(cda=1.1, cla=3.3, rho=1.2),
                  tyre=tyre, powertrain=PowerLimited(400000.0))
    M = car.mass + car.rotating_mass
    rho, k = car.aero.rho, 0.5 * car.aero.rho * car.aero.cla
    A = (mu + tyre.frr) * car.mass * G
    B = (mu + tyre.frr) * k + 0.5 * rho * car.aero.cda
    straight = 900.0
    tr = Track.from_segments([{"type": "straight", "length": straight},
                              {"type": "arc", "length": 20.0, "radius": 5.0,
                               "direction": "left"}], ds=1.0, closed=False, start_speed=50.0)
    lap = solve_qss(tr, car)
    assert lap.success
    # reference: the last node whose segment (and the one before) has zero curvature at both
    # ends (the node at s = 900 m, the joint, carries the hairpin's 1/R)
    i_ref = int(np.searchsorted(tr.s, straight - 1.0 - 1e-9))
    assert np.all(tr.kappa[: i_ref + 1] == 0.0)
    s_ref, u_ref = tr.s[i_ref], lap.v[i_ref] ** 2
    braking = np.nonzero(lap.ax[:i_ref] < 0)[0]
    first = braking[0]
    assert np.all(np.diff(braking) == 1)  # one braking zone
    zone = np.arange(first + 1, i_ref)  # skip the node where acceleration meets braking
    assert tr.s[i_ref] - tr.s[first] > 100.0  # 119 m, from 78 m/s down to 11.5 m/s
    u = ((A + B * u_ref) * np.exp(2.0 * B * (s_ref - tr.s[zone]) / M) - A) / B
    # the scheme is the trapezoidal rule of this linear ODE: 3.2e-6 measured, 2e-5 allowed (a
    # rotating mass of 30 instead of 40 kg is 7e-3 off)
    np.testing.assert_allclose(lap.v[zone], np.sqrt(u), rtol=2e-5)
    # the check can fail: the same closed form without drag is > 2 % off at the zone's start
    u_nodrag = ((A + (B - 0.5 * rho * car.aero.cda) * u_ref)
                * np.exp(2.0 * (B - 0.5 * rho * car.aero.cda) * (s_ref - tr.s[zone[0]]) / M)
                - A) / (B - 0.5 * rho * car.aero.cda)
    assert abs(math.sqrt(u_nodrag) / lap.v[zone[0]] - 1.0) > 0.02


# ---------------------------------------------------------------------- 4. non-uniform meshes
def _alternating(track, short=0.5):
    """The same straight or circle (constant curvature, no grade) on a non-uniform mesh:
    steps alternate short and (2 - short) of the uniform step, the node arrays follow."""
    h = track.length / track.n_segments
    steps = np.where(np.arange(track.n_segments) % 2 == 0, short, 2.0 - short) * h
    s = np.concatenate([[0.0], np.cumsum(steps)])
    s *= track.length / s[-1]
    k = float(track.kappa[0])
    heading = k * s
    if k == 0.0:
        x, y = s.copy(), np.zeros_like(s)
    else:
        x, y = np.sin(heading) / k, (1.0 - np.cos(heading)) / k
    const = np.full_like(s, 1.0)
    return replace(track, s=s, x=x, y=y, heading=heading, kappa=k * const,
                   z=np.zeros_like(s), grade=np.zeros_like(s), w_left=track.w_left[0] * const,
                   w_right=track.w_right[0] * const)


def test_constant_power_acceleration_on_a_non_uniform_mesh():
    """The constant-power sprint of section 2 on steps alternating 0.5 and 1.5 m: the ODE, and
    the uniform mesh's lap. Before the QSS took per-segment lengths it stepped every segment
    by the first one's 0.5 m (the sprint took 20 % longer than the ODE's)."""
    car, sol = _power_sprint(3.3)
    uniform = Track.straight(SPRINT_LENGTH, ds=1.0, start_speed=SPRINT_START)
    mixed = _alternating(uniform)
    steps = np.diff(mixed.s)
    assert steps.max() / steps.min() == pytest.approx(3.0)
    lap = solve_qss(mixed, car)
    assert lap.success
    # the scheme is second order on this mesh too: time 2.1e-6, speeds 2.9e-6 off (measured);
    # 2e-5 and 3e-5 allowed
    assert lap.time == pytest.approx(sol.y[1, -1], rel=2e-5)
    np.testing.assert_allclose(lap.v, sol.sol(lap.s)[0], rtol=3e-5)
    # the uniform lap at 1 m agrees to the mesh error of either (6.4e-6 measured)
    assert lap.time == pytest.approx(solve_qss(uniform, car).time, rel=3e-5)
    # the fixed-line OCP on the same mesh: full power is optimal, the same lap to IPOPT's
    # tolerance (1.3e-7 on the time, 1.7e-6 on the speeds measured)
    ocp = solve_ocp(mixed, car)
    assert ocp.success, ocp.message
    assert ocp.time == pytest.approx(lap.time, rel=1e-6)
    np.testing.assert_allclose(ocp.v, lap.v, rtol=1e-5)


@pytest.mark.parametrize("grade", [0.06, -0.04])
def test_constant_power_on_a_grade_matches_ode(grade):
    """Uphill (6 %) and downhill (4 %): the grade force m g sin(zeta) and the rolling resistance
    of the weight's normal part, frr m g cos(zeta), against the ODE (conftest's resistance_ref).
    Second order as on the flat (measured up / down: the time 1.0e-6 / 1.4e-6 off, the speeds
    3.7e-6 / 2.8e-6); 1e-5 and 3e-5 allowed: a flipped grade sign is 6.6 % / 4.2 % off on
    the time."""
    car, sol = _power_sprint(3.3, grade)
    track = Track.straight(SPRINT_LENGTH, ds=1.0, start_speed=SPRINT_START, grade=grade)
    np.testing.assert_allclose(track.grade, grade, rtol=1e-12)
    lap = solve_qss(track, car)
    assert lap.success and lap.top_speed < car.speed_cap
    assert lap.time == pytest.approx(sol.y[1, -1], rel=1e-5)
    np.testing.assert_allclose(lap.v, sol.sol(lap.s)[0], rtol=3e-5)


@pytest.mark.parametrize("radius", [20.0, 80.0])
def test_skidpad_on_a_non_uniform_mesh(radius):
    mu = 1.45
    car = _skidpad_car(Tyre(frr=0.0, pdy1=mu, pdy2=0.0), cla=0.0, mass=720.0)
    track = _alternating(Track.circle(radius, ds=2.0), short=0.3)
    v = math.sqrt(mu * G * radius)  # constant mu, no downforce, no resistance: exact
    qss = solve_qss(track, car)
    # round-off only for the QSS (bit-exact speeds, 5.6e-16 on the time measured): 1e-12
    np.testing.assert_allclose(qss.v, v, rtol=1e-12)
    assert qss.time == pytest.approx(2 * math.pi * radius / v, rel=1e-12)
    # the OCP's lateral limit is an active constraint, met to IPOPT's tolerance: speeds within
    # 2e-8, the time 3.1e-9 (measured, R = 80 m): 1e-7 and 1e-8
    ocp = solve_ocp(track, car)
    assert ocp.success, ocp.message
    np.testing.assert_allclose(ocp.v, v, rtol=1e-7)
    assert ocp.time == pytest.approx(2 * math.pi * radius / v, rel=1e-8)


# ---------------------------------------------------------------------- 5. mesh convergence
@requires_shared
def test_mesh_convergence_on_spa(lmp3):
    path = shared_file("tracks/Spa.csv")
    times = {ds: solve_qss(Track.from_csv(path, ds=ds), lmp3).time for ds in (5.0, 1.0)}
    assert all(math.isfinite(t) for t in times.values())
    # 0.3 % (spec): a second-order scheme moves ~0.15 % from 5 m to 1 m on Spa; a first-order
    # one (limits at the entry speed) moves ~1 %
    assert times[5.0] == pytest.approx(times[1.0], rel=3e-3)
    assert 120.0 < times[1.0] < 160.0  # an LMP3 round the 7 km of Spa: ~2:20
