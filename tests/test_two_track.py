"""The two-track vehicle and its quasi-steady-state envelope (issue 8): the point-mass limit,
the known directions of load transfer, traction of rear vs all-wheel drive, the yaw balance at
every envelope point, the B-spline / table representations, the schema, and its disk cache."""
from __future__ import annotations

import math

import numpy as np
import pytest

from olap import Vehicle, VehicleError
from olap.vehicle.powertrain import ICE, Electric, PowerLimited
from olap.vehicle.tyre import Tyre
from olap.qss.kernel import table_grip
from olap.qss.tables import qss_tables, table_grips
from olap.vehicle.two_track import WHEELS, Chassis, Envelope, TwoTrackVehicle, build_envelope
from olap.vehicle.two_track import max_force as _max_force
from olap.vehicle import G, Aero, load_vehicle

from conftest import ROOT

VEHICLES = ROOT / "problems" / "vehicles"
LMP3 = VEHICLES / "lmp3_two_track.toml"
FS = VEHICLES / "formula_student_two_track.toml"


def symmetric_car(**kw) -> TwoTrackVehicle:
    """Zero CoG height, 50/50 weight and downforce, all-wheel drive, identical tyres: the
    two-track car that is the point mass."""
    chassis = dict(cog_height=0.0, wheelbase=2.8, front_weight_fraction=0.5, track_front=1.6,
                   track_rear=1.6, roll_stiffness_front_fraction=0.5)
    chassis.update(kw.pop("chassis", {}))
    args = dict(mass=1000.0, aero=Aero(cda=1.1, cla=3.3), chassis=Chassis(**chassis),
                tyre_front=Tyre(), tyre_rear=Tyre(), powertrain=PowerLimited(310000.0),
                driven="all", brake_front_fraction="ideal", front_downforce_fraction=0.5)
    args.update(kw)
    return TwoTrackVehicle(**args)


def with_chassis(car, **kw) -> TwoTrackVehicle:
    return car.with_params({f"chassis.{k}": v for k, v in kw.items()})


def _random_points(car, n, rng, s_max=1.0):
    v = rng.uniform(0.0, car.speed_cap, n)
    ay = rng.uniform(0.0, s_max, n) * car.lateral_limit(v)
    return v, ay


# ---------------------------------------------------------------------- the point-mass limit
@pytest.mark.parametrize("brakes", ["ideal", 0.5])
def test_symmetric_two_track_is_the_point_mass(brakes):
    car = symmetric_car(brake_front_fraction=brakes)
    pm = car.to_point_mass()
    env = build_envelope(car)
    # the grid values: the exact solve (bisection to ~1e-7 N)
    fxm = pm.tyre_limits(env.v_grid)[0]
    ref = pm.longitudinal_limit(env.v_grid[:, None], car.mass * env.ay_grid)
    np.testing.assert_allclose(env.ay_max, pm.ay_max(env.v_grid), rtol=1e-12)
    np.testing.assert_allclose(env.fx_drive_max, ref, rtol=0, atol=1e-6 * fxm.max())
    np.testing.assert_allclose(env.fx_brake_max, ref, rtol=0, atol=1e-6 * fxm.max())
    # the B-splines anywhere: within 4.8e-6 of the pure longitudinal limit Fx_max(v) of the
    # exact ellipse (measured, 4000 random points), 2e-5 allowed; the lateral limit and the
    # apex speeds to 5.4e-11 and 2.6e-12 (measured): 1e-9, 1e-10
    rng = np.random.default_rng(1)
    v, ay = _random_points(car, 4000, rng)
    ref = pm.longitudinal_limit(v, car.mass * ay)
    fxm = pm.tyre_limits(v)[0]
    assert np.max(np.abs(env.fx_drive(v, ay) - ref) / fxm) < 2e-5
    assert np.max(np.abs(env.fx_brake(v, ay) - ref) / fxm) < 2e-5
    np.testing.assert_allclose(env.ay_limit(v), pm.ay_max(v), rtol=1e-9)
    # and the apex speeds
    kappa = np.array([0.0, 1e-3, 5e-3, 0.01, 0.02, 0.05, 0.1, -0.03])
    np.testing.assert_allclose(env.apex_speed(kappa, car.speed_cap), pm.apex_speed(kappa),
                               rtol=1e-10)


