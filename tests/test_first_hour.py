"""What a newcomer meets in the first hour (issue "the first hour"): every option does what it
says or is an error, the flagship problem's commands run end to end, Ctrl-C stops a solve,
errors come before the work, and the outputs carry what a race engineer reads.

Each test here failed on the code before its fix.
"""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

import olap
from olap import OlapError, ProblemError
from olap.cli import main
from olap.planning import capped_power_lap
from olap.problem import Problem, resolve_method

from conftest import PAPER_PROBLEM, ROOT, read_terminal, sigint_default_in_child

FS = ROOT / "problems" / "fs_autocross.toml"
FS_TT = ROOT / "problems" / "fs_autocross_two_track.toml"


@pytest.fixture(scope="module")
def estoril5():
    return Problem.from_toml(PAPER_PROBLEM, ds=5.0)


# ------------------------------------------------------------------ 1. pareto's heuristic
def test_capped_power_searches_only_cars_that_exist(estoril5):
    """The ICE LMP3 at 1 % torque cannot overcome its rolling resistance (the car cannot be
    built): the heuristic must bound its search by the weakest car that laps, and say that
    a budget below that car's energy is infeasible, instead of raising."""
    tr, car = estoril5.track, estoril5.vehicle
    with pytest.raises(OlapError):
        car.with_params({"powertrain.torque_factor": 0.01})
    lap = capped_power_lap(tr, car, budget=1.0)  # 1 J: below any car's lap
    assert not lap.success and lap.status == "infeasible"
    assert "weakest car" in lap.message
    weakest = lap.info["power_factor"]
    assert 0.01 < weakest < 1.0
    # a budget between the weakest car's energy and the full car's: a cap in between that
    # meets it, within the bisection's tolerance
    full = olap.energy(olap.solve_qss(tr, car), car).store
    mid = capped_power_lap(tr, car, budget=0.8 * full)
    assert mid.success and weakest <= mid.info["power_factor"] < 1.0
    assert olap.energy(mid, mid.vehicle).store <= 0.8 * full


