"""The one loader of vehicle files and its registry of models.

* ``load_vehicle(source, model=None)``: the car of a vehicle file or of its ``[vehicle]`` table,
  of the class its ``model`` key names (``MODELS``: "point_mass", "two_track", "dynamic" and
  any model added with ``register_model``), checked against plausible ranges (``PLAUSIBLE``);
* ``resolve_vehicle_file(ref, base_dir)``: the file a ``[vehicle] file = ref`` names, relative to
  the folder of the file that holds the reference; ``read_vehicle_table(path)``: a vehicle
  file's ``[vehicle]`` table. Everything that follows a vehicle file reference (problems,
  ``--set`` on a car's own file, a fit written back) goes through these two;
* ``register_model(name, cls)`` and ``model_class(name)``: the registry. A registered class
  implements the vehicle-model interface (``olap.model.VehicleModel``), checked when it is
  registered (a lazy "module:Class" entry: when it is first imported).

The built-in models are registered as "module:Class" strings, imported when a table first asks
for them, so that this module imports no model (each model's ``from_toml`` reads through
``load_vehicle``).
"""
from __future__ import annotations

import importlib
import math
import os
from pathlib import Path

import numpy as np

from ..errors import VehicleError, did_you_mean
from ..model import VehicleModel, missing_members
from ..util import fileio

# ---------------------------------------------------------------------- plausible figures
# Plausible ranges of the figures of a vehicle file. A value outside is no car (or a slip of
# units: tonnes for kg, kW for W, mm for m, MJ/L for kWh/L) and an error naming the key, the
# value and the range, before anything is solved (it would give a NaN lap, or a lap of no
# car). Checked by ``load_vehicle`` (every file, every [vehicle] table, every --set), on the
# car it built, for the keys its model has; the constructors keep their own hard limits (a
# mass > 0, efficiencies in (0, 1], ...: a value <= 0 is theirs to name). Python code building
# cars (sweeps, fits) is free. The table is the built-in models' (they are cars); a model
# registered with ``register_model`` brings its own as a class attribute ``PLAUSIBLE`` (the
# same columns), or is not checked.
#   key, low, high, unit, what it spans
PLAUSIBLE = (
    ("mass", 50.0, 50000.0, "kg", "a kart with its driver to a truck; tonnes for kg?"),
    ("width", 0.0, 5.0, "m", "the car's overall width; mm for m?"),
    ("rotating_mass", 0.0, 5000.0, "kg", "the fictive mass of the rotating parts, a few % "
     "of the car's"),
    ("aero.cda", 0.0, 10.0, "m^2", "drag area Cd A: a streamliner 0.1, a race car 0.5-1.5, "
     "a truck 6-8"),
    ("aero.cla", -10.0, 20.0, "m^2", "downforce area Cl A: an F1 car 4-5"),
    ("aero.rho", 0.5, 2.0, "kg/m^3", "air: 1.2 at sea level, 0.74 at 5000 m, 1.5 at -40 C"),
    ("tyre.frr", 0.0, 0.1, "", "rolling resistance coefficient: 0.01-0.02 on tarmac"),
    ("tyre.fz0", 50.0, 100000.0, "N", "nominal load per tyre: a kart 400, a car 2500-5000; "
     "kN for N?"),
    ("tyre.mu_x", 0.1, 5.0, "", "peak friction pdx1 lambda_mux at fz0: 1-2 for racing tyres"),
    ("tyre.mu_y", 0.1, 5.0, "", "peak friction pdy1 lambda_muy at fz0: 1-2 for racing tyres"),
    ("powertrain.max_power", 1000.0, 1.0e7, "W", "a kart 10 kW, an F1 car 750 kW; kW for W?"),
    ("powertrain.peak_power", 1000.0, 1.0e7, "W", "peak power at the wheels (of the torque "
     "curve, gears and driveline): a kart 10 kW, an F1 car 750 kW; N m in kN m?"),
    ("powertrain.wheel_radius", 0.1, 1.0, "m", "loaded tyre radius: 0.23-0.36 m; mm for m?"),
    ("powertrain.rpm_limit", 500.0, 30000.0, "1/min", "engine speed limit"),
    ("powertrain.max_rpm", 500.0, 50000.0, "1/min", "motor speed limit (inf: none)"),
    ("powertrain.fuel_energy_density", 1.0, 15.0, "kWh/L", "petrol 8.9-9.7, diesel 10, "
     "methanol 4.4; MJ/L for kWh/L?"),
    ("chassis.cog_height", 0.02, 2.0, "m", "centre of gravity height: a race car 0.25-0.4"),
    ("chassis.wheelbase", 0.5, 10.0, "m", "a kart 1.05, a car 2.5-3.6"),
    ("chassis.track_front", 0.3, 4.0, "m", "front track width: a car 1.2-1.7"),
    ("chassis.track_rear", 0.3, 4.0, "m", "rear track width: a car 1.2-1.7"),
)


