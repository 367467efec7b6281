"""The dynamic two-track car (``olap.vehicle.dynamic``): its file, its steady state against the
quasi-static car's closed-form lateral limit and the bicycle's understeer closed form, its
optimal laps, energy and budgets."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import fsolve

import olap
from olap.ocp.lap_ocp import BUDGET_TOL
from olap.vehicle.dynamic import DynamicVehicle, MagicFormula
from olap.errors import VehicleError
from olap.util import fileio
from olap.ocp import V_SCALE, Layout
from olap.ocp.transcription import segment
from olap.vehicle.two_track import TwoTrackVehicle
from olap.vehicle import G, load_vehicle

from conftest import ROOT

VEHICLES = ROOT / "problems" / "vehicles"


@pytest.fixture(scope="module")
def lmp3():
    return load_vehicle(VEHICLES / "lmp3_dynamic.toml")


def _no_resistance(car):
    return car.with_params({"aero.cda": 0.0, "tyre_front.frr": 0.0, "tyre_rear.frr": 0.0})


# ---------------------------------------------------------------------- the file
def test_file_reads_the_dynamic_keys(lmp3):
    assert isinstance(lmp3, DynamicVehicle) and isinstance(lmp3, TwoTrackVehicle)
    assert lmp3.yaw_inertia == 1100.0 and lmp3.steering.max_rate == 1.5
    assert (lmp3.mf_front.b, lmp3.mf_rear.b) == (10.0, 11.0)
    twin = lmp3.quasi_static
    assert type(twin) is TwoTrackVehicle
    import dataclasses

    two_track = load_vehicle(VEHICLES / "lmp3_two_track.toml")  # the same figures, by design
    assert dataclasses.replace(twin, name=two_track.name) == two_track
    assert lmp3.simpler_model() is twin
    assert lmp3.file_key("chassis.yaw_inertia") == "vehicle.chassis.yaw_inertia"
    assert lmp3.with_params({"vehicle.chassis.yaw_inertia": 900.0}).yaw_inertia == 900.0
    assert lmp3.file_key("mf_rear.c") == "vehicle.tyre.rear.c"
    assert lmp3.file_key("steering.max_rate") == "vehicle.steering.max_rate"


def _table(**over):
    d = fileio.read_toml(VEHICLES / "lmp3_dynamic.toml",
                                                  VehicleError)["vehicle"]
    for key, val in over.items():
        head, _, tail = key.rpartition(".")
        t = d
        for part in filter(None, head.split(".")):
            t = t.setdefault(part, {})
        if val is None:
            t.pop(tail, None)
        else:
            t[tail] = val
    return d


@pytest.mark.parametrize("over, words", [
    ({"chassis.yaw_inertia": None}, "yaw_inertia"),
    ({"chassis.yaw_inertia": -1.0}, "vehicle.chassis.yaw_inertia"),
    ({"tyre.front.c": 1.0}, "vehicle.tyre.front.c"),
    ({"tyre.rear.e": 1.0, "tyre.rear.c": 1.2}, "no peak"),
    ({"tyre.front.b": 0.0}, "vehicle.tyre.front.b"),
    ({"steering.max_rate": 0.0}, "vehicle.steering.max_rate"),
    ({"steering.lock": 0.3}, "[vehicle.steering]"),
])
def test_bad_dynamic_keys_are_named(over, words):
    with pytest.raises(VehicleError, match=words.replace("[", r"\[").replace(".", r"\.")):
        load_vehicle(_table(**over))


def test_a_two_track_file_rejects_the_dynamic_keys():
    d = _table()
    d["model"] = "two_track"
    with pytest.raises(VehicleError, match="steering"):
        load_vehicle(d)


def test_magic_formula_peaks_at_one():
    mf = MagicFormula(b=10.0, c=1.9, e=0.3)
    a = mf.peak_slip
    assert mf.shape(a) == pytest.approx(1.0, abs=1e-12)
    grid = np.linspace(0, 3 * a, 3001)
    assert mf.shape(grid).max() <= 1.0 + 1e-12
    assert float(mf.argument(a) / mf.peak_argument) == pytest.approx(1.0, abs=1e-9)
    s = np.array([-0.9, -0.2, 0.0, 0.5, 0.99])
    assert mf.shape(mf.slip_of(s)) == pytest.approx(s, abs=1e-4)  # 400-point inverse table


# ---------------------------------------------------------------------- steady state
def _steady_rows(car, v, radius):
    """The dynamic rows of one segment in a steady turn (both nodes alike, r = v / R), as a
    function of (beta, delta, fd) -> (tangential, normal, yaw) balances."""
    lay = Layout.of(car, "fixed", None, False, nseg=1, closed=False)
    seg = segment(car, lay, "fixed", 0.0)
    fn = ca.Function("g", [seg.y, seg.d, seg.p], [seg.g])
    p = np.array([float(car.get(n)) for n in car.parameter_names()])
    k = 1.0 / radius
    d = np.array([k, k, 0.0, 1.0, 1.0, 1.0])
    mg = car.mass * G

    def rows(x):
        beta, delta, fd = x
        z = [v / V_SCALE, beta / 0.1, v * k, delta / 0.1]
        y = np.array(z + z + [fd / mg, 0.0] + [0.0] * (lay.nu - 2))
        g = np.asarray(fn(y, d, p)).ravel()
        return g[:3]  # the dynamics row (tangential), the normal and the yaw balance
    return rows


def test_understeer_closed_form_at_low_lateral_demand(lmp3):
    """At 0.5 m/s^2 on a 400 m circle the steer angle is the bicycle's L/R + K ay, with the
    understeer gradient K = (m / L) (b / C_f - a / C_r), C the axles' cornering stiffness
    B C D (D = mu_y(Fz) Fz of each wheel at its load): the load transfer's and the small
    angles' second-order terms (both ~ay^2 and ~(L/R)^2) leave the steer angle 9.4e-6 and the
    sideslip 5.9e-4 off the bicycle's (measured); 1e-4 and 3e-3 allowed."""
    car = _no_resistance(lmp3)
    radius, v = 400.0, math.sqrt(0.5 * 400.0)
    beta, delta, fd = fsolve(_steady_rows(car, v, radius), [0.0, 0.01, 0.0], xtol=1e-13)
    assert np.abs(_steady_rows(car, v, radius)([beta, delta, fd])).max() < 1e-10
    ch = car.chassis
    zf, zr = car.axle_loads(v, 0.0)
    cf = 2 * car.mf_front.b * car.mf_front.c * car.tyre_front.mu_y(4 * zf / 2) * zf / 2
    cr = 2 * car.mf_rear.b * car.mf_rear.c * car.tyre_rear.mu_y(4 * zr / 2) * zr / 2
    L = ch.wheelbase
    K = car.mass / L * (ch.b / cf - ch.a / cr)
    ay = v * v / radius
    assert delta == pytest.approx(L / radius + K * ay, rel=1e-4)
    assert K > 0  # the LMP3's rear is stiffer than its weight share: it understeers
    # and the sideslip is the bicycle's: beta = b / R - alpha_r, alpha_r = m ay a / (L C_r)
    assert beta == pytest.approx(ch.b / radius - car.mass * ay * ch.a / (L * cr), rel=3e-3)


