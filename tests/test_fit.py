"""olap.fit: calibrating a car to a measured lap (olap/calibration.py).

The synthetic logs are made from a hidden car: a shipped vehicle with 3-5 parameters perturbed
by 5-15 %, lapped by the solver, resampled in time at 15 Hz, with 1 km/h of speed noise and a
0.5 % distance scale error (a logger's wheel-speed distance). The fit starts from the shipped
car and must find the hidden one.
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.calibration import FitResult, parameter_groups, set_toml_value
from olap.errors import ProblemError
from olap.measured import MeasuredLap
from olap.problem import Problem
from olap.qss import solve_qss
from olap.track import Track

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "tracks"
LMP3 = ROOT / "problems" / "lmp3_estoril.toml"
LMP3_TT = ROOT / "problems" / "lmp3_estoril_two_track.toml"

# Recovery tolerance of the issue: identifiable parameters within 2 %. With 1 km/h noise on
# ~1400 samples the standard errors are 0.05-0.4 % (FitResult.std_errors), so 2 % is 5+ sigma:
# a pass is not luck, and a biased fit (a wrong alignment, Jacobian or residual) fails it.
RECOVERY = 0.02
# the logs of the QSS tests below are driven on the centre line, and fitted on it: the fit's
# warning that a centre line is no racing line is right in general and moot here (a test of it
# is below, test_a_centre_line_fit_to_a_real_lap_warns)
pytestmark = pytest.mark.filterwarnings("ignore:fit on the track's centre line")


def _log(lap, rate=15.0, noise_kmh=1.0, scale=1.005, seed=0, path=None):
    """A logged lap from a simulated one: samples in time at ``rate`` Hz (and at the lap's end,
    as a beacon-split lap has), speed noise, distance scaled by ``scale``."""
    rng = np.random.default_rng(seed)
    t = np.append(np.arange(0.0, lap.time, 1.0 / rate), lap.time)
    dist = np.asarray(lap.s, float) if path is None else path
    s = np.interp(t, lap.t, dist) * scale
    v = np.interp(t, lap.t, lap.v) + rng.normal(0.0, noise_kmh / 3.6, len(t))
    return MeasuredLap.from_arrays(v, distance=s, time=t, name="synthetic")


def _hidden(car, factors):
    return car.with_params({n: car.get(n) * f for n, f in factors.items()})


def _recovered(result, hidden):
    return {n: result.values[n] / hidden.get(result.groups[n][0]) - 1 for n in result.parameters}


# ---------------------------------------------------------------------------- QSS
def test_qss_fit_recovers_a_hidden_car_from_a_noisy_log():
    pb = Problem.from_toml(LMP3, ds=4.0)
    factors = {"tyre.lambda_muy": 1.08, "aero.cda": 0.92, "powertrain.torque_factor": 0.94,
               "tyre.lambda_mux": 0.90}
    hidden = _hidden(pb.vehicle, factors)
    measured = _log(solve_qss(pb.track, hidden))
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=list(factors), method="qss")
    assert isinstance(res, FitResult) and res.success, res.message
    err = _recovered(res, hidden)
    assert all(abs(e) < RECOVERY for e in err.values()), err
    assert all(res.identifiable.values()), res.warnings
    # the residual left is the noise: RMS within 15 % of 1 km/h (1400 samples: the RMS of pure
    # noise is within ~4 % of sigma; the rest is the 15 Hz resampling of a piecewise-linear lap)
    rms = float(np.sqrt(np.mean(res.residuals["speed"] ** 2))) * 3.6
    assert 0.9 < rms < 1.15, rms
    # standard errors are honest: every recovered error within 4 of them
    for n in res.parameters:
        assert abs(res.values[n] - hidden.get(n)) < 4 * res.std_errors[n] + 1e-9, n


def test_collinear_parameters_are_flagged_not_reported_as_fitted():
    """mu_y = pdy1 * lambda_muy (eq. 4): the data fix the product only."""
    pb = Problem.from_toml(LMP3, ds=4.0)
    hidden = _hidden(pb.vehicle, {"tyre.lambda_muy": 1.06})
    measured = _log(solve_qss(pb.track, hidden))
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.pdy1", "tyre.lambda_muy"],
                   method="qss")
    assert not res.identifiable["tyre.pdy1"] and not res.identifiable["tyre.lambda_muy"]
    assert any("correlated" in w or "singular" in w for w in res.warnings), res.warnings
    # their product is still found (to the recovery tolerance)
    prod = res.values["tyre.pdy1"] * res.values["tyre.lambda_muy"]
    want = pb.vehicle.get("tyre.pdy1") * hidden.get("tyre.lambda_muy")
    assert abs(prod / want - 1) < RECOVERY


def test_fit_to_summary_figures_alone():
    """A lap known by its time and top speed fixes two parameters; the fit reproduces the
    figures of a hidden car (no noise: to the solver's tolerance)."""
    pb = Problem.from_toml(LMP3, ds=4.0)
    hidden = _hidden(pb.vehicle, {"tyre.lambda_muy": 0.93, "aero.cda": 1.10})
    lap = solve_qss(pb.track, hidden)
    measured = MeasuredLap.from_figures(lap.time, top_speed_kmh=lap.top_speed * 3.6)
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.lambda_muy", "aero.cda"],
                   method="qss")
    assert res.success and res.targets == ("time", "top_speed")
    assert abs(res.lap.time / lap.time - 1) < 1e-5
    assert abs(res.lap.top_speed / lap.top_speed - 1) < 1e-5
    err = _recovered(res, hidden)
    # the QSS is piecewise smooth in p: two figures pin two parameters to ~1e-4 here
    assert all(abs(e) < 2e-3 for e in err.values()), err
    with pytest.raises(ProblemError, match="at most 2"):
        olap.fit(pb.track, pb.vehicle, measured, method="qss",
                 parameters=["tyre.lambda_muy", "aero.cda", "mass"])


