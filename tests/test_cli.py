"""`olap solve` end to end, and problem files (good and bad)."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import olap
from olap import ProblemError, TrackError, VehicleError
from olap.cli import main
from olap.problem import Problem, default_problem_path

from conftest import ROOT

SUMMARY_KEYS = {"lap_time_s", "avg_speed_kmh", "top_speed_kmh", "wheel_energy_kWh",
                "store_energy_kWh", "energy_split", "status", "ds_m", "smoothing"}


POINT_MASS = ROOT / "problems" / "lmp3_estoril.toml"  # the paper's point mass, QSS


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """A bare `olap solve` at a coarse step (the default problem at 2 m takes ~4 s)."""
    out = tmp_path_factory.mktemp("default")
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        rc = main(["solve", "--ds", "5", "--out", str(out)])
    return rc, out, text.getvalue()


def test_default_problem_end_to_end(default_run):
    """A bare `olap solve` solves the paper's case as a driver drives it (issue 31): the
    calibrated two-track LMP3 on the free racing line (OCP) beside its centre-line QSS, each
    lap labelled with model, method and line, and the real lap's column with each lap's
    deltas (time, top and average speed, fuel in kWh and litres), in the console table and in
    summary.json."""
    rc, out, text = default_run
    assert rc == 0
    labels = {"qss": "two-track, QSS, centre line", "ocp": "two-track, OCP, free line"}
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["laps"]) == {"qss", "ocp"}
    for method, label in labels.items():
        with open(out / f"lap_{method}.csv", newline="") as fh:
            first = fh.readline()  # the lap's label and status (issue 29)
            rows = list(csv.reader(fh))
        assert first.startswith(f"# olap lap: {label}; status ")
        header, data = rows[0], np.array(rows[1:], dtype=float)
        assert {"s_m", "v_mps", "t_s", "gear", "rpm", "drive_N"} <= set(header)
        col = {name: data[:, i] for i, name in enumerate(header)}
        rec = summary["laps"][method]
        assert rec["label"] == label and rec["model"] == "two_track" and rec["success"]
        assert SUMMARY_KEYS <= set(rec)
        assert sum(rec["energy_split"].values()) == pytest.approx(1.0, rel=1e-12)
        assert rec["smoothing"] == "exact"  # a segment table
        # the files agree with each other (CSV holds 6 significant digits: 1e-5 relative)
        assert col["t_s"][-1] == pytest.approx(rec["lap_time_s"], rel=1e-5)
        assert col["v_mps"].max() * 3.6 == pytest.approx(rec["top_speed_kmh"], rel=1e-5)
        # the real lap and this lap's deltas: (simulated - real), and in % of the real lap
        ref, d = rec["reference"], rec["deltas"]
        assert ref["lap_time"] == pytest.approx(98.295) and ref["top_speed_kmh"] == 257.0
        assert ref["fuel_per_lap_l"] == 2.0 and "fuel_per_lap_kwh" not in ref  # litres measured
        assert ref["avg_speed_kmh"] == pytest.approx(3.6 * rec["length_m"] / 98.295)
        assert d["lap_time_s"] == pytest.approx(rec["lap_time_s"] - 98.295, abs=1e-9)
        assert d["lap_time_s_pct"] == pytest.approx(100 * (rec["lap_time_s"] / 98.295 - 1))
        assert d["top_speed_kmh"] == pytest.approx(rec["top_speed_kmh"] - 257.0, abs=1e-9)
        assert d["avg_speed_kmh"] == pytest.approx(rec["avg_speed_kmh"] - ref["avg_speed_kmh"])
        assert "fuel_kwh" not in d  # no kWh measured: litres of the car's own fuel compared
        assert d["fuel_litres_pct"] == pytest.approx(100 * (rec["fuel_litres"] / 2.0 - 1))
    assert summary["reference"] == summary["laps"]["ocp"]["reference"]
    # the free line drives near the real lap (its car was fitted there at 2 m; here 5 m), the
    # centre line is no racing line: 10-20 % slower
    assert abs(summary["laps"]["ocp"]["deltas"]["lap_time_s_pct"]) < 2.0
    assert 10.0 < summary["laps"]["qss"]["deltas"]["lap_time_s_pct"] < 20.0
    # the console table: the real lap's column first, then the two laps, with delta rows
    head = next(line for line in text.splitlines() if "real lap" in line)
    assert head.index("real lap") < head.index(labels["qss"]) < head.index(labels["ocp"])
    assert text.count("  vs real lap") == 4  # time, average and top speed, fuel
    assert "1:38.295" in text and "(2.00 L)" in text
    assert "real lap: ADESS-03 LMP3, Estoril test day (seed paper, section 3)" in text


def test_qss_alone_on_the_default_problem_says_how(tmp_path, capsys):
    """The default problem's [solver] line is free: --method qss alone cannot honour it, and
    the one-line error says what can (issue 31)."""
    assert main(["solve", "--method", "qss", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[solver] line = 'free' needs the OCP" in err[0]
    assert err[0].endswith("allowed: --method ocp or both (or --line fixed: the centre line)")


def test_the_paper_point_mass_problem(tmp_path, capsys, estoril_lap):
    """The paper's own model stays at hand: problems/lmp3_estoril.toml, the point mass by the
    QSS on the centre line, with the same real lap beside it."""
    assert main(["solve", str(POINT_MASS), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["label"] == "point mass, QSS, centre line"
    assert summary["lap_time_s"] == pytest.approx(estoril_lap.time, rel=1e-12)
    assert summary["deltas"]["lap_time_s"] == pytest.approx(estoril_lap.time - 98.295)
    assert "real lap" in out and "the paper's table: `python bench/paper_table.py`" in out


def test_ds_option_changes_the_step(tmp_path, capsys):
    assert main(["solve", str(POINT_MASS), "--ds", "5", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    # 4182 m in round(4182 / 5) = 836 equal steps
    assert summary["ds_m"] == pytest.approx(4182.0 / 836, rel=1e-6)
    assert "ds = 5.00 m" in capsys.readouterr().out


def test_explicit_problem_path(tmp_path):
    path = ROOT / "problems" / "fs_autocross.toml"
    assert main(["solve", str(path), "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["closed"] is False and summary["start_speed_kmh"] == 0.0
    assert summary["store"] == "battery"


def _one_error_line(capsys):
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("olap: error: ")
    assert "Traceback" not in cap.err and "Traceback" not in cap.out
    return lines[0]


def test_missing_problem_file(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert main(["solve", str(missing), "--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys)
    assert str(missing) in line and "file not found" in line
    assert not (tmp_path / "o").exists()


def test_bad_problem_files_exit_2(tmp_path, capsys):
    cases = {
        "syntax.toml": ('name = "x"\n[track\nfile = "a.csv"\n', "line 2"),
        "typo.toml": ('name = "x"\n[trak]\nfile = "a.csv"\n[vehicle]\nmass = 1.0\n',
                      "did you mean 'track'"),
        "novehicle.toml": ('[track]\nfile = "../tracks/estoril.toml"\n', "missing [vehicle]"),
    }
    for name, (text, needle) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        assert main(["solve", str(path), "--out", str(tmp_path / "o")]) == 2, name
        assert needle in _one_error_line(capsys), name


def test_infeasible_sprint_exits_2_with_summary(tmp_path, capsys):
    path = tmp_path / "sprint.toml"
    path.write_text(
        '[track]\nclosed = false\nstart_speed = 70.0\nds = 1.0\n'
        '[[track.segment]]\ntype = "straight"\nlength = 30.0\n'
        '[[track.segment]]\ntype = "arc"\nlength = 40.0\nradius = 15.0\ndirection = "left"\n'
        f'[vehicle]\nfile = "{ROOT / "problems" / "vehicles" / "lmp3.toml"}"\n')
    out = tmp_path / "o"
    assert main(["solve", str(path), "--out", str(out)]) == 2
    line = _one_error_line(capsys)
    assert "infeasible" in line and "start speed" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "infeasible" and summary["success"] is False
    assert not (out / "lap.csv").exists()  # a failed lap is not written as a result


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "usage" in capsys.readouterr().out


def test_debug_after_the_command_shows_the_exception(tmp_path):
    with pytest.raises(ProblemError, match="file not found"):
        main(["solve", str(tmp_path / "nope.toml"), "--debug"])


def test_debug_before_the_command_shows_the_exception(tmp_path):
    with pytest.raises(ProblemError):
        main(["--debug", "solve", str(tmp_path / "nope.toml")])


# ---------------------------------------------------------------------- problem files
def test_default_problem_file():
    path = default_problem_path()
    assert path.name == "lmp3_estoril_two_track.toml" and path.is_file()
    p = Problem.from_toml(path)
    assert p.vehicle.name == "LMP3 two-track" and p.track.name == "Estoril"
    assert (p.solver["method"], p.solver["line"]) == ("both", "free")
    assert p.reference.lap_time == pytest.approx(98.295)
    # the nearest step that divides the lap into whole segments (4182 / 1045 m)
    assert p.with_ds(4.0).track.ds == pytest.approx(4.0, rel=1e-3)


@pytest.mark.parametrize("text, error, needle", [
    ('[track]\nfile = "../tracks/estoril.toml"\n[vehicle]\nmass = 1000.0\n[solver]\n'
     'method = "fast"\n', ProblemError, "allowed: qss, ocp, both"),
    ('[track]\nfile = "../tracks/estoril.toml"\n[vehicle]\nmass = 1000.0\n[solver]\n'
     'metod = "qss"\n', ProblemError, "did you mean 'method'"),
    ('[track]\nfile = "../tracks/estoril.toml"\nds = 0.001\n[vehicle]\nmass = 1000.0\n',
     TrackError, "must be a step in [0.05, 50] m"),
    ('[track]\nfile = "../tracks/estoril.toml"\nclosed = "yes"\n[vehicle]\nmass = 1000.0\n',
     ProblemError, "must be true or false"),
    ('[track]\nds = 2.0\n[vehicle]\nmass = 1000.0\n', ProblemError, "needs 'file'"),
    ('[track]\nfile = "../tracks/estoril.toml"\n[vehicle]\nmass = -1.0\n', VehicleError,
     "vehicle.mass = -1.0"),
    ('[track]\nfile = "../tracks/estoril.toml"\n[vehicle]\nfile = "x.toml"\nmass = 1.0\n',
     ProblemError, "takes no other keys"),
    ('[track]\nfile = "missing.csv"\n[vehicle]\nmass = 1000.0\n', TrackError, "file not found"),
])
def test_bad_problem_tables(tmp_path, text, error, needle):
    # written inside problems/'s sibling layout so that ../tracks resolves
    problems = tmp_path / "problems"
    problems.mkdir()
    (tmp_path / "tracks").mkdir()
    (tmp_path / "tracks" / "estoril.toml").write_text(
        (ROOT / "tracks" / "estoril.toml").read_text())
    path = problems / "p.toml"
    path.write_text(text)
    with pytest.raises(error) as err:
        Problem.from_toml(path)
    assert needle in str(err.value)
    assert isinstance(err.value, olap.OlapError)


def test_problem_ds_override_out_of_range():
    with pytest.raises(TrackError, match=r"must be a step in \[0.05, 50\] m"):
        Problem.from_toml(default_problem_path(), ds=100.0)
    assert math.isclose(Problem.from_toml(default_problem_path(), ds=3.0).track.ds,
                        4182.0 / 1394, rel_tol=1e-9)