def _stiff(car, b=40.0):
    """The car with stiff tyres (peak slip ~0.03 rad instead of ~0.11)."""
    return car.with_params({"mf_front.b": b, "mf_rear.b": b})


@pytest.mark.parametrize("radius", [40.0, 120.0])
def test_circle_speed_is_the_quasi_static_lateral_limit(lmp3, radius):
    """Without drag and rolling resistance the dynamic car's optimal lap on a circle (fixed
    line: a steady turn) runs at the quasi-static car's closed-form lateral limit: the Magic
    Formula peaks at the ellipse's mu_y Fz on every wheel. What the dynamic car has and the
    quasi-static one has not is the slip angles' geometry: each axle's lateral force is
    turned from the path's normal by its slip angle alpha, a cornering drag ~alpha m ay that
    the rear's drive must hold inside its ellipse, and a front force turned by the steer
    angle; both cost ~alpha^2 of the limit. With stiff tyres (alpha ~0.03 rad at the peak)
    that is below 0.5 % (the issue's figure); with the LMP3's own (~0.11 rad) ~1-1.5 %
    (``test_cornering_drag_costs_the_slip_angles_square``)."""
    car = _stiff(_no_resistance(lmp3))
    track = olap.Track.circle(radius, ds=2.0)
    lap = olap.solve_ocp(track, car, line="fixed")
    assert lap.success, lap.message
    v_lim = float(car.quasi_static.apex_speed(np.array([1.0 / radius]))[0])
    assert np.std(lap.v) < 1e-9 * lap.v.mean()  # a steady turn: 5e-16 measured
    # (the drive's thrust, turned into the corner by the sideslip, adds a little lateral
    # force the quasi-static car has not: the dynamic car may be a hair above the limit);
    # the slip angles' ~alpha^2: 1.86e-3 below at R = 40 m, 1.83e-3 above at 120 m (measured),
    # the issue's bound 0.5 %, 3e-3 here
    assert lap.v.mean() == pytest.approx(v_lim, rel=3e-3)


