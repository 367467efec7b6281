"""pandas in and out (olap.frames): every table result's ``to_dataframe()``, the lap's DataFrame
round trip to the lap CSV (byte for byte), ``MeasuredLap.from_dataframe`` against
``from_csv`` on the same log, and the one-line message without pandas."""
from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace

import numpy as np
import pytest

import olap
from olap.errors import ProblemError
from olap.frames import MissingDependency
from olap.lap.frames import read_lap, write_lap_csv
from olap.measured import MeasuredLap
from olap.problem import Problem
from olap.qss import solve_qss
from olap.synthetic import synthetic_log

from conftest import ROOT

pd = pytest.importorskip("pandas", reason="pandas is not installed (pip install -e '.[test]')")

LMP3 = ROOT / "problems" / "lmp3_estoril.toml"
LMP3_TT = ROOT / "problems" / "lmp3_estoril_two_track.toml"


@pytest.fixture(scope="module")
def pb():
    return Problem.from_toml(LMP3, ds=8.0)


@pytest.fixture(scope="module")
def lap(pb):
    return solve_qss(pb.track, pb.vehicle)


# ---------------------------------------------------------------------- the lap
def test_lap_dataframe_has_the_csv_columns_and_what_the_lap_is(lap):
    df = lap.to_dataframe()
    assert list(df.columns) == lap.csv_columns()[0]
    assert df["v_kmh"].to_numpy() == pytest.approx(lap.v * 3.6, rel=1e-15)
    assert np.array_equal(df["t_s"].to_numpy(), lap.t)  # full precision, not the CSV's
    a = df.attrs
    assert a["label"] == "point mass, QSS, centre line" and a["success"] is True
    assert a["time_s"] == lap.time and a["track"] == "Estoril" and a["units"]["v_mps"] == "m/s"
    assert a["comment"].startswith("# olap lap: point mass, QSS, centre line; status ok")


@pytest.mark.parametrize("two_track", [False, True])
def test_lap_dataframe_round_trips_to_the_lap_csv_exactly(tmp_path, lap, two_track):
    """Lap.to_csv, the lap's DataFrame written as a lap CSV, and a lap CSV read into a
    DataFrame and written again: the same bytes."""
    if two_track:
        p2 = Problem.from_toml(LMP3_TT, ds=8.0)
        lap = solve_qss(p2.track, p2.vehicle)  # wheel loads and usages: more channels
    lap.to_csv(tmp_path / "a.csv")
    write_lap_csv(lap.to_dataframe(), tmp_path / "b.csv")
    assert (tmp_path / "b.csv").read_bytes() == (tmp_path / "a.csv").read_bytes()
    back = read_lap(tmp_path / "a.csv")
    write_lap_csv(back, tmp_path / "c.csv")
    assert (tmp_path / "c.csv").read_bytes() == (tmp_path / "a.csv").read_bytes()
    assert list(back.columns) == list(lap.to_dataframe().columns)
    assert back["v_mps"].to_numpy() == pytest.approx(lap.v, rel=5e-6)  # 6 digits
    assert back.attrs["label"] == lap.label and back.attrs["status"] == "ok"
    assert back.attrs["vehicle"] == lap.vehicle.name
    assert olap.read_lap(tmp_path / "a.csv").equals(back)


