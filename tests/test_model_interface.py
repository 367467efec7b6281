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

# a car that cannot drive the FS autocross this suite runs on is no sample: the F1 car's 3.4 m
# wheelbase and 20 deg of lock turn no tighter than ~9 m, the autocross's hairpins are tighter
NOT_SAMPLES = ("f1_limebeer2014",)
SAMPLES = {p.stem: p for p in sorted((ROOT / "problems" / "vehicles").glob("*.toml"))
           if p.stem not in NOT_SAMPLES}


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


def _class_without(member):
    """A model class with every member of the interface (the point mass's) but ``member``."""
    import inspect

    from olap.model import MEMBERS
    from olap.vehicle import Vehicle

    body = {name: inspect.getattr_static(Vehicle, name) for name in MEMBERS if name != member}
    body.update(model="partial", _from_table=classmethod(lambda cls, d: cls()))
    return type("Partial", (), body)


@pytest.mark.parametrize("member", ["qss_grip", "ocp_warm_start_from", "ocp_path_rows",
                                    "speed_cap", "qss_feasible_in_ocp", "file_key"])
def test_the_registry_refuses_a_model_missing_part_of_the_interface(member, monkeypatch):
    """The loader's registry checks a model's class against the whole interface
    (``olap.model.VehicleModel``): one that lacks a method, a property or an attribute is a
    TypeError naming what it lacks, registered as a class or lazily ("module:Class", checked
    when a table first asks for it); with every member it registers. The built-in models have
    all of it."""
    import olap.vehicle.loader as loader
    from olap.model import missing_members

    monkeypatch.setattr(loader, "MODELS", dict(loader.MODELS))  # restored after the test
    partial = _class_without(member)
    assert missing_members(partial) == [member] and not isinstance(partial, VehicleModel)
    with pytest.raises(TypeError, match=rf"does not implement the vehicle-model interface "
                                        rf"\(olap.model.VehicleModel\); missing: {member}$"):
        loader.register_model("partial", partial)
    assert "partial" not in loader.MODELS
    monkeypatch.setattr(loader, "_test_partial", partial, raising=False)
    loader.register_model("partial", "olap.vehicle.loader:_test_partial")
    with pytest.raises(TypeError, match=f"missing: {member}$"):
        load_vehicle({"model": "partial"})
    complete = _class_without(None)
    assert loader.register_model("complete", complete) is complete
    assert type(load_vehicle({"model": "complete"})) is complete
    for model in loader.BUILT_IN:
        assert missing_members(model_class(model)) == []