def test_circle_with_drag_matches_the_quasi_static_car(lmp3):
    """With drag the steady turn needs rear drive too; the quasi-static car's optimal lap on
    the same circle holds the same combination: within 1 % with stiff tyres (the slip
    angles' drag, ~0.03 x m ay, now adds to the aero drag the rear's drive holds: ~0.5 %)."""
    car = _stiff(lmp3)
    track = olap.Track.circle(80.0, ds=2.0)
    dyn = olap.solve_ocp(track, car, line="fixed")
    qs = olap.solve_ocp(track, car.quasi_static, line="fixed")
    assert dyn.success and qs.success
    assert dyn.time == pytest.approx(qs.time, rel=1e-2)
    assert dyn.time >= qs.time * (1 - 1e-4)


def test_cornering_drag_costs_the_slip_angles_square(lmp3):
    """The dynamic car's loss on the circle against the quasi-static limit grows as the
    square of the peak slip angle (the cornering drag alpha m ay held in the rear's
    ellipse): halving the slip (doubling B) cuts the loss to between 0.15 and 0.45 of it
    (0.25 for the square; the other terms of the loss, the sideslip's load transfer and the
    turned front force, are not all quadratic)."""
    track = olap.Track.circle(60.0, ds=2.0)
    base = _no_resistance(lmp3)
    v_lim = float(base.quasi_static.apex_speed(np.array([1 / 60.0]))[0])
    loss = []
    for b in (10.0, 20.0):
        lap = olap.solve_ocp(track, _stiff(base, b), line="fixed")
        assert lap.success
        loss.append(1 - lap.v.mean() / v_lim)
    assert loss[0] > 0 and loss[1] > 0
    assert 0.15 < loss[1] / loss[0] < 0.45


# ---------------------------------------------------------------------- laps
@pytest.fixture(scope="module")
def fs_laps():
    car = load_vehicle(VEHICLES / "formula_student_dynamic.toml")
    track = olap.Track.from_toml(ROOT / "tracks" / "fs_autocross.toml", ds=1.0)
    twin = olap.solve_ocp(track, car.quasi_static, line="free")
    lap = olap.solve_ocp(track, car, line="free")
    return car, track, twin, lap


def test_free_line_converges_near_its_quasi_static_twin(fs_laps):
    """The dynamic car drives the same peak friction with transients, steering limits and
    tyre drag on top: its lap is not faster than the quasi-static twin's beyond the models'
    steady-state difference (0.5 %, as on the circle), and within a few per cent of it."""
    car, track, twin, lap = fs_laps
    assert lap.success, lap.message
    assert lap.time >= twin.time * (1 - 5e-3)
    assert lap.time <= twin.time * 1.06
    for key in ("beta_rad", "r_radps", "delta_rad", "tyre_drag_N", "usage_rl"):
        assert key in lap.channels and np.all(np.isfinite(lap.channels[key]))
    assert np.abs(lap.channels["delta_rad"]).max() <= car.steering.max_angle + 1e-6
    dt = np.diff(lap.t)
    rate = np.abs(np.diff(lap.channels["delta_rad"][:-1])) / (0.5 * (dt[:-1] + dt[1:]))
    # the channel is at the segments' midpoints: its rate between two of them is the mean of
    # the nodes' over the two segments, bounded by the rows' max_rate (1e-6: IPOPT's tolerance)
    assert rate.max() <= car.steering.max_rate * (1 + 1e-6)
    assert lap.channels["usage_rl"].max() <= 1 + 1e-6


