"""Logger files (issue 15, part 2): AiM Race Studio and MoTeC i2 CSV exports, lap splitting,
units, and the synthetic logs olap writes of a simulated lap (olap.synthetic).

tests/data/aim_estoril.csv and motec_estoril.csv are two laps (with an out- and an in-lap) of
the LMP3 at Estoril on its free-line OCP racing line, written by synthetic_log
(tests/data/make_logger_fixtures.py); tests/data/estoril_logs.json holds what they hold."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.errors import ProblemError
from olap.lap import format_time
from olap.measured import LAP_LENGTH_TOLERANCE, MeasuredLap, read_log
from olap.problem import Problem
from olap.synthetic import synthetic_log
from olap.track import wgs84_to_local
from olap.vehicle import G

from conftest import PAPER_PROBLEM

DATA = Path(__file__).resolve().parent / "data"
TRUTH = json.loads((DATA / "estoril_logs.json").read_text())
FIXTURES = {"aim": DATA / "aim_estoril.csv", "motec": DATA / "motec_estoril.csv"}
SPLIT_BY = {"aim": "beacon markers", "motec": "lap channel 'Lap Number'"}


def raw_columns(path, names):
    """The named columns of a logger export as floats, read independently of olap: the rows
    after the units row that start with a number."""
    rows = list(csv.reader(Path(path).read_text().splitlines()))
    head = max(k for k, r in enumerate(rows) if r and r[0] == "Time" and len(r) > 2)
    header = rows[head]
    data = [r for r in rows[head + 2:] if r and r[0][:1].isdigit()]
    return {n: np.array([float(r[header.index(n)]) for r in data]) for n in names}


@pytest.fixture(scope="module")
def qss_lap():
    pb = Problem.from_toml(PAPER_PROBLEM, ds=5.0)
    return olap.solve_qss(pb.track, pb.vehicle)


# ---------------------------------------------------------------------- the two exports
@pytest.mark.parametrize("fmt", ["aim", "motec"])
def test_exports_split_into_their_laps(fmt):
    """Out-lap 0, laps 1 and 2, in-lap 3, at the crossing times written (to the file's 1 ms);
    the fastest is the simulated lap (2), lap 1 its 1 % slower copy; the laps' times add up
    to the log's duration (they share their ends)."""
    truth = TRUTH[fmt]
    info = read_log(FIXTURES[fmt])
    assert info.format == fmt and info.split_by == SPLIT_BY[fmt]
    assert [lp.kind for lp in info.laps] == ["out-lap", "lap", "lap", "in-lap"]
    assert [lp.number for lp in info.laps] == [0, 1, 2, 3]
    ends = [lp.end for lp in info.laps[:-1]]
    np.testing.assert_allclose(ends, truth["crossings_s"], atol=1e-3)
    np.testing.assert_allclose([lp.time for lp in info.laps[1:3]], truth["lap_times_s"],
                               atol=2e-3)
    assert info.fastest.number == truth["fastest"] == 2
    assert info.laps[0].start == 0.0
    last = raw_columns(FIXTURES[fmt], ("Time",))["Time"][-1]  # the in-lap ends with the log
    assert sum(lp.time for lp in info.laps) == pytest.approx(last, abs=1e-9)
    assert 0 <= float(info.metadata["Duration"][0]) - last < 1 / truth["rate_hz"]
    assert info.metadata["Venue"] == ["Estoril"] and info.metadata["Vehicle"] == ["LMP3"]
    if fmt == "motec":  # two key / value pairs a line
        assert info.metadata["Workbook"] == ["olap"]
        assert info.metadata["Origin Time"] == ["0.000", "s"]
        assert info.metadata["Driver"] == ["olap synthetic_log"]
    else:
        assert info.metadata["Racer"] == ["olap synthetic_log"]
        assert len(info.metadata["Segment Times"]) == 4
    text = info.describe()
    out_lap, fastest = truth["crossings_s"][0], truth["lap_times_s"][truth["fastest"] - 1]
    assert f"out-lap 0 {format_time(out_lap)}" in text
    assert f"2 {format_time(fastest)} (fastest)" in text


@pytest.mark.parametrize("fmt", ["aim", "motec"])
def test_units_read_from_the_units_row(fmt):
    """Closed forms on the fastest lap's samples: a column in g (AiM 'g', MoTeC 'G') is
    olap.vehicle.G m/s^2 per g, km/h is 1/3.6 m/s, degrees stay degrees, to round-off; the samples
    at the lap's ends are interpolated to the crossings; the distance channel's lap is the
    line's length x 1.005 (the calibration error written), to the interpolation of the
    distance at the ends (< 2 cm)."""
    truth = TRUTH[fmt]
    names = {"aim": ("Time", "GPS Speed", "LatAcc", "LonAcc", "GPS Latitude"),
             "motec": ("Time", "Ground Speed", "G Force Lat", "G Force Long", "GPS Latitude")}
    raw = raw_columns(FIXTURES[fmt], names[fmt])
    t_raw, v_raw, ay_raw, ax_raw, lat_raw = (raw[n] for n in names[fmt])
    m = MeasuredLap.from_csv(FIXTURES[fmt], lap="fastest")
    assert m.lap_number == 2 and m.complete and m.log.format == fmt
    start = m.log.lap(2).start
    inside = (t_raw > start) & (t_raw < m.log.lap(2).end)
    np.testing.assert_allclose(m.t[1:-1] + start, t_raw[inside], rtol=0, atol=1e-9)
    np.testing.assert_allclose(m.v[1:-1], v_raw[inside] / 3.6, rtol=1e-12)
    np.testing.assert_allclose(m.ay[1:-1], ay_raw[inside] * G, rtol=1e-12)
    np.testing.assert_allclose(m.ax[1:-1], ax_raw[inside] * G, rtol=1e-12)
    np.testing.assert_allclose(m.lat[1:-1], lat_raw[inside], rtol=0, atol=1e-12)
    assert m.ay[0] == pytest.approx(np.interp(start, t_raw, ay_raw) * G, rel=1e-12)
    assert m.time == pytest.approx(truth["lap_times_s"][1], abs=1e-3)
    assert m.length == pytest.approx(1.005 * truth["line_length_m"], abs=0.02)
    assert m.columns["ay"][1] == "g" and m.columns["speed"][1] == "km/h"
    assert m.columns["lat"][1] == "deg"
    # explicit units still override the units row
    m2 = MeasuredLap.from_csv(FIXTURES[fmt], lap=2, units={"ay": "m/s^2"})
    np.testing.assert_allclose(m2.ay[1:-1], ay_raw[inside], rtol=1e-12)
    assert "lap 2 of" in m.describe_lap() and "fastest of 2 complete" in m.describe_lap()


@pytest.mark.parametrize("fmt", ["aim", "motec"])
def test_the_drivers_line_from_the_gps_trace(fmt):
    """The fastest lap's GPS track is the racing line: its length within 0.3 % of the line's
    (measured < 0.1 %), so the distance channel's 0.5 % calibration error shows against it."""
    truth = TRUTH[fmt]
    m = MeasuredLap.from_csv(FIXTURES[fmt], lap="fastest")
    tr = m.gps_track(ds=2.0, width=10.0)
    assert tr.closed and tr.length == pytest.approx(truth["line_length_m"], rel=3e-3)
    assert m.length / tr.length == pytest.approx(1.005, abs=3e-3)
    assert tr.info["gps"]["origin_deg"][0] == pytest.approx(truth["origin_deg"][0], abs=0.01)
    assert np.all(tr.w_left == 5.0) and tr.name == f"{m.name} (GPS)"
    assert tr.info["gps"]["residual_m"] == pytest.approx(1.5, rel=0.15)  # the noise written


def test_choosing_a_lap():
    path = FIXTURES["aim"]
    with pytest.raises(ProblemError) as exc:
        MeasuredLap.from_csv(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    truth = TRUTH["aim"]
    times = [format_time(t) for t in truth["lap_times_s"]]
    for needle in ("2 complete laps", f"out-lap 0 {format_time(truth['crossings_s'][0])}",
                   f"1 {times[0]}", f"2 {times[1]} (fastest)",
                   "in-lap 3", "lap='fastest' or lap=N", "--lap"):
        assert needle in msg
    with pytest.raises(ProblemError, match=r"no lap 7 in the log.*allowed: 0, 1, 2, 3"):
        MeasuredLap.from_csv(path, lap=7)
    for bad in ("best", True, 1.0):
        with pytest.raises(ProblemError, match=r"lap = .*allowed: None"):
            MeasuredLap.from_csv(path, lap=bad)
    out = MeasuredLap.from_csv(path, lap=0)
    assert out.lap_kind == "out-lap" and not out.complete
    assert out.time == pytest.approx(TRUTH["aim"]["crossings_s"][0], abs=1e-3)
    with pytest.raises(ProblemError, match="is an out-lap"):
        out.gps_track()
    laps = MeasuredLap.laps(path)
    assert [lp.lap_number for lp in laps] == [0, 1, 2, 3]
    assert sum(lp.time for lp in laps) == pytest.approx(253.4, abs=1e-6)  # its last sample
    assert laps[2].name == "aim_estoril lap 2" and laps[3].lap_kind == "in-lap"


def test_cli_validate_on_a_multi_lap_log_is_one_line(capsys):
    from olap.cli import main

    assert main(["validate", "--measured", str(FIXTURES["motec"]), "--ds", "5"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "choose one" in err and "motec_estoril.csv" in err


# ---------------------------------------------------------------------- synthetic logs
def test_synthetic_kinematics_and_noise_in_closed_form(tmp_path, qss_lap):
    """One lap, no noise, no scale: the log is the lap: its time and path length to the
    file's rounding, its speeds the lap's (v linear in time over a segment). Then the noise:
    the same seed draws the same numbers, so the difference of two logs is the noise: 1 km/h
    and 1.5 m per axis RMS, within 5 % (1500 samples: the RMS's spread is 1.8 %), and the
    distance channel x 1.005 to its cm rounding."""
    lap = qss_lap
    clean = synthetic_log(lap, tmp_path / "a.csv", fmt="aim", speed_noise_kmh=0.0,
                          gps_noise_m=0.0, distance_scale=1.0)
    m = MeasuredLap.from_csv(clean.path)
    assert m.lap_number is None and m.complete and m.log.split_by == ""
    assert m.time == pytest.approx(lap.time, abs=1e-3)
    assert m.length == pytest.approx(lap.distance, abs=0.02)
    assert clean.lap_length == pytest.approx(lap.distance, rel=1e-12)
    # v is linear in time over a segment: the log's speeds are the nodes' interpolated in
    # time, to the file's rounding (1 ms of time at the lap's largest |acceleration|, 1e-3 km/h)
    a_max = float(np.max(np.abs(np.diff(lap.v) / np.diff(lap.t))))
    np.testing.assert_allclose(m.v, np.interp(m.t, lap.t, lap.v), rtol=0,
                               atol=a_max * 5e-4 + 2e-4)
    noisy = synthetic_log(lap, tmp_path / "b.csv", fmt="aim")
    r0 = raw_columns(clean.path, ("GPS Speed", "GPS Latitude", "GPS Longitude",
                                  "Distance on GPS Speed"))
    r1 = raw_columns(noisy.path, ("GPS Speed", "GPS Latitude", "GPS Longitude",
                                  "Distance on GPS Speed"))
    dv = r1["GPS Speed"] - r0["GPS Speed"]
    assert np.sqrt(np.mean(dv ** 2)) == pytest.approx(1.0, rel=0.05)
    x0, y0, _ = wgs84_to_local(r0["GPS Latitude"], r0["GPS Longitude"], clean.origin)
    x1, y1, _ = wgs84_to_local(r1["GPS Latitude"], r1["GPS Longitude"], clean.origin)
    for d in (x1 - x0, y1 - y0):
        assert np.sqrt(np.mean(d ** 2)) == pytest.approx(1.5, rel=0.05)
    np.testing.assert_allclose(r1["Distance on GPS Speed"], 1.005 * r0["Distance on GPS Speed"],
                               atol=0.006 + 0.005 * 1.005)


def test_plain_csv_log_split_at_its_distance_resets(tmp_path, qss_lap):
    """The plain CSV's lap distance resets at the line: the crossings from the resets
    (extrapolated from the first sample past the line) within 5 ms of the truth; three laps,
    the middle one the fastest, the others 0.67 % slower (spread 1 %, |k - 2| / 3)."""
    log = synthetic_log(qss_lap, tmp_path / "plain.csv", fmt="csv", laps=3, rate_hz=20.0,
                        seed=3)
    info = read_log(log.path)
    assert info.format == "csv" and info.split_by == "distance resets"
    assert [lp.kind for lp in info.laps] == ["out-lap", "lap", "lap", "lap", "in-lap"]
    np.testing.assert_allclose([lp.end for lp in info.laps[:-1]], log.crossings, atol=5e-3)
    assert info.fastest.number == log.fastest == 2
    assert log.lap_times[0] == pytest.approx(qss_lap.time * (1 + 0.01 / 3), rel=1e-12)
    m = MeasuredLap.from_csv(log.path, lap="fastest")
    assert m.time == pytest.approx(qss_lap.time, abs=5e-3)
    assert m.has_gps and m.columns["distance"] == ("distance [m]", "m")


@pytest.mark.parametrize("fmt", ["aim", "motec", "csv"])
def test_single_lap_logs_are_one_lap(tmp_path, qss_lap, fmt):
    log = synthetic_log(qss_lap, tmp_path / f"one_{fmt}.csv", fmt=fmt, laps=1)
    m = MeasuredLap.from_csv(log.path)
    assert m.log.split_by == "" and len(m.log.laps) == 1 and m.complete
    assert m.time == pytest.approx(qss_lap.time, abs=1e-3)
    assert MeasuredLap.from_csv(log.path, lap="fastest").time == m.time


def test_synthetic_log_bad_options(tmp_path, qss_lap):
    for kw, needle in ((dict(fmt="xrk"), "fmt = 'xrk'; allowed: aim, motec, csv"),
                       (dict(laps=0), "laps = 0"), (dict(rate_hz=-1.0), "rate_hz = -1.0"),
                       (dict(distance_scale=0.0), "distance_scale = 0.0")):
        with pytest.raises(olap.OlapError, match=needle.replace("(", r"\(")):
            synthetic_log(qss_lap, tmp_path / "x.csv", **kw)
    sprint = olap.solve_qss(olap.Track.straight(500.0, start_speed=10.0), qss_lap.vehicle)
    with pytest.raises(olap.OlapError, match="open sprint"):
        synthetic_log(sprint, tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()


# ---------------------------------------------------------------------- other layouts, errors
def write(tmp_path, text, name="log.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def constant_speed_rows(v=40.0, duration=300.0, rate=10.0, lap_len=None):
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    return t, np.full(t.size, v), v * t


def test_race_studio_2_layout(tmp_path):
    """Race Studio 2: 'AIM CSV File', the channel row twice, units 'sec', a row of channel ids
    below the units, the beacon markers in one cell: laps of exactly 100 s at 40 m/s."""
    t, v, s = constant_speed_rows()
    head = ['"Format","AIM CSV File"', '"Venue","Test"', '"User","Driver"',
            '"Data Source","AIM Data Logger"', '"Date","10/11/26"', '"Time","09:28:29"',
            '"Sample Rate","10"', '"Duration","300.000"', '"Segment","Session"',
            '"Beacon Markers","50.000, 150.000, 250.000, 300.000"', '""',
            '"Time","Distance","Speed"', '"Time","Distance","Speed"', '"sec","km","m/s"',
            '"","1","2"', ""]
    body = [f'"{a:.3f}","{b / 1000:.6f}","{c:.3f}"' for a, b, c in zip(t, s, v)]
    path = write(tmp_path, "\n".join(head + body) + "\n")
    info = read_log(path)
    assert info.format == "aim" and info.split_by == "beacon markers"
    assert [(lp.kind, lp.number) for lp in info.laps] == [("out-lap", 0), ("lap", 1),
                                                           ("lap", 2), ("in-lap", 3)]
    m = MeasuredLap.from_csv(path, lap=1)
    assert m.time == pytest.approx(100.0, abs=1e-9)
    assert m.length == pytest.approx(4000.0, abs=1e-6)  # km read as km
    assert m.columns["time"] == ("Time", "sec")


def test_motec_lap_number_without_beacons(tmp_path):
    """A lap-number channel alone: the crossing is taken in the middle of the sample interval
    where the number changes, so the lap times are right to one sample interval (0.1 s)."""
    t, v, s = constant_speed_rows()
    lapno = 1 + np.searchsorted([50.0, 150.0, 250.0], t, side="right")
    head = ['"Format","MoTeC CSV File",,,"Workbook",""', '"Venue","Test",,,"Worksheet",""',
            '"Sample Rate","10","Hz",,"End Time","300.000","s"', '"Beacon Markers",""', "", "",
            '"Time","Distance","Ground Speed","Lap Number"', '"s","m","m/s",""', "", ""]
    body = [f'"{a:.3f}","{b:.2f}","{c:.3f}","{n}"' for a, b, c, n in zip(t, s, v, lapno)]
    path = write(tmp_path, "\n".join(head + body) + "\n")
    info = read_log(path)
    assert info.split_by == "lap channel 'Lap Number'" and len(info.laps) == 4
    for lp in info.laps[1:3]:
        assert lp.time == pytest.approx(100.0, abs=0.1)


def test_plain_csv_with_a_units_row_and_no_fix_samples(tmp_path):
    """A plain CSV's units row ('s', 'mph', 'g', 'deg'): 1 mph = 0.44704 m/s; a fix at (0, 0)
    is no fix (NaN)."""
    path = write(tmp_path, "Time,Speed,LatAcc,Latitude,Longitude\ns,mph,g,deg,deg\n"
                           "0,100,0.5,38.75,-9.39\n1,100,0.5,0,0\n2,100,1.0,38.7501,-9.3901\n")
    m = MeasuredLap.from_csv(path)
    np.testing.assert_allclose(m.v, 100 * 0.44704)
    np.testing.assert_allclose(m.ay, [0.5 * G, 0.5 * G, G])
    assert np.isnan(m.lat[1]) and np.isnan(m.lon[1]) and m.lat[2] == 38.7501
    assert m.columns["speed"] == ("Speed", "mph")


def test_laps_of_odd_length_are_not_the_fastest(tmp_path):
    """A split beacon inside a lap (at 160 s) cuts it into a 400 m and a 3600 m part: both are
    flagged short against the usual 4000 m and neither is the fastest, though both are
    quicker than the full laps of 100 s."""
    t, v, s = constant_speed_rows(duration=400.0)
    head = ['"Format","AiM CSV File"', '"Beacon Markers","50","150","160","250","350","400"',
            "", '"Time","Distance on GPS Speed","GPS Speed"', '"s","m","m/s"', ""]
    body = [f'"{a:.3f}","{b:.2f}","{c:.3f}"' for a, b, c in zip(t, s, v)]
    info = read_log(write(tmp_path, "\n".join(head + body) + "\n"))
    assert [lp.kind for lp in info.laps] == ["out-lap", "lap", "short", "short", "lap",
                                             "in-lap"]
    assert info.laps[3].distance == pytest.approx(3600.0)
    assert 3600.0 < (1 - LAP_LENGTH_TOLERANCE) * 4000.0
    assert info.fastest.number == 1 and info.fastest.time == pytest.approx(100.0)
    assert "short 2 0:10.000 (400 m)" in info.describe()


@pytest.mark.parametrize("text, needles", [
    ('"Format","Foo CSV File"\n"Time","Speed"\n"s","km/h"\n"0","1"\n"1","2"\n',
     ["row 1", "unknown logger format 'Foo CSV File'", "AiM CSV File", "MoTeC CSV File"]),
    ('"Format","AiM CSV File"\n"Venue","x"\n\n"Time","GPS Speed"\n"s","furlong/h"\n"0","1"\n'
     '"1","2"\n', ["row 5 (units), column 'GPS Speed'", "unknown speed unit 'furlong/h'"]),
    ('"Format","AiM CSV File"\n\n"Time","GPS Speed"\n"s","km/h"\n"0","100"\n"0.1","fast"\n',
     ["row 6, column 'GPS Speed'", "'fast' is not a number"]),
    ('"Format","MoTeC CSV File"\n"Venue","x"\n"Speed","Distance"\n"0","1"\n"1","2"\n',
     ["row 4", "no channel-name row", "MoTeC i2 CSV"]),
    ('"Format","AiM CSV File"\n"Venue","x"\n',
     ["no data rows", "AiM Race Studio CSV"]),
    ('"Format","AiM CSV File"\n"Beacon Markers","12.5","lap"\n\n"Time","GPS Speed"\n'
     '"s","km/h"\n"0","100"\n"1","100"\n', ["row 2", "Beacon Markers: 'lap' is not a time"]),
    ('"Format","AiM CSV File"\n\n"Time","GPS Speed"\n"s","km/h"\n"0","100"\n"2","100"\n'
     '"1","100"\n', ["row 7, column 'Time'", "time goes back"]),
    ("distance,speed\n0,100\n3000,100\n6000,100\n10,100\n200,100\n",
     ["distance reset at row 5", "no time column", "needs the sample times"]),
])
def test_bad_logs_name_file_and_row(tmp_path, text, needles):
    path = write(tmp_path, text)
    with pytest.raises(ProblemError) as exc:
        MeasuredLap.from_csv(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and "\n" not in msg
    for needle in needles:
        assert needle in msg, msg


def test_binary_log_is_named(tmp_path):
    path = tmp_path / "session.xrk"
    path.write_bytes(b"<hCNF\x00\x00\x01\x02binary")
    with pytest.raises(ProblemError, match=r"session\.xrk: not a text CSV file \(binary.*Race "
                                           r"Studio or i2"):
        MeasuredLap.from_csv(path)


def test_gps_track_needs_a_gps_trace(tmp_path):
    path = write(tmp_path, "time,speed\n0,100\n10,100\n")
    with pytest.raises(ProblemError, match=r"no GPS trace.*columns=\{'lat'"):
        MeasuredLap.from_csv(path).gps_track()