def test_two_track_ay_max_matches_point_mass_and_to_point_mass_matches_lmp3():
    car = TwoTrackVehicle.from_toml(LMP3)
    pm = car.to_point_mass()
    lmp3 = Vehicle.from_toml(VEHICLES / "lmp3.toml")
    for f in ("mass", "rotating_mass", "width", "aero", "tyre", "powertrain"):
        assert getattr(pm, f) == getattr(lmp3, f), f
    assert car.speed_cap == pytest.approx(lmp3.speed_cap)
    # identical tyres front/rear: the resistance is the point mass's
    for grade in (0.0, 0.05):
        np.testing.assert_allclose(car.resistance_coeffs(grade), lmp3.resistance_coeffs(grade),
                                   rtol=1e-14)
    # load transfer costs grip: the two-track car corners less than its point mass
    v = np.linspace(0.0, car.speed_cap, 20)
    assert np.all(car.lateral_limit(v) < pm.ay_max(v))


# ---------------------------------------------------------------------- known directions
def test_cog_height_lowers_the_lateral_limit_with_load_sensitive_tyres():
    base = symmetric_car()
    v = np.array([0.0, 30.0, 60.0])
    prev = base.lateral_limit(v)
    for h in (0.1, 0.2, 0.3, 0.4):
        ay = with_chassis(base, cog_height=h).lateral_limit(v)
        assert np.all(ay < prev - 1e-6)  # pdy2 = -0.1 < 0: the load transfer costs grip
        prev = ay
    # without load sensitivity the CoG height does not matter laterally
    flat = symmetric_car(tyre_front=Tyre(pdy2=0.0), tyre_rear=Tyre(pdy2=0.0))
    np.testing.assert_allclose(with_chassis(flat, cog_height=0.4).lateral_limit(v),
                               flat.lateral_limit(v), rtol=1e-12)


def test_roll_stiffness_split_saturates_the_stiffer_axle_first():
    base = symmetric_car(chassis=dict(cog_height=0.3))
    v = np.array([5.0, 40.0])
    ay0 = base.lateral_limit(v)
    for lam, stiff in ((0.6, "front"), (0.7, "front"), (0.4, "rear"), (0.3, "rear")):
        car = with_chassis(base, roll_stiffness_front_fraction=lam)
        ay = car.lateral_limit(v)
        assert np.all(ay < ay0)  # a 50/50 split balances this symmetric car best
        w = car.wheel_forces(v, ay, 0.0)
        r_stiff, r_soft = ((w["r_front"], w["r_rear"]) if stiff == "front"
                           else (w["r_rear"], w["r_front"]))
        np.testing.assert_allclose(r_stiff, 1.0, rtol=1e-9)  # the stiffer axle saturates
        assert np.all(r_soft < 1.0 - 1e-3)
    # further from the balanced split: lower still (front limiting: more front stiffness, less ay)
    a6 = with_chassis(base, roll_stiffness_front_fraction=0.6).lateral_limit(v)
    a7 = with_chassis(base, roll_stiffness_front_fraction=0.7).lateral_limit(v)
    assert np.all(a7 < a6)


def test_front_limited_car_loses_lateral_limit_with_more_front_roll_stiffness():
    car = TwoTrackVehicle.from_toml(FS)
    v = np.linspace(10.0, car.speed_cap, 9)
    stiffer = with_chassis(car, roll_stiffness_front_fraction=0.65)
    w = stiffer.wheel_forces(v, stiffer.lateral_limit(v), 0.0)
    np.testing.assert_allclose(w["r_front"], 1.0, rtol=1e-9)  # front limiting
    assert np.all(w["r_rear"] < 0.96)
    even_stiffer = with_chassis(car, roll_stiffness_front_fraction=0.75)
    assert np.all(even_stiffer.lateral_limit(v) < stiffer.lateral_limit(v))
    # at a standstill (no downforce) that split lifts the inside front wheel first: the limit
    w0 = stiffer.wheel_forces(0.0, stiffer.lateral_limit(0.0), 0.0)
    assert w0["fz"][1] == pytest.approx(0.0, abs=1e-9) and w0["r_front"] < 1.0