def test_fit_energy_target_uses_the_fuel_figure():
    """A fuel figure [L] becomes store energy through the car's fuel energy density; fitting
    the engine efficiency to it reproduces the hidden car's fuel (eq. 2 / efficiencies)."""
    from dataclasses import replace

    from olap.vehicle.powertrain import without_stages

    pb = Problem.from_toml(LMP3, ds=4.0)
    pb = pb.with_vehicle(replace(pb.vehicle, powertrain=without_stages(pb.vehicle.powertrain)))
    hidden = _hidden(pb.vehicle, {"powertrain.engine_efficiency": 0.9})
    lap = solve_qss(pb.track, hidden)
    kwh = olap.energy(lap, hidden).store_kwh
    litres = kwh / hidden.powertrain.fuel_energy_density
    measured = MeasuredLap.from_figures(lap.time, fuel_litres=litres)
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["powertrain.engine_efficiency"],
                   targets=["energy"], method="qss")
    assert res.success
    assert abs(res.values["powertrain.engine_efficiency"]
               / hidden.get("powertrain.engine_efficiency") - 1) < 1e-6
    assert abs(res.figures["energy"][2] / (kwh * 3.6e6) - 1) < 1e-6


def test_start_offset_of_a_log_is_found():
    """A log whose beacon is 600 m after the track's start line: align='shift' finds it (to
    the alignment grid's step of length/2048, ~2 m) and the fit is as good as aligned."""
    pb = Problem.from_toml(LMP3, ds=4.0)
    hidden = _hidden(pb.vehicle, {"tyre.lambda_muy": 1.05, "aero.cda": 0.95})
    lap = solve_qss(pb.track, hidden)
    L, off = lap.length, 600.0
    d = np.linspace(0.0, L, 2001)  # the log's own distance from its beacon
    v = np.interp((d + off) % L, lap.s, lap.v)
    v += np.random.default_rng(3).normal(0, 1 / 3.6, len(v))
    measured = MeasuredLap.from_arrays(v, distance=d, name="offset log")
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.lambda_muy", "aero.cda"],
                   align="shift", method="qss")
    assert abs(res.shift - off) < 2 * L / 2048 + 1e-9, res.shift
    err = _recovered(res, hidden)
    assert all(abs(e) < RECOVERY for e in err.values()), err