def _plausible_value(car, key):
    """The value of a PLAUSIBLE key of ``car`` (None: its model has no such figure, or it is
    a limit that is not set, e.g. an unlimited motor speed): a dotted parameter, or one of
    the derived figures ``tyre.mu_x``/``mu_y`` (at fz0, per axle on a two-track car: the
    lower) and ``powertrain.peak_power`` (the most drive force x speed up to the car's top
    speed). A model that lacks the interface a figure needs (a plug-in's) has none."""
    if key == "powertrain.peak_power":
        if not (hasattr(car, "speed_cap") and hasattr(car, "drive_force")):
            return None
        v = np.linspace(1.0, min(float(car.speed_cap), 150.0), 300)
        with np.errstate(all="ignore"):
            return float(np.nanmax(np.asarray(car.drive_force(v), float) * v))
    if key in ("tyre.mu_x", "tyre.mu_y"):
        tyres = [t for t in (getattr(car, "tyre", None), getattr(car, "tyre_front", None),
                             getattr(car, "tyre_rear", None)) if hasattr(t, "pdx1")]
        if not tyres:
            return None
        axis = key[-1]
        return min(getattr(t, f"pd{axis}1") * getattr(t, f"lambda_mu{axis}") for t in tyres)
    try:
        val = car.get(key)
    except (VehicleError, AttributeError):
        return None
    if isinstance(val, bool) or not isinstance(val, (int, float)) or math.isinf(val):
        return None
    return float(val)


def _table_value(table, key):
    """The number at dotted ``key`` of a [vehicle] table (None where it has none)."""
    node = table
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
        return None  # not a number: the constructors say what is wrong with it
    return float(node)


BUILT_IN = ("point_mass", "two_track", "dynamic")  # the models PLAUSIBLE is for


def check_plausible(car=None, table=None, rules=PLAUSIBLE) -> None:
    """A ``VehicleError`` for the first figure outside its ``rules`` range (``PLAUSIBLE``),
    naming the key, the value and the range: of a built ``car`` (every figure, derived ones
    too), or of the numbers a [vehicle] ``table`` gives (before the car is built, whose
    constructors would fail on a slip of units with a less direct message; a value <= 0 of
    a key that must be positive is left to them)."""
    for key, lo, hi, unit, what in rules:
        val = _table_value(table, key) if table is not None else _plausible_value(car, key)
        if val is None or lo <= val <= hi or (table is not None and lo >= 0 and val <= 0):
            continue
        u = f" {unit}" if unit else ""
        raise VehicleError(f"vehicle.{key} = {val:.6g}{u}: implausible; allowed: {lo:g} to "
                           f"{hi:g}{u} ({what})")


DEFAULT_MODEL = "point_mass"
MODELS: dict = {}  # [vehicle] model -> its class, or "module:Class" until first asked for