def test_cog_height_moves_the_longitudinal_limits_the_known_way():
    base = symmetric_car()
    v = np.array([0.0, 40.0])
    zero = np.zeros_like(v)

    def limits(car):
        return _max_force(car, v, zero, 1.0), _max_force(car, v, zero, -1.0)

    for driven in ("rear", "front"):
        low = base.with_params({"driven": driven})
        high = with_chassis(low, cog_height=0.4)
        d_low, _ = limits(low)
        d_high, _ = limits(high)
        if driven == "rear":
            assert np.all(d_high > d_low * 1.05)  # squat loads the driven rear wheels
        else:
            assert np.all(d_high < d_low * 0.95)  # and unloads driven front wheels
    _, b_low = limits(base)
    _, b_high = limits(with_chassis(base, cog_height=0.4))
    assert np.all(b_high < b_low)  # ideal brakes: load sensitivity (pdx2 < 0) costs grip
    flat = symmetric_car(tyre_front=Tyre(pdx2=0.0), tyre_rear=Tyre(pdx2=0.0))
    _, b_flat = limits(flat)
    _, b_flat_high = limits(with_chassis(flat, cog_height=0.4))
    np.testing.assert_allclose(b_flat_high, b_flat, rtol=1e-7)  # no sensitivity: no loss
    # a fixed balance far from the ideal one brakes worse than the ideal
    _, b_fixed = limits(with_chassis(base, cog_height=0.4).with_params(
        {"brake_front_fraction": 0.5}))
    assert np.all(b_fixed < b_high * 0.97)


def test_rear_drive_halves_the_standstill_traction_of_all_wheel_drive():
    awd = symmetric_car()
    rwd = awd.with_params({"driven": "rear"})
    fwd = awd.with_params({"driven": "front"})
    v = np.array([0.0, 1.0, 3.0])
    zero = np.zeros_like(v)
    f_awd = _max_force(awd, v, zero, 1.0)
    np.testing.assert_allclose(_max_force(rwd, v, zero, 1.0), 0.5 * f_awd, rtol=1e-7)
    np.testing.assert_allclose(_max_force(fwd, v, zero, 1.0), 0.5 * f_awd, rtol=1e-7)
    np.testing.assert_allclose(f_awd, awd.to_point_mass().tyre_limits(v)[0], rtol=1e-7)
    # the same through the envelopes' splines
    np.testing.assert_allclose(rwd.envelope().fx_drive(v, zero),
                               0.5 * awd.envelope().fx_drive(v, zero), rtol=1e-6)


# ---------------------------------------------------------------------- envelope points
@pytest.mark.parametrize("path", [LMP3, FS])
@pytest.mark.parametrize("variant", [{}, {"driven": "all", "brake_front_fraction": "ideal"},
                                     {"driven": "front", "brake_front_fraction": 0.75}])
