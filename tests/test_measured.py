"""olap.measured: reading logged laps (names, units, alignment, errors) and comparing them with
simulated laps (the seed paper's Tables 1-2)."""
from __future__ import annotations

import numpy as np
import pytest

import olap
from olap.errors import ProblemError
from olap.measured import MeasuredLap, compare, table
from olap.problem import Problem

from conftest import PAPER_PROBLEM


@pytest.fixture(scope="module")
def problem():
    return Problem.from_toml(PAPER_PROBLEM, ds=5.0)


@pytest.fixture(scope="module")
def sim(problem):
    return olap.solve_qss(problem.track, problem.vehicle)


def write(tmp_path, text, name="log.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------- compare
def test_compare_known_speed_scaling(sim):
    """Measured v = 0.95 sim v on the same distances: the measured lap takes 1/0.95 as long
    (+5.26 %) at 0.95 the top speed (-5 %), so the simulation's errors against it are -5 % in
    lap time and +5.26 % in average and top speed."""
    meas = MeasuredLap.from_arrays(speed=0.95 * sim.v, distance=sim.s)
    assert meas.time == pytest.approx(sim.time / 0.95, rel=1e-12)
    assert meas.top_speed == pytest.approx(0.95 * sim.top_speed)
    c = compare(sim, meas)
    err = c.errors
    assert err["lap_time"] == pytest.approx(-5.0, abs=1e-9)
    assert err["top_speed"] == pytest.approx(100 * (1 / 0.95 - 1), abs=1e-9)
    assert err["avg_speed"] == pytest.approx(100 * (1 / 0.95 - 1), abs=1e-9)
    assert "energy" not in err and c.energy is None
    # same length: the predicted real-trajectory time is the lap time
    assert c.predicted_time.sim == pytest.approx(sim.time)
    # RMS of 0.05 v over distance (the nodes' spacing as weights: a segment table's mesh
    # has its nodes at the segments' joints, so the steps differ)
    w = np.gradient(sim.s)
    assert c.rms_speed_error == pytest.approx(
        0.05 * np.sqrt(np.sum(w * sim.v ** 2) / np.sum(w)) * 3.6, rel=2e-3)
    assert c.max_speed_error == pytest.approx(0.05 * sim.top_speed * 3.6)
    text = c.to_text()
    for word in ("Lap time", "Avg speed", "Top speed", "Error (%)", "RMS speed error",
                 "-5.00", "5.26"):
        assert word in text
    assert "Pred real trajec time" not in text  # same length: nothing to predict


def test_compare_shorter_trajectory_and_energy(sim, problem):
    """A real lap 100 m shorter (the paper's case): its distance is scaled to the simulated
    length for the RMS error, and the predicted time subtracts the 100 m at the sim's average
    speed. Fuel litres become kWh with the car's energy density."""
    L = sim.distance
    meas = MeasuredLap.from_arrays(speed=sim.v, distance=sim.s * (L - 100.0) / L,
                                   fuel_litres=2.0)
    c = compare(sim, meas, vehicle=problem.vehicle)
    assert c.real_length == pytest.approx(L - 100.0)
    assert c.predicted_time.sim == pytest.approx(sim.time - 100.0 / sim.avg_speed)
    assert c.rms_speed_error == pytest.approx(0.0, abs=1e-9)  # same profile once scaled
    e = olap.energy(sim, problem.vehicle).store_kwh
    density = problem.vehicle.powertrain.fuel_energy_density
    assert c.energy.real == pytest.approx(2.0 * density)
    assert c.energy.sim == pytest.approx(e)
    assert c.errors["energy"] == pytest.approx(100 * (e / (2.0 * density) - 1))
    text = " ".join(c.to_text().split())
    assert "Pred real trajec time" in text
    assert f"{L:.0f} m simulated vs {L - 100:.0f} m driven" in text
    d = c.as_dict()
    assert d["energy"]["unit"] == "kWh" and d["real_length_m"] == pytest.approx(L - 100)


def test_paper_tables_from_their_figures():
    """The paper's Tables 1-2 come out of its published figures (errors to the paper's
    rounding; the simulated trajectory is 100 m longer than the real one)."""
    real = MeasuredLap.from_figures(98.295, 164.5, 257.0, energy_kwh=19.22, length=4500.0,
                                    name="Real")
    racelap = MeasuredLap.from_figures(99.588, 167.7, 256.6, energy_kwh=19.51, length=4600.0,
                                       name="RaceLap")
    pmsim = MeasuredLap.from_figures(91.507, 179.5, 267.6, energy_kwh=22.98, length=4600.0,
                                     name="PMSim")
    t1 = compare(racelap, real).errors
    assert [round(t1[k], 2) for k in ("lap_time", "avg_speed", "top_speed")] == \
        [1.32, 1.95, -0.16]
    assert round(t1["predicted_time"], 2) == -0.87
    assert round(t1["energy"], 1) == 1.5
    t2 = compare(pmsim, real).errors
    assert round(t2["lap_time"], 1) == -6.9
    assert round(t2["predicted_time"], 1) == -8.9
    assert round(t2["avg_speed"], 1) == 9.1
    assert round(t2["top_speed"], 1) == 4.1
    assert round(t2["energy"], 2) == 19.56
    text = table([compare(racelap, real), compare(pmsim, real)])
    assert "1:37.44" in text and "1:29.50" in text and "19.56" in text
    assert text.splitlines()[0].split() == ["Real", "RaceLap", "Error", "(%)", "PMSim",
                                            "Error", "(%)"]


def test_distance_mean_speed(sim):
    meas = MeasuredLap.from_arrays(speed=sim.v, distance=sim.s)
    c = compare(sim, meas, avg_speed="distance")
    mean = np.trapezoid(sim.v, sim.s) / sim.length * 3.6
    assert c.avg_speed.sim == pytest.approx(mean) and c.avg_speed.real == pytest.approx(mean)
    assert mean > sim.avg_speed * 3.6  # distance mean >= length / time
    assert "Mean of the speed over distance" in c.to_text()
    with pytest.raises(ValueError):
        compare(sim, meas, avg_speed="median")


# ---------------------------------------------------------------------- reading
def test_units_from_headers_and_declared(tmp_path):
    p = write(tmp_path, "Distance [km],Speed [mph],Lat Acc [g]\n0,100,0.5\n0.5,110,1.0\n"
                        "1.0,120,\n")
    m = MeasuredLap.from_csv(p)
    np.testing.assert_allclose(m.s, [0, 500, 1000])
    np.testing.assert_allclose(m.v, np.array([100, 110, 120]) * 0.44704)
    np.testing.assert_allclose(m.ay[:2], np.array([0.5, 1.0]) * 9.81)
    assert m.ay[2] == pytest.approx(9.81)  # empty optional cell filled along distance
    # constant acceleration per interval: dt = 2 ds / (v0 + v1)
    v = m.v
    assert m.time == pytest.approx(2 * 500 / (v[0] + v[1]) + 2 * 500 / (v[1] + v[2]))
    # default speed unit km/h; declared units override
    p = write(tmp_path, "dist,vel\n0,36\n100,36\n")
    assert MeasuredLap.from_csv(p).time == pytest.approx(10.0)
    assert MeasuredLap.from_csv(p, units={"speed": "m/s"}).time == pytest.approx(100 / 36)
    assert MeasuredLap.from_csv(p, units={"distance": "km"}).length == pytest.approx(1e5)


def test_time_only_integrates_distance(tmp_path):
    p = write(tmp_path, "t_ms;v_kmh;throttle\n0;180,0;100\n5000;180,0;50\n10000;180,0;0\n",
              "semi.csv")
    m = MeasuredLap.from_csv(p)
    assert m.time == pytest.approx(10.0)
    assert m.length == pytest.approx(500.0)
    np.testing.assert_allclose(m.throttle, [1.0, 0.5, 0.0])


def test_columns_mapped_by_name_and_energy_counters(tmp_path):
    p = write(tmp_path, "# exported by a logger\nLapDist,GPS Speed,Fuel Level,Foo\n"
                        "0,50,60.0,1\n500,60,59.2,2\n500,60,59.2,2\n1000,70,58.0,3\n")
    m = MeasuredLap.from_csv(p, units={"speed": "m/s"})
    assert len(m.s) == 3  # the repeated sample is dropped
    assert m.fuel_litres == pytest.approx(2.0)
    m = MeasuredLap.from_csv(p, columns={"speed": "Foo", "distance": "lapdist"},
                             units={"speed": "m/s"}, fuel_litres=1.5, name="x")
    np.testing.assert_allclose(m.v, [1, 2, 3])
    assert m.fuel_litres == 1.5 and m.name == "x"
    p = write(tmp_path, "time,speed,energy [Wh]\n0,100,0\n10,100,2500\n")
    assert MeasuredLap.from_csv(p).energy_kwh == pytest.approx(2.5)


def test_reads_olaps_own_lap_csv(tmp_path, sim):
    sim.to_csv(tmp_path / "lap.csv")
    m = MeasuredLap.from_csv(tmp_path / "lap.csv")
    np.testing.assert_allclose(m.v, sim.v, rtol=1e-5)  # v_mps, in m/s by its name
    np.testing.assert_allclose(m.ax, sim.ax, rtol=1e-5, atol=1e-6)
    assert m.time == pytest.approx(sim.time, rel=1e-5)
    c = compare(sim, m)
    assert abs(c.errors["lap_time"]) < 1e-3 and c.rms_speed_error < 0.01


@pytest.mark.parametrize("text, needles", [
    ("distance,speed\n0,100\n10,fast\n20,120\n", ["row 3", "column 'speed'", "'fast'"]),
    ("distance,speed\n0,100\n10,\n", ["row 3", "column 'speed'", "empty"]),
    ("distance,speed\n0,100\n10,110\n5,120\n", ["row 4", "column 'distance'", "goes back"]),
    ("time,speed\n0,100\n2,110\n1,120\n", ["row 4", "column 'time'", "goes back"]),
    ("distance,rpm\n0,100\n10,110\n", ["no speed column", "distance, rpm"]),
    ("speed,rpm\n100,1\n110,2\n", ["distance or a time column"]),
    ("distance,speed [furlong/h]\n0,1\n1,2\n", ["column 'speed [furlong/h]'", "unknown speed unit",
                                                "km/h"]),
    ("distance,speed\n0,100\n", ["1 data row"]),
    ("", ["empty file"]),
    ("distance,speed\n0,0\n10,0\n", ["row 3", "speed is 0"]),
])
def test_bad_files_name_file_row_and_column(tmp_path, text, needles):
    p = write(tmp_path, text)
    with pytest.raises(ProblemError) as exc:
        MeasuredLap.from_csv(p)
    msg = str(exc.value)
    assert str(p) in msg
    for needle in needles:
        assert needle in msg


def test_bad_mappings_and_units(tmp_path):
    p = write(tmp_path, "distance,speed\n0,100\n10,110\n")
    with pytest.raises(ProblemError, match="no column 'Sped'.*did you mean"):
        MeasuredLap.from_csv(p, columns={"speed": "Sped"})
    with pytest.raises(ProblemError, match="unknown column role 'sped'.*did you mean 'speed'"):
        MeasuredLap.from_csv(p, units={"sped": "m/s"})
    with pytest.raises(ProblemError, match="unknown speed unit 'knots'"):
        MeasuredLap.from_csv(p, units={"speed": "knots"})
    # 100 and 110 read as m/s is fine; 400 m/s is not a car
    p = write(tmp_path, "distance,speed\n0,100\n10,400\n")
    with pytest.raises(ProblemError, match=r"row 3.*1440 km/h.*not plausible"):
        MeasuredLap.from_csv(p, units={"speed": "m/s"})
    with pytest.raises(ProblemError, match="file not found"):
        MeasuredLap.from_csv(tmp_path / "missing.csv")


def test_scaled_and_figures_only(sim):
    m = MeasuredLap.from_arrays(speed=sim.v, distance=sim.s).scaled(1000.0)
    assert m.length == pytest.approx(1000.0) and m.time == pytest.approx(sim.time)
    f = MeasuredLap.from_figures(98.295, 164.5, 257.0, energy_kwh=19.22)
    assert not f.has_trace and f.length is None
    c = compare(sim, f)
    assert c.predicted_time.sim is None and c.rms_speed_error is None
    assert "Pred real trajec time" not in c.to_text()
    assert "1:38.295" in c.to_text()


def test_cli_validate_prints_the_paper_table(tmp_path, capsys):
    """`olap validate` on a synthetic log 4 % slower than the QSS lap: lap-time error -4 %
    (sim vs real), within 0.2 % for the 10 Hz sampling of the log."""
    import numpy as np

    import olap
    from olap.cli import main
    from olap.problem import Problem

    pb = Problem.from_toml(PAPER_PROBLEM, ds=5.0)
    lap = olap.solve_qss(pb.track, pb.vehicle)
    t = np.arange(0.0, lap.time / 0.96, 0.1)
    s = np.interp(t * 0.96, lap.t, lap.s)
    v = np.interp(s, lap.s, lap.v) * 0.96
    log = tmp_path / "log.csv"
    log.write_text("time [s],speed [km/h]\n" + "".join(f"{a:.2f},{b * 3.6:.4f}\n"
                                                       for a, b in zip(t, v)))
    assert main(["validate", str(PAPER_PROBLEM), "--measured", str(log), "--ds", "5"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("Lap time"))
    err = float(line.split()[-1])
    assert err == pytest.approx(-4.0, abs=0.2)
    assert main(["validate", "--measured", str(tmp_path / "missing.csv")]) == 2
    assert "missing.csv" in capsys.readouterr().err
