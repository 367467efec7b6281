"""The two-track car on the solvers: the QSS through its envelope tables."""
from pathlib import Path

import numpy as np
import pytest

import olap
from olap.problem import Problem
from olap.two_track import TwoTrackVehicle

from test_two_track import symmetric_car

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def estoril():
    return Problem.from_toml(ROOT / "problems" / "lmp3_estoril.toml", ds=2.0).track


def test_symmetric_two_track_laps_like_the_point_mass(estoril):
    """Zero CoG height, 50/50, all-wheel drive, identical tyres: the envelope is the point-mass
    ellipse (to its tables' interpolation, < 1e-4 of Fx_max), so the QSS lap time agrees
    within 0.1 % (spec)."""
    car = symmetric_car()
    a = olap.solve_qss(estoril, car)
    b = olap.solve_qss(estoril, car.to_point_mass())
    assert a.success and b.success
    assert a.time == pytest.approx(b.time, rel=1e-3)
    assert np.max(np.abs(a.v - b.v)) < 0.01 * b.v.max()


def test_lmp3_two_track_is_slower_than_its_point_mass(estoril):
    tt = TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    a = olap.solve_qss(estoril, tt)
    b = olap.solve_qss(estoril, tt.to_point_mass())
    assert a.success
    # load transfer on load-sensitive tyres (pdy2 < 0) and rear drive cost grip: slower,
    # by a few per cent, not by a factor
    assert b.time < a.time < 1.1 * b.time
    e = olap.energy(a, tt)
    assert e.traction > 0 and e.store_kwh > 0


def test_two_track_kernel_matches_python(estoril):
    tt = TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    a = olap.solve_qss(estoril, tt)
    b = olap.solve_qss(estoril, tt, use_numba=False)
    assert np.max(np.abs(a.v - b.v)) < 1e-9


def test_cli_compare_models(tmp_path, capsys):
    from olap.cli import main

    problem = ROOT / "problems" / "lmp3_estoril_two_track.toml"
    assert main(["solve", str(problem), "--ds", "5", "--compare-models", "--out",
                 str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "TWO-TRACK vs POINT MASS: +" in out and "T1 (right)" in out
    # a point-mass problem has nothing to compare with: one-line error, exit 2
    assert main(["solve", "--compare-models", "--out", str(tmp_path)]) == 2
    assert "needs a two-track vehicle" in capsys.readouterr().err


def test_gg_envelope_of_a_two_track_car():
    from olap.plots import gg_diagram, gg_envelope

    tt = TwoTrackVehicle.from_toml(ROOT / "problems" / "vehicles" / "lmp3_two_track.toml")
    ay, drive, brake = gg_envelope(tt, 40.0)
    pm_ay, pm_drive, pm_brake = gg_envelope(tt.to_point_mass(), 40.0)
    assert ay.max() < pm_ay.max()  # load transfer costs lateral grip
    assert np.all(brake <= 0) and np.max(drive) > 0
    fig = gg_diagram(tt, 40.0)
    assert fig.axes and fig.axes[0].lines
