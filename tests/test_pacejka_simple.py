"""The simple Pacejka tyre (olap.vehicle.pacejka_simple): closed forms of its load dependence and
its combined-slip law (Perantoni & Limebeer 2014, as fastest-lap's tire-pacejka-simple)."""
import math

import casadi as ca
import numpy as np
import pytest

from olap.errors import VehicleError
from olap.vehicle.pacejka_simple import PacejkaSimple, tyres_of

T = PacejkaSimple()  # the F1 tyre's figures (limebeer-2014-f1.xml)


def test_friction_and_peak_slips_linear_in_load_through_the_reference_loads():
    # exact at the reference loads (1e-15: two float operations), linear between and beyond
    for f, (a, b) in ((T.mu_x, (1.75, 1.40)), (T.mu_y, (1.80, 1.45)),
                      (T.kappa_max, (0.11, 0.10)),
                      (T.lambda_max, (math.radians(9), math.radians(8)))):
        assert f(2000.0) == pytest.approx(a, rel=1e-15)
        assert f(6000.0) == pytest.approx(b, rel=1e-15)
        assert f(4000.0) == pytest.approx(0.5 * (a + b), rel=1e-15)
        assert f(10000.0) == pytest.approx(2 * b - a, rel=1e-14)


def test_friction_floor_is_smooth_and_holds_mu_above_mu_min():
    t = PacejkaSimple(mu_min=1.0)
    assert t.mu_x(2000.0) == pytest.approx(1.75, abs=1e-6)  # far above: the floor adds w^2/4x
    assert t.mu_x(20000.0) == pytest.approx(1.0, abs=1e-3)  # linear would be -0.23
    assert t.mu_x(2000.0 + 0.75 / 0.35 * 4000.0) == pytest.approx(1.0005, abs=1e-9)  # w / 2


@pytest.mark.parametrize("q", [1.3, 1.9, 2.5])
def test_pure_slip_maximum_is_mu_fz_at_the_closed_form_slip(q):
    t = PacejkaSimple(qx=q, qy=q)
    fz = 4500.0
    rho_star = math.tan(math.pi / (2 * q)) / (math.pi / (2 * math.atan(q)))
    assert t.peak_rho(q) == pytest.approx(rho_star, rel=1e-15)
    kap = rho_star * t.kappa_max(fz)
    lam = rho_star * t.lambda_max(fz)
    fx, fy = t.forces(fz, kap, 0.0)
    # the maximum, sin(pi/2) = 1, to RHO_EPS's smoothing of rho: 1e-12 / (2 kn^2) < 1e-10
    assert fx == pytest.approx(t.mu_x(fz) * fz, rel=1e-10)
    assert abs(fy) < 1e-6 * fz
    fx, fy = t.forces(fz, 0.0, lam)
    assert fy == pytest.approx(t.mu_y(fz) * fz, rel=1e-10)
    # it is the maximum: a grid of slips never exceeds it (the curve's derivative vanishes)
    grid = np.linspace(0.0, 3.0, 3001) * t.kappa_max(fz)
    fxs = t.forces(fz, grid, 0.0)[0]
    assert fxs.max() <= t.mu_x(fz) * fz * (1 + 1e-12)
    # at the nominal peak slip the force is sin(Q atan S) of the maximum
    s = math.pi / (2 * math.atan(q))
    fx, _ = t.forces(fz, t.kappa_max(fz), 0.0)
    assert fx == pytest.approx(t.mu_x(fz) * fz * math.sin(q * math.atan(s)), rel=1e-10)


def test_symmetry():
    fz, k, a = 5200.0, 0.04, 0.07
    fx, fy = T.forces(fz, k, a)
    for sk, sa in ((1, -1), (-1, 1), (-1, -1)):
        gx, gy = T.forces(fz, sk * k, sa * a)
        assert gx == pytest.approx(sk * fx, rel=1e-15)
        assert gy == pytest.approx(sa * fy, rel=1e-15)


def test_combined_slip_reduces_to_pure_slip_and_shares_the_combined_curve():
    fz = 3000.0
    kap = np.linspace(-0.2, 0.2, 41)
    fx, fy = T.forces(fz, kap, 0.0)
    s = math.pi / (2 * math.atan(T.qx))
    pure = T.mu_x(fz) * fz * np.sin(T.qx * np.arctan(s * np.abs(kap) / T.kappa_max(fz)))
    # RHO_EPS = 1e-12 smooths rho = |kn| by 1e-12 / (2 kn^2) relative: 1e-9 at kn 0.05
    assert np.allclose(fx, np.sign(kap) * pure, rtol=1e-8, atol=1e-6)
    assert np.all(fy == 0.0)
    # combined: the force direction is the slip's, its size the curve at the combined slip
    k, a = 0.05, 0.08
    fx, fy = T.forces(fz, k, a)
    kn, ln = k / T.kappa_max(fz), a / T.lambda_max(fz)
    rho = math.hypot(kn, ln)
    assert fx / (T.mu_x(fz) * fz) == pytest.approx(T.curve(T.qx, rho) * kn / rho, rel=1e-10)
    assert fy / (T.mu_y(fz) * fz) == pytest.approx(T.curve(T.qy, rho) * ln / rho, rel=1e-10)
    # with Qx = Qy: the friction ellipse (Fx/mu_x Fz)^2 + (Fy/mu_y Fz)^2 = curve(rho)^2 <= 1
    e = (fx / (T.mu_x(fz) * fz)) ** 2 + (fy / (T.mu_y(fz) * fz)) ** 2
    assert e == pytest.approx(T.curve(T.qx, rho) ** 2, rel=1e-10)


def test_casadi_matches_numpy():
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], list(PacejkaSimple(mu_min=1.0).forces(x[0], x[1], x[2])))
    for fz, k, a in ((2500.0, 0.03, -0.05), (9000.0, -0.08, 0.1)):
        got = [float(v) for v in f([fz, k, a])]
        want = PacejkaSimple(mu_min=1.0).forces(fz, k, a)
        assert got == pytest.approx([float(w) for w in want], rel=1e-12)


def test_reduced_tyre_has_the_same_peak_friction():
    from olap.vehicle.two_track.wheels import mu_x, mu_y

    r = T.reduced()
    for fz in (1000.0, 2000.0, 4321.0, 6000.0, 9000.0):
        assert mu_x(r, fz) == pytest.approx(T.mu_x(fz), rel=1e-12)
        assert mu_y(r, fz) == pytest.approx(T.mu_y(fz), rel=1e-12)


@pytest.mark.parametrize("table, msg", [
    ({"qx": 0.9}, "vehicle.tyre.qx = 0.9: must be > 1"),
    ({"reference_load_2": 1000.0}, "vehicle.tyre.reference_load_2 = 1000.0: must be >"),
    ({"lambda_max_1": 9.0}, "vehicle.tyre.lambda_max_1 = 9.0: must be < pi/2"),
    ({"mu_x_max_1": "a"}, "vehicle.tyre.mu_x_max_1 = 'a': must be a number"),
    ({"b": 10.0}, "unknown key 'b'"),
    ({"front": {"kappa_max_1": -0.1}}, "vehicle.tyre.front.kappa_max_1 = -0.1: must be > 0"),
])
def test_bad_keys_are_named(table, msg):
    with pytest.raises(VehicleError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        tyres_of(dict(model="pacejka_simple", **table))
