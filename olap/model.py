"""The vehicle-model interface: everything a solver or an analysis may ask of a car.

The point mass (``olap.vehicle.Vehicle``, the seed paper's model), the quasi-static two-track
car (``olap.vehicle.two_track.TwoTrackVehicle``) and the dynamic two-track car
(``olap.vehicle.dynamic.DynamicVehicle``) implement all of it (the part they share is
``olap.vehicle.base.VehicleBase``); the QSS, the OCP, energy, planning, sensitivity and plots
type against it and use it without asking which model they have. A new model implements it,
registers with the one loader (``olap.vehicle.register_model``, which checks that it has every
member: ``missing_members``) and is then driven by every solver
(``tests/test_model_interface.py``). See docs/architecture.md.

The QSS tabulates a car's grip itself (``olap.qss.tables``): ``qss_grip()`` names its kind and
the object that gives it, an ``EllipseGrip`` (the point mass's friction ellipse) or an
``EnvelopeGrip`` (a two-track car's exact envelope).

SI units throughout: v [m/s], forces [N], accelerations [m/s^2], curvature [1/m]. "numpy or
CasADi" methods take numbers, numpy arrays or CasADi expressions (the OCP builds its rows from a
car whose parameters are CasADi symbols, ``with_params``).
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class VehicleModel(Protocol):
    """A car olap can drive. Attributes: ``name``, ``mass`` [kg], ``mass_long`` (m + m_f, eq. 1)
    [kg], ``width`` [m], ``powertrain`` (``olap.vehicle.powertrain``), ``speed_cap`` [m/s] (no lap is
    faster: the top speed or the tyres' limit)."""

    name: str
    mass: float
    width: float
    qss_feasible_in_ocp: bool  # the QSS lap is a feasible point of the fixed-line OCP
    # its tangential force is fd - fb and its rows bound seg.drive and seg.brake from above:
    # a fixed-line minimum-time NLP carries only the net force (olap.ocp.layout.Layout.net)
    ocp_net_force: bool
    # its OCP rows read the road frame's node terms (gz, ay_tyre: olap.ocp.road_frame), so the
    # OCP drives it on a 3D road; False: the OCP refuses a 3D road for it
    road_frame: bool

    @property
    def mass_long(self) -> float:
        """m + m_f (eq. 1) [kg]."""

    @property
    def speed_cap(self) -> float:
        """No lap is faster [m/s]."""

    # ------------------------------------------------------------------ parameters
    def get(self, name: str):
        """The value of a dotted parameter ('mass', 'aero.cda', ...)."""

    def with_params(self, values: dict):
        """A copy with dotted parameters replaced (numbers, or CasADi symbols)."""

    def parameter_names(self) -> tuple:
        """The parameters that are NLP parameters of the OCP (a change re-solves, no rebuild)."""

    def file_key(self, name: str) -> str:
        """Where parameter ``name`` lives in a vehicle file, as a dotted TOML path
        ('vehicle.tyre.lambda_muy'): for writing a fitted car back (``olap.fit``)."""

    def default_gradient_parameters(self) -> tuple:
        """The parameters ``olap.gradients`` reports by default."""

    # ------------------------------------------------------------------ limits (numpy or CasADi)
    def normal_load(self, v, gz=9.81):
        """Total normal load, weight and downforce (eq. 8a, 10b) [N]; m gz + downforce at the
        apparent vertical acceleration gz [m/s^2] of a 3D road (default: g)."""

    def resistance_coeffs(self, grade=0.0):
        """(kd, c): the resistance kd v^2 + c (drag, rolling, grade; eq. 1) [N s^2/m^2, N]."""

    def resistance(self, v, grade=0.0):
        """The resistance at speed v [N]."""

    def drive_force(self, v):
        """The powertrain's drive force envelope at the wheels (eq. 5, 8b) [N]."""

    def drive_constraints(self, v, f):
        """Rows <= 0 that hold where drive force f is within the powertrain envelope at v."""

    def ay_max(self, v):
        """The pure-lateral acceleration limit at speed v [m/s^2]."""

    def apex_speed(self, kappa):
        """The largest speed [m/s] at which the car holds curvature kappa (<= speed_cap)."""

    def grip_limits(self, v, fy):
        """(drive, brake) tyre force left with a lateral force fy [N] at speed v (numpy)."""

    # ------------------------------------------------------------------ tyre losses
    cornering_drag_in_dynamics: bool
    """Whether the car's own dynamics carry its tyres' cornering drag (a dynamic car: its
    lateral forces' component along the path); else the energy adds it
    (``olap.vehicle.tyre_losses``)."""

    tyre_slip_in_dynamics: bool
    """Whether the car's own dynamics carry its tyres' longitudinal slip (a combined-slip
    tyre's slip ratios: its drive force already pays for the slip's power); else the energy
    adds it (``olap.vehicle.tyre_losses``)."""

    def tyre_loss_loads(self, v, ay, fx) -> list:
        """The normal loads [N] of the tyres the tyre losses are shared by, at speed v,
        lateral acceleration ay and net longitudinal force fx (numpy or CasADi): one (the
        whole car's) or four (fr, fl, rr, rl)."""

    # ------------------------------------------------------------------ QSS
    def qss_grip(self) -> tuple:
        """(kind, source): the grip the QSS kernel drives on, which the QSS tabulates
        (``olap.qss.tables``): ("ellipse", an ``EllipseGrip``) or ("envelope", an
        ``EnvelopeGrip``)."""

    def qss_road_grip(self) -> tuple:
        """(kind, source): the grip the QSS drives on over a 3D road (``olap.track.road``:
        banking, slope and normal curvature change the load and the lateral balance):
        ("road_ellipse", a ``RoadEllipseGrip``), tabulated per node by ``olap.qss.road``, or
        ("road_envelope", a ``RoadEnvelopeGrip``), its g-g-g-v tables.
        A model that cannot drive a 3D road yet raises a VehicleError saying so (never a flat
        road's grip in its place)."""

    # ------------------------------------------------------------------ OCP
    def structure_key(self) -> tuple:
        """What the NLP's shape depends on beyond the parameter values."""

    def serves(self, key) -> bool:
        """Whether an NLP built for this car's structure solves a car of structure ``key``."""

    def powertrain_states(self):
        """The powertrain's declared states (``olap.vehicle.powertrain_states.PowertrainStates``:
        the battery's state of charge, the temperatures, their bounds and dynamics), or None:
        a car without them, whose laps carry none."""

    def with_state_start(self, values: dict, end: dict | None = None):
        """This car with its powertrain states starting at ``values`` {name: SI value} (a
        stint's lap starting where the last ended) and, with ``end``, at most those values
        at the lap's last node: the same NLP structure."""

    def ocp_node_variables(self, line: str) -> tuple:
        """The car's own variables at each node (grips), by name, beyond v (and n, xi, ay)."""

    def ocp_segment_variables(self, line: str) -> tuple:
        """The car's own controls per segment, by name, beyond fd, fb (and fr)."""

    def ocp_scales(self, line: str) -> dict:
        """{name: scale} of the car's own variables that are not forces (the NLP holds
        value / scale; a force's default is m g)."""

    def ocp_path_rows(self, car, seg, line: str) -> list:
        """The segment's path-constraint rows (expression, lower, upper) of the symbolic ``car``
        on segment ``seg`` (``olap.ocp.transcription.SegmentState``: its nodes, namespaces of
        the node variables, its drive and brake force fd, fb [N], its own controls, length,
        time, ...): the tyres' limits and the segment's force within its nodes' grip."""

    def ocp_tangential_force(self, car, seg, line: str):
        """The segment's net tyre force along the path [N], in its dynamics row (eq. 1):
        fd - fb for a quasi-static car; a dynamic car's also has its tyres' lateral forces'
        component along the path."""

    def ocp_objective_terms(self, car, seg, line: str):
        """The car's own terms of the segment's objective (regularisations), or 0.0."""

    def ocp_channels(self, car, seg, line: str) -> dict:
        """Per-segment channels of an optimal lap ({name: expression of the segment}), e.g. a
        dynamic car's sideslip and its tyres' cornering drag; {} for a quasi-static car."""

    def ocp_failure_hint(self, track, line: str):
        """Why an OCP of this car on ``track`` may have failed (a line beyond its limits), or
        None: added to a failed lap's message."""

    def ocp_warm_start_from(self, line: str) -> tuple:
        """(method, car): which lap an OCP of this car on ``line`` starts from by default, for
        the OCP to solve (``olap.ocp.lap_ocp.default_warm_start``; a car runs no solver):
        ("qss", the car itself), its QSS lap; or ("ocp", another car, e.g. a dynamic car's
        quasi-static twin), that car's optimal lap on the same line from its own default
        warm start, or that default itself if the solve fails."""

    def ocp_node_bounds(self, line: str, kappa, start=None, road=None) -> dict:
        """Bounds of the node variables: {name: (lower, upper)} arrays, speed bounds included;
        ``road``: a 3D road's node terms (``olap.track.road.node_road``), else None."""

    def ocp_node_guess(self, lap, v, ay, grips=None, gz=9.81, ay_path=None) -> dict:
        """The node variables of a warm start from ``lap`` at node speeds v and lateral
        accelerations ay (on a 3D road the tyres', ``ay_tyre``) at apparent vertical
        accelerations gz [m/s^2] (a 3D road's; default g); ``grips``: (drive, brake) [N], the
        grips of the QSS tables the lap drove on when it is the car's own QSS lap
        (``olap.qss.tables.node_grips``), else None; ``ay_path``: on a 3D road the path's
        own lateral acceleration [m/s^2] (without banking's gravity: what a yaw rate
        follows), else None (ay is the path's)."""

    # ------------------------------------------------------------------ outputs
    def lap_channels(self, v, ay, fx, gz=9.81) -> dict:
        """Per-node diagnostics for a lap's CSV (friction usage, wheel loads, ...); on a 3D
        road ay is the tyres' lateral acceleration and gz the apparent vertical one [m/s^2]."""

    def simpler_model(self):
        """The next simpler model of the same car (for model comparisons), or None."""


class EllipseGrip(Protocol):
    """An "ellipse" grip (``qss_grip``): the friction ellipse of eq. 13 between the pure
    longitudinal and lateral tyre forces."""

    def tyre_limits(self, v):
        """(Fx_max, Fy_max) [N] at speeds v [m/s] (numpy; eq. 3-4)."""


class RoadEllipseGrip(Protocol):
    """A "road_ellipse" grip (``qss_road_grip``): a friction ellipse whose pure longitudinal
    and lateral forces are quadratic in the normal load, on a load that is the road's apparent
    vertical acceleration times the mass plus the downforce (``olap.qss.road``)."""

    mass: float

    def road_grip_coeffs(self) -> tuple:
        """(k, cx0, cx1, cy0, cy1): the downforce k v^2 [N] (k [N s^2/m^2]) and Fx_max =
        cx0 Fz + cx1 Fz^2, Fy_max = cy0 Fz + cy1 Fz^2 [N] at total normal load Fz [N]."""


class RoadEnvelopeGrip(Protocol):
    """A "road_envelope" grip (``qss_road_grip``): an ``EnvelopeGrip`` that gives itself at an
    apparent vertical acceleration gz (``olap.qss.road.road_envelope_grip`` tabulates it at
    levels of gz)."""

    def lateral_limit(self, v):
        """The pure-lateral acceleration limit ay_max(v) [m/s^2] at g (numpy)."""

    def at_load(self, gz):
        """The car at apparent vertical acceleration gz [m/s^2], as an ``EnvelopeGrip`` whose
        forces [N] are this car's there and whose accelerations are in units of its own mass
        (``olap.vehicle.two_track.TwoTrackVehicle.at_load``)."""


class EnvelopeGrip(Protocol):
    """An "envelope" grip (``qss_grip``): a car's exact drive and braking force capacities over
    (v, ay). A frozen dataclass (its fields key the tables' caches)."""

    envelope_code: tuple  # the modules whose code computes them (part of the disk cache's key)

    def lateral_limit(self, v):
        """The pure-lateral acceleration limit ay_max(v) [m/s^2] (numpy)."""

    def force_capacity(self, v, ay, sign):
        """The largest drive (sign 1) or braking (sign -1) tyre force [N] reached from 0 within
        the envelope at speeds v [m/s] and lateral accelerations |ay| <= ay_max(v) [m/s^2]
        (numpy arrays of one shape)."""


def _members(protocol) -> tuple:
    names = set(getattr(protocol, "__annotations__", {}))
    names |= {k for k in vars(protocol) if not k.startswith("_")}
    return tuple(sorted(names))


MEMBERS = _members(VehicleModel)  # every attribute and method of the interface


def missing_members(obj) -> list:
    """The members of ``VehicleModel`` that ``obj`` (a car, or a model's class) lacks: what
    keeps ``isinstance(obj, VehicleModel)`` false."""
    return [name for name in MEMBERS if not hasattr(obj, name)]


__all__ = ["EllipseGrip", "EnvelopeGrip", "RoadEllipseGrip", "RoadEnvelopeGrip", "MEMBERS",
           "VehicleModel", "missing_members"]