def test_yaw_balance_and_saturation_at_every_envelope_point(path, variant):
    car = TwoTrackVehicle.from_toml(path).with_params(variant)
    env = build_envelope(car)
    V = np.broadcast_to(env.v_grid[:, None], env.ay_grid.shape)
    AY = env.ay_grid
    wb = car.chassis.wheelbase
    for fx in (env.fx_drive_max, -env.fx_brake_max):
        w = car.wheel_forces(V, AY, fx)
        assert np.all(w["feasible"])
        # lateral balance, and the yaw balance: driving, equal forces left and right and
        # Fy_f a = Fy_r b; braking, the heavier wheel brakes harder and the axles' lateral
        # forces take up that moment (a Fy_f - b Fy_r = moment of the Fx split)
        np.testing.assert_allclose(w["fy"].sum(axis=0), car.mass * AY, rtol=1e-12, atol=1e-9)
        fyf, fyr = w["fy"][:2].sum(axis=0), w["fy"][2:].sum(axis=0)
        m_fx = (w["y"][:, None, None] * w["fx"]).sum(axis=0)
        np.testing.assert_allclose(fyf * car.chassis.a - fyr * car.chassis.b, m_fx,
                                   rtol=1e-9, atol=1e-9 * car.mass * G * wb)
        if np.all(fx >= 0):
            np.testing.assert_allclose(m_fx, 0.0, atol=1e-9 * car.mass * G * wb)
        else:  # the outer (right, heavier) wheels brake harder: a yaw moment -m_fx out of
            # the turn, which the front axle's extra lateral force balances
            assert np.all(m_fx[(AY > 0) & (fx < -1.0)] > 0)
        np.testing.assert_allclose(w["yaw_moment"], 0.0, atol=1e-9 * car.mass * G * wb)
        np.testing.assert_allclose(w["fx"].sum(axis=0), fx, rtol=1e-12, atol=1e-9)
        # every wheel inside its own ellipse, and at the envelope some wheel on it
        usage = np.nan_to_num(w["usage"], nan=0.0)
        assert usage.max() <= 1.0 + 1e-6
        np.testing.assert_allclose(usage.max(axis=0), 1.0, atol=1e-5)
        # the drive goes to the driven wheels only, equally
        if np.all(fx >= 0):
            driven = {"rear": [2, 3], "front": [0, 1], "all": [0, 1, 2, 3]}[car.driven]
            idle = [k for k in range(4) if k not in driven]
            assert np.all(w["fx"][idle] == 0.0)
            np.testing.assert_allclose(w["fx"][driven], np.stack([fx / len(driven)] * len(driven)),
                                       rtol=1e-12)
        elif not isinstance(car.brake_front_fraction, str):
            f = car.brake_front_fraction
            np.testing.assert_allclose(-w["fx"][:2].sum(axis=0), f * -fx, rtol=1e-12)
    # beyond the envelope (1e-6 more force) the point is infeasible
    for sign, fx in ((1.0, env.fx_drive_max), (-1.0, env.fx_brake_max)):
        more = sign * (fx * (1 + 1e-6) + 1e-3)
        assert not np.any(car._feasible(V, AY, more))


def test_splines_follow_the_exact_envelope():
    rng = np.random.default_rng(7)
    for path in (LMP3, FS):
        car = TwoTrackVehicle.from_toml(path)
        env = build_envelope(car)
        v, ay = _random_points(car, 3000, rng)
        fz = car.normal_load(v)
        for sign, fn in ((1.0, env.fx_drive), (-1.0, env.fx_brake)):
            err = np.abs(fn(v, ay) - _max_force(car, v, ay, sign)) / fz
            assert err.max() < 6e-3 and np.percentile(err, 99) < 3.5e-3
        # symmetric in ay, 0 beyond the lateral limit, clipped beyond the speed grid
        np.testing.assert_array_equal(env.fx_drive(v, -ay), env.fx_drive(v, ay))
        lim = env.ay_limit(v)
        assert np.all(env.fx_brake(v, 1.001 * lim) == 0.0)
        assert np.all(env.fx_drive(v, 1.001 * lim) == 0.0)
        assert env.fx_drive(2 * env.v_max, 0.0) == env.fx_drive(env.v_max, 0.0) > 0


def test_casadi_functions_match_numpy_and_differentiate():
    import casadi as ca

    car = TwoTrackVehicle.from_toml(LMP3)
    env = car.envelope()
    fns = env.casadi_functions()
    assert {"ay_limit", "lateral_usage", "q_drive", "q_brake", "fx_drive", "fx_brake",
            "drive_usage", "brake_usage"} <= set(fns)
    v, ay = 42.0, 15.0
    assert float(fns["fx_drive"](v, ay)) == pytest.approx(float(env.fx_drive(v, ay)), rel=1e-14)
    fz = car.normal_load(v)
    fd = float(env.fx_drive(v, ay))
    assert float(fns["drive_usage"](v, ay, fd)) == pytest.approx(0.0, abs=1e-12)
    assert float(fns["drive_usage"](v, ay, 1.01 * fd)) > 0
    assert float(fns["lateral_usage"](v, float(env.ay_limit(v)))) == pytest.approx(1.0)
    # in an MX graph, with finite derivatives (the OCP's constraint rows)
    x = ca.MX.sym("x", 3)
    row = fns["brake_usage"](x[0], x[1], x[2])
    jac = ca.Function("j", [x], [ca.jacobian(row, x)])
    jv = np.asarray(jac([v, ay, 5000.0])).ravel()
    assert np.all(np.isfinite(jv)) and jv[2] == pytest.approx(2 * 5000.0 / fz ** 2)
    assert jv[1] > 0  # more lateral acceleration: less braking left
    # smooth at ay = 0
    j0 = np.asarray(jac([v, 0.0, 5000.0])).ravel()
    assert np.all(np.isfinite(j0)) and abs(j0[1]) < 1e-6


