"""A problem file's [reference] table: the real car's lap (olap.lap.reference, issue 31).

Its figures are read and checked (one-line errors naming the file, the key and what is
allowed), set from the command line like any table (--set reference.KEY=VALUE), dropped when
--track replaces the track they were measured on, and every lap's deltas are (simulated -
real) exactly, in the figure's unit and in % of the real figure."""
from __future__ import annotations

import json
import math

import pytest

import olap
from olap.cli import main
from olap.errors import ProblemError
from olap.lap.energy import energy
from olap.lap.reference import Reference, parse_time
from olap.problem import Problem

from conftest import PAPER_PROBLEM, ROOT

TRACK = ROOT / "tracks" / "estoril.toml"
CAR = ROOT / "problems" / "vehicles" / "lmp3.toml"


def _problem(tmp_path, reference: str):
    path = tmp_path / "p.toml"
    path.write_text(f'[track]\nfile = "{TRACK}"\nds = 5.0\n[vehicle]\nfile = "{CAR}"\n'
                    f"[reference]\n{reference}\n")
    return path


@pytest.mark.parametrize("text, seconds", [("1:38.295", 98.295), (98.295, 98.295), (61, 61.0),
                                           ("0:59.5", 59.5), ("98.295", 98.295),
                                           ("2:00.000", 120.0)])
def test_lap_times_as_numbers_or_text(text, seconds):
    assert parse_time(text) == pytest.approx(seconds, rel=1e-15)


@pytest.mark.parametrize("text", ["1:60.0", "fast", "", -1.0, 0, math.nan, math.inf, True,
                                  "1:-3.0"])
def test_what_is_no_lap_time(text):
    with pytest.raises(ValueError):
        parse_time(text)


@pytest.mark.parametrize("line, needle", [
    ('lap_tme = "1:38.295"', "[reference]: unknown key 'lap_tme' (did you mean 'lap_time'?); "
     "allowed: avg_speed_kmh, fuel_per_lap_kwh, fuel_per_lap_l, lap_time, source, top_speed_kmh"),
    ('lap_time = "fast"', "[reference] lap_time = 'fast': must be a positive time, s as a number "
     "(98.295) or \"m:ss.sss\" text (\"1:38.295\")"),
    ("lap_time = -98.3", "[reference] lap_time = -98.3: must be a positive time"),
    ("lap_time = true", "[reference] lap_time = True: must be a positive time"),
    ("top_speed_kmh = 0", "[reference] top_speed_kmh = 0: must be a positive number (km/h)"),
    ('top_speed_kmh = "257"', "[reference] top_speed_kmh = '257': must be a positive number"),
    ("avg_speed_kmh = -1.0", "[reference] avg_speed_kmh = -1.0: must be a positive number"),
    ("fuel_per_lap_l = nan", "[reference] fuel_per_lap_l = nan: must be a positive number "
     "(L per lap)"),
    ("fuel_per_lap_kwh = [19.22]", "[reference] fuel_per_lap_kwh = [19.22]: must be a positive "
     "number (kWh per lap)"),
    ("source = 3", "[reference] source = 3: must be text"),
    ('source = "a test day"', "[reference] has no figure; allowed: lap_time, top_speed_kmh, "
     "avg_speed_kmh, fuel_per_lap_l, fuel_per_lap_kwh (and source)"),
])
def test_bad_reference_tables_are_one_line_naming_file_and_key(tmp_path, capsys, line, needle):
    path = _problem(tmp_path, line)
    with pytest.raises(ProblemError) as err:
        Problem.from_toml(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ") and needle in msg, msg
    assert main(["solve", str(path), "--out", str(tmp_path / "out")]) == 2
    out = capsys.readouterr()
    assert out.err.count("\n") == 1 and needle in out.err and not out.out
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_reference_that_is_no_table(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(f'reference = 98.3\n[track]\nfile = "{TRACK}"\n[vehicle]\nfile = "{CAR}"\n')
    with pytest.raises(ProblemError, match=r"p.toml: reference = 98.3: must be a table"):
        Problem.from_toml(path)


def test_deltas_are_simulated_minus_real(tmp_path):
    """Every delta of a lap against the [reference] is (simulated - real) and 100 (sim / real
    - 1) %, the fuel from olap.lap.energy.energy; the average speed, when not measured, is the
    track's length over the real lap time; figures not measured have no delta."""
    path = _problem(tmp_path, 'lap_time = "1:40.000"\nfuel_per_lap_kwh = 20.0\nsource = "x"')
    pb = Problem.from_toml(path)
    ref = pb.reference
    assert ref.avg_speed_kmh == pytest.approx(3.6 * pb.track.length / 100.0, rel=1e-15)
    assert ref.avg_from_length and ref.figures()["avg_speed_from"] == "track length / lap time"
    lap = olap.solve_qss(pb.track, pb.vehicle)
    d = ref.deltas(lap)
    e = energy(lap, pb.vehicle)
    assert set(d) == {"lap_time_s", "lap_time_s_pct", "avg_speed_kmh", "avg_speed_kmh_pct",
                      "fuel_kwh", "fuel_kwh_pct"}  # no top speed, no litres measured
    assert d["lap_time_s"] == lap.time - 100.0
    assert d["lap_time_s_pct"] == pytest.approx(lap.time - 100.0, rel=1e-12)  # of 100 s
    assert d["avg_speed_kmh"] == 3.6 * lap.avg_speed - ref.avg_speed_kmh
    assert d["fuel_kwh"] == e.store_kwh - 20.0
    assert d["fuel_kwh_pct"] == pytest.approx(5.0 * (e.store_kwh - 20.0), rel=1e-12)
    measured = Reference(lap_time=100.0, avg_speed_kmh=150.0).with_length(pb.track.length)
    assert measured.avg_speed_kmh == 150.0 and not measured.avg_from_length


def test_set_reference_keys_and_track_drops_the_reference(tmp_path, capsys):
    """--set reference.KEY=VALUE sets the table like any other (a bare m:ss.sss is text);
    --track replaces the track the real lap was driven on, so the reference goes with it
    (unless --set gives one); a bad key set is an error naming the option."""
    pb = Problem.from_toml(PAPER_PROBLEM, ds=5.0, overrides=["reference.lap_time=1:40.5",
                                                             "reference.top_speed_kmh=250"])
    assert pb.reference.lap_time == pytest.approx(100.5) and pb.reference.top_speed_kmh == 250
    assert pb.reference.fuel_per_lap_l == 2.0  # the file's other figures stay
    fs = ROOT / "tracks" / "fs_autocross.toml"
    assert Problem.from_toml(PAPER_PROBLEM, track=str(fs)).reference is None
    again = Problem.from_toml(PAPER_PROBLEM, track=str(fs), overrides=["reference.lap_time=60"])
    assert again.reference.lap_time == 60.0 and again.reference.fuel_per_lap_l is None
    assert main(["solve", str(PAPER_PROBLEM), "--ds", "5", "--set", "reference.lap_time=x",
                 "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("olap: error: --set reference.lap_time=x: [reference] lap_time = "
                          "'x': must be a positive time"), err
    assert main(["solve", str(PAPER_PROBLEM), "--ds", "5", "--set", "reference.lap_time=100",
                 "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["reference"]["lap_time"] == 100.0
    assert summary["deltas"]["lap_time_s"] == pytest.approx(summary["lap_time_s"] - 100.0)
    assert main(["solve", "--track", str(fs), "--vehicle", str(CAR), "--out",
                 str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "real lap" not in out
    assert "reference" not in json.loads((tmp_path / "summary.json").read_text())
