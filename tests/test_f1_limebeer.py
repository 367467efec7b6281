"""The Perantoni-Limebeer 2014 F1 car (problems/vehicles/f1_limebeer2014.toml): its file carries
fastest-lap's figures, the simple Pacejka tyre and the brake cap are dynamic-tier options with
errors naming their keys, and a coarse optimal lap on fastest-lap's flat Catalunya lands near
fastest-lap's own (77.791 s, bench/bench_f1.py; skipped when ../shared is missing)."""
import math

import pytest

import olap
from olap.errors import VehicleError
from olap.vehicle import load_vehicle
from olap.vehicle.dynamic.rows import KAPPA

from conftest import ROOT, shared_file

CAR = ROOT / "problems" / "vehicles" / "f1_limebeer2014.toml"
FASTEST_LAP = 77.791438  # s: fastest-lap's f1_optimal_laptime_catalunya_discrete.xml, 0660208


def test_the_file_carries_fastest_laps_figures():
    car = load_vehicle(CAR)
    assert car.model == "dynamic" and car.mass == 660.0
    assert car.aero.cda == pytest.approx(0.9 * 1.5) and car.aero.cla == pytest.approx(3.0 * 1.5)
    ch = car.chassis
    assert (ch.wheelbase, ch.cog_height, ch.track_front, ch.yaw_inertia) == (3.4, 0.3, 1.46, 450)
    assert ch.front_weight_fraction == pytest.approx(1.6 / 3.4, rel=1e-15)
    assert car.front_downforce_fraction == pytest.approx(1.5 / 3.4, rel=1e-15)
    assert car.powertrain.max_power == 735499.0 and car.driven == "rear"
    assert car.brake_front_fraction == 0.6
    assert car.brake_max_force == pytest.approx(2 * 5000.0 / 0.33, rel=1e-15)
    for t in (car.slip_front, car.slip_rear):
        # (the floor at mu_min = 1 adds FLOOR_WIDTH^2 / (4 (mu - 1)) < 1e-6)
        assert (t.mu_x(2000.0), t.mu_y(6000.0)) == pytest.approx((1.75, 1.45), rel=1e-6)
        assert t.lambda_max(2000.0) == pytest.approx(math.radians(9.0), rel=1e-15)
    # the quasi-static twin has the same peak friction (the reduced-Pacejka twin's)
    assert car.quasi_static.tyre_front.mu_x(4 * 4000.0) == pytest.approx(1.575, rel=1e-14)
    # its NLP: a slip ratio per wheel, the tyre's figures as parameters, its own structure
    assert set(KAPPA) <= set(car.ocp_segment_variables("free"))
    assert "slip_front.mu_y_max_1" in car.parameter_names()
    assert car.file_key("slip_rear.qx") == "vehicle.tyre.rear.qx"
    assert car.with_params({"slip_front.mu_x_max_1": 1.6}).slip_front.mu_x_max_1 == 1.6


def test_the_default_tyre_has_no_slip_ratios():
    car = load_vehicle(ROOT / "problems" / "vehicles" / "lmp3_dynamic.toml")
    assert car.slip_front is None and car.brake_max_force is None
    assert not set(KAPPA) & set(car.ocp_segment_variables("free"))
    assert not any(p.startswith("slip_") for p in car.parameter_names())


def _with(tmp_path, old, new):
    text = CAR.read_text()
    assert old in text
    path = tmp_path / "car.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("old, new, msg", [
    ('model = "pacejka_simple"', 'model = "magic"', "vehicle.tyre.model = 'magic': allowed"),
    ("qx = 1.9", "qx = 1.9\nb = 10.0", "unknown key 'b'"),
    ("max_force = 30303.030303030304", "max_force = -1.0",
     "vehicle.brakes.max_force = -1.0: must be a finite number > 0"),
    ("mu_min = 1.0 ", "mu_min = -1.0 ", "vehicle.tyre.mu_min = -1.0: must be >= 0"),
    ("lambda_max_1 = 0.15707963267948966", "lambda_max_1 = 9.0",
     "vehicle.tyre.lambda_max_1 = 9.0: must be < pi/2"),
])
def test_bad_keys_are_named(tmp_path, old, new, msg):
    with pytest.raises(VehicleError, match=msg.replace("(", r"\(")):
        load_vehicle(_with(tmp_path, old, new))


def test_a_two_track_car_refuses_the_slip_tyre(tmp_path):
    path = _with(tmp_path, 'model = "dynamic"', 'model = "two_track"')
    with pytest.raises(VehicleError, match="unknown key"):
        load_vehicle(path)


def test_coarse_lap_on_catalunya_near_fastest_lap():
    """At 12 m (386 nodes) the lap is 77.09 s, 0.9 % under fastest-lap's and 0.5 % under
    olap's converged 77.50 s (bench/bench_f1.py: the mesh table in docs/dynamic.md): a band of
    -2 % .. +1 % holds the coarse mesh's error and the models' differences."""
    path = shared_file("tracks/fastest-lap/catalunya.xml")
    track = olap.Track.from_xml(path, ds=12.0)
    lap = olap.solve_ocp(track, load_vehicle(CAR), line="free")
    assert lap.success, lap.message
    assert 0.98 * FASTEST_LAP < lap.time < 1.01 * FASTEST_LAP
    # the brakes' cap holds and the slip ratios stay on the rising branch (|kappa| <= 0.756
    # kappa_max at most, kappa_max <= 0.11)
    assert lap.brake.max() <= load_vehicle(CAR).brake_max_force * (1 + 1e-6)
    for k in KAPPA:
        assert abs(lap.channels[k]).max() <= 0.11 * 0.76
    # its energy: the drive's own slip (slip_drag_N) is the "tyre slip", not a modelled one,
    # and with the cornering drag it makes the OCP's tyre term; the store is the traction
    # (drive efficiency 1): to float rounding
    e = olap.energy(lap)
    assert e.losses["tyre slip"] > 0
    assert e.losses["tyre slip"] + e.losses["cornering drag"] == \
        pytest.approx(e.traction_split["tyre"], rel=1e-12)
    assert e.store == pytest.approx(e.traction, rel=1e-9)


def test_problem_file_reads_the_shared_track():
    shared_file("tracks/fastest-lap/catalunya.xml")
    from olap.problem import Problem

    prob = Problem.from_toml(ROOT / "problems" / "f1_catalunya.toml")
    assert prob.vehicle.slip_front is not None
    assert prob.track.s[-1] == pytest.approx(4634.15, abs=0.01)  # the file's track_length
    assert not prob.track.is_3d