def test_qss_tables_and_the_kernel_lookup():
    car = TwoTrackVehicle.from_toml(LMP3)
    tab = qss_tables(car, car.speed_cap)
    assert tab["AY"].shape[0] == tab["XD"].shape[0] == tab["XB"].shape[0]
    rng = np.random.default_rng(3)
    v, ay = _random_points(car, 500, rng, s_max=0.999)
    kappa = ay / np.maximum(v, 1e-6) ** 2
    lookup = {}
    try:
        import numba

        lookup["numba"] = numba.njit(table_grip)
    except ImportError:  # pragma: no cover
        pass
    lookup["python"] = table_grip
    fz = car.normal_load(v)
    for fn in lookup.values():
        for key, sign in (("XD", 1.0), ("XB", -1.0)):
            ref = _max_force(car, v, ay, sign)
            got = np.array([fn(vi * vi, ki, tab["dv"], tab["dt"], tab["AY"], tab[key])
                            for vi, ki in zip(v, kappa)])
            err = (got - ref) / fz
            # bilinear between exact table points: the kinks where the limiting wheel or
            # axle changes set the error (measured 1.3e-3 worst, 7e-5 at the 99th
            # percentile); above the exact envelope by at most ~1e-4 (the convex kinks)
            assert np.abs(err).max() < 2.5e-3 and np.percentile(np.abs(err), 99) < 3e-4
            assert err.max() < 3e-4
    # beyond the limit: nothing left
    vv = 30.0
    k_over = 1.01 * float(car.lateral_limit(vv)) / vv ** 2
    assert table_grip(vv ** 2, k_over, tab["dv"], tab["dt"], tab["AY"], tab["XD"]) == 0.0
    # the vectorised lookup (the OCP's warm start) is the kernel's, to round-off, and holds
    # |ay| at the tabulated limit beyond it (speeds up to past the table's end)
    tables = (tab["dv"], tab["dt"], tab["AY"], tab["XD"], tab["XB"])
    vs = np.concatenate([v, [0.0, car.speed_cap + 5.0]])
    ays = np.concatenate([ay, [0.0, 1.0]]) * np.where(rng.random(len(vs)) < 0.5, -1.0, 1.0)
    for key in ("XD", "XB"):
        got = table_grips(tables, vs, ays, key)
        ref = [table_grip(vi * vi, a / max(vi * vi, 1e-12), *tables[:3], tab[key])
               for vi, a in zip(vs, np.abs(ays))]
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-9 * car.mass * G)
        at_limit = table_grips(tables, [vv], [float(car.lateral_limit(vv))], key)
        assert table_grips(tables, [vv], [3.0 * car.lateral_limit(vv)], key) == \
            pytest.approx(at_limit, rel=1e-3)


CARS = [("rear", 0.6), ("front", 0.7), ("all", "ideal"), ("rear", "ideal"), ("all", 1.0),
        ("rear", 0.0)]


