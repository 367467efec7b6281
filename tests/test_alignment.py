"""olap.calibration.alignment: a log laid on the simulated lap (start offset, direction,
distance scale), and the fits, validations and reports that use it.

The logs are the issue's: a hidden car (three parameters a few % off the starting car's) lapped
by the QSS on the line the log is fitted on (the point is the alignment, not the line), written
by ``olap.synthetic_log`` as a logger would (15 Hz, 1 km/h of speed noise, 1.5 m of GPS noise),
with the logger's beacon at 5 places along the lap, the car driven both ways round, and the
distance channel 1 % long or short.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.calibration.alignment import align, reversed_track
from olap.measured import MeasuredLap
from olap.problem import Problem
from olap.qss import solve_qss
from olap.synthetic import synthetic_log
from olap.track import Track

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "tracks"
LMP3 = ROOT / "problems" / "lmp3_estoril.toml"
FACTORS = {"tyre.lambda_muy": 1.04, "aero.cda": 0.96, "powertrain.torque_factor": 1.03}
STARTS = (0.07, 0.26, 0.45, 0.63, 0.86)  # the beacon, as a fraction of the lap
# the bars: identifiable parameters within 2 %, the start within 5 m. The standard
# errors here are 0.1-0.3 % and the shift's ~0.1 m, so both are many sigma: a pass is no luck,
# and an alignment a metre off (a braking zone's speed changes ~3 km/h per metre) fails them.
RECOVERY, SHIFT_TOL = 0.02, 5.0
# the distance scale: the log's 1 % error is taken out to the fit's precision (a full lap: its
# length fixes the scale to the line's, ~1e-5); 5e-4 is 20 m over a lap
SCALE_TOL = 5e-4
pytestmark = pytest.mark.filterwarnings("ignore:fit on the track's centre line")


def _circuit(where):
    if where == "estoril":
        return Problem.from_toml(LMP3, ds=4.0).track
    if not (SHARED / f"{where}.csv").exists():
        pytest.skip("../shared/tracks is not beside the checkout")
    return Track.from_csv(SHARED / f"{where}.csv", ds=4.0)


def _car():
    return Problem.from_toml(LMP3, ds=4.0).vehicle


def _hidden(car):
    return car.with_params({n: car.get(n) * f for n, f in FACTORS.items()})


def _logs(track, hidden, tmp_path):
    """(MeasuredLap, true start on the track as given [m], distance scale, reversed) of the 10
    logs: 5 beacons x 2 directions, the distance 1 % long or short in turn."""
    out = []
    for rev in (False, True):
        lap = solve_qss(reversed_track(track) if rev else track, hidden)
        for k, frac in enumerate(STARTS):
            start = frac * lap.length
            scale = 1.01 if (k + rev) % 2 else 0.99
            fmt = ("aim", "motec", "csv")[k % 3]
            path = tmp_path / f"log_{int(rev)}_{k}.csv"
            synthetic_log(lap, path, fmt=fmt, start=start, distance_scale=scale, seed=k)
            truth = (track.length - start) % track.length if rev else start
            out.append((MeasuredLap.from_csv(path), truth, scale, rev))
    return out


@pytest.mark.parametrize("where", ["estoril", "Monza"])
def test_fit_aligns_logs_that_start_anywhere_run_either_way_and_are_scaled(where, tmp_path):
    """The issue's check: every log gives the hidden car back within 2 %, its start within 5 m,
    its direction and its distance scale; the same logs with the alignment switched off
    (align='none', the distance as logged from the track's start) are misfits, never a
    success."""
    track = _circuit(where)
    car = _car()
    hidden = _hidden(car)
    for measured, truth, scale, rev in _logs(track, hidden, tmp_path):
        what = f"{where}: start {truth:.0f} m, scale {scale}, reversed {rev}"
        res = olap.fit(track, car, measured, parameters=list(FACTORS), method="qss")
        assert res.success, (what, res.message)
        assert res.reversed is rev, what
        d = (res.shift - truth + track.length / 2) % track.length - track.length / 2
        assert abs(d) < SHIFT_TOL, (what, res.shift)
        assert abs(res.scale * scale - 1) < SCALE_TOL, (what, res.scale)
        err = {n: res.values[n] / hidden.get(n) - 1 for n in res.parameters}
        assert all(abs(e) < RECOVERY for e in err.values()), (what, err, res.table())
        assert all(res.identifiable.values()), (what, res.warnings)
        # the residual left is the noise (the goodness-of-fit test's own figure)
        assert res.goodness["noise_ratio"]["speed"] < 1.2, (what, res.goodness)
        off = olap.fit(track, car, measured, parameters=list(FACTORS), method="qss",
                       align="none")
        assert not off.success and off.status == "misfit", (what, off.message)
        assert "not aligned" in off.message and not any(off.identifiable.values()), what


def test_align_on_speed_alone_finds_start_and_direction():
    """Without ay or GPS the speed trace alone places the log against the starting car's lap
    (5-8 % off the hidden one in its parameters): its direction, and its start within 5 m. A
    log driven the other way round is found so on the track as given (its speed trace
    backwards is no lap of the car: braking and accelerating swap, so the start is only
    roughly there), then placed on the track reversed, as olap.fit does."""
    track = _circuit("estoril")
    car = _car()
    hidden = car.with_params({"tyre.lambda_muy": car.get("tyre.lambda_muy") * 1.08,
                              "aero.cda": car.get("aero.cda") * 0.95})
    lap0 = solve_qss(track, car)
    for rev in (False, True):
        lap = solve_qss(reversed_track(track) if rev else track, hidden)
        for frac in (0.2, 0.7):
            start = frac * lap.length
            t = np.arange(0.0, lap.time, 0.1)
            tau = (t + np.interp(start, lap.s, lap.t)) % lap.time
            d = (np.interp(tau, lap.t, lap.s) - start) % lap.length
            v = np.interp(tau, lap.t, lap.v)
            m = MeasuredLap.from_arrays(v, distance=d * 1.007, time=t)
            a = align(lap0, m)
            assert a.signals == ("speed",) and a.reversed is rev, (rev, frac, a)
            if rev:
                a = align(solve_qss(reversed_track(track), car), m, directions="forward")
            dd = (a.shift - start + track.length / 2) % track.length - track.length / 2
            assert abs(dd) < SHIFT_TOL, (rev, frac, a.describe())
            assert a.quality > 0.95 and a.margin > 0.1, a.describe()


def test_reversed_track_is_the_same_place_driven_the_other_way():
    """Node for node the same points; s runs back, curvature and grade change sign, the left
    edge becomes the right; reversing twice gives the track back."""
    track = _circuit("estoril")
    rev = reversed_track(track)
    assert rev.length == pytest.approx(track.length, abs=1e-9)
    assert np.allclose(rev.x, track.x[::-1]) and np.allclose(rev.kappa, -track.kappa[::-1])
    assert np.allclose(rev.w_left, track.w_right[::-1])
    assert np.allclose(rev.s, track.length - track.s[::-1])
    back = reversed_track(rev)
    assert back.name == track.name
    for key in ("s", "x", "y", "kappa", "grade", "w_left", "w_right"):
        assert np.allclose(getattr(back, key), getattr(track, key)), key
    # the total turning is a full turn, the other way round
    turn = np.sum(track.kappa[:-1] * np.diff(track.s))
    assert np.sum(rev.kappa[:-1] * np.diff(rev.s)) == pytest.approx(-turn, rel=1e-6)
    assert abs(abs(turn) - 2 * math.pi) < 0.05


def test_validate_and_report_lay_the_log_where_the_fit_does(tmp_path, capsys):
    """olap validate and olap report --measured use the fit's alignment: a log whose beacon is
    1500 m down the lap compares at ~1 km/h RMS (the noise) with it, at tens of km/h without."""
    from olap.cli import main

    track = _circuit("estoril")
    lap = solve_qss(track, _car())
    log = tmp_path / "log.csv"
    synthetic_log(lap, log, fmt="aim", start=1500.0, distance_scale=1.01, laps=3)
    args = ["validate", str(LMP3), "--ds", "4", "--measured", str(log), "--lap", "fastest"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "alignment to" in out and "start 1500." in out, out

    def rms(text):
        line = next(x for x in text.splitlines() if x.startswith("RMS speed error"))
        return float(line.split()[-1])

    assert rms(out) < 1.5  # the log's 1 km/h of noise, and the 1.01 Hz..15 Hz resampling
    assert main(args + ["--align", "scale"]) == 0
    assert rms(capsys.readouterr().out) > 10
    pytest.importorskip("bokeh")
    csv = tmp_path / "lap.csv"
    lap.to_csv(csv)
    html = tmp_path / "r.html"
    assert main(["report", str(csv), "--measured", str(log), "--lap", "fastest", "-o",
                 str(html)]) == 0
    text = html.read_text(encoding="utf-8")
    assert "aligned to" in text and "start 1500." in text
    # --lap is for the log; without --measured it is an error that says so
    assert main(["report", str(csv), "--lap", "2", "-o", str(html)]) == 2
    assert "--measured" in capsys.readouterr().err