def test_pareto_front_survives_a_failing_heuristic(tmp_path, monkeypatch, capsys):
    """A failure in the QSS baseline costs its column, never the front."""
    import olap.planning as planning

    def broken(*args, **kw):
        raise olap.SolverError("heuristic exploded")

    monkeypatch.setattr(planning, "capped_power_lap", broken)
    rc = main(["pareto", str(FS), "--points", "2", "--lowest", "95", "--out", str(tmp_path)])
    assert rc == 0
    rows = (tmp_path / "pareto.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[1].endswith(',error,"point mass, OCP, centre line"')
    assert "heuristic exploded" in capsys.readouterr().err


# ------------------------------------------------------------------ 2. no option ignored
def test_ocp_options_select_the_ocp_or_fail(estoril5):
    p = estoril5  # its [solver] says method = "qss"
    assert resolve_method(p) == ("qss", "fixed", "")
    method, line, note = resolve_method(p, budget=4.0)
    assert method == "ocp" and "--budget" in note
    method, line, note = resolve_method(p, line="free")
    assert (method, line) == ("ocp", "free") and "--line free" in note
    assert resolve_method(p, method="both", line="free")[:2] == ("both", "free")
    with pytest.raises(ProblemError, match="--line free needs the OCP.*--method qss"):
        resolve_method(p, method="qss", line="free")
    with pytest.raises(ProblemError, match="--budget needs the OCP"):
        resolve_method(p, method="qss", budget=4.0)
    # sweeps allow qss / ocp only: a free line selects the ocp there too
    assert resolve_method(p, line="free", allowed=("qss", "ocp"))[0] == "ocp"


def test_problem_file_qss_with_ocp_keys_is_an_error(tmp_path):
    text = (ROOT / "problems" / "lmp3_estoril.toml").read_text().replace(
        'file = "../tracks/estoril.toml"', f'file = "{ROOT / "tracks" / "estoril.toml"}"').replace(
        'file = "vehicles/lmp3.toml"', f'file = "{ROOT / "problems" / "vehicles" / "lmp3.toml"}"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('line = "fixed"', 'line = "free"'))
    with pytest.raises(ProblemError, match=r"\[solver\] line = 'free' needs the OCP"):
        Problem.from_toml(bad)
    bad.write_text(text.replace('line = "fixed"', 'line = "fixed"\nenergy_budget_kwh = 4.0'))
    with pytest.raises(ProblemError, match="energy_budget_kwh = 4.0 needs the OCP"):
        Problem.from_toml(bad)


def test_cli_free_line_runs_the_ocp_and_says_so(tmp_path, capsys):
    assert main(["solve", str(FS), "--line", "free", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "--line free selects the OCP" in out and "point mass, OCP, free line" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["method"] == "ocp" and summary["line"] == "free"


def test_cli_explicit_qss_with_a_free_line_is_one_line_exit_2(tmp_path, capsys):
    assert main(["solve", str(FS), "--method", "qss", "--line", "free",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs the OCP" in err[0]
    assert not any(tmp_path.iterdir())


# ------------------------------------------------------------------ 4. Ctrl-C
def test_interrupt_in_ipopt_raises_keyboard_interrupt(estoril5):
    """CasADi catches SIGINT inside IPOPT and returns a failed solve, which the retry used to
    restart; the interrupt must reach the caller as KeyboardInterrupt."""
    from olap.ocp import LapOCP

    p = estoril5.with_ds(2.0)
    ocp = LapOCP(p.track, p.vehicle, line="free")
    warm = olap.solve_qss(p.track, p.vehicle)
    # Python's own Ctrl-C handler, whatever this process inherited: a test run started in the
    # background of a non-interactive shell ignores SIGINT, which olap rightly leaves alone
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            ocp.solve(p.vehicle, warm_start=warm, ipopt={"tol": 1e-14, "max_iter": 3000})
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_cli_interrupt_exits_130_and_keeps_earlier_results(tmp_path):
    import pty

    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{\"earlier\": true}\n")
    (out / "lap.csv").write_text("s_m\n0\n")
    # a solve that cannot end before the interrupt: tol 1e-14 is out of reach, and without
    # IPOPT's "acceptable" stop (15 iterations within 1e-4) it runs to max_iter
    cmd = [sys.executable, "-m", "olap.cli", "solve", "--method", "ocp", "--line", "free",
           "--ds", "1", "--set", "solver.tol=1e-14", "--set", "solver.max_iter=3000",
           "--set", "solver.ipopt.acceptable_iter=0", "--out", str(out)]
    # stderr on a pseudo-terminal, so that the run shows its IPOPT line: the interrupt is sent
    # once IPOPT iterates (seen, not timed); the child with Ctrl-C's default disposition, as a
    # terminal gives it (a test run in the background of a non-interactive shell would hand it
    # an ignored SIGINT)
    master, slave = pty.openpty()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave,
                            preexec_fn=sigint_default_in_child)
    os.close(slave)
    sent = []

    def interrupt_once_iterating(shown):
        if not sent and b"iteration" in shown:
            proc.send_signal(signal.SIGINT)
            sent.append(True)

    try:
        shown = read_terminal(master, interrupt_once_iterating)
        proc.wait()
    finally:
        proc.kill()
        os.close(master)
    err_text = shown.decode(errors="replace")
    assert sent, err_text  # the run iterated before it ended
    assert proc.returncode == 130, err_text
    assert "interrupted" in err_text and "Traceback" not in err_text
    assert (out / "summary.json").read_text() == "{\"earlier\": true}\n"
    assert (out / "lap.csv").read_text() == "s_m\n0\n"
    assert sorted(p.name for p in out.iterdir()) == ["lap.csv", "summary.json"]


# ------------------------------------------------------------------ 6. errors before the work
def test_gradients_names_are_checked_before_the_solve(monkeypatch, capsys):
    import olap.ocp as ocp

    def no_solve(*args, **kw):
        raise AssertionError("solved before checking the parameter names")

    monkeypatch.setattr(ocp.LapOCP, "solve", no_solve)
    assert main(["gradients", str(FS), "--param", "cdax"]) == 2
    err = capsys.readouterr().err
    assert "'cdax' is not an OCP parameter" in err and "did you mean 'cda'" in err
    assert "aero.cda" in err and len(err.strip().splitlines()) == 1


def test_gradients_accept_the_names_the_help_lists():
    from olap.ocp.parameters import resolve_parameters

    car = Problem.from_toml(PAPER_PROBLEM, ds=5.0).vehicle
    assert resolve_parameters(car, ["cda", "vehicle.mass", "pdy1", "power", "aero.cla"]) == (
        "aero.cda", "mass", "tyre.pdy1", "powertrain.torque_factor", "aero.cla")
    tt = Problem.from_toml(ROOT / "problems" / "lmp3_estoril_two_track.toml", ds=5.0).vehicle
    with pytest.raises(ProblemError, match="ambiguous: tyre_front.pdy1, tyre_rear.pdy1"):
        resolve_parameters(tt, ["pdy1"])


def test_gradients_of_a_car_with_efficiency_one(tmp_path):
    """type = "power" has drive_efficiency = 1.0 by default: the bound derivative's step must
    stay inside [0, 1] (it stepped to 1.000001 and raised VehicleError)."""

    p = Problem.from_toml(FS)
    car = olap.Vehicle(name="power car", mass=300.0,
                       powertrain=olap.vehicle.parse_powertrain({"type": "power",
                                                                 "max_power": 60000.0}))
    assert car.powertrain.drive_efficiency == 1.0
    g = p.with_vehicle(car).gradients(parameters=["mass", "powertrain.drive_efficiency"])
    assert g.dT["mass"] > 0 and math.isfinite(g.dT["powertrain.drive_efficiency"])
    assert g.dE["powertrain.drive_efficiency"] < 0  # more efficient: less store energy


def test_unwritable_out_fails_before_solving(monkeypatch, capsys, tmp_path):
    import olap.qss as qss

    def no_solve(*args, **kw):
        raise AssertionError("solved before checking --out")

    monkeypatch.setattr(qss, "solve_qss", no_solve)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["solve", str(FS), "--out", str(blocker / "out")]) == 2
    assert "cannot write" in capsys.readouterr().err


# ------------------------------------------------------------------ 7. track or car by path
def test_track_vehicle_and_set_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["solve", "--track", str(ROOT / "tracks" / "fs_autocross.toml"),
                 "--vehicle", str(ROOT / "problems" / "vehicles" / "formula_student.toml"),
                 "--out", str(out)]) == 0
    base = json.loads((out / "summary.json").read_text())
    assert base["track"] == "FS autocross" and base["problem"] == "Formula Student EV at FS autocross"
    assert main(["solve", "--track", str(ROOT / "tracks" / "fs_autocross.toml"),
                 "--vehicle", str(ROOT / "problems" / "vehicles" / "formula_student.toml"),
                 "--set", "vehicle.mass=400", "--set", "track.ds=1", "--out", str(out)]) == 0
    heavy = json.loads((out / "summary.json").read_text())
    assert heavy["lap_time_s"] > base["lap_time_s"] and heavy["ds_m"] < base["ds_m"]
    assert main(["solve", str(FS), "--set", "vehicle.masss=400", "--out", str(out)]) == 2
    assert "unknown key 'masss' (did you mean 'mass'?)" in capsys.readouterr().err


# ------------------------------------------------------------------ 8. outputs
def test_printed_summary_has_sector_and_corner_times(tmp_path, capsys):
    assert main(["solve", "--ds", "5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    for k, t in enumerate(summary["sector_times_s"]):
        assert f"Sector {k + 1} (s)" in out and f"{t:.3f}" in out
    assert "T1 R" in out and "time from entry to exit" in out


def test_average_speed_is_length_over_time_on_any_line(estoril5):
    from olap.ocp import solve_ocp

    p = Problem.from_toml(FS)
    free = solve_ocp(p.track, p.vehicle, line="free")
    assert free.success and free.distance != pytest.approx(free.length, rel=1e-3)
    assert free.avg_speed == pytest.approx(p.track.length / free.time, rel=1e-12)


def test_two_track_lap_csv_has_wheel_loads_and_usage(tmp_path):
    assert main(["solve", str(FS_TT), "--out", str(tmp_path)]) == 0
    with open(tmp_path / "lap.csv", newline="") as fh:
        assert fh.readline().startswith("# olap lap: two-track, QSS, centre line;")
        rows = list(csv.reader(fh))
    col = {n: np.array([float(r[i]) for r in rows[1:]]) for i, n in enumerate(rows[0])}
    for w in ("fr", "fl", "rr", "rl"):
        assert f"fz_{w}_N" in col and f"usage_{w}" in col
    p = Problem.from_toml(FS_TT)
    total = sum(col[f"fz_{w}_N"] for w in ("fr", "fl", "rr", "rl"))
    # the four wheel loads carry the weight and the downforce (CSV: 6 significant digits)
    assert total == pytest.approx(p.vehicle.normal_load(col["v_mps"]), rel=1e-4)


def test_no_negative_zero_in_the_pareto_table():
    from olap.planning import ParetoPoint

    pt = ParetoPoint(budget=1.0, lap=None, store=1.0, dT_dE=0.0)
    assert math.copysign(1.0, pt.seconds_per_kwh) == 1.0


def test_validate_prints_the_columns_it_recognised(tmp_path, capsys):
    lap = olap.solve_qss(*(lambda p: (p.track, p.vehicle))(Problem.from_toml(FS)))
    log = tmp_path / "log.csv"
    log.write_text("Distance [m],Speed [km/h]\n" + "".join(
        f"{s:.3f},{v * 3.6:.3f}\n" for s, v in zip(lap.s, lap.v)))
    assert main(["validate", str(FS), "--measured", str(log)]) == 0
    out = capsys.readouterr().out
    assert "distance = 'Distance [m]' [m]" in out and "speed = 'Speed [km/h]' [km/h]" in out


def test_ocp_sweep_keeps_the_problems_energy_budget():
    """[solver] energy_budget_kwh applies to an OCP sweep's variants (it was dropped)."""

    p = Problem.from_toml(ROOT / "problems" / "electric_estoril_limited.toml")  # 4 kWh
    table = p.sweep({"vehicle.aero.cda": [0.6, 1.2]}, method="ocp", progress=False)
    assert all(r["success"] for r in table.rows)
    # the budget binds (the car's unconstrained lap needs ~4.4 kWh); IPOPT's 1e-6 tolerance
    assert np.all(table.column("store_energy_kWh") <= 4.0 * (1 + 1e-5))
