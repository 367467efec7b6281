"""FastF1 laps in: ``MeasuredLap.from_fastf1`` and ``Track.from_fastf1`` on FastF1's own
``fastf1.core.Telemetry`` objects, built offline from a simulated lap
(``olap.synthetic.synthetic_fastf1``: Speed in whole km/h, X/Y/Z in whole 1/10 m with GPS noise,
a timedelta Time, Throttle with FastF1's 104 "no data"). Nothing is downloaded: FastF1's cache is
disabled and pointed at a temporary folder, and the test checks nothing was written outside it.

The fit's bar is the issue's: the identifiable parameters of a hidden car within 2 % (as
tests/test_fit.py's, whose log has 15 Hz and exact distances; FastF1's 7.5 Hz, whole km/h and
no distance of its own leave the recovery at 0.5 % here, so 2 % is still 4+ standard errors).
"""
from __future__ import annotations

import numpy as np
import pytest

import olap
from olap.errors import OlapError, ProblemError, TrackError
from olap.measured import MeasuredLap
from olap.problem import Problem
from olap.qss import solve_qss
from olap.synthetic import synthetic_fastf1
from olap.track import Track

from conftest import ROOT

pd = pytest.importorskip("pandas", reason="pandas is not installed (pip install -e '.[test]')")
fastf1 = pytest.importorskip("fastf1", reason="fastf1 is not installed (pip install -e '.[test]')")

LMP3 = ROOT / "problems" / "lmp3_estoril.toml"
RECOVERY = 0.02
FACTORS = {"tyre.lambda_muy": 1.08, "aero.cda": 0.92, "powertrain.torque_factor": 0.94,
           "tyre.lambda_mux": 0.90}
pytestmark = pytest.mark.filterwarnings("ignore:fit on the track's centre line")


@pytest.fixture(autouse=True)
def offline_fastf1(tmp_path, monkeypatch):
    """FastF1 without a network or a cache of its own: its cache folder a temporary one, and
    disabled."""
    monkeypatch.setenv("FASTF1_CACHE", str(tmp_path / "fastf1_cache"))
    fastf1.Cache.set_disabled()
    yield
    fastf1.Cache.set_enabled()
    assert not (tmp_path / "fastf1_cache").exists()


@pytest.fixture(scope="module")
def estoril():
    pb = Problem.from_toml(LMP3, ds=4.0)
    car = pb.vehicle
    hidden = car.with_params({n: car.get(n) * f for n, f in FACTORS.items()})
    return pb.track, car, hidden, solve_qss(pb.track, hidden)


def test_synthetic_telemetry_is_fastf1s_own(estoril):
    tel = synthetic_fastf1(estoril[3])
    assert type(tel) is fastf1.core.Telemetry
    assert tel["Time"].dtype.kind == "m" and tel["Time"].iloc[0] == pd.Timedelta(0)
    assert np.all(tel["X"] == np.round(tel["X"]))  # whole 1/10 m
    assert (tel["Throttle"] == 104).any()  # FastF1's "no data"
    assert "Distance" in tel.columns  # FastF1's own add_distance


def test_fastf1_lap_loads_with_its_units(estoril):
    lap = estoril[3]
    tel = synthetic_fastf1(lap, speed_noise_kmh=0.0, gps_noise_m=0.0)
    m = MeasuredLap.from_fastf1(tel)
    assert m.time == pytest.approx(lap.time, abs=1e-9)  # Time: a timedelta, to the ns
    assert m.top_speed * 3.6 == pytest.approx(lap.top_speed * 3.6, abs=0.5)  # whole km/h
    assert m.length == pytest.approx(lap.length, rel=2e-3)  # the speed integrated in time
    assert np.nanmax(m.throttle) == 1.0 and np.nanmin(m.throttle) == 0.0  # 104 is no data
    assert set(m.channels) == {"gear", "rpm", "brake", "drs", "x_m", "y_m", "z_m"}
    # X, Y in 1/10 m: the channel in m is the lap's line to the rounding's 5 cm
    k = len(m.t) // 3
    assert m.channels["x_m"][k] == pytest.approx(np.interp(m.t[k], lap.t, lap.x), abs=0.3)
    assert set(np.unique(m.channels["brake"])) <= {0.0, 1.0}
    assert m.describe_columns().startswith("time = 'Time' [s], speed = 'Speed' [km/h]")
    df = m.to_dataframe()
    assert list(df.columns[:4]) == ["s_m", "t_s", "v_mps", "v_kmh"] and "gear" in df.columns
    # FastF1's own Distance on request
    assert MeasuredLap.from_fastf1(tel, distance=True).columns["distance"][0] == "Distance"