@pytest.mark.parametrize("driven,brakes", CARS)
@pytest.mark.parametrize("inner_only", [True, False])
def test_envelope_rows_are_the_exact_envelope(driven, brakes, inner_only):
    """The OCP's rows hold at the exact envelope (drive and braking limits together), one of
    them binds in each state, and 0.1 % more force breaks one (0.3 % with the smoothed inner
    wheel)."""
    base = TwoTrackVehicle.from_toml(LMP3)
    car = base.with_params({"driven": driven, "brake_front_fraction": brakes})
    rng = np.random.default_rng(11)
    v, ay = _random_points(car, 2000, rng, s_max=0.999)
    ay = ay * rng.choice([-1.0, 1.0], ay.shape)  # both turning directions
    fy = car.mass * ay
    fd, fb = car.drive_limit(v, fy), car.brake_limit(v, fy)
    bf = car.brake_split(v, fy, fb)
    rows = np.array(car.envelope_rows(v, ay, fd, fb, bf, inner_only=inner_only,
                                      lift_rows=True))
    # the exact solve stops within ~1e-9 of the limit; the smoothed |d| of the inner-wheel
    # form leaves it up to INNER_SMOOTH m g (~1 N) of load, a usage change of ~1e-3 at most
    tol = 2e-3 if inner_only else 1e-6
    assert rows.max() <= 1e-6
    assert np.all(rows.max(axis=0) > -tol)
    k = 1.003 if inner_only else 1.001
    more = np.array(car.envelope_rows(v, ay, k * fd + 1.0, fb, bf, inner_only=inner_only,
                                      lift_rows=True))
    assert np.all(more.max(axis=0) > 0)
    scale = k * fb + 1.0
    more = np.array(car.envelope_rows(v, ay, fd, scale, bf * scale / np.maximum(fb, 1e-9),
                                      inner_only=inner_only, lift_rows=True))
    assert np.all(more.max(axis=0) > 0)


def test_inner_wheel_and_lift_checks():
    car = TwoTrackVehicle.from_toml(LMP3)
    assert car.inner_wheel_limits and car.slides_before_lift
    # a tyre whose capacity turns over below the loads it sees: both wheels need their rows
    soft = car.with_params({"tyre_rear.pdx2": -0.7})
    assert not soft.inner_wheel_limits
    # the per-axle rollover threshold: the inner wheel unloads when the axle's lateral
    # transfer (mu_y m g h lambda / track) reaches its static share; with the fitted LMP3
    # grip (peak mu_y 1.7 x 0.77 = 1.31) the car slides first up to h ~ 0.42 m, and at 0.5 m
    # its inner wheel can lift: the envelope does reach zero load there (slow corners)
    tall = with_chassis(car, cog_height=0.50)
    assert not tall.slides_before_lift
    assert min(float(w.min()) for w in tall._envelope_loads()) < 1e-3 * car.mass
    assert with_chassis(car, cog_height=0.0).slides_before_lift
    with pytest.raises(VehicleError, match="numeric"):
        import casadi as ca

        car.with_params({"mass": ca.SX.sym("m")}).slides_before_lift


def test_apex_speed_solves_the_lateral_limit():
    car = TwoTrackVehicle.from_toml(LMP3)
    kappa = np.array([0.0, 0.002, 0.01, 0.03, 0.1, -0.01])
    va = car.apex_speed(kappa)
    assert va[0] == car.speed_cap
    assert va[5] == va[2]
    inner = kappa[1:5] != 0
    k = np.abs(kappa[1:5][inner])
    ok = va[1:5][inner] < car.speed_cap
    np.testing.assert_allclose((va[1:5][inner] ** 2 * k)[ok],
                               car.ay_max(va[1:5][inner])[ok], rtol=1e-9)
    assert np.all(np.diff(va[1:5]) < 0)


# ---------------------------------------------------------------------- the envelope's grid
def test_envelope_builds_its_grid():
    """A 30 x 40 (v, ay) grid and its B-splines (no wall-clock assertion: a loaded machine
    flakes it; bench/bench_two_track.py prints the times)."""
    car = TwoTrackVehicle.from_toml(LMP3)
    env = build_envelope(car, 30, 40)
    env.casadi_functions()
    assert env.fx_drive_max.shape == env.fx_brake_max.shape == (30, 40)
    assert np.all(env.fx_drive_max > 0) and np.all(env.fx_brake_max > 0)


