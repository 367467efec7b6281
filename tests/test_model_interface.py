"""Every solver and analysis on every vehicle model, through the vehicle-model interface only
(``olap.model.VehicleModel``): a model the loader's registry knows is driven by the QSS, the
OCP on both lines, energy, an energy budget, gradients and the g-g plot without any of them
asking which model it is. A third model plugs in by implementing the interface and
registering; this test then covers it by its registry entry and a sample file."""
from __future__ import annotations

import math

import numpy as np
import pytest

import olap
from olap.model import VehicleModel
from olap.ocp import SLOWER_TOL
from olap.vehicle import MODELS, load_vehicle, model_class

from conftest import ROOT

SAMPLES = {p.stem: p for p in sorted((ROOT / "problems" / "vehicles").glob("*.toml"))}


def _sample_of(model: str):
    cls = model_class(model)
    for path in SAMPLES.values():
        car = load_vehicle(path)
        if type(car) is cls:
            return car
    pytest.skip(f"no sample vehicle file of model {model!r} in problems/vehicles")


@pytest.fixture(scope="module")
def track():
    return olap.Track.from_toml(ROOT / "tracks" / "fs_autocross.toml", ds=1.0)


@pytest.mark.parametrize("model", sorted(MODELS))
def test_every_solver_on_every_model(model, track):
    car = _sample_of(model)
    assert isinstance(car, VehicleModel)
    qss = olap.solve_qss(track, car)
    assert qss.success and math.isfinite(qss.time)
    for line in ("fixed", "free"):
        ocp = olap.solve_ocp(track, car, line=line, warm_start=qss)
        assert ocp.success, ocp.message
        if line == "fixed" and car.qss_feasible_in_ocp:  # the QSS lap is a feasible point of the fixed-line OCP, to the
            # QSS grip tables' interpolation (a two-track car's: ~1e-4 of the load above its
            # exact envelope; the OCP's own false-convergence guard uses the same SLOWER_TOL)
            assert ocp.time <= qss.time * (1 + SLOWER_TOL)
        e = olap.energy(ocp, car)
        assert e.store > 0 and e.traction > 0
    need = olap.energy(ocp, car).store
    budgeted = olap.solve_ocp(track, car, line="free", warm_start=ocp, energy_budget=0.95 * need)
    assert budgeted.success and olap.energy(budgeted, car).store <= 0.95 * need * (1 + 1e-5)
    assert budgeted.time >= ocp.time
    g = olap.gradients(track, car, parameters=["mass"])
    assert g.dT["mass"] > 0
    from olap.plots import gg_envelope

    ay, drive, brake = gg_envelope(car, 20.0)
    assert np.all(brake <= drive)