def test_synthetic_fastf1_lap_loads_aligns_and_fits_within_2_percent(estoril):
    """The issue's test: a Telemetry of a hidden car's lap with GPS noise, 1/10 m units and
    a timedelta Time loads, aligns (auto) and fits within 2 % on the identifiable ones."""
    track, car, hidden, lap = estoril
    m = MeasuredLap.from_fastf1(synthetic_fastf1(lap, seed=4))
    res = olap.fit(track, car, m, parameters=list(FACTORS), method="qss")
    assert res.success, res.message
    assert all(res.identifiable.values()), res.warnings
    err = {n: res.values[n] / hidden.get(n) - 1 for n in res.parameters}
    assert all(abs(e) < RECOVERY for e in err.values()), err
    assert abs(res.shift) < 2.0 and abs(res.scale - 1) < 2e-3  # aligned: line to line


def test_track_from_fastf1_is_the_driven_line_with_its_height(estoril):
    track, car, hidden, lap = estoril
    tel = synthetic_fastf1(lap, gps_noise_m=1.5)
    tr = Track.from_fastf1(tel, ds=4.0)
    assert tr.closed and tr.length == pytest.approx(track.length, rel=2e-3)
    assert "gps" in tr.info and tr.info["gps"]["from"] == "FastF1 X, Y, Z"
    # the height from Z (Estoril climbs 40 m): the track's own, to the fit's smoothing
    z_true = np.interp(tr.s / tr.length, track.s / track.length, track.z)
    assert np.ptp(tr.z) == pytest.approx(np.ptp(track.z), abs=1.0)
    assert np.max(np.abs((tr.z - tr.z.mean()) - (z_true - z_true.mean()))) < 1.0
    # a lap on it is on the GPS line; the fit drives it as given
    assert solve_qss(tr, hidden).line == "gps"
    assert tr.resampled(8.0).length == pytest.approx(tr.length, rel=1e-3)


class FakeLap(pd.Series):
    """A FastF1 ``Lap``'s interface (a Series of the lap's fields with ``get_telemetry``)
    without a session."""

    _metadata = ["telemetry_frame"]

    @property
    def _constructor(self):
        return FakeLap

    def get_telemetry(self):
        if self.telemetry_frame is None:
            raise RuntimeError("The data you are trying to access has not been loaded yet.")
        return self.telemetry_frame


def test_a_fastf1_lap_is_read_through_get_telemetry(estoril):
    lap = estoril[3]
    fields = FakeLap({"Driver": "VER", "LapNumber": 17.0, "Team": "Red Bull Racing",
                      "LapTime": pd.Timedelta(seconds=lap.time), "Compound": "SOFT"})
    fields.telemetry_frame = synthetic_fastf1(lap)
    m = MeasuredLap.from_fastf1(fields)
    assert m.name == "VER lap 17 (FastF1)"
    assert m.log.metadata["LapTime"] == pytest.approx(lap.time)
    assert Track.from_fastf1(fields, ds=8.0).name == "VER 17.0 (FastF1)"
    fields.telemetry_frame = None
    with pytest.raises(ProblemError, match="session.load"):
        MeasuredLap.from_fastf1(fields)


def test_bad_fastf1_input_is_one_clear_error(estoril):
    tel = synthetic_fastf1(estoril[3])
    with pytest.raises(ProblemError, match="no Speed column"):
        MeasuredLap.from_fastf1(tel.drop(columns=["Speed"]))
    with pytest.raises(ProblemError, match="FastF1 Lap or Telemetry expected"):
        MeasuredLap.from_fastf1([1, 2, 3])
    with pytest.raises(TrackError, match="no X column"):
        Track.from_fastf1(tel.drop(columns=["X"]))
    laps = pd.DataFrame({"LapTime": [pd.Timedelta(seconds=90)], "Driver": ["VER"]})
    with pytest.raises(OlapError, match="pick_fastest"):
        Track.from_fastf1(laps)
    with pytest.raises(TrackError, match="width"):
        Track.from_fastf1(tel, width=0.0)