# ---------------------------------------------------------------------------- OCP
@pytest.mark.parametrize("where", ["estoril", "Monza"])
def test_ocp_free_line_fit_recovers_a_hidden_car(where):
    """The issue's check: a hidden car lapped by the OCP on a free line, logged at 15 Hz with
    noise and a 0.5 % distance error; the OCP fit on the free line finds it within 2 %, with
    the Jacobian from the NLP's parametric sensitivities."""
    from olap.calibration.alignment import path_distance as _path
    from olap.ocp import LapOCP

    if where == "estoril":
        pb = Problem.from_toml(LMP3, ds=5.0)
        track = pb.track
    else:
        if not (SHARED / f"{where}.csv").exists():
            pytest.skip("../shared/tracks is not beside the checkout")
        pb = Problem.from_toml(LMP3, ds=5.0)
        track = Track.from_csv(SHARED / f"{where}.csv", ds=5.0)
    factors = {"tyre.lambda_muy": 0.92, "aero.cda": 1.07, "tyre.lambda_mux": 1.10}
    hidden = _hidden(pb.vehicle, factors)
    lap = LapOCP(track, hidden, line="free").solve(hidden)
    assert lap.success
    measured = _log(lap, path=_path(lap), seed=7)
    res = olap.fit(track, pb.vehicle, measured, parameters=list(factors), method="ocp",
                   line="free")
    assert res.success, res.message
    assert res.lap.info["line"] == "free"
    err = _recovered(res, hidden)
    assert all(abs(e) < RECOVERY for e in err.values()), (err, res.table())
    # the Jacobian came from the sensitivities: a handful of solves, not one per parameter
    # per iteration (finite differences would need (1 + 3) per iteration)
    assert res.nfev <= 3 * res.njev + 3


def test_lap_sensitivity_matches_finite_differences_and_the_adjoint():
    """dv/dp of every node from one KKT solve against central differences of re-solves, and
    dT/dp against the adjoint of olap.gradients (same KKT system, other side)."""
    from olap.ocp import LapOCP
    from olap.ocp.gradients import lap_gradients, lap_sensitivity

    # (at 8 m the free line's KKT system is well conditioned; at 10 m a few nodes of T6 sit
    # on a nearly degenerate active set and their dv is off by ~10 % while dT still agrees:
    # the fit's trust region checks every step against the true residuals, so it tolerates
    # that, but a test of the derivative itself needs a regular point)
    pb = Problem.from_toml(LMP3, ds=8.0)
    car = pb.vehicle
    ocp = LapOCP(pb.track, car, line="free")
    lap = ocp.solve(car, ipopt={"tol": 1e-9})
    names = ("tyre.lambda_muy", "aero.cda")
    S = lap_sensitivity(lap, names)
    G = lap_gradients(lap, names)
    for j, n in enumerate(names):
        # the adjoint and the forward solve are the same linear algebra: to round-off
        assert math.isclose(S.dT[j], G.dT[n], rel_tol=1e-8)
        assert math.isclose(S.dE[j], G.dE[n], rel_tol=1e-6)
        h = 1e-5 * car.get(n)
        up, dn = (ocp.solve(car.with_params({n: car.get(n) + k * h}), warm_start=lap,
                            ipopt={"tol": 1e-11}) for k in (1, -1))
        fw, bw = (up.v - lap.v) / h, (lap.v - dn.v) / h
        scale = np.max(np.abs(fw + bw)) / 2
        # the lap is differentiable in p where the one-sided differences agree; on a coarse
        # free line a few nodes are not (a flat optimum in n: the re-solves wander there).
        # Compare on the rest, which must be most of the lap (the test cannot pass empty).
        smooth = np.abs(fw - bw) < 0.02 * scale
        assert smooth.mean() > 0.75, smooth.mean()
        fd = (fw + bw) / 2
        # central differences at 1e-5 relative: O(h^2) truncation plus solver noise of
        # ~1e-11 / h, far below 1 % of the scale
        assert np.max(np.abs(fd - S.dv[:, j])[smooth]) < 1e-2 * scale, n
        # and the lap time, which sums over all nodes, to the same
        assert math.isclose(S.dT[j], (up.time - dn.time) / (2 * h), rel_tol=1e-4)


