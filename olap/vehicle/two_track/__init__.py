"""Two-track vehicle: four wheels with their own loads and friction ellipses, and the
quasi-steady-state acceleration envelope the solvers use in place of the point mass's ellipse
(GitHub issue 8). The model, its file schema, its assumptions and the equations of every layer:
docs/two_track.md.

One module per layer:

* ``model``: ``Chassis`` and ``TwoTrackVehicle`` (parsing, loads, wheel forces, braking,
  exact limits);
* ``rows``: the OCP's closed-form envelope rows (``envelope_rows``, a mixin of the car);
* ``solve``: the exact force solve and the first-crossing apex speed;
* ``tables``: the QSS tables and their lookup (``table_grip``, compiled by numba);
* ``envelope``: the B-spline envelope (``Envelope``, ``build_envelope``);
* ``wheels``: the tyre seen per wheel.

Read a car with ``olap.vehicle.load_vehicle`` (or ``TwoTrackVehicle.from_toml``).
"""
from .envelope import AY_SMOOTH, LAT_REFINE, NS, NV, S_POWER, Envelope, build_envelope, s_of_t
from .model import DRIVEN, TOL, Chassis, TwoTrackVehicle
from .rows import AY_BOUND, INNER_SMOOTH, LIFT_MARGIN, EnvelopeRows
from .solve import BISECT, SCAN, _first_crossing, _max_force  # noqa: F401 (tests use them)
from .tables import qss_tables, table_grip, table_grips
from .wheels import WHEELS

__all__ = ["AY_BOUND", "AY_SMOOTH", "BISECT", "DRIVEN", "INNER_SMOOTH", "LAT_REFINE",
           "LIFT_MARGIN", "NS", "NV", "SCAN", "S_POWER", "TOL", "WHEELS", "Chassis", "Envelope",
           "EnvelopeRows", "TwoTrackVehicle", "build_envelope", "qss_tables", "s_of_t",
           "table_grip", "table_grips"]