def test_envelope_is_read_back_from_the_disk_cache(tmp_path, monkeypatch):
    """A fresh process reads the envelope from olap's disk cache: the same arrays, bit for
    bit, as the solved one (the entry is written once, by the first)."""
    from olap.util import diskcache
    from olap.vehicle.two_track.envelope import cached_envelope as _cached_envelope

    monkeypatch.setenv(diskcache.CACHE_ENV, str(tmp_path))
    car = TwoTrackVehicle.from_toml(LMP3)
    _cached_envelope.cache_clear()
    solved = car.envelope()
    assert len(list(tmp_path.glob("envelope-*.npz"))) == 1
    _cached_envelope.cache_clear()  # as a new process
    read = car.envelope()
    assert read is not solved
    for name in ("v_grid", "s_grid", "ay_max", "fx_drive_max", "fx_brake_max", "v_lat",
                 "ay_lat"):
        np.testing.assert_array_equal(getattr(read, name), getattr(solved, name))
    assert (read.weight, read.k_aero) == (solved.weight, solved.k_aero)
    _cached_envelope.cache_clear()


def test_envelope_is_cached_per_vehicle():
    car = TwoTrackVehicle.from_toml(FS)
    assert car.envelope() is car.envelope()
    assert TwoTrackVehicle.from_toml(FS).envelope() is car.envelope()  # equal cars share it
    other = with_chassis(car, cog_height=0.3)
    assert other.envelope() is not car.envelope()
    assert isinstance(car.envelope(), Envelope)


# ---------------------------------------------------------------------- schema
def _lmp3_dict():
    import tomllib

    return tomllib.loads(LMP3.read_text())["vehicle"]


def test_bundled_two_track_files():
    lmp3 = TwoTrackVehicle.from_toml(LMP3)
    assert lmp3.model == "two_track" and lmp3.driven == "rear"
    assert lmp3.brake_front_fraction == 0.6 and lmp3.aero_front_fraction == 0.42
    assert lmp3.chassis == Chassis(0.30, 2.968, 0.42, 1.60, 1.55, 0.55)
    assert isinstance(lmp3.powertrain, ICE)
    fs = TwoTrackVehicle.from_toml(FS)
    assert isinstance(fs.powertrain, Electric) and fs.driven == "rear"
    assert fs.to_point_mass().tyre == Vehicle.from_toml(VEHICLES / "formula_student.toml").tyre
    assert isinstance(load_vehicle(LMP3), TwoTrackVehicle)
    assert isinstance(load_vehicle(VEHICLES / "lmp3.toml"), Vehicle)
    assert lmp3.get("chassis.cog_height") == 0.30
    assert lmp3.with_params({"vehicle.chassis.cog_height": 0.25}).chassis.cog_height == 0.25