# ---------------------------------------------------------------------------- two-track
def test_two_track_axle_groups_tie_both_axles():
    car = Problem.from_toml(LMP3_TT, ds=5.0).vehicle
    g = parameter_groups(car, ["tyre.lambda_muy", "tyre.lambda_mux+aero.cda", "power"])
    assert g["tyre.lambda_muy"] == ("tyre_front.lambda_muy", "tyre_rear.lambda_muy")
    assert g["tyre.lambda_mux+aero.cda"] == ("tyre_front.lambda_mux", "tyre_rear.lambda_mux",
                                             "aero.cda")
    assert g["powertrain.torque_factor"] == ("powertrain.torque_factor",)
    with pytest.raises(ProblemError, match="twice"):
        parameter_groups(car, ["tyre.lambda_muy", "tyre_front.lambda_muy"])
    with pytest.raises(ProblemError, match="not a numeric vehicle parameter"):
        parameter_groups(car, ["tyre.lambda_mu"])


# ---------------------------------------------------------------------------- writing
def test_fitted_vehicle_toml_keeps_comments_and_loads_as_the_fitted_car(tmp_path):
    pb = Problem.from_toml(LMP3_TT, ds=5.0)
    grip = "tyre.lambda_mux+tyre.lambda_muy"
    hidden = _hidden(pb.vehicle, {f"tyre_{a}.lambda_mu{d}": 0.95 for a in ("front", "rear")
                                  for d in "xy"})
    measured = MeasuredLap.from_figures(solve_qss(pb.track, hidden).time)
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=[grip], method="qss")
    assert abs(res.values[grip] / hidden.get("tyre_front.lambda_mux") - 1) < 1e-4
    out = res.to_toml(tmp_path / "fitted.toml", LMP3_TT)
    text = out.read_text()
    assert text.startswith("# --- olap fit")
    assert "cog_height = 0.30" in text  # untouched lines (and their comments) kept
    data = tomllib.loads(text)
    back = olap.load_vehicle(data["vehicle"])
    for m in res.groups[grip]:
        assert math.isclose(back.get(m), res.vehicle.get(m), rel_tol=1e-6)
    # the tied axles went into the shared [vehicle.tyre] table, no per-axle tables added
    for key in ("lambda_mux", "lambda_muy"):
        assert data["vehicle"]["tyre"][key] == pytest.approx(res.values[grip], rel=1e-6)
    assert "front" not in data["vehicle"]["tyre"] and "rear" not in data["vehicle"]["tyre"]
    # a second fit written from the fitted file replaces the record, not stacks it
    res2 = olap.fit(pb.track, back, measured, parameters=[grip], method="qss")
    text2 = res2.to_toml(tmp_path / "fitted2.toml", out).read_text()
    assert text2.count("# --- olap fit:") == 1


def test_set_toml_value_places_keys():
    text = "[vehicle]\nmass = 1000.0  # kg\n\n[vehicle.aero]\ncda = 1.1\n"
    out = set_toml_value(text, "vehicle.aero", "cda", 1.234)
    assert "cda = 1.234" in out and "mass = 1000.0  # kg" in out
    out = set_toml_value(out, "vehicle.aero", "cla", 3.0)
    assert tomllib.loads(out)["vehicle"]["aero"] == {"cda": 1.234, "cla": 3.0}
    out = set_toml_value(out, "vehicle.brakes", "front_fraction", 0.6)
    assert tomllib.loads(out)["vehicle"]["brakes"]["front_fraction"] == 0.6
    assert tomllib.loads(set_toml_value(out, "vehicle", "mass", 990.0))["vehicle"]["mass"] == 990