def test_energy_has_the_tyre_term(fs_laps):
    """The dynamic lap's wheel energy adds its tyres' cornering drag (``tyre``) to eq. 1's
    terms; its traction energy is its drive force's work fd L (the NLP's energy), which its
    traction split (with ``brakes``, braking while driving) sums to, and its net energy is
    the net force's, to round-off (1e-9)."""
    car, track, twin, lap = fs_laps
    e = olap.energy(lap)
    assert "tyre" in e.net_split and e.net_split["tyre"] > 0
    assert "tyre" not in olap.energy(twin).net_split
    fd = lap.channels["fd_N"][:-1]
    fb = lap.channels["fb_N"][:-1]
    L = np.diff(lap.t) * 0.5 * (lap.v[:-1] + lap.v[1:])
    assert e.traction == pytest.approx(np.sum(fd * L), rel=1e-9)
    assert sum(e.traction_split.values()) == pytest.approx(e.traction, rel=1e-9)
    assert e.net == pytest.approx(np.sum((fd - fb) * L), rel=1e-6, abs=1e-6 * e.traction)


def test_energy_budget_is_met(fs_laps):
    """A 90 % budget binds and is met to IPOPT's tolerance (the NLP's bound on the running
    sum moved until the lap's own energy meets it: never above, at most BUDGET_TOL = 2e-5
    below; the issue's figure was 0.1 %)."""
    car, track, twin, lap = fs_laps
    need = olap.energy(lap).store
    budgeted = olap.solve_ocp(track, car, line="free", warm_start=lap,
                              energy_budget=0.9 * need)
    assert budgeted.success, budgeted.message
    assert 0.9 * need * (1 - BUDGET_TOL) <= olap.energy(budgeted).store <= 0.9 * need * (1 + 1e-9)
    assert budgeted.time > lap.time


@pytest.mark.parametrize("diff", [{"differential": "locked"},
                                  {"differential": "limited_slip", "bias_ratio": 2.0}])
def test_differential_on_the_dynamic_car(diff):
    """A dynamic car with a locked or limited-slip differential: the left-minus-right drive of
    its driven axle is a control (dd_rear), bounded by the bias ratio's rows; the lap
    converges and is not slower than with the open differential (the open split, dd = 0, is
    one it may choose; 1e-3 for IPOPT's tolerance on a non-convex problem)."""
    import dataclasses

    track = olap.Track.from_toml(ROOT / "tracks" / "estoril.toml", ds=10.0)
    car = load_vehicle(VEHICLES / "lmp3_dynamic.toml")
    other = dataclasses.replace(car, **diff)
    assert "dd_rear" in other.ocp_segment_variables("free")
    assert other.structure_key() != car.structure_key()
    open_lap = olap.solve_ocp(track, car, line="free")
    lap = olap.solve_ocp(track, other, line="free")
    assert open_lap.success and lap.success, lap.message
    assert lap.time <= open_lap.time * (1 + 1e-3)


def test_cli_compare_models_runs_all_three_tiers(tmp_path, capsys):
    """``olap solve --compare-models`` on a dynamic car: its two simpler models beside it, a
    table of the three and a comparison of each adjacent pair, each tier's lap CSV, and the
    summary's per-model records."""
    import json

    from olap.cli import main

    problem = ROOT / "problems" / "lmp3_estoril_two_track.toml"  # its track, the dynamic LMP3
    args = ["solve", str(problem), "--ds", "8", "--method", "ocp", "--line", "free",
            "--vehicle", str(VEHICLES / "lmp3_dynamic.toml"), "--compare-models",
            "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "point mass / two-track / dynamic, OCP, free line:" in out
    assert "two-track vs point mass (OCP, free line): " in out
    assert "dynamic vs two-track (OCP, free line): " in out
    assert "tyre" in out  # the dynamic car's split
    for name in ("lap.csv", "lap_point_mass.csv", "lap_two_track.csv"):
        assert (tmp_path / name).is_file()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["compare_models"]["ocp free"]) == {"point_mass", "two_track", "dynamic"}


def test_a_line_beyond_the_steering_lock_is_named(lmp3):
    """A fixed line tighter than the steering allows (atan(L / R) > max_angle) is named in a
    failed lap's message; the free line and wide radii have no hint."""
    tight = olap.Track.circle(4.0, ds=0.5, width=20.0)
    hint = lmp3.ocp_failure_hint(tight, "fixed")
    assert "4.0 m" in hint and "steering.max_angle = 0.35" in hint
    assert lmp3.ocp_failure_hint(tight, "free") is None
    assert lmp3.ocp_failure_hint(olap.Track.circle(50.0, ds=2.0), "fixed") is None
    assert lmp3.quasi_static.ocp_failure_hint(tight, "fixed") is None
