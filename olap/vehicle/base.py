"""The base class every vehicle model derives from: what the models share of the vehicle-model
interface (``olap.model.VehicleModel``).

* construction through the one loader (``from_toml``, ``from_dict``: ``olap.vehicle.loader``);
* dotted parameters on the frozen dataclass tree of a car (``get``, ``with_params``,
  ``file_key``, ``numeric_parameters``);
* the quasi-static limits every model computes alike from its own ``resistance_coeffs`` and
  ``powertrain``: the inertia m + m_f, the downforce and normal load, the resistance, the drive
  force envelope, the top speed and the speed cap (seed paper eq. 1, 5, 6, 8);
* the defaults of the OCP interface for a quasi-static car (no own segment variables, scales,
  objective terms or channels; the tangential force fd - fb; the warm start from its own QSS
  lap), which a model overrides where it differs (``olap.vehicle.dynamic.rows``).

A model is a frozen dataclass deriving from ``VehicleBase`` with a ``model`` name, a
``_from_table(d)`` classmethod and the rest of the interface (its limits, its QSS grip, its OCP
rows); ``olap.vehicle.loader.register_model`` checks that it has all of it. SI units.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from ..errors import VehicleError, did_you_mean
from .aero import Aero
from .loader import load_vehicle

G = 9.81  # m/s^2, as in the seed paper (fz0 = 1000 kg * 9.81 / 4 = 2452.5 N)

MASS_RULES = (("mass", "a finite number > 0", lambda x: x > 0),
              ("rotating_mass", "a finite number >= 0", lambda x: x >= 0),
              ("width", "a finite number >= 0", lambda x: x >= 0))


def numeric_parameters(obj, prefix: str = "") -> list:
    """The dotted names of an object's numeric dataclass fields, nested ('mass', 'aero.cda',
    'powertrain.max_power', ...): what ``get`` and ``with_params`` take."""
    out = []
    for f in dataclasses.fields(obj):
        if f.name.startswith("_"):
            continue
        val = getattr(obj, f.name)
        if dataclasses.is_dataclass(val):
            out += numeric_parameters(val, f"{prefix}{f.name}.")
        elif isinstance(val, (int, float)) and not isinstance(val, bool):
            out.append(f"{prefix}{f.name}")
    return out


def _replaced(obj, values: dict):
    """A copy of the dataclass ``obj`` with dotted fields replaced, nested to any depth
    (``engine_map.indicated_efficiency`` of a powertrain)."""
    groups: dict = {}
    top = {}
    for name, val in values.items():
        head, _, rest = name.partition(".")
        if rest:
            groups.setdefault(head, {})[rest] = val
        else:
            top[name] = val
    for head, sub in groups.items():
        top[head] = _replaced(getattr(obj, head), sub)
    return replace(obj, **top)


@dataclass(frozen=True)
class VehicleBase:
    """The part of the vehicle-model interface every model shares (see the module docstring),
    and the fields every model has first: name; mass: total mass incl. driver [kg];
    rotating_mass: fictive mass m_f of the rotating parts (eq. 1), added to the longitudinal
    inertia only [kg]; width: overall width [m], its half the margin to the track edges on a
    free racing line; aero (``olap.vehicle.aero.Aero``). A model adds its own, a
    ``powertrain`` (``olap.vehicle.powertrain``) among them."""

    name: str = "car"
    mass: float = 1000.0
    rotating_mass: float = 0.0
    width: float = 2.0
    aero: Aero = field(default_factory=Aero)
    model = None  # the [vehicle] model key of the class (its file's ``model = ...``)
    # the car's QSS lap is a feasible point of its fixed-line OCP (the same discretisation and
    # limits): a converged OCP lap slower than it is a false convergence
    qss_feasible_in_ocp = True
    # its tangential force is fd - fb and its rows bound them from above: a fixed-line
    # minimum-time NLP carries its net force alone (``olap.ocp.layout.Layout.net``)
    ocp_net_force = True
    # its OCP rows read the road frame's node terms gz and ay_tyre (``olap.ocp.road_frame``):
    # it drives a 3D road in the OCP; a model whose rows do not is refused one there
    road_frame = False

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_toml(cls, path):
        """The vehicle of a file with a ``[vehicle]`` table (``load_vehicle``), which must be
        of this class's model (``file_model``)."""
        return load_vehicle(path, model=cls.file_model())

    @classmethod
    def from_dict(cls, d: dict):
        """The vehicle of a ``[vehicle]`` table of a TOML file (nested dicts; ``load_vehicle``),
        which must be of this class's model (``file_model``)."""
        return load_vehicle(d, model=cls.file_model())

    @classmethod
    def file_model(cls):
        """The model ``from_toml`` and ``from_dict`` insist on: the class's own (None: any
        registered model)."""
        return cls.model

    # ------------------------------------------------------------------ parameters
    def get(self, name: str):
        """Value of a dotted parameter, e.g. ``'mass'``, ``'aero.cda'``, ``'tyre.pdy1'``; an
        unknown name is a ``VehicleError`` listing the car's numeric parameters."""
        obj = self
        for part in name.split("."):
            if not hasattr(obj, part) or part.startswith("_"):
                valid = numeric_parameters(self)
                raise VehicleError(f"unknown vehicle parameter '{name}'"
                                   f"{did_you_mean(name, valid)}; allowed: {', '.join(valid)}")
            obj = getattr(obj, part)
        return obj

    def file_key(self, name: str) -> str:
        """The dotted TOML path of parameter ``name`` in a vehicle file: by default the
        parameter's own path under [vehicle], 'vehicle.' + name."""
        self.get(name)
        return "vehicle." + name

    def with_params(self, values: dict):
        """A copy with dotted parameters replaced (numbers, or CasADi symbols for the OCP)."""
        from .powertrain import superseded

        gone = superseded(self.powertrain)
        named = {}
        for name, val in values.items():
            name = name.removeprefix("vehicle.")
            self.get(name)  # validates the name
            field_ = name.removeprefix("powertrain.")
            if name.startswith("powertrain.") and field_ in gone:
                raise VehicleError(f"vehicle.{name}: has no effect on this car: {gone[field_]}")
            named[name] = val
        return _replaced(self, named)

    # ------------------------------------------------------------------ shared limits
    @property
    def mass_long(self):
        """Longitudinal inertia m + m_f [kg] (eq. 1)."""
        return self.mass + self.rotating_mass

    def qss_road_grip(self) -> tuple:
        """The QSS grip on a 3D road (``olap.model.VehicleModel.qss_road_grip``): a model
        without one raises a VehicleError naming it (banking and crests are never ignored)."""
        raise VehicleError(f"{self.name}: a 3D road (banking, crests) is not yet supported for "
                           f"the {getattr(self, 'model', type(self).__name__)} model; allowed: "
                           f"a model with a 3D grip (point_mass, two_track, dynamic), or a "
                           f"flat track")

    def downforce(self, v):
        """F_L = 1/2 rho cla v^2 [N] (eq. 6b)."""
        return 0.5 * self.aero.rho * self.aero.cla * v * v

    def normal_load(self, v, gz=G):
        """Fz = m g + F_L [N] (eq. 8a, 10b): the car's total normal load; on a 3D road m gz +
        F_L, gz the apparent vertical acceleration [m/s^2] (``olap.track.road``)."""
        return self.mass * gz + self.downforce(v)

    def resistance(self, v, grade=0.0):
        """Drag + rolling resistance + grade force [N] opposing motion at speed v (eq. 1): kd v^2
        + c of the model's ``resistance_coeffs``."""
        kd, c = self.resistance_coeffs(grade)
        return kd * v * v + c

    def drive_force(self, v):
        """Powertrain envelope at the wheels [N] (eq. 5, 8b), numpy; all driven wheels together."""
        return self.powertrain.drive_force(v)

    def drive_constraints(self, v, f):
        """Expressions <= 0 when the wheel force f [N] is within the powertrain envelope."""
        return self.powertrain.drive_constraints(v, f)

    @cached_property
    def top_speed(self) -> float:
        """Flat-road top speed [m/s]: drive force = resistance, or the rev limit."""
        vmax = min(self.powertrain.max_speed, 200.0)
        grid = np.linspace(1.0, vmax, 4000)
        excess = self.drive_force(grid) - self.resistance(grid)
        neg = np.nonzero(excess <= 0)[0]
        if len(neg) == 0:
            return float(vmax)
        k = neg[0]
        if k == 0:
            raise VehicleError("vehicle.powertrain: the drive force cannot overcome the rolling "
                               "resistance even at 1 m/s; check max_power / torque")
        # linear interpolation of the crossing
        a, b = excess[k - 1], excess[k]
        return float(grid[k - 1] + (grid[k] - grid[k - 1]) * a / (a - b))

    @property
    def speed_cap(self) -> float:
        """Upper bound on any speed [m/s]: 1.25 x the flat top speed (room for downhill runs), but
        never beyond the powertrain's own limit (rev limiter in top gear); also the apex speed
        where downforce grows grip faster than the cornering demand."""
        return min(1.25 * self.top_speed, self.powertrain.max_speed)

    def simpler_model(self):
        """The next simpler model of this car, for model comparisons (None: none)."""
        return None

    def powertrain_states(self):
        """The powertrain's states (its ``states``: SOC, temperatures), or None."""
        return self.powertrain.states

    def with_state_start(self, values: dict, end: dict | None = None):
        """This car with its powertrain states starting at ``values`` {name: SI value} and,
        with ``end``, at most those values at the lap's last node
        (``PowertrainStates.with_start``; the same NLP structure)."""
        states = self.powertrain_states()
        if states is None:
            raise VehicleError(f"{self.name}: no powertrain states to start from {values!r}")
        pt = dataclasses.replace(self.powertrain, states=states.with_start(values, end=end))
        return dataclasses.replace(self, powertrain=pt)

    # ------------------------------------------------------------------ tyre losses
    # a quasi-static car's dynamics have no cornering drag: the energy adds it
    # (``olap.vehicle.tyre_losses``), the OCP's energy row alike
    cornering_drag_in_dynamics = False
    tyre_slip_in_dynamics = False  # its tyres' slip neither: the energy adds it alike

    def tyre_loss_loads(self, v, ay, fx) -> list:
        """[the whole car's normal load at v] [N]: one tyre carries the car (eq. 3-4)."""
        return [self.normal_load(v)]

    # ------------------------------------------------------------------ OCP defaults
    def serves(self, key) -> bool:
        """Whether an NLP built for this car's structure solves a car of structure ``key``:
        only the same structure."""
        return key == self.structure_key()

    def ocp_segment_variables(self, line) -> tuple:
        """The car's own segment controls beyond fd, fb: none."""
        return ()

    def ocp_scales(self, line) -> dict:
        """Scales of the car's own variables (the NLP holds value / scale): none beyond the
        default, a force in units of m g."""
        return {}

    def ocp_tangential_force(self, car, seg, line):
        """The segment's net tyre force along the path [N] for its dynamics row (eq. 1):
        fd - fb (a quasi-static car has no other tyre force along its path)."""
        return seg.fd - seg.fb

    def ocp_objective_terms(self, car, seg, line):
        """The car's own terms of the segment's objective: none (0.0)."""
        return 0.0

    def ocp_channels(self, car, seg, line) -> dict:
        """Per-segment channels of an optimal lap the car adds ({name: expression}): none."""
        return {}

    def ocp_failure_hint(self, track, line):
        """Why an OCP of this car on ``track`` may have failed, when the car can tell (a line
        beyond its limits, a hybrid's rules: its powertrain's ``failure_hint``), for the lap's
        message; else None."""
        return self.powertrain.failure_hint()

    def ocp_warm_start_from(self, line) -> tuple:
        """Which lap an OCP of this car starts from by default, for the OCP to solve
        (``olap.ocp.lap_ocp.default_warm_start``): ("qss", self), the car's own QSS lap."""
        return "qss", self