# ---------------------------------------------------------------------------- errors
def test_bad_fit_requests_are_one_clear_error():
    pb = Problem.from_toml(LMP3, ds=5.0)
    m = MeasuredLap.from_figures(98.3, top_speed_kmh=257)
    cases = [
        (dict(parameters=["tyre.lambda_mu"]), "lambda_muy"),  # did you mean
        (dict(parameters=[]), "no parameters"),
        (dict(parameters=["aero.cda"], targets=["speed"]), "needs a measured trace"),
        (dict(parameters=["aero.cda"], targets=["energy"]), "no energy or fuel"),
        (dict(parameters=["aero.cda"], targets=["lap_time"]), "allowed"),
        (dict(parameters=["aero.cda"], method="qss", line="free"), "needs method = 'ocp'"),
        (dict(parameters=["aero.cda"], bounds={"aero.cda": (1.5 * pb.vehicle.aero.cda,
                                                              2.0 * pb.vehicle.aero.cda)}),
         "exclude"),
        (dict(parameters=["aero.cda"], bounds={"mass": (900, 1100)}), "not fitted"),
        (dict(parameters=["aero.cda"], sigma={"time": 0.0}), "must be > 0"),
        (dict(parameters=["aero.cda"], method="newton"), "allowed: 'qss', 'ocp'"),
        (dict(parameters=["aero.cda"], line="centre"), "allowed: 'free', 'fixed', 'gps'"),
        (dict(parameters=["aero.cda"], align="shift"), "is for a measured trace"),
        (dict(parameters=["aero.cda"], line="gps"), "no GPS"),
    ]
    for kw, match in cases:
        with pytest.raises(ProblemError, match=match):
            olap.fit(pb.track, pb.vehicle, m, **kw)


def test_cli_fit_to_figures_writes_the_fitted_car(tmp_path):
    """A fit to a real lap's figures drives the free line by default (the OCP): the fitted car's
    own free-line lap gives the figures back. (It was the centre-line QSS before, whose grip is
    inflated to make up for the centre line's ~12 % longer lap.)"""
    from olap.cli import main

    out = tmp_path / "fit"
    rc = main(["fit", str(LMP3), "--ds", "5", "--param", "tyre.lambda_muy", "--param",
               "aero.cda", "--lap-time", "1:38.295", "--top-speed", "257", "--out", str(out),
               "--plot"])
    assert rc == 0
    for name in ("fit.json", "vehicle_fitted.toml", "lap_fitted.csv", "lap_initial.csv",
                 "fit.png"):
        assert (out / name).exists(), name
    summary = json.loads((out / "fit.json").read_text())
    assert summary["method"] == "ocp" and summary["line"] == "free"
    car = olap.load_vehicle(out / "vehicle_fitted.toml")
    lap = olap.solve_ocp(Problem.from_toml(LMP3, ds=5.0).track, car, line="free")
    # the fitted car written to 7 digits, re-solved: to IPOPT's tolerance (~1e-3 s here)
    assert abs(lap.time - 98.295) < 0.01 and abs(lap.top_speed * 3.6 - 257) < 0.1


