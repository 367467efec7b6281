"""The point-mass vehicle: tyre and resistance formulas, powertrain envelopes, gear choice,
the closed-form apex speed, and bad vehicle descriptions."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from scipy.optimize import brentq

import olap
from olap import Track, Vehicle, VehicleError, solve_qss
from olap.vehicle.powertrain import ICE, Electric, PowerLimited
from olap.vehicle.tyre import Tyre
from olap.vehicle import G, Aero, load_vehicle

from conftest import ROOT, fz_total, mu_x_ref, mu_y_ref, resistance_ref

RPM = 2 * math.pi / 60


# ---------------------------------------------------------------------- formulas
def test_gravity_constant():
    assert G == 9.81  # the seed paper's value (fz0 = 1000 kg * 9.81 / 4 = 2452.5 N)


@pytest.mark.parametrize("tyre", [Tyre(), Tyre(pdy2=0.07, pdx2=0.03, fz0=1800.0),
                                  Tyre(pdy3=3.0, gamma=0.12, lambda_muy=0.93, lambda_mux=1.05)])
def test_tyre_limits_match_reduced_pacejka(tyre):
    car = Vehicle(mass=870.0, aero=Aero(cda=1.0, cla=3.0, rho=1.18), tyre=tyre)
    v = np.linspace(0.0, 90.0, 37)
    fz = fz_total(car.mass, 1.18, 3.0, v)
    np.testing.assert_allclose(car.normal_load(v), fz, rtol=1e-13)
    fx, fy = car.tyre_limits(v)
    # identical formulas written twice: agreement to round-off
    np.testing.assert_allclose(fx, mu_x_ref(tyre, fz) * fz, rtol=1e-12)
    np.testing.assert_allclose(fy, mu_y_ref(tyre, fz) * fz, rtol=1e-12)
    c0, c1 = tyre.lateral_coeffs()
    np.testing.assert_allclose(c0 * fz + c1 * fz ** 2, fy, rtol=1e-12)
    # at the nominal load per tyre (Fz = 4 fz0) dfz = 0: mu = pdx1, pdy1 (times the scalings)
    fz_nom = 4 * tyre.fz0
    assert tyre.mu_x(fz_nom) == pytest.approx(tyre.pdx1 * tyre.lambda_mux, rel=1e-14)
    assert tyre.mu_y(fz_nom) == pytest.approx(
        tyre.pdy1 * tyre.lambda_muy / (1 + tyre.pdy3 * tyre.gamma ** 2), rel=1e-14)


@pytest.mark.parametrize("grade", [0.0, 0.06, -0.1])
def test_resistance_matches_eq1(grade):
    car = Vehicle(mass=950.0, aero=Aero(cda=1.1, cla=3.3), tyre=Tyre(frr=0.015))
    for v in (0.0, 10.0, 45.0, 80.0):
        assert car.resistance(v, grade) == pytest.approx(resistance_ref(car, v, grade),
                                                         rel=1e-12, abs=1e-9)


def test_rotating_mass_only_in_longitudinal_inertia():
    car = Vehicle(mass=1000.0, rotating_mass=35.0)
    assert car.mass_long == 1035.0
    assert car.normal_load(0.0) == pytest.approx(1000.0 * G)
    assert car.resistance(0.0) == pytest.approx(car.tyre.frr * 1000.0 * G)


@pytest.mark.parametrize("cla, pdy2", [(0.0, 0.0), (3.3, -0.1), (2.0, 0.05), (0.0, -0.2)])
def test_apex_speed_is_root_of_lateral_balance(cla, pdy2):
    car = Vehicle(mass=1000.0, aero=Aero(cda=0.9, cla=cla), tyre=Tyre(pdy2=pdy2),
                  powertrain=PowerLimited(310000.0))
    for radius in (8.0, 40.0, 120.0):
        def f(v):
            fz = fz_total(car.mass, 1.2, cla, v)
            return car.mass * v * v / radius - mu_y_ref(car.tyre, fz) * fz

        v_ref = brentq(f, 0.5, car.speed_cap, xtol=1e-13)
        # closed form vs root finding: round-off only
        assert car.apex_speed(1.0 / radius) == pytest.approx(v_ref, rel=1e-9)
        assert car.apex_speed(-1.0 / radius) == pytest.approx(v_ref, rel=1e-9)  # |kappa|
    # no curvature, no limit but the cap
    assert car.apex_speed(0.0) == car.speed_cap
    np.testing.assert_allclose(car.apex_speed(np.array([0.0, 1 / 40.0])),
                               [car.speed_cap, car.apex_speed(1 / 40.0)])


def test_power_limited_top_speed():
    P = 250000.0
    car = Vehicle(mass=900.0, aero=Aero(cda=0.9, cla=2.0), powertrain=PowerLimited(P))
    v_ref = brentq(lambda v: P / v - resistance_ref(car, v), 1.0, 199.0, xtol=1e-12)
    # olap interpolates the crossing on a 0.05 m/s grid: error ~ curvature * dv^2, < 1e-4
    assert car.top_speed == pytest.approx(v_ref, rel=1e-4)
    assert car.speed_cap == pytest.approx(1.25 * car.top_speed)


def test_electric_envelope():
    pt = Electric(max_power=200000.0, max_torque=500.0, gear_ratio=8.0, wheel_radius=0.32,
                  max_rpm=15000.0)
    v = np.array([1.0, 10.0, 20.0, 40.0, 60.0, 70.0])
    v_max = 15000.0 * RPM * 0.32 / 8.0
    assert pt.max_speed == pytest.approx(v_max)
    ref = np.where(v <= v_max, np.minimum(500.0 * 8.0 / 0.32, 200000.0 / v), 0.0)
    np.testing.assert_allclose(pt.drive_force(v), ref, rtol=1e-12)
    np.testing.assert_allclose(pt.engine_rpm(v), v * 8.0 / 0.32 / RPM, rtol=1e-12)


# ---------------------------------------------------------------------- gears (eq. 5)
def _gear_forces_ref(pt, v):
    """Wheel force in each gear, computed from eq. 5 directly; 0 above the rev limit."""
    out, rpms = [], []
    for gr in pt.gear_ratios:
        rpm = gr * pt.final_drive * v / pt.wheel_radius / RPM
        torque = np.interp(rpm, pt.rpm, pt.torque)
        force = pt.torque_factor * torque * gr * pt.final_drive * pt.driveline_efficiency \
            / pt.wheel_radius
        # (at the rev limit itself the gear is still available; 1e-12 for the rounding of
        # rpm at max_speed)
        out.append(np.where(rpm <= pt.rpm_limit * (1 + 1e-12), force, 0.0))
        rpms.append(rpm)
    return np.array(out), np.array(rpms)


def test_gear_choice_maximises_wheel_force(lmp3):
    pt = lmp3.powertrain
    assert isinstance(pt, ICE) and len(pt.gear_ratios) == 6
    v = np.linspace(0.5, pt.max_speed, 1500)
    forces, rpms = _gear_forces_ref(pt, v)
    gear = pt.gear(v)
    best = forces.max(axis=0)
    chosen = forces[gear - 1, np.arange(len(v))]
    # the engaged gear gives the largest wheel force (= the most power at this road speed)
    np.testing.assert_allclose(chosen, best, rtol=1e-12)
    np.testing.assert_allclose(pt.drive_force(v), best, rtol=1e-12)
    # rev limit respected in the engaged gear, and reported rpm is that gear's
    rpm = pt.engine_rpm(v)
    np.testing.assert_allclose(rpm, rpms[gear - 1, np.arange(len(v))], rtol=1e-12)
    assert np.all(rpm <= pt.rpm_limit * (1 + 1e-12))
    # every gear is used, in order, upshifts only as speed grows
    assert set(gear) == set(range(1, 7))
    assert np.all(np.diff(gear) >= 0)
    # the top of each gear is the rev limit or the power crossover to the next, never beyond
    for g in range(1, 6):
        top = v[gear == g].max()
        assert pt.gear_ratios[g - 1] * pt.final_drive * top / pt.wheel_radius / RPM \
            <= pt.rpm_limit + 1e-9


def test_ice_max_speed_is_rev_limit_in_top_gear(lmp3):
    pt = lmp3.powertrain
    v_max = pt.rpm_limit * RPM * pt.wheel_radius / (pt.gear_ratios[-1] * pt.final_drive)
    assert pt.max_speed == pytest.approx(v_max, rel=1e-12)
    assert pt.drive_force(v_max * 0.999) > 0 and pt.drive_force(v_max * 1.001) == 0
    # the speed cap honours the rev limiter
    assert lmp3.speed_cap <= pt.max_speed + 1e-12


def test_lap_gears_and_rpm_on_estoril(estoril_lap, lmp3):
    pt = lmp3.powertrain
    lap = estoril_lap
    assert np.all(lap.rpm <= pt.rpm_limit + 1e-6)
    forces, _ = _gear_forces_ref(pt, lap.v)
    np.testing.assert_array_equal(lap.gear, forces.argmax(axis=0) + 1)
    assert lap.gear.max() == 6 and lap.gear.min() >= 1


# ---------------------------------------------------------------------- construction
@pytest.mark.parametrize("name", ["lmp3", "electric_prototype", "formula_student"])
def test_bundled_vehicles_load(name):
    car = Vehicle.from_toml(ROOT / "problems" / "vehicles" / f"{name}.toml")
    assert car.mass > 0 and car.top_speed > 20.0
    assert car.speed_cap >= car.top_speed * (1 - 1e-12)


VEHICLE_FILES = sorted((ROOT / "problems" / "vehicles").glob("*.toml"))


@pytest.mark.parametrize("path", VEHICLE_FILES, ids=[p.stem for p in VEHICLE_FILES])
def test_every_vehicle_file_loads_as_its_model(path):
    """One loader: Vehicle.from_toml, load_vehicle of the path (Path or str) and of its
    [vehicle] table all give the class its model key names, and the same car."""
    from olap.vehicle.two_track import TwoTrackVehicle

    table = tomllib.loads(path.read_text())["vehicle"]
    from olap.vehicle import model_class

    cls = model_class(table.get("model", "point_mass"))
    assert cls in (Vehicle, TwoTrackVehicle) or issubclass(cls, TwoTrackVehicle)
    car = olap.Vehicle.from_toml(path)
    assert type(car) is cls and car.model == table.get("model", "point_mass")
    assert load_vehicle(path) == car and load_vehicle(str(path)) == car
    assert load_vehicle(table) == car and Vehicle.from_dict(table) == car
    assert cls.from_toml(path) == car and cls.from_dict(table) == car


def test_a_model_class_insists_on_its_own_model(tmp_path):
    from olap.vehicle.two_track import TwoTrackVehicle

    point_mass = tmp_path / "car.toml"
    point_mass.write_text('[vehicle]\nmodel = "point_mass"\nmass = 1000.0\n')
    assert Vehicle.from_toml(point_mass) == Vehicle(mass=1000.0)
    with pytest.raises(VehicleError) as err:
        TwoTrackVehicle.from_toml(point_mass)
    assert str(err.value) == (f"{point_mass}: vehicle.model = 'point_mass': a two-track vehicle "
                              f"needs model = 'two_track' (allowed: 'point_mass', 'two_track', 'dynamic')")
    # no model key: the class's own model is the default
    assert type(TwoTrackVehicle.from_dict(
        {k: v for k, v in _table("lmp3_two_track").items() if k != "model"})) is TwoTrackVehicle
    assert Vehicle.from_dict({"mass": 1000.0}) == Vehicle(mass=1000.0)


@pytest.mark.parametrize("model, needle", [
    ("two_trak", "vehicle.model = 'two_trak': unknown model (did you mean 'two_track'?); "
                 "allowed: 'point_mass', 'two_track'"),
    ("pointmass", "(did you mean 'point_mass'?)"),
    ("bicycle", "vehicle.model = 'bicycle': unknown model; allowed: 'point_mass', 'two_track'"),
    (2, "vehicle.model = 2: unknown model; allowed: 'point_mass', 'two_track'"),
])
def test_unknown_model(tmp_path, model, needle):
    with pytest.raises(VehicleError) as err:
        load_vehicle({"model": model, "mass": 1000.0})
    assert needle in str(err.value)
    path = tmp_path / "car.toml"
    path.write_text(f"[vehicle]\nmodel = {model!r}\nmass = 1000.0\n".replace("'", '"'))
    with pytest.raises(VehicleError) as err:
        Vehicle.from_toml(path)
    assert str(err.value).startswith(f"{path}: vehicle.model = ") and needle in str(err.value)
    with pytest.raises(VehicleError, match=r"\[vehicle\] must be a table"):
        load_vehicle(["mass", 1000.0])


def test_a_third_model_plugs_in_by_registering(monkeypatch, tmp_path):
    """A model registered with register_model loads through the same loader, from a table or
    a file, with the loader's errors; the built-in models are untouched."""
    from dataclasses import dataclass

    import olap.vehicle.loader as vehicle
    from olap.errors import check_keys

    @dataclass(frozen=True)
    class Bicycle(Vehicle):  # the vehicle-model interface of the point mass, its own model
        name: str = "bike"
        mass: float = 100.0
        model = "bicycle"

        @classmethod
        def _from_table(cls, d):
            check_keys(d, ("model", "name", "mass"), "[vehicle] (model = 'bicycle')",
                       VehicleError)
            return cls(**{k: v for k, v in d.items() if k != "model"})

    monkeypatch.setattr(vehicle, "MODELS", dict(vehicle.MODELS))  # restored after the test
    assert vehicle.register_model("bicycle", Bicycle) is Bicycle
    assert load_vehicle({"model": "bicycle", "mass": 80.0}) == Bicycle(mass=80.0)
    path = tmp_path / "bike.toml"
    path.write_text('[vehicle]\nmodel = "bicycle"\nname = "fixie"\nmass = 9.0\n')
    assert Vehicle.from_toml(path) == Bicycle(name="fixie", mass=9.0) == Bicycle.from_toml(path)
    assert type(load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")) is Vehicle
    with pytest.raises(VehicleError) as err:
        load_vehicle({"model": "bicycel"})
    assert "(did you mean 'bicycle'?); allowed: 'point_mass', 'two_track', 'dynamic', 'bicycle'" in \
        str(err.value)
    path.write_text('[vehicle]\nmodel = "bicycle"\nmas = 9.0\n')
    with pytest.raises(VehicleError, match=r"bike.toml: \[vehicle\] \(model = 'bicycle'\): "
                                           r"unknown key 'mas' \(did you mean 'mass'\?\)"):
        load_vehicle(path)
    with pytest.raises(VehicleError, match="a bicycle vehicle needs model = 'bicycle'"):
        Bicycle.from_dict({"model": "point_mass", "mass": 1000.0})
    # a lazy entry ("module:Class") is imported when first asked for
    monkeypatch.setattr(vehicle, "_test_bicycle", Bicycle, raising=False)
    vehicle.register_model("bicycle", "olap.vehicle.loader:_test_bicycle", replace=True)
    assert type(load_vehicle({"model": "bicycle"})) is Bicycle
    with pytest.raises(ValueError, match="already registered"):
        vehicle.register_model("two_track", Bicycle)
    with pytest.raises(TypeError, match="_from_table"):
        vehicle.register_model("car", object)


def test_the_loader_has_no_import_cycle():
    """olap.vehicle does not import the two-track package; either can be imported first."""
    import subprocess
    import sys

    for first in ("olap.vehicle", "olap.vehicle.two_track"):
        code = (f"import sys, {first}\n"
                "from olap.vehicle import load_vehicle\n"
                f"car = load_vehicle({str(ROOT / 'problems/vehicles/lmp3_two_track.toml')!r})\n"
                "assert type(car).__name__ == 'TwoTrackVehicle'\n")
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def _table(name):
    return tomllib.loads((ROOT / "problems" / "vehicles" / f"{name}.toml").read_text())["vehicle"]


def test_with_params_and_get(lmp3):
    heavy = lmp3.with_params({"mass": 1100.0, "aero.cla": 4.0, "vehicle.tyre.pdy1": 1.8})
    assert (heavy.mass, heavy.aero.cla, heavy.tyre.pdy1) == (1100.0, 4.0, 1.8)
    assert heavy.aero.cda == lmp3.aero.cda and lmp3.mass == 1025.0  # a copy
    assert lmp3.get("tyre.fz0") == 2513.8
    with pytest.raises(VehicleError, match="unknown vehicle parameter 'aero.cdx'"):
        lmp3.get("aero.cdx")


ICE_OK = {"type": "ice", "rpm": [1000.0, 5000.0, 7000.0], "torque": [300.0, 500.0, 400.0],
          "gear_ratios": [3.0, 2.0, 1.5]}


@pytest.mark.parametrize("table, needle", [
    ({"mass": -5.0}, "vehicle.mass = -5.0: must be a finite number > 0"),
    ({"mass": 0.0}, "vehicle.mass = 0.0"),
    ({"mass": "heavy"}, "must be a number"),
    ({}, "missing key 'mass'"),
    ({"mass": 1000.0, "rotating_mas": 5.0}, "did you mean 'rotating_mass'"),
    ({"mass": 1000.0, "aero": {"cdaa": 1.0}}, "did you mean 'cda'"),
    ({"mass": 1000.0, "tyre": {"pdy11": 1.0}}, "did you mean 'pdy1'"),
    ({"mass": 1000.0, "powertrain": dict(ICE_OK, gear_ratio=[1.0])},
     "did you mean 'gear_ratios'"),
    ({"mass": 1000.0, "powertrain": dict(ICE_OK, gear_ratios=[1.5, 2.0, 3.0])},
     "strictly descending"),
    ({"mass": 1000.0, "powertrain": dict(ICE_OK, gear_ratios=[3.0, 3.0])}, "strictly descending"),
    ({"mass": 1000.0, "powertrain": dict(ICE_OK, rpm=[1000.0, 7000.0, 5000.0])},
     "strictly increasing"),
    ({"mass": 1000.0, "powertrain": dict(ICE_OK, torque=[300.0, 500.0])}, "same length"),
    ({"mass": 1000.0, "powertrain": {"type": "ice", "rpm": [1.0, 2.0]}}, "missing key"),
    ({"mass": 1000.0, "powertrain": dict(ICE_OK, rpm_limit=500.0)}, "rpm_limit = 500.0"),
    ({"mass": 1000.0, "powertrain": {"type": "jet"}}, "allowed: 'power', 'ice', 'electric'"),
    ({"mass": 1000.0, "tyre": {"pdy1": 0.0}}, "vehicle.tyre.pdy1 = 0.0: must be > 0"),
    ({"mass": 1000.0, "tyre": {"pdy1": -1.7}}, "vehicle.tyre.pdy1 = -1.7: must be > 0"),
    ({"mass": 1000.0, "tyre": {"pdx1": 0.0}}, "vehicle.tyre.pdx1"),
    ({"mass": 1000.0, "tyre": {"fz0": 100.0, "pdy1": 0.3, "pdy2": -0.1}},
     "friction coefficients are <= 0 at the static load"),
    ({"mass": 1000.0, "tyre": {"frr": 0.7}}, "frr"),
    ({"mass": 1000.0, "aero": {"rho": 0.0}}, "vehicle.aero.rho"),
    ({"mass": 1000.0, "aero": {"cda": -1.0}}, "vehicle.aero.cda"),
    ({"mass": 1000.0, "model": "bicycle"},
     "vehicle.model = 'bicycle': unknown model; allowed: 'point_mass', 'two_track'"),
    ({"mass": 1000.0, "model": "two_track"}, "[vehicle]: missing key 'chassis'"),
    ({"mass": 1000.0, "powertrain": {"max_power": -3.0}}, "max_power"),
    ({"mass": 1000.0, "powertrain": {"type": "electric", "drive_efficiency": 1.5}},
     "efficiency in (0, 1]"),
])
def test_bad_vehicle_tables(table, needle):
    with pytest.raises(VehicleError) as err:
        Vehicle.from_dict(table)
    assert needle in str(err.value)


def test_bad_vehicle_objects():
    with pytest.raises(VehicleError, match="vehicle.mass = -1"):
        Vehicle(mass=-1.0)
    with pytest.raises(VehicleError, match="pdy1"):
        Tyre(pdy1=-0.1)
    with pytest.raises(VehicleError, match="strictly descending"):
        ICE(rpm=(1000, 6000), torque=(300, 400), gear_ratios=(1.0, 2.0))
    with pytest.raises(VehicleError, match="cannot overcome the rolling resistance"):
        Vehicle(mass=1000.0, powertrain=PowerLimited(100.0)).top_speed  # noqa: B018


def test_vehicle_toml_errors(tmp_path):
    syntax = tmp_path / "car.toml"
    syntax.write_text("[vehicle]\nmass = 1000.0\n[vehicle.aero]\ncda = 1..1\n")
    with pytest.raises(VehicleError) as err:
        Vehicle.from_toml(syntax)
    assert "TOML syntax error" in str(err.value) and "line 4" in str(err.value)
    assert str(syntax) in str(err.value)
    other = tmp_path / "other.toml"
    other.write_text("[car]\nmass = 1000.0\n")
    with pytest.raises(VehicleError, match=r"no \[vehicle\] table"):
        Vehicle.from_toml(other)
    typo = tmp_path / "typo.toml"
    typo.write_text("[vehicle]\nmass = 1000.0\n[vehicle.tyre]\npdy11 = 1.0\n")
    with pytest.raises(VehicleError) as err:
        Vehicle.from_toml(typo)
    assert str(typo) in str(err.value) and "did you mean 'pdy1'" in str(err.value)
    with pytest.raises(VehicleError, match="file not found"):
        Vehicle.from_toml(tmp_path / "none.toml")


NEGATIVE_GRIP_BUG = (
    "olap/vehicle.py Vehicle.__post_init__ checks mu_x, mu_y > 0 only at the static load, so a "
    "car whose mu_y = pdy1 + pdy2 dfz turns negative below its speed cap (here from 64 m/s, cap "
    "121 m/s) is accepted; olap/qss.py _long_force then has Fy_max < 0, r = |Fy|/Fy_max < -1 and "
    "math.sqrt(1 - r*r) raises a bare ValueError('math domain error') in the pure-Python kernel "
    "(the numba kernel instead returns NaN, silently replaced by the apex cap): expected a "
    "VehicleError at construction, or the same finite lap from both kernels")


def test_grip_that_vanishes_below_the_speed_cap_is_rejected_or_handled():
    try:
        car = Vehicle(mass=1000.0, aero=Aero(cda=0.8, cla=8.0),
                      tyre=Tyre(pdy1=1.0, pdy2=-0.5), powertrain=PowerLimited(500000.0))
    except VehicleError:
        return  # a fix may reject the car up front
    assert car.tyre_limits(70.0)[1] < 0 and car.speed_cap > 70.0  # the premise
    tr = Track.from_segments([{"type": "straight", "length": 1500.0},
                              {"type": "arc", "length": 300.0, "radius": 200.0,
                               "direction": "left"}], ds=2.0, closed=False, start_speed=30.0)
    try:
        py = solve_qss(tr, car, use_numba=False)
    except olap.OlapError:
        return  # a fix may refuse to solve, with a proper error
    fast = solve_qss(tr, car)
    assert np.all(np.isfinite(py.v))
    np.testing.assert_allclose(py.v, fast.v, atol=1e-9)
