"""The vehicle layer: every car model olap can drive, the one loader of vehicle files and the
parts the models share.

* ``base``: ``VehicleBase``, the base class of every model (dotted parameters, construction
  through the loader, the shared quasi-static limits, the OCP interface's defaults), ``G``;
* ``loader``: ``load_vehicle``, the registry (``register_model``, ``model_class``, ``MODELS``),
  the plausible ranges of a vehicle file (``PLAUSIBLE``) and the resolution of a vehicle file
  reference (``resolve_vehicle_file``, ``read_vehicle_table``);
* ``parse``: the helpers of the models' table readers (``number``, ``sub_table``,
  ``parse_powertrain``, ``check_numbers``);
* ``point_mass``: ``Vehicle``, the seed paper's point mass; ``two_track``: ``TwoTrackVehicle``;
  ``dynamic``: ``DynamicVehicle``;
* ``aero``, ``tyre``, ``powertrain``: the parts (``Aero``, ``Tyre``, the powertrains).

Every model implements the vehicle-model interface (``olap.model.VehicleModel``); the solvers
ask a car for its limits through it and never ask which model they have. The two-track and
dynamic packages are imported when a file first asks for their model (``register_model``).
"""
from .aero import Aero
from .base import MASS_RULES, G, VehicleBase, numeric_parameters
from .loader import (BUILT_IN, DEFAULT_MODEL, MODELS, PLAUSIBLE, check_model_class,
                     check_plausible, load_vehicle, model_class, read_vehicle_table,
                     register_model, resolve_vehicle_file)
from .parse import check_numbers, number, parse_powertrain, sub_table
from .point_mass import Vehicle

__all__ = ["Aero", "BUILT_IN", "DEFAULT_MODEL", "G", "MASS_RULES", "MODELS", "PLAUSIBLE",
           "Vehicle", "VehicleBase", "check_model_class", "check_numbers", "check_plausible",
           "load_vehicle", "model_class", "number", "numeric_parameters", "parse_powertrain",
           "read_vehicle_table", "register_model", "resolve_vehicle_file", "sub_table"]