def test_cli_fit_errors_are_one_line(tmp_path, capsys):
    from olap.cli import main

    rc = main(["fit", str(LMP3), "--param", "aero.cda", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--measured" in err[0]
    rc = main(["fit", str(LMP3), "--param", "aero.cda", "--lap-time", "1:3x",
               "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "m:ss.sss" in err[0]
    assert not (tmp_path / "x").exists()
    # a lap known by its time alone fits one parameter (and prints as such)
    rc = main(["fit", str(LMP3), "--ds", "5", "--param", "tyre.lambda_muy", "--lap-time", "1:52",
               "--out", str(tmp_path / "y")])
    out = capsys.readouterr().out
    assert rc == 0 and "MeasuredLap('real', 1:52.000)" in out


# ---------------------------------------------------------------------------- bundled LMP3
def test_bundled_lmp3_laps_like_the_real_car_on_the_free_line():
    """The issue's bar: the two-track LMP3 problem's free-line lap within 2 % of the paper's
    real 1:38.295 and its top speed within 3 % of 257 km/h. The fit (tools/fit_lmp3.py)
    matched both to ~1e-4 at this step; the bands are the issue's, not tuned to the fit."""
    pb = Problem.from_toml(LMP3_TT)
    lap = olap.solve_ocp(pb.track, pb.vehicle, line="free")
    assert lap.success, lap.message
    assert abs(lap.time / 98.295 - 1) < 0.02, lap.time
    assert abs(lap.top_speed * 3.6 / 257.0 - 1) < 0.03, lap.top_speed * 3.6


def test_bundled_lmp3_files_agree_and_record_their_fit():
    """The point mass carries the two-track car's fitted tyre and aero figures, and the fit
    record at the top of the two-track file names the values the file holds."""
    tt = olap.load_vehicle(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    pm = olap.load_vehicle(ROOT / "problems" / "vehicles" / "lmp3.toml")
    for a in ("front", "rear"):
        for k in ("lambda_mux", "lambda_muy", "pdx1", "pdy1", "pdx2", "pdy2", "frr", "fz0"):
            assert tt.get(f"tyre_{a}.{k}") == pm.get(f"tyre.{k}"), (a, k)
    for k in ("mass", "aero.cda", "aero.cla", "powertrain.torque_factor",
              "powertrain.engine_efficiency"):
        assert tt.get(k) == pm.get(k), k
    text = (ROOT / "problems" / "vehicles" / "lmp3_two_track.toml").read_text()
    record = text[: text.index("# --- olap fit end")]
    assert f"-> {tt.get('aero.cda'):.6g}" in record
    assert f"-> {tt.get('tyre_front.lambda_muy'):.6g}" in record


# ---------------------------------------------------------------------------- logger files
DATA = ROOT / "tests" / "data"


def _fixture_truth():
    """The car the logger fixtures were made from (tests/data/make_logger_fixtures.py: a copy
    of the bundled LMP3 point mass then, lapped on its free line at 2 m)."""
    return olap.load_vehicle(DATA / "fixture_lmp3.toml")


def test_aim_log_fits_end_to_end_on_the_free_line():
    """An AIM Race Studio export (units row, beacon markers, out- and in-lap, 10 Hz, 1 km/h
    speed and 1.5 m GPS noise, 0.5 % distance error) of the bundled LMP3: its fastest lap,
    fitted from a car 8 % off in three figures, gives the car back within 2 %."""
    truth = _fixture_truth()
    measured = MeasuredLap.from_csv(DATA / "aim_estoril.csv", lap="fastest")
    start = _hidden(truth, {"tyre.lambda_muy": 0.92, "aero.cda": 1.08, "tyre.lambda_mux": 1.08})
    pb = Problem.from_toml(LMP3, ds=4.0)
    res = olap.fit(pb.track, start, measured, method="ocp", line="free",
                   parameters=["tyre.lambda_muy", "aero.cda", "tyre.lambda_mux"])
    assert res.success, res.message
    err = _recovered(res, truth)
    # 2 % as the issue asks; the fit at 4 m of a lap made at 2 m adds ~0.1 % of mesh error
    assert all(abs(e) < RECOVERY for e in err.values()), (err, res.table())


def test_motec_log_fits_on_its_own_gps_line():
    """A MoTeC i2 export fitted on the line the driver took (its GPS trace, Track.from_gps),
    with the QSS. The rebuilt line laps ~2 % away from the free-line OCP that made the log (see
    docs/calibration.md), so at the stated 1 km/h the residuals are ~5 times the noise: a
    misfit, and said so (it was reported as converged before). With the line's error stated
    as noise (sigma 6 km/h) the same fit passes its test, runs end to end, takes most of the
    lap time's error out and its sections table covers the lap."""
    measured = MeasuredLap.from_csv(DATA / "motec_estoril.csv", lap="fastest")
    assert measured.has_gps
    pb = Problem.from_toml(LMP3, ds=4.0)
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.lambda_muy", "aero.cda"],
                   line="gps", gps={"ds": 2.0})
    assert res.line == "gps" and res.method == "qss" and "gps" in res.track.info
    assert not res.success and res.status == "misfit", res.message
    assert "GPS line" in res.message and not any(res.identifiable.values())
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.lambda_muy", "aero.cda"],
                   line="gps", gps={"ds": 2.0}, sigma={"speed": 6.0 / 3.6, "time": 0.5})
    assert res.success, res.message
    t0 = res.initial_lap.time
    assert abs(res.lap.time / measured.time - 1) < min(1e-2, abs(t0 / measured.time - 1))
    assert sum(s["samples"] for s in res.sections) == len(measured.v)


def test_corner_minima_and_lateral_acceleration_targets():
    """min_speeds (each measured corner minimum against the simulated one in that corner) and
    an ay trace fix the lateral grip of a hidden car: mu_y sets the apex speeds (eq. 9-10)."""
    pb = Problem.from_toml(LMP3, ds=4.0)
    hidden = _hidden(pb.vehicle, {"tyre.lambda_muy": 1.07})
    lap = solve_qss(pb.track, hidden)
    t = np.append(np.arange(0.0, lap.time, 1 / 15), lap.time)
    v = np.interp(t, lap.t, lap.v)
    ay = np.interp(t, lap.t, lap.ay)
    m = MeasuredLap.from_arrays(v, distance=np.interp(t, lap.t, lap.s), time=t, ay=ay)
    for targets in (("min_speeds",), ("ay", "time")):
        res = olap.fit(pb.track, pb.vehicle, m, parameters=["tyre.lambda_muy"],
                       targets=targets, method="qss")
        assert res.success, (targets, res.message)
        # no noise: the hidden value to the QSS's piecewise smoothness (~1e-4)
        assert abs(res.values["tyre.lambda_muy"] / hidden.get("tyre.lambda_muy") - 1) < 2e-3, \
            (targets, res.values)


# ---------------------------------------------------------------------------- honest fits
def test_effective_samples_of_correlated_residuals():
    """n_eff = n / (1 + 2 sum rho_k): white noise has n_eff ~ n; an AR(1) sequence of
    coefficient phi has rho_k = phi^k, so n_eff -> n (1 - phi) / (1 + phi) (19x fewer at 0.9).
    Tolerance: tau's estimate scatters by ~sqrt(2 (2M + 1) / n) = 4 % relative (M ~ 2 tau = 40
    lags summed, n = 1e5), so 15 % is ~3.5 of its standard deviations."""
    from scipy.signal import lfilter

    from olap.calibration.goodness import _effective_samples

    rng = np.random.default_rng(1)
    n = 100_000
    white = rng.normal(size=n)
    assert 0.95 * n < _effective_samples(white) <= n
    phi = 0.9
    x = lfilter([1.0], [1.0, -phi], rng.normal(size=n))
    want = n * (1 - phi) / (1 + phi)
    assert abs(_effective_samples(x) / want - 1) < 0.15, (_effective_samples(x), want)


def test_a_fit_far_above_the_noise_is_a_misfit_that_says_why():
    """The issue's case: a log whose beacon is 900 m down the lap, fitted with the log's start
    taken at the track's (align='scale', the old default): residuals ~20x the noise. It is
    success False, status 'misfit', its message gives the figures and names the alignment
    first; no parameter is identified, and the table never says 'yes'."""
    pb = Problem.from_toml(LMP3, ds=4.0)
    hidden = _hidden(pb.vehicle, {"tyre.lambda_muy": 1.05, "aero.cda": 0.95})
    lap = solve_qss(pb.track, hidden)
    L, off = lap.length, 900.0
    d = np.linspace(0.0, L, 1500)
    v = np.interp((d + off) % L, lap.s, lap.v)
    v += np.random.default_rng(3).normal(0, 1 / 3.6, len(v))
    measured = MeasuredLap.from_arrays(v, distance=d, name="offset log")
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.lambda_muy", "aero.cda"],
                   align="scale", method="qss")
    assert not res.success and res.status == "misfit"
    g = res.goodness
    assert g["misfit"] and g["noise_ratio"]["speed"] > 5 and g["reduced_chi2"] > 25
    assert {"speed", "chi2"} <= set(g["reasons"])  # the trace's test and the chi-square's
    assert 1 <= g["n_eff"] < g["dof"]  # the misfit's residuals are strongly correlated
    assert "km/h against sigma 1 km/h" in res.message and "not aligned" in res.message
    assert not any(res.identifiable.values())
    assert "yes" not in res.table().split("target")[0] and "misfit" in res.table()
    assert res.as_dict()["goodness"]["misfit"] and "NOT identified" in res.record()
    # the same log aligned: a success at the noise, the start found
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.lambda_muy", "aero.cda"],
                   method="qss")
    assert res.success and not res.goodness["misfit"], res.message
    assert abs(res.shift - off) < 1.0 and 0.9 < res.goodness["noise_ratio"]["speed"] < 1.1
    assert res.alignment_errors["shift"] < 0.5


def test_a_parameter_at_its_bound_is_never_identified():
    """A lap time the car cannot reach inside its bounds: the grip ends at its bound, the
    figure is far off (a misfit), and every output says the parameter is not identified."""
    pb = Problem.from_toml(LMP3, ds=5.0)
    measured = MeasuredLap.from_figures(80.0)  # 80 s: no LMP3 laps Estoril so fast
    mu = pb.vehicle.get("tyre.lambda_muy")
    res = olap.fit(pb.track, pb.vehicle, measured, parameters=["tyre.lambda_muy"],
                   method="qss", bounds={"tyre.lambda_muy": (0.9 * mu, 1.1 * mu)})
    assert res.values["tyre.lambda_muy"] == pytest.approx(1.1 * mu, rel=1e-4)
    assert not res.success and res.status == "misfit"
    assert not res.identifiable["tyre.lambda_muy"]
    assert any("at its bound" in w for w in res.warnings)
    assert res.as_dict()["parameters"]["tyre.lambda_muy"]["at_bound"]
    assert "at its bound" in res.record() and "yes" not in res.table().split("target")[0]


def test_a_centre_line_fit_to_a_real_lap_warns():
    """Only when asked for, and then with a warning that names the bias."""
    from olap.errors import OlapWarning

    pb = Problem.from_toml(LMP3, ds=5.0)
    real = MeasuredLap.from_figures(98.295, top_speed_kmh=257)
    with pytest.warns(OlapWarning, match="centre line is no racing line.*biases grip"):
        res = olap.fit(pb.track, pb.vehicle, real, parameters=["tyre.lambda_muy"],
                       method="qss", targets=["time"])
    assert res.line == "fixed" and "centre line" in res.table()
    with pytest.warns(OlapWarning, match="centre line is no racing line"):
        olap.fit(pb.track, pb.vehicle, real, parameters=["tyre.lambda_muy"], method="ocp",
                 line="fixed", targets=["time"])


def test_readme_fit_example_gives_the_cars_own_grip_back(tmp_path, capsys):
    """The README's fit example on the car that was fitted (problems/lmp3_estoril_two_track.toml,
    its header: grip 0.769246, drag area 1.20893, on the free line at the problem's 2 m): the
    free line is the default, so it gives back the grip within one standard error (on the
    centre-line QSS, the old default, it gave 1.049, +36 %, and said 'identified')."""
    import re
    import shlex

    from olap.cli import main

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    cmd = next(line for line in readme.splitlines() if line.startswith("olap fit ")
               and "--lap-time 1:38.295" in line)
    argv = shlex.split(cmd.split("#")[0])[1:]
    assert argv[1] == "problems/lmp3_estoril_two_track.toml", cmd
    argv[1] = str(ROOT / argv[1])
    assert main(argv + ["--out", str(tmp_path / "fit")]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "fit" / "fit.json").read_text())
    p = summary["parameters"]["tyre.lambda_mux+tyre.lambda_muy"]
    header = (ROOT / "problems" / "vehicles" / "lmp3_two_track.toml").read_text()
    fitted = float(re.search(r"lambda_muy: 1 -> ([0-9.]+)", header).group(1))
    assert abs(p["value"] - fitted) < p["std_error"], (p, fitted)
    assert summary["line"] == "free" and "identified" in out
