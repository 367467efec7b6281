"""Two-track vehicle: four wheels with their own loads and friction ellipses, and the
quasi-steady-state acceleration envelope the solvers use in place of the point mass's ellipse
(GitHub issue 8). The model, its file schema, its assumptions and the equations of every layer:
docs/two_track.md.

One module per layer:

* ``model``: ``Chassis`` and ``TwoTrackVehicle`` (parsing, loads, wheel forces, braking,
  exact limits);
* ``rows``: the OCP's closed-form envelope rows (``envelope_rows``, a mixin of the car);
* ``solve``: the exact force solve (``max_force``, ``force_capacity``: the grip the car gives
  the QSS, which tabulates it in ``olap.qss.tables``), the differential's split and the
  first-crossing apex speed;
* ``envelope``: the B-spline envelope (``Envelope``, ``build_envelope``);
* ``wheels``: the tyre seen per wheel.

Read a car with ``olap.vehicle.load_vehicle`` (or ``TwoTrackVehicle.from_toml``).
"""
from .envelope import (AY_SMOOTH, LAT_REFINE, NS, NV, S_POWER, Envelope, build_envelope,
                       cached_envelope, s_of_t)
from .model import DRIVEN, TOL, Chassis, TwoTrackVehicle, table_fields
from .rows import AY_BOUND, INNER_SMOOTH, LIFT_MARGIN, EnvelopeRows
from .solve import BISECT, SCAN, differential_split, first_crossing, force_capacity, max_force
from .wheels import WHEELS, cap_y, mu_x, mu_y, wheel_coeffs

__all__ = ["AY_BOUND", "AY_SMOOTH", "BISECT", "DRIVEN", "INNER_SMOOTH", "LAT_REFINE",
           "LIFT_MARGIN", "NS", "NV", "SCAN", "S_POWER", "TOL", "WHEELS", "Chassis", "Envelope",
           "EnvelopeRows", "TwoTrackVehicle", "build_envelope", "cached_envelope", "cap_y",
           "differential_split", "first_crossing", "force_capacity", "max_force", "mu_x",
           "mu_y", "s_of_t", "table_fields", "wheel_coeffs"]