def test_tyre_overrides_per_axle():
    d = _lmp3_dict()
    d["tyre"] = dict(d["tyre"], front={"pdy1": 1.8}, rear={"pdx1": 1.7, "fz0": 3000.0})
    car = TwoTrackVehicle.from_dict(d)
    assert car.tyre_front.pdy1 == 1.8 and car.tyre_front.pdx1 == 1.6
    assert car.tyre_rear.pdx1 == 1.7 and car.tyre_rear.fz0 == 3000.0
    assert car.tyre_rear.pdy1 == 1.7
    pm = car.to_point_mass().tyre
    assert pm.pdy1 == pytest.approx(0.42 * 1.8 + 0.58 * 1.7)
    # more front grip: the front-limited car corners harder
    base = TwoTrackVehicle.from_dict(_lmp3_dict())
    assert np.all(car.lateral_limit(np.array([0.0, 50.0]))
                  >= base.lateral_limit(np.array([0.0, 50.0])))


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(wheels=4), r"\[vehicle\] \(model = 'two_track'\): unknown key 'wheels'"),
    (lambda d: d["chassis"].update(cog_hieght=0.3), r"did you mean 'cog_height'"),
    (lambda d: d["chassis"].pop("wheelbase"), r"missing key 'wheelbase'"),
    (lambda d: d.pop("chassis"), r"missing key 'chassis'"),
    (lambda d: d["chassis"].update(front_weight_fraction=1.2),
     r"front_weight_fraction = 1.2: must be in \(0, 1\)"),
    (lambda d: d["chassis"].update(cog_height=-0.1), r"cog_height = -0.1"),
    (lambda d: d["chassis"].update(roll_stiffness_front_fraction="stiff"), r"must be a number"),
    (lambda d: d["aero"].update(front_downforce_fraction=1.5),
     r"front_downforce_fraction = 1.5: must be in \[0, 1\]"),
    (lambda d: d["aero"].update(balance=0.4), r"\[vehicle.aero\]: unknown key 'balance'.*"
                                               r"front_downforce_fraction"),
    (lambda d: d["tyre"].update(front={"pdy9": 1.0}), r"\[vehicle.tyre.front\]: unknown key"),
    (lambda d: d["tyre"].update(rear={"pdx1": -1.0}), r"vehicle.tyre.rear.pdx1 = -1.0"),
    (lambda d: d["tyre"].update(pdx1=-1.0), r"vehicle.tyre.pdx1 = -1.0"),
    (lambda d: d["tyre"].update(middle={}), r"\[vehicle.tyre\]: unknown key 'middle'"),
    (lambda d: d["powertrain"].update(driven="both"),
     r"driven = 'both': allowed: 'rear', 'front', 'all'"),
    (lambda d: d["powertrain"].update(drivn="rear"), r"did you mean 'driven'"),
    (lambda d: d["brakes"].update(front_fraction=1.3), r"front_fraction = 1.3: must be in"),
    (lambda d: d["brakes"].update(front_fraction="optimal"), r"'optimal': allowed: a number"),
    (lambda d: d["brakes"].update(bias=0.6), r"\[vehicle.brakes\]: unknown key 'bias'.*"
                                             r"allowed: front_fraction"),
    (lambda d: d.update(model="point_mass"), r"needs model = 'two_track'"),
    (lambda d: d.update(brakes=0.6), r"vehicle.brakes must be a table"),
])
def test_schema_errors(edit, match):
    d = _lmp3_dict()
    edit(d)
    with pytest.raises(VehicleError, match=match):
        TwoTrackVehicle.from_dict(d)


def test_dispatch_and_file_errors(tmp_path):
    with pytest.raises(VehicleError, match="allowed: 'point_mass', 'two_track'"):
        load_vehicle({"model": "bicycle", "mass": 1000.0})
    bad = tmp_path / "car.toml"
    bad.write_text(LMP3.read_text().replace("track_rear = 1.55", "track_rear = 0.0"))
    with pytest.raises(VehicleError, match=r"car.toml: vehicle.chassis.track_rear = 0.0"):
        TwoTrackVehicle.from_toml(bad)
    with pytest.raises(VehicleError, match="needs numeric vehicle parameters"):
        import casadi as ca

        build_envelope(TwoTrackVehicle.from_toml(LMP3).with_params(
            {"chassis.cog_height": ca.SX.sym("h")}))


def test_wheel_order_and_loads_add_up():
    car = TwoTrackVehicle.from_toml(LMP3)
    assert WHEELS[0] == "front_outer"
    fz = car.wheel_loads(40.0, 20.0, 5000.0)
    assert fz.sum() == pytest.approx(car.normal_load(40.0))
    assert fz[0] > fz[1] and fz[2] > fz[3]  # outer wheels loaded in a left turn
    # pitch: driving moves load rearwards by F h / L
    zf0, zr0 = car.axle_loads(40.0, 0.0)
    zf, zr = car.axle_loads(40.0, 5000.0)
    assert zf0 - zf == pytest.approx(5000.0 * 0.30 / 2.968)
    assert zr - zr0 == pytest.approx(5000.0 * 0.30 / 2.968)
    # roll: m ay h split by the roll stiffness, over the track widths
    df, dr = car.lateral_transfer(20.0)
    assert df * 1.60 + dr * 1.55 == pytest.approx(1025.0 * 20.0 * 0.30)
    assert df * 1.60 / (1025.0 * 20.0 * 0.30) == pytest.approx(0.55)
    assert math.isclose(car.chassis.a + car.chassis.b, 2.968)