def test_read_lap_errors_name_the_file_and_row(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("# olap lap: x; status ok (converged)\ns_m,t_s\n0,0\n1,oops\n")
    with pytest.raises(ProblemError, match=r"bad.csv, row 4, column 't_s': 'oops'"):
        read_lap(p)
    with pytest.raises(ProblemError, match="file not found"):
        read_lap(tmp_path / "none.csv")


# ---------------------------------------------------------------------- tables
def test_every_table_result_has_to_dataframe(pb, lap, tmp_path):
    from olap.ocp.gradients import Gradients
    from olap.planning.front import Pareto, ParetoPoint
    from olap.planning.stint.output import Stint, StintLap, Strategy

    e = olap.energy(lap, pb.vehicle).store
    front = Pareto(lap, e, [ParetoPoint(e, lap, e, 0.0), ParetoPoint(0.9 * e, lap, 0.9 * e,
                                                                     -2e-7)])
    df = front.to_dataframe()
    assert df["budget_pct"].to_numpy() == pytest.approx([100.0, 90.0], rel=1e-14)
    assert df["s_per_kWh"].iloc[1] == pytest.approx(2e-7 * 3.6e6)
    g = Gradients(("mass",), {"mass": 1025.0}, {"mass": 0.03}, {"mass": 2e4}, lap.time, e, lap,
                  0.1)
    gdf = g.to_dataframe()
    assert gdf.loc["mass", "elasticity_T"] == pytest.approx(0.03 * 1025 / lap.time)
    laps = tuple(StintLap(k, "free", 1025.0 - k, 1.0, None, e, 1.5, lap.time, 0.0, 0.0, 0.0,
                          0.0, lap) for k in (1, 2))
    plan = Strategy("plan", laps, 2.2 * e, True, "ok", "")
    st = Stint(plan, {"equal": plan}, SimpleNamespace(allowance=2.2 * e), 0.0, False, (), 0.0,
               2, 0.1)
    sdf = st.to_dataframe()
    assert list(sdf.index) == [1, 2] and np.isnan(sdf.loc[1, "budget_kWh"])
    assert st.to_dataframe("equal").attrs["strategy"] == "equal energy"
    with pytest.raises(ProblemError, match="allowed: plan, equal"):
        st.to_dataframe("flat_out")
    m = MeasuredLap.from_arrays(lap.v * 0.98, distance=lap.s)
    c = olap.compare(lap, m).to_dataframe()
    assert c.loc["lap_time", "error_pct"] == pytest.approx(
        100 * (lap.time / m.time - 1), rel=1e-9)
    assert m.to_dataframe()["v_mps"].to_numpy() == pytest.approx(lap.v * 0.98)
    with pytest.raises(ProblemError, match="by its figures has no trace"):
        MeasuredLap.from_figures(98.3).to_dataframe()


@pytest.mark.filterwarnings("ignore:fit on the track's centre line")
def test_fit_tables(pb, lap):
    hidden = pb.vehicle.with_params({"aero.cda": pb.vehicle.get("aero.cda") * 0.95})
    hl = solve_qss(pb.track, hidden)
    m = MeasuredLap.from_arrays(hl.v, distance=hl.s, time=hl.t)
    res = olap.fit(pb.track, pb.vehicle, m, parameters=["aero.cda", "tyre.lambda_muy"],
                   method="qss")
    p = res.to_dataframe()
    assert list(p.index) == ["aero.cda", "tyre.lambda_muy"]
    assert p.loc["aero.cda", "fitted"] == res.values["aero.cda"]
    assert p.loc["aero.cda", "std_error"] == res.std_errors["aero.cda"]
    assert len(res.to_dataframe("sections")) == len(res.sections)
    r = res.to_dataframe("residuals")
    assert np.array_equal(r["residual_mps"].to_numpy(), res.residuals["speed"])
    assert res.to_dataframe("correlation").loc["aero.cda", "aero.cda"] == pytest.approx(1.0)
    assert "time" in res.to_dataframe("figures").index
    with pytest.raises(ProblemError, match="allowed: parameters, sections"):
        res.to_dataframe("nope")


def test_sweep_table_dataframe(tmp_path):
    fs = Problem.from_toml(ROOT / "problems" / "fs_autocross.toml")
    t = fs.sweep({"mass": [200.0, 210.0]}, executor=ThreadPoolExecutor(1))
    df = t.to_dataframe()
    assert list(df.columns) == list(t.columns) and list(df["mass"]) == [200.0, 210.0]
    assert df["lap_time_s"].to_numpy().tolist() == list(t.column("lap_time_s"))


# ---------------------------------------------------------------------- DataFrames in
def test_from_dataframe_is_from_csv_on_the_same_log(tmp_path, lap):
    """A plain CSV log of 3 laps with resetting distance, read by pandas: the same laps, the
    same samples, the same lap chosen."""
    path = tmp_path / "log.csv"
    synthetic_log(lap, path, fmt="csv", laps=3)
    df = pd.read_csv(path, float_precision="round_trip")
    a = MeasuredLap.from_csv(path, lap="fastest")
    b = MeasuredLap.from_dataframe(df, lap="fastest")
    assert b.lap_number == a.lap_number and b.log.split_by == "distance resets"
    for key in ("s", "t", "v", "ax", "ay", "lat", "lon"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert [lp.label() for lp in b.log.laps] == [lp.label() for lp in a.log.laps]
    with pytest.raises(ProblemError, match="3 complete laps"):
        MeasuredLap.from_dataframe(df)


def test_from_dataframe_columns_units_timedeltas_and_channels(lap):
    t = np.asarray(lap.t)
    df = pd.DataFrame({"elapsed": pd.to_timedelta(t, unit="s"), "GPS Speed": lap.v * 2.2369363,
                       "RPM": lap.rpm, "Driver": "olap"})
    m = MeasuredLap.from_dataframe(df, speed="GPS Speed", units={"speed": "mph"})
    assert m.v == pytest.approx(lap.v, rel=1e-7)
    assert m.time == pytest.approx(lap.time, abs=1e-9)
    assert list(m.channels) == ["RPM"]  # text columns are not channels
    assert m.channels["RPM"] == pytest.approx(lap.rpm, nan_ok=True)
    assert m.describe_columns() == "time = 'elapsed' [s], speed = 'GPS Speed' [mph]"


def test_from_dataframe_errors_name_the_frame_row_and_column(lap):
    df = pd.DataFrame({"time": lap.t, "speed": lap.v * 3.6})
    bad = df.copy()
    bad.loc[5, "speed"] = np.nan
    with pytest.raises(ProblemError, match=r"DataFrame, row 5, column 'speed'"):
        MeasuredLap.from_dataframe(bad)
    with pytest.raises(ProblemError, match="no speed column"):
        MeasuredLap.from_dataframe(df.rename(columns={"speed": "foo"}))
    with pytest.raises(ProblemError, match="no column 'vel'"):
        MeasuredLap.from_dataframe(df, speed="vel")
    with pytest.raises(ProblemError, match="a pandas DataFrame expected"):
        MeasuredLap.from_dataframe({"time": [0, 1], "speed": [1, 2]})
    with pytest.raises(ProblemError, match="is not plausible"):
        MeasuredLap.from_dataframe(df, units={"speed": "m/s"}, name="mine")


# ---------------------------------------------------------------------- without pandas
def test_without_pandas_the_call_says_what_to_install(monkeypatch, lap):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    with pytest.raises(MissingDependency) as exc:
        lap.to_dataframe()
    assert str(exc.value) == "to_dataframe() needs pandas: pip install 'olap[pandas]'"
    assert isinstance(exc.value, ImportError) and isinstance(exc.value, olap.OlapError)