def register_model(name: str, cls, *, replace: bool = False):
    """Make ``[vehicle] model = name`` load with ``cls``: a class that implements the
    vehicle-model interface (``olap.model.VehicleModel``; deriving from
    ``olap.vehicle.base.VehicleBase`` gives the shared part), with a ``model`` attribute and a
    ``_from_table(d)`` classmethod that builds the car from its ``[vehicle]`` table (a dict,
    its model already checked), or a ``"package.module:Class"`` string naming one, imported and
    checked the first time a table asks for the model (the built-in models are registered so,
    which keeps this module free of an import of any model). A class that lacks part of the
    interface is a TypeError naming what it lacks. Returns ``cls``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_model: the model name must be a non-empty string, "
                         f"got {name!r}")
    if isinstance(cls, str):
        if ":" not in cls:
            raise ValueError(f"register_model({name!r}, {cls!r}): a string must name "
                             f"'package.module:Class'")
    else:
        check_model_class(name, cls)
    if name in MODELS and MODELS[name] is not cls and not replace:
        raise ValueError(f"register_model: model {name!r} is already registered "
                         f"({MODELS[name]!r}); pass replace=True to replace it")
    MODELS[name] = cls
    return cls


def check_model_class(name: str, cls) -> None:
    """A TypeError unless ``cls`` can be the class of ``[vehicle] model = name``: a
    ``_from_table(d)`` classmethod, and every member of ``olap.model.VehicleModel``."""
    if not callable(getattr(cls, "_from_table", None)):
        raise TypeError(f"register_model({name!r}, {cls!r}): the class needs a "
                        f"_from_table(d) classmethod")
    if not isinstance(cls, VehicleModel):
        raise TypeError(f"register_model({name!r}, {cls!r}): the class does not implement "
                        f"the vehicle-model interface (olap.model.VehicleModel); missing: "
                        f"{', '.join(missing_members(cls))}")


def model_class(name: str):
    """The class registered for ``[vehicle] model = name`` (imported, and checked by
    ``check_model_class``, on first use)."""
    cls = MODELS[name]
    if isinstance(cls, str):
        module, _, attr = cls.partition(":")
        cls = getattr(importlib.import_module(module), attr)
        check_model_class(name, cls)
        MODELS[name] = cls
    return cls


def resolve_vehicle_file(ref, base_dir) -> Path:
    """The vehicle file that ``file = ref`` names in a file of the folder ``base_dir`` (a
    problem file's ``[vehicle] file = "vehicles/lmp3.toml"``): ``ref`` itself when absolute,
    else relative to ``base_dir``. A ``ref`` that is not a string or path is a VehicleError."""
    if not isinstance(ref, (str, os.PathLike)):
        raise VehicleError(f"[vehicle] file = {ref!r}: must be a string (a path to a vehicle "
                           f".toml)")
    path = Path(ref)
    return path if path.is_absolute() else Path(base_dir) / path


def read_vehicle_table(path) -> dict:
    """The ``[vehicle]`` table of the vehicle file ``path``; VehicleErrors name the file (one
    that cannot be read or parsed, no [vehicle] table, a [vehicle] that is not a table)."""
    data = fileio.read_toml(path, VehicleError)
    if "vehicle" not in data:
        raise VehicleError(f"{path}: no [vehicle] table")
    if not isinstance(data["vehicle"], dict):
        raise VehicleError(f"{path}: [vehicle] must be a table")
    return data["vehicle"]


def load_vehicle(source, model: str | None = None):
    """The vehicle of ``source``: a path to a TOML file with a ``[vehicle]`` table
    (``read_vehicle_table``), or that ``[vehicle]`` table itself (a dict). Its ``model`` key
    (default "point_mass") picks the class from ``MODELS`` ("point_mass": ``Vehicle``,
    "two_track": ``TwoTrackVehicle``, "dynamic": ``DynamicVehicle``, and any model added with
    ``register_model``). ``model``: the model the table must be, and its default when it names
    none (``TwoTrackVehicle.from_toml`` passes "two_track"). Errors are VehicleErrors naming
    the file (for a path), the key and what is allowed."""
    if isinstance(source, (str, os.PathLike)):
        table = read_vehicle_table(source)
        try:
            return load_vehicle(table, model)
        except VehicleError as exc:
            raise VehicleError(f"{source}: {exc}") from None
    if not isinstance(source, dict):
        raise VehicleError("[vehicle] must be a table")
    name = source.get("model", model or DEFAULT_MODEL)
    allowed = ", ".join(repr(m) for m in MODELS)
    if not isinstance(name, str) or name not in MODELS:
        hint = did_you_mean(name, MODELS) if isinstance(name, str) else ""
        raise VehicleError(f"vehicle.model = {name!r}: unknown model{hint}; allowed: {allowed}")
    if model is not None and name != model:
        raise VehicleError(f"vehicle.model = {name!r}: a {model.replace('_', '-')} vehicle "
                           f"needs model = '{model}' (allowed: {allowed})")
    cls = model_class(name)
    rules = PLAUSIBLE if name in BUILT_IN else getattr(cls, "PLAUSIBLE", ())
    check_plausible(table=source, rules=rules)
    car = cls._from_table(source)
    check_plausible(car, rules=rules)
    return car


register_model("point_mass", "olap.vehicle.point_mass:Vehicle")
register_model("two_track", "olap.vehicle.two_track:TwoTrackVehicle")
register_model("dynamic", "olap.vehicle.dynamic:DynamicVehicle")
