"""Two-track vehicle: four wheels with their own loads and friction ellipses, and the
quasi-steady-state acceleration envelope the solvers use in place of the point mass's ellipse
(GitHub issue 8).

The car (SI units throughout; ``a``, ``b``: CoG to front / rear axle, ``L = a + b``)::

    [vehicle]          model = "two_track", name, mass, rotating_mass, width
    [vehicle.chassis]  cog_height, wheelbase, front_weight_fraction (= b / L), track_front,
                       track_rear, roll_stiffness_front_fraction (default 0.5)
    [vehicle.aero]     cda, cla, rho as for the point mass, plus front_downforce_fraction
                       (default: the front weight fraction, i.e. no aero balance shift)
    [vehicle.tyre]     the reduced Pacejka tyre of ``olap.tyre``, *per tyre*; optional
                       [vehicle.tyre.front] / [vehicle.tyre.rear] override keys per axle
    [vehicle.powertrain]  as for the point mass, plus driven = "rear" | "front" | "all"
    [vehicle.brakes]   front_fraction = 0.6 (fixed balance) or "ideal" (default)

The envelope, per speed v and lateral acceleration ay >= 0 (the car is symmetric), is the
largest drive force and the largest braking force the tyres can put on the road, with these
modelling assumptions (quasi-static: no transients, no pitch/roll dynamics):

* Loads: static weight split by ``front_weight_fraction``, downforce 1/2 rho cla v^2 split by
  ``front_downforce_fraction``. Longitudinal load transfer F h / L from the total tyre
  longitudinal force F (drive > 0, braking < 0). Drag is taken to act at the CoG height (it
  pitches the car not at all), the rotating mass and the rolling resistance do not enter the
  load transfer, the road is level (grade only enters the resistance). Lateral load transfer
  m ay h, split between the axles by the roll-stiffness fraction (roll centres at ground level:
  all of it elastic), Delta Fz_axle = m ay h lambda_axle / track_axle. A wheel that would lift
  (load < 0) ends the envelope (a race car with a sane CoG never gets there).
* Yaw balance (steady state, no yaw acceleration): the axles' lateral forces, with
  Fy_front + Fy_rear = m ay, balance every yaw moment: Fy_front a - Fy_rear b = Delta, the
  moment of the longitudinal forces' left/right split. Driving it is zero (equal force left and
  right, below), so Fy_front = m ay b / L = m ay front_weight_fraction; braking, the heavier
  outer wheel brakes harder and the front axle takes the extra lateral force. Steer angles are
  small (tyre forces act along the car's axes).
* Across an axle the lateral force is shared in proportion to each wheel's lateral capacity
  mu_y(Fz_w) Fz_w: both wheels of an axle run at the same lateral utilisation r_axle
  = Fy_axle / (sum of the axle's capacities) (both tyres work at about the same slip angle).
  An axle with r_axle > 1 cannot hold the car.
* Each wheel's longitudinal capacity is its own load-sensitive friction ellipse:
  X_w = mu_x(Fz_w) Fz_w sqrt(1 - r_axle^2), mu from ``olap.tyre`` at the wheel's own load
  (``Tyre.mu_x(4 Fz_w)``: the Tyre's formulas take a car load shared by four tyres).
* Drive: equal force on every driven wheel (open differentials, equal torque split; a
  centre differential splits 50/50 on "all"), so the weakest driven wheel limits:
  F_drive = n_driven min over the driven wheels of X_w.
* Braking: each wheel brakes to its own limit. One pressure per axle brakes both wheels
  equally until the lighter one reaches its limit; from there it holds its friction force and
  the heavier one takes the rest, so at the envelope both are at their limits, each wheel's
  force in proportion to its capacity X0_w = mu_x(Fz_w) Fz_w and its lateral force in
  proportion to mu_y(Fz_w) Fz_w: the axle's wheels share one usage,
  (B_axle / sum X0)^2 + (Fy_axle / sum Y0)^2 <= 1 (``_brake_axles``). Fixed balance f: axle
  forces f B and (1 - f) B; "ideal": every axle at its own limit, B = front + rear (a fixed
  point of the yaw moment, which couples them; the OCP chooses the split per node).
* Consistency: F enters the loads it is limited by, so the envelope force is the fixed point
  F = capacity(F): the largest F reached from 0 along which every axle holds laterally and the
  capacity covers F; a vectorised scan and bisection on F over the whole grid.
* The envelope is the tyres' only: the powertrain limit (``drive_force(v)``) and the
  resistances are applied by the solvers, as for the point mass.
* Lateral limit ``ay_max(v)``: the yaw-balanced pure-lateral limit at zero longitudinal force,
  in closed form (per axle a quadratic in ay; the smaller axle limit, or wheel lift). Beyond it
  the envelope gives no grip (a car whose rear saturates first can corner a little harder
  while accelerating; that sliver is left out).

The solvers drive on this envelope exactly:

* The OCP (``olap.ocp``) puts it in as constraint rows (``envelope_rows``): in the driving
  state at F = a and the braking state at F = -ab: driving, each axle without drive holds
  laterally (r^2 <= 1) and each driven wheel with force f stays in its ellipse,
  (f / (mu_x(Fz) Fz))^2 + r^2 <= 1; braking, each axle's shared usage <= 1; and the rear axle
  holds at no force (on the fixed line a speed bound at each node's lateral limit instead).
  Then every force in between is feasible too. When a wheel's
  capacity grows with its load (``inner_wheel_limits``) the inner wheel limits its axle and
  the fixed line, which knows |ay| = v^2 |kappa|, writes one row for it; a free line's ay
  changes sign, so both wheels get their rows there. When an axle always slides before its
  inner wheel could lift (``slides_before_lift``, the per-axle static rollover threshold) no
  load rows are needed; otherwise they are added. Chassis and tyre figures are NLP parameters.
* The QSS reads tables of the exact force solve (``qss_tables``, bilinear lookup
  ``table_grip``, ~1e-4 of the normal load off), and ``drive_limit`` / ``brake_limit`` /
  ``apex_speed`` solve it exactly.
* Braking rows are per axle and even in ay (no inner-wheel kink). An earlier model with
  equal braking force left and right limited each axle by its lighter wheel: where the inner
  wheel ran out of load in slow corners the envelope had a notch that cost the free-line OCP
  twice the point mass's iterations (88 against 37 on Estoril; now 39). A car that can lift a
  wheel gets its driven-wheel rows in the division-free form f^2 <= (mu_x Fz)^2 (1 - r^2),
  which stays finite at zero load.

``build_envelope`` also tabulates the envelope on a (v, s) grid, s = |ay| / ay_max(v) in
[0, 1], so each speed's grid spans exactly its feasible lateral range, with smooth CasADi
B-splines of q = (F / Fz(v))^2 (Fz(v) = m g + 1/2 rho cla v^2) for plots and for users who want a
differentiable g-g-v surface of their own (``Envelope.casadi_functions``): the two-track
envelope has a genuine kink at ay = 0 (the inner wheel, which limits an open differential,
changes side), which these smooth over AY_SMOOTH = 0.01 m/s^2; the s grid clusters at the
limit, s = 1 - (1 - t)^2 with t uniform, where the limiting axle and wheel change. On the
bundled cars the 30 x 40 B-splines are within 0.6 % of the normal load of the exact solve.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, fields
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from . import _io
from ._num import is_number
from .errors import VehicleError, check_keys
from .powertrain import PowerLimited
from .tyre import N_TYRES, Tyre
from .vehicle import (MASS_RULES, G, Aero, Vehicle, _number, _sub, check_numbers,
                      parse_powertrain)

DRIVEN = ("rear", "front", "all")
# order of the wheel arrays; "outer" is the right-hand side, the outer one for ay > 0 (left turn)
WHEELS = ("front_outer", "front_inner", "rear_outer", "rear_inner")
NV, NS = 30, 40  # default envelope grid: speeds x normalised lateral accelerations
LAT_REFINE = 8  # the 1-D lateral limit spline has LAT_REFINE x finer speed steps
SCAN, BISECT = 24, 34  # scan steps and bisection halvings of the envelope's force solve
TOL = 1e-9  # slack on the lateral utilisation (the grid's s = 1 sits exactly on the limit)
LIFT_MARGIN = 0.98  # slides_before_lift: an axle's grip at zero inner load below 98 % of need
AY_BOUND = 1.5  # the free line's |ay| bound, x the largest lateral limit
INNER_SMOOTH = 1e-4  # |d| ~ sqrt(d^2 + e^2) - e, e = INNER_SMOOTH m g: the OCP's inner wheel
#                      load is smooth where ay changes sign (~1 N, ay ~ 0.01 m/s^2 for a race car)


# ---------------------------------------------------------------------- data
@dataclass(frozen=True)
class Chassis:
    """Mass distribution and geometry [m].

    front_weight_fraction: static front-axle share of the weight, b / L (b: CoG to rear axle);
    roll_stiffness_front_fraction: front share of the lateral load transfer.
    """

    cog_height: float = 0.3
    wheelbase: float = 2.8
    front_weight_fraction: float = 0.5
    track_front: float = 1.6
    track_rear: float = 1.6
    roll_stiffness_front_fraction: float = 0.5

    def __post_init__(self):
        rules = (("cog_height", ">= 0", lambda x: x >= 0),
                 ("wheelbase", "> 0", lambda x: x > 0),
                 ("front_weight_fraction", "in (0, 1)", lambda x: 0 < x < 1),
                 ("track_front", "> 0", lambda x: x > 0),
                 ("track_rear", "> 0", lambda x: x > 0),
                 ("roll_stiffness_front_fraction", "in [0, 1]", lambda x: 0 <= x <= 1))
        check_numbers(self, "vehicle.chassis", rules)

    @property
    def a(self):
        """CoG to front axle [m]."""
        return (1.0 - self.front_weight_fraction) * self.wheelbase

    @property
    def b(self):
        """CoG to rear axle [m]."""
        return self.front_weight_fraction * self.wheelbase


@dataclass(frozen=True)
class TwoTrackVehicle:
    """Two-track race car; the fields of ``olap.vehicle.Vehicle`` plus the chassis, a tyre per
    axle (per tyre, as ``olap.tyre.Tyre``), the driven axle(s), the brake balance and the aero
    balance. See the module docstring for the model."""

    name: str = "car"
    mass: float = 1000.0
    rotating_mass: float = 0.0
    width: float = 2.0
    aero: Aero = field(default_factory=Aero)
    chassis: Chassis = field(default_factory=Chassis)
    tyre_front: Tyre = field(default_factory=Tyre)
    tyre_rear: Tyre = field(default_factory=Tyre)
    powertrain: object = field(default_factory=PowerLimited)
    driven: str = "rear"
    brake_front_fraction: object = "ideal"  # float in [0, 1], or "ideal"
    front_downforce_fraction: object = None  # None: chassis.front_weight_fraction
    model = "two_track"

    # the dotted-parameter helpers work on any frozen dataclass tree
    get = Vehicle.get
    with_params = Vehicle.with_params

    def __post_init__(self):
        check_numbers(self, "vehicle", MASS_RULES)
        if self.driven not in DRIVEN:
            raise VehicleError(f"vehicle.powertrain.driven = {self.driven!r}: allowed: "
                               f"{', '.join(repr(d) for d in DRIVEN)}")
        bf = self.brake_front_fraction
        if isinstance(bf, str):
            if bf != "ideal":
                raise VehicleError(f"vehicle.brakes.front_fraction = {bf!r}: allowed: a number "
                                   f"in [0, 1] or 'ideal'")
        elif is_number(bf) and not (math.isfinite(bf) and 0 <= bf <= 1):
            raise VehicleError(f"vehicle.brakes.front_fraction = {bf!r}: must be in [0, 1] "
                               f"(front share of the braking force) or 'ideal'")
        kf = self.front_downforce_fraction
        if is_number(kf) and not (math.isfinite(kf) and 0 <= kf <= 1):
            raise VehicleError(f"vehicle.aero.front_downforce_fraction = {kf!r}: must be in "
                               f"[0, 1]")
        if self._numeric():
            self._check_grip()

    def _numeric(self) -> bool:
        vals = [self.mass, self.aero.cla, self.aero.rho, self.aero_front_fraction]
        vals += [getattr(self.chassis, f.name) for f in fields(Chassis)]
        for t in (self.tyre_front, self.tyre_rear):
            vals += [getattr(t, f.name) for f in fields(Tyre)]
        if not isinstance(self.brake_front_fraction, str):
            vals.append(self.brake_front_fraction)
        return all(is_number(x) for x in vals)

    def _check_grip(self):
        """Every wheel's mu_x, mu_y positive at the loads it sees straight-line from standstill
        to the flat top speed; the car must corner at standstill."""
        v = np.linspace(0.0, self.top_speed, 100)
        zf, zr = self.axle_loads(v, 0.0)
        for axle, tyre, z in (("front", self.tyre_front, zf), ("rear", self.tyre_rear, zr)):
            if np.any(z <= 0):
                raise VehicleError(f"vehicle: the {axle} axle load falls to {z.min():.0f} N "
                                   f"(aerodynamic lift); check aero.cla and "
                                   f"front_downforce_fraction")
            fw = 0.5 * z
            mux, muy = _mu_x(tyre, fw), _mu_y(tyre, fw)
            bad = np.nonzero((mux <= 0.05) | (muy <= 0.05))[0]
            if len(bad):
                k = bad[0]
                raise VehicleError(
                    f"vehicle.tyre ({axle}): the friction coefficient falls to "
                    f"{min(mux[k], muy[k]):.3g} at {v[k]:.0f} m/s (load {fw[k]:.0f} N per tyre, "
                    f"{fw[k] / tyre.fz0:.1f} x fz0); check pdx1/pdx2/pdy1/pdy2 and fz0")

    # ------------------------------------------------------------------ construction
    from_toml = classmethod(Vehicle.from_toml.__func__)  # reads [vehicle], then from_dict

    @classmethod
    def from_dict(cls, d: dict) -> "TwoTrackVehicle":
        """Build from the ``[vehicle]`` table (nested dicts); see the module docstring."""
        if not isinstance(d, dict):
            raise VehicleError("[vehicle] must be a table")
        top = {"name", "mass", "rotating_mass", "width", "model", "aero", "chassis", "tyre",
               "powertrain", "brakes"}
        check_keys(d, top, "[vehicle] (model = 'two_track')", VehicleError)
        if d.get("model", "two_track") != "two_track":
            raise VehicleError(f"vehicle.model = {d['model']!r}: a two-track vehicle needs "
                               f"model = 'two_track' (allowed: 'point_mass', 'two_track')")
        for key, what in (("mass", "total mass in kg"), ("chassis", "[vehicle.chassis] table")):
            if key not in d:
                raise VehicleError(f"[vehicle]: missing key '{key}' ({what})")
        scalars = {k: _number(d[k], f"vehicle.{k}") for k in ("mass", "rotating_mass", "width")
                   if k in d}
        name = d.get("name", "car")
        if not isinstance(name, str):
            raise VehicleError("vehicle.name: must be a string")
        # aero: the point mass's table plus the aero balance
        aero_d = d.get("aero", {})
        if not isinstance(aero_d, dict):
            raise VehicleError("vehicle.aero must be a table")
        aero_d = dict(aero_d)
        allowed = [f.name for f in fields(Aero)] + ["front_downforce_fraction"]
        check_keys(aero_d, allowed, "[vehicle.aero]", VehicleError)
        kf = aero_d.pop("front_downforce_fraction", None)
        if kf is not None:
            kf = _number(kf, "vehicle.aero.front_downforce_fraction")
        aero = _sub({"aero": aero_d}, "aero", Aero)
        # chassis: all geometry required, the roll-stiffness split defaults to 50/50
        ch = d["chassis"]
        if not isinstance(ch, dict):
            raise VehicleError("vehicle.chassis must be a table")
        check_keys(ch, [f.name for f in fields(Chassis)], "[vehicle.chassis]", VehicleError)
        for f in fields(Chassis):
            if f.name not in ch and f.name != "roll_stiffness_front_fraction":
                raise VehicleError(f"[vehicle.chassis]: missing key '{f.name}'")
        chassis = _sub(d, "chassis", Chassis)
        tyre_front, tyre_rear = _tyres(d.get("tyre", {}))
        # powertrain: the point mass's table plus driven
        pt = d.get("powertrain", {})
        if not isinstance(pt, dict):
            raise VehicleError(f"vehicle.powertrain = {pt!r}: must be a table "
                               f"([vehicle.powertrain] with type = 'power', 'ice' or 'electric')")
        pt = dict(pt)
        driven = pt.pop("driven", "rear")
        if not isinstance(driven, str) or driven not in DRIVEN:
            raise VehicleError(f"vehicle.powertrain.driven = {driven!r}: allowed: "
                               f"{', '.join(repr(x) for x in DRIVEN)}")
        powertrain = parse_powertrain(pt, extra_keys=("driven",))
        # brakes
        br = d.get("brakes", {})
        if not isinstance(br, dict):
            raise VehicleError("vehicle.brakes must be a table")
        check_keys(br, ["front_fraction"], "[vehicle.brakes]", VehicleError)
        bf = br.get("front_fraction", "ideal")
        if not isinstance(bf, str):
            bf = _number(bf, "vehicle.brakes.front_fraction")
        return cls(name=name, aero=aero, chassis=chassis, tyre_front=tyre_front,
                   tyre_rear=tyre_rear, powertrain=powertrain, driven=driven,
                   brake_front_fraction=bf, front_downforce_fraction=kf, **scalars)

    def to_point_mass(self) -> Vehicle:
        """The equivalent point mass (same mass, aero, powertrain; the tyre: the front/rear
        tyres' coefficients averaged with the static weight split, i.e. the tyre itself when
        both axles have the same). Exact for a car with identical tyres, zero CoG height,
        50/50 weight and downforce splits and all-wheel drive (see the tests)."""
        return self._point_mass

    @cached_property
    def _point_mass(self) -> Vehicle:
        if self.tyre_front == self.tyre_rear:
            tyre = self.tyre_front
        else:
            wf = self.chassis.front_weight_fraction
            tyre = Tyre(**{f.name: wf * getattr(self.tyre_front, f.name)
                           + (1 - wf) * getattr(self.tyre_rear, f.name) for f in fields(Tyre)})
        return Vehicle(name=self.name, mass=self.mass, rotating_mass=self.rotating_mass,
                       width=self.width, aero=self.aero, tyre=tyre, powertrain=self.powertrain)

    # ------------------------------------------------------------------ the point-mass interface
    @property
    def aero_front_fraction(self):
        """Front share of the downforce."""
        kf = self.front_downforce_fraction
        return self.chassis.front_weight_fraction if kf is None else kf

    @property
    def mass_long(self):
        """Longitudinal inertia m + m_f [kg]."""
        return self.mass + self.rotating_mass

    @property
    def n_driven(self) -> int:
        return 4 if self.driven == "all" else 2

    def downforce(self, v):
        """F_L = 1/2 rho cla v^2 [N]."""
        return 0.5 * self.aero.rho * self.aero.cla * v * v

    def normal_load(self, v):
        """Total normal load m g + F_L [N]."""
        return self.mass * G + self.downforce(v)

    def resistance_coeffs(self, grade=0.0):
        """(kd, c), resistance = kd v^2 + c, with each axle's own rolling-resistance coefficient
        on its share of the weight and of the downforce."""
        wf, kf = self.chassis.front_weight_fraction, self.aero_front_fraction
        frr_w = wf * self.tyre_front.frr + (1 - wf) * self.tyre_rear.frr
        frr_a = kf * self.tyre_front.frr + (1 - kf) * self.tyre_rear.frr
        kd = 0.5 * self.aero.rho * (self.aero.cda + frr_a * self.aero.cla)
        if is_number(grade) or isinstance(grade, np.ndarray):
            cos, sin = np.cos(grade), np.sin(grade)
        else:
            import casadi

            cos, sin = casadi.cos(grade), casadi.sin(grade)
        return kd, self.mass * G * (frr_w * cos + sin)

    resistance = Vehicle.resistance
    drive_force = Vehicle.drive_force  # all driven wheels together
    drive_constraints = Vehicle.drive_constraints
    top_speed = Vehicle.top_speed
    speed_cap = Vehicle.speed_cap

    # ------------------------------------------------------------------ loads and forces
    def axle_loads(self, v, fx):
        """(front, rear) axle normal loads [N] at speed v with total tyre longitudinal force
        fx [N] (drive > 0): weight, downforce and the longitudinal load transfer fx h / L."""
        ch = self.chassis
        fl = self.downforce(v)
        kf = self.aero_front_fraction
        dz = fx * ch.cog_height / ch.wheelbase
        wgt = self.mass * G
        return (ch.front_weight_fraction * wgt + kf * fl - dz,
                (1 - ch.front_weight_fraction) * wgt + (1 - kf) * fl + dz)

    def lateral_transfer(self, ay):
        """(front, rear) lateral load transfer per axle [N]: m ay h lambda / track."""
        ch = self.chassis
        lam = ch.roll_stiffness_front_fraction
        mh = self.mass * ay * ch.cog_height
        return mh * lam / ch.track_front, mh * (1 - lam) / ch.track_rear

    def wheel_loads(self, v, ay, fx=0.0):
        """Normal loads [N] of the 4 wheels, stacked in the order of ``WHEELS``."""
        zf, zr = self.axle_loads(v, fx)
        df, dr = self.lateral_transfer(ay)
        return np.stack(np.broadcast_arrays(0.5 * zf + df, 0.5 * zf - df,
                                            0.5 * zr + dr, 0.5 * zr - dr))

    def _state(self, v, ay, fx):
        """Wheel loads, lateral utilisation per axle and the wheels' longitudinal capacities."""
        fz = self.wheel_loads(v, ay, fx)
        fzp = np.maximum(fz, 0.0)
        tf, tr = self.tyre_front, self.tyre_rear
        cf = _cap_y(tf, fzp[0]) + _cap_y(tf, fzp[1])
        cr = _cap_y(tr, fzp[2]) + _cap_y(tr, fzp[3])
        wf = self.chassis.front_weight_fraction
        m_ay = self.mass * np.abs(ay)
        with np.errstate(divide="ignore", invalid="ignore"):
            rf = np.where(cf > 0, wf * m_ay / cf, np.inf)
            rr = np.where(cr > 0, (1 - wf) * m_ay / cr, np.inf)
        kf = np.sqrt(np.maximum(1.0 - rf * rf, 0.0))
        kr = np.sqrt(np.maximum(1.0 - rr * rr, 0.0))
        xcap = np.stack([np.maximum(_mu_x(tf, fzp[0]), 0) * fzp[0] * kf,
                         np.maximum(_mu_x(tf, fzp[1]), 0) * fzp[1] * kf,
                         np.maximum(_mu_x(tr, fzp[2]), 0) * fzp[2] * kr,
                         np.maximum(_mu_x(tr, fzp[3]), 0) * fzp[3] * kr])
        ok = (fz.min(axis=0) >= -1e-9 * self.mass * G) & (rf <= 1 + TOL) & (rr <= 1 + TOL)
        return fz, rf, rr, xcap, ok

    def _drive_capacity(self, xcap):
        if self.driven == "rear":
            return 2.0 * np.minimum(xcap[2], xcap[3])
        if self.driven == "front":
            return 2.0 * np.minimum(xcap[0], xcap[1])
        return 4.0 * xcap.min(axis=0)

    def _feasible(self, v, ay, fx):
        """True where the total tyre force fx (drive > 0, brake < 0) is within the envelope."""
        v, ay, fx = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, ay, fx)))
        _, _, _, xcap, ok = self._state(v, ay, np.maximum(fx, 0.0))
        drive = ok & (self._drive_capacity(xcap) >= fx)
        return np.where(fx >= 0, drive, self._brake_ok(v, ay, np.maximum(-fx, 0.0)))

    # ------------------------------------------------------------------ braking
    def _brake_axles(self, v, ay, b_front, b_rear):
        """Braking with axle forces b_front, b_rear >= 0 [N]. Per axle (front, rear) a dict:
        load z, lateral transfer d (signed), the wheels' pure capacities X0p, X0m (mu_x Fz Fz
        at loads z/2 +- d), Y0p, Y0m (mu_y Fz Fz), their sums SX, SY, the braking force B and
        the lateral force Fy. Each braked wheel takes the axle's force in proportion to its
        capacity (both wheels reach their limits together), so the heavier wheel brakes harder;
        the yaw moment of that, Delta = sum (track/2) B (X0p - X0m) / SX, is taken up by the
        axles' lateral forces: a Fy_f - b Fy_r = Delta, Fy_f + Fy_r = m ay. Arithmetic only
        (numpy or CasADi)."""
        ch = self.chassis
        zf, zr = self.axle_loads(v, -(b_front + b_rear))
        df, dr = self.lateral_transfer(ay)
        axles = []
        delta = 0.0
        for tyre, z, d, B, track in ((self.tyre_front, zf, df, b_front, ch.track_front),
                                     (self.tyre_rear, zr, dr, b_rear, ch.track_rear)):
            lp, lm = 0.5 * z + d, 0.5 * z - d
            # the sums and the difference in the quadratic forms c0 Fz + c1 Fz^2 (fewer
            # operations for the OCP's derivatives): X0p + X0m = c0 z + c1 (z^2/2 + 2 d^2),
            # X0p - X0m = 2 d (c0 + c1 z)
            cx0, cx1 = _wheel_coeffs(tyre.longitudinal_coeffs())
            cy0, cy1 = _wheel_coeffs(tyre.lateral_coeffs())
            sq = 0.5 * z * z + 2.0 * d * d
            ax = {"z": z, "d": d, "X0p": _mu_x(tyre, lp) * lp, "X0m": _mu_x(tyre, lm) * lm,
                  "SX": cx0 * z + cx1 * sq, "Y0p": _cap_y(tyre, lp), "Y0m": _cap_y(tyre, lm),
                  "SY": cy0 * z + cy1 * sq, "B": B}
            delta = delta + track * B * d * (cx0 + cx1 * z) / ax["SX"]
            axles.append(ax)
        L = ch.wheelbase
        axles[0]["Fy"] = (self.mass * ay * ch.b + delta) / L
        axles[1]["Fy"] = (self.mass * ay * ch.a - delta) / L
        return axles

    def _brake_split_ideal(self, v, ay, brake, iterations=8):
        """Ideal brakes at total braking force ``brake``: the axle forces with both axles at
        their limit at these loads (a fixed point of the yaw moment, which couples them), and
        the capacity front + rear. numpy."""
        bf = 0.5 * brake
        br = brake - bf
        for _ in range(iterations):
            axles = self._brake_axles(v, ay, bf, br)
            caps = []
            for ax in axles:
                with np.errstate(divide="ignore", invalid="ignore"):
                    r = np.where(ax["SY"] > 0, ax["Fy"] / ax["SY"], np.inf)
                caps.append(np.maximum(ax["SX"], 0.0) * np.sqrt(np.maximum(1.0 - r * r, 0.0)))
            bf, br = caps
        return bf, br

    def _brake_forces(self, v, ay, brake):
        """Axle braking forces (front, rear) [N] for a total ``brake``: the fixed balance, or
        for ideal brakes in proportion to the axles' capacities."""
        f = self.brake_front_fraction
        if isinstance(f, str):
            cf, cr = self._brake_split_ideal(v, ay, brake)
            with np.errstate(divide="ignore", invalid="ignore"):
                share = np.where(cf + cr > 0, cf / (cf + cr), 0.5)
            return share * brake, (1.0 - share) * brake
        return f * brake, (1.0 - f) * brake

    def _brake_ok(self, v, ay, brake):
        """True where a total braking force ``brake`` >= 0 is within the envelope: wheels keep
        their loads and every axle's wheels stay inside their ellipses (the same usage on
        both: B <= SX sqrt(1 - (Fy / SY)^2))."""
        bf, br = self._brake_forces(v, ay, brake)
        axles = self._brake_axles(v, ay, bf, br)
        ok = np.ones(np.shape(brake), dtype=bool)
        for ax in axles:
            ok &= np.minimum(0.5 * ax["z"] + ax["d"], 0.5 * ax["z"] - ax["d"]) >= \
                -1e-9 * self.mass * G
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(ax["SY"] > 0, np.abs(ax["Fy"]) / ax["SY"], np.inf)
            cap = np.maximum(ax["SX"], 0.0) * np.sqrt(np.maximum(1.0 - r * r, 0.0))
            ok &= (r <= 1.0 + TOL) & (cap >= ax["B"])
        return ok

    def wheel_forces(self, v, ay, fx):
        """The quasi-static wheel forces at (v, ay) with total longitudinal tyre force fx [N]
        (drive > 0, braking < 0), shared as the model shares them. Returns a dict of arrays
        stacked in the order of ``WHEELS``: fx, fy, fz [N], usage (fx/(mu_x fz))^2
        + (fy/(mu_y fz))^2 (<= 1 inside every wheel's ellipse), x, y: wheel positions from the
        CoG [m] (x forward, y left; ay > 0 turns left, so the outer wheels are on the right),
        and yaw_moment [N m] about the CoG."""
        v, ay, fx = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, ay, fx)))
        fz, rf, rr, xcap, ok = self._state(v, ay, fx)
        fzp = np.maximum(fz, 0.0)
        tf, tr = self.tyre_front, self.tyre_rear
        ch = self.chassis
        wf = ch.front_weight_fraction
        capy = np.stack([_cap_y(tf, fzp[0]), _cap_y(tf, fzp[1]),
                         _cap_y(tr, fzp[2]), _cap_y(tr, fzp[3])])
        m_ay = self.mass * ay
        with np.errstate(divide="ignore", invalid="ignore"):
            fy_f = wf * m_ay * capy[:2] / (capy[0] + capy[1])
            fy_r = (1 - wf) * m_ay * capy[2:] / (capy[2] + capy[3])
        fy = np.concatenate([fy_f, fy_r])
        drive = np.maximum(fx, 0.0)
        brake = np.maximum(-fx, 0.0)
        mask = {"rear": (0, 0, 1, 1), "front": (1, 1, 0, 0), "all": (1, 1, 1, 1)}[self.driven]
        share_d = np.array(mask, float)[(slice(None),) + (None,) * v.ndim] / self.n_driven
        fxw = drive * share_d
        mux = np.stack([_mu_x(tf, fzp[0]), _mu_x(tf, fzp[1]), _mu_x(tr, fzp[2]),
                        _mu_x(tr, fzp[3])])
        if np.any(fx < 0):  # braking: each wheel in proportion to its capacity (_brake_axles)
            bf, br = self._brake_forces(v, ay, brake)
            axles = self._brake_axles(v, ay, bf, br)
            with np.errstate(divide="ignore", invalid="ignore"):
                fxb = np.stack([ax["B"] * ax[k] / ax["SX"] for ax in axles
                                for k in ("X0p", "X0m")])
                fyb = np.stack([ax["Fy"] * ax[k] / ax["SY"] for ax in axles
                                for k in ("Y0p", "Y0m")])
            braking = fx < 0
            fxw = np.where(braking, -np.nan_to_num(fxb), fxw)
            fy = np.where(braking, np.nan_to_num(fyb), fy)
            rf = np.where(braking, np.abs(axles[0]["Fy"]) / axles[0]["SY"], rf)
            rr = np.where(braking, np.abs(axles[1]["Fy"]) / axles[1]["SY"], rr)
            ok = np.where(braking, self._brake_ok(v, ay, brake), ok)
        with np.errstate(divide="ignore", invalid="ignore"):
            usage = (fxw / (mux * fzp)) ** 2 + (fy / capy) ** 2
        x = np.array([ch.a, ch.a, -ch.b, -ch.b])
        y = np.array([-0.5 * ch.track_front, 0.5 * ch.track_front,
                      -0.5 * ch.track_rear, 0.5 * ch.track_rear])
        ex = (slice(None),) + (None,) * v.ndim
        yaw = (x[ex] * fy - y[ex] * fxw).sum(axis=0)
        return {"fx": fxw, "fy": fy, "fz": fz, "usage": usage, "x": x, "y": y,
                "yaw_moment": yaw, "r_front": rf, "r_rear": rr, "feasible": ok}

    def lap_channels(self, v, ay, fx) -> dict:
        """Per-node diagnostics for a lap's CSV: each wheel's normal load [N] and friction
        usage (fx/(mu_x fz))^2 + (fy/(mu_y fz))^2 (<= 1 inside its ellipse) from
        ``wheel_forces``, wheels by position: front right, front left, rear right, rear left
        (y < 0 is right; the outer wheels in a left turn, ay > 0, are the right ones)."""
        w = self.wheel_forces(v, ay, fx)
        out = {}
        for k, pos in enumerate(("fr", "fl", "rr", "rl")):
            out[f"fz_{pos}_N"] = w["fz"][k]
        for k, pos in enumerate(("fr", "fl", "rr", "rl")):
            out[f"usage_{pos}"] = w["usage"][k]
        return out

    def lateral_limit(self, v):
        """Yaw-balanced pure-lateral limit ay_max(v) [m/s^2] at zero longitudinal force, in
        closed form: per axle, m ay w_axle <= c0 Z + c1 (Z^2/2 + 2 k^2 ay^2) (the two wheels'
        capacities c0 Fz + c1 Fz^2 at loads Z/2 +- k ay), a quadratic in ay whose smallest
        positive root is the axle's limit; the smaller axle limit, or where a wheel lifts."""
        v = np.asarray(v, dtype=float)
        zf, zr = self.axle_loads(v, 0.0)
        ch = self.chassis
        lam = ch.roll_stiffness_front_fraction
        wf = ch.front_weight_fraction
        out = np.full(v.shape, np.inf)
        for tyre, z, w, k in ((self.tyre_front, zf, wf,
                               self.mass * ch.cog_height * lam / ch.track_front),
                              (self.tyre_rear, zr, 1 - wf,
                               self.mass * ch.cog_height * (1 - lam) / ch.track_rear)):
            c0, c1 = tyre.lateral_coeffs()
            c1 = N_TYRES * c1  # per wheel: mu_y(4 Fz) Fz = c0 Fz + 4 c1 Fz^2
            A = 2.0 * c1 * k * k
            B = self.mass * w
            C = c0 * z + 0.5 * c1 * z * z
            disc = B * B - 4.0 * A * C
            with np.errstate(divide="ignore", invalid="ignore"):
                root = np.where(disc >= 0, 2.0 * C / (B + np.sqrt(np.maximum(disc, 0.0))),
                                np.inf)
                lift = 0.5 * z / k if k > 0 else np.inf
            out = np.minimum(out, np.minimum(root, lift))
        return out

    # ------------------------------------------------------------------ exact limits
    def _axles(self, v, ay, fx):
        """Per axle (front, rear): (axle load Z, lateral transfer d, tyre, lateral utilisation
        r = Fy_axle / (the two wheels' capacities)), with total longitudinal tyre force fx [N].
        Arithmetic only: floats, numpy arrays and CasADi expressions alike. The two wheels'
        capacities mu_y(Fz) Fz at loads Z/2 +- d add up to c0 Z + c1 (Z^2/2 + 2 d^2)."""
        zf, zr = self.axle_loads(v, fx)
        df, dr = self.lateral_transfer(ay)
        wf = self.chassis.front_weight_fraction
        out = []
        for tyre, z, d, share in ((self.tyre_front, zf, df, wf),
                                  (self.tyre_rear, zr, dr, 1.0 - wf)):
            c0, c1 = _wheel_coeffs(tyre.lateral_coeffs())
            capy = c0 * z + c1 * (0.5 * z * z + 2.0 * d * d)
            out.append((z, d, tyre, share * self.mass * ay / capy))
        return out

    def _drive_shares(self, drive):
        """Drive force per wheel (front, rear) [N]; None where an axle is not driven (open
        differentials: equal force on the driven wheels)."""
        if self.driven == "rear":
            return (None, 0.5 * drive)
        if self.driven == "front":
            return (0.5 * drive, None)
        return (0.25 * drive, 0.25 * drive)

    def envelope_rows(self, v, ay, drive, brake, brake_front=None, inner_only=None,
                      lift_rows=None, ay_abs=None, lateral_row=True):
        """The envelope as smooth constraint rows, each <= 0 (the OCP's node grip constraints):
        a drive force ``drive`` >= 0 and a braking force ``brake`` >= 0 [N] are both within the
        envelope at (v, ay) exactly when every row is <= 0.

        Driving: each axle without drive holds laterally, r^2 - 1 <= 0, and each driven wheel
        (equal force f on each, open differentials) stays in its friction ellipse,
        (f / (mu_x(Fz_w) Fz_w))^2 + r^2 - 1 <= 0 (with load rows as
        (f^2 - (mu_x Fz_w)^2 (1 - r^2)) / (m g)^2 <= 0, finite at zero load). Braking: each
        axle's wheels at one usage, (B / SX)^2 + (Fy / SY)^2 - 1 <= 0, with the lateral forces
        of the yaw balance that includes the moment of unequal braking (``_brake_axles``).
        The inner wheel of the axle that unloads (front driving, rear braking) keeps its load.
        Ideal brakes: ``brake_front`` [N], the front axle's part, with brake_front <= brake.

        A first row keeps the rear axle within its pure lateral limit (at no longitudinal
        force); the driving state implies the front's (driving unloads it). Every force in
        between is then feasible: the rows describe the same set as the envelope's solve
        from 0. ``lateral_row=False`` leaves that row to the caller (the fixed-line OCP bounds
        each node's speed at its pure-lateral limit instead). ``inner_only`` (default
        ``self.inner_wheel_limits``): when a wheel's capacity mu_x(Fz) Fz grows with its load
        over the whole envelope, the inner (lighter) driven wheel limits its axle, and one row
        at the load Z/2 - |d| stands for both wheels (|d| smoothed over INNER_SMOOTH: at most
        that much load too much, ~1 N; ``ay_abs``, an exact |ay| where the caller has one,
        replaces the smoothing); otherwise both wheels get a row. ``lift_rows``
        (default: not ``self.slides_before_lift``): the inner-wheel load rows, left out when
        an axle always slides before its inner wheel could lift. Arithmetic only (numpy or
        CasADi)."""
        mg = self.mass * G
        if inner_only is None:
            inner_only = self.inner_wheel_limits
        if lift_rows is None:
            lift_rows = not self.slides_before_lift
        shares_d = self._drive_shares(drive)
        eps = INNER_SMOOTH * mg
        d_abs = None if ay_abs is None else self.lateral_transfer(ay_abs)

        def absd_of(k, d):
            return (d * d + eps * eps) ** 0.5 - eps if d_abs is None else d_abs[k]

        # the pure lateral limit at the rear: driving loads the rear, and braking moves lateral
        # force to the front (the moment of unequal braking), so neither state implies it
        rows = []
        if lateral_row:
            r_rear0 = self._axles(v, ay, 0.0)[1][3]
            rows.append(r_rear0 * r_rear0 - 1.0)
        # driving
        for k, ((z, d, tyre, r), f) in enumerate(zip(self._axles(v, ay, drive), shares_d)):
            absd = absd_of(k, d)
            if f is None:
                rows.append(r * r - 1.0)
            else:
                loads = (0.5 * z - absd,) if inner_only else (0.5 * z + d, 0.5 * z - d)
                cx0, cx1 = _wheel_coeffs(tyre.longitudinal_coeffs())
                for load in loads:
                    cap = (cx0 + cx1 * load) * load  # mu_x(Fz) Fz
                    if lift_rows:  # loads may reach 0: no division by them
                        rows.append((f * f - cap * cap * (1.0 - r * r)) / (mg * mg))
                    else:
                        rows.append((f / cap) ** 2 + r * r - 1.0)
            if lift_rows and k == 0:
                rows.append((absd - 0.5 * z) / mg)
        # braking
        bf, br = self._brake_forces_symbolic(brake, brake_front)
        for k, ax in enumerate(self._brake_axles(v, ay, bf, br)):
            rows.append((ax["B"] / ax["SX"]) ** 2 + (ax["Fy"] / ax["SY"]) ** 2 - 1.0)
            if lift_rows and k == 1:
                rows.append((absd_of(k, ax["d"]) - 0.5 * ax["z"]) / mg)
        if isinstance(self.brake_front_fraction, str):
            rows.append((brake_front - brake) / mg)
        return rows

    def _brake_forces_symbolic(self, brake, brake_front=None):
        """Axle braking forces (front, rear) for the rows: the fixed balance, or the given
        front part (ideal brakes)."""
        f = self.brake_front_fraction
        if isinstance(f, str):
            return brake_front, brake - brake_front
        return f * brake, (1.0 - f) * brake

    def _envelope_loads(self):
        """Wheel loads (4, nv, ns) [N] at the envelope's grid points, driving and braking at
        its limits."""
        env = self.envelope()
        V = np.repeat(env.v_grid[:, None], len(env.s_grid), axis=1)
        return [self.wheel_loads(V, env.ay_grid, sign * fx)
                for sign, fx in ((1.0, env.fx_drive_max), (-1.0, env.fx_brake_max))]

    @cached_property
    def ay_bound(self) -> float:
        """A bound on |ay| [m/s^2] far beyond the lateral limit (AY_BOUND x its largest value
        up to the speed cap): the OCP's free line keeps ay within it."""
        return float(AY_BOUND * self.lateral_limit(np.linspace(0.0, self.speed_cap, 200)).max())

    @cached_property
    def slides_before_lift(self) -> bool:
        """True when no inner wheel can lift while its axle holds laterally, whatever the
        speed and the longitudinal force: at zero inner load the axle's load is the lateral
        transfer 2 k |ay| (k = m h lambda / track), all of it on the outer wheel, whose
        capacity mu_y(2 k |ay|) 2 k |ay| must then fall short of the axle's share of m |ay|
        for every |ay| up to ``ay_bound``: mu_y 2 h lambda / track < share, the per-axle form
        of the static rollover threshold (with 2 % margin). Then the OCP's rows need no load
        rows (module docstring). Numeric vehicles only."""
        if not self._numeric():
            raise VehicleError("slides_before_lift needs numeric vehicle parameters")
        ch = self.chassis
        lam = ch.roll_stiffness_front_fraction
        wf = ch.front_weight_fraction
        for tyre, share, k in ((self.tyre_front, wf, self.mass * ch.cog_height * lam
                                / ch.track_front),
                               (self.tyre_rear, 1 - wf, self.mass * ch.cog_height * (1 - lam)
                                / ch.track_rear)):
            load = 2.0 * k * self.ay_bound  # the outer wheel's load at lift, at most
            mu = max(float(_mu_y(tyre, 0.0)), float(_mu_y(tyre, load)))  # linear in load
            if not 2.0 * k * mu < LIFT_MARGIN * share * self.mass:
                return False
        return True

    @cached_property
    def inner_wheel_limits(self) -> bool:
        """True when every wheel's longitudinal capacity mu_x(Fz) Fz grows with its load up to
        the heaviest load the envelope puts on it (with a 10 % margin): then the inner wheel of
        an axle is the one that limits it (``envelope_rows``). Numeric vehicles only."""
        if not self._numeric():
            raise VehicleError("inner_wheel_limits needs numeric vehicle parameters")
        loads = self._envelope_loads()
        for k, tyre in ((0, self.tyre_front), (1, self.tyre_front), (2, self.tyre_rear),
                        (3, self.tyre_rear)):
            fmax = 1.1 * max(float(w[k].max()) for w in loads)
            # d/dFz [mu_x(4 Fz) Fz] = mu_x(4 Fz) + 4 Fz mu_x'(...), linear in Fz
            slope = 2.0 * _mu_x(tyre, fmax) - _mu_x(tyre, 0.0)
            if not slope > 0:
                return False
        return True

    def drive_limit(self, v, fy):
        """Tyre drive force left [N] with a lateral force fy [N] (cf. longitudinal_limit): the
        exact envelope (numpy, vectorised; 0 beyond the lateral limit)."""
        return self._limit(v, fy, 1.0)

    def brake_limit(self, v, fy):
        """Tyre braking force left [N] with a lateral force fy [N] (positive; exact)."""
        return self._limit(v, fy, -1.0)

    def _limit(self, v, fy, sign):
        v, ay = np.broadcast_arrays(np.asarray(v, dtype=float),
                                    np.abs(np.asarray(fy, dtype=float)) / self.mass)
        lim = self.lateral_limit(v)
        inside = ay <= lim * (1.0 + 1e-6)  # a lap a hair beyond it (tabulated limits) is at it
        return np.where(inside, _max_force(self, v, np.minimum(ay, lim), sign), 0.0)

    def brake_split(self, v, fy, brake):
        """Front axle's share of a braking force ``brake`` [N] at (v, fy) (the fixed balance, or
        for ideal brakes each axle in proportion to its capacity, as ``wheel_forces``)."""
        w = self.wheel_forces(v, np.abs(np.asarray(fy, dtype=float)) / self.mass,
                              -np.asarray(brake, dtype=float))
        return -(w["fx"][0] + w["fx"][1])

    def apex_speed(self, kappa):
        """Pure-lateral speed limit at curvature kappa: the largest v <= the speed cap with
        v^2 |kappa| <= ay_max(v) from standstill up (the closed-form lateral limit)."""
        cap = float(self.speed_cap)
        return _first_crossing(kappa, self.lateral_limit, np.linspace(0.0, cap, 257))

    def ay_max(self, v):
        """Lateral acceleration limit at speed v [m/s^2] (closed form, ``lateral_limit``)."""
        return self.lateral_limit(v)

    # ------------------------------------------------------------------ envelope
    def envelope(self, nv: int = NV, ns: int = NS) -> "Envelope":
        """The (v, ay) envelope on a grid with its B-splines, built once per vehicle and grid
        (cached)."""
        return _cached_envelope(self, int(nv), int(ns))


def _mu_x(tyre, fz_wheel):
    return tyre.mu_x(N_TYRES * fz_wheel)


def _mu_y(tyre, fz_wheel):
    return tyre.mu_y(N_TYRES * fz_wheel)


def _wheel_coeffs(coeffs):
    """(c0, c1) of a wheel's capacity c0 Fz + c1 Fz^2 at its own load Fz from a tyre's
    ``longitudinal_coeffs()`` or ``lateral_coeffs()`` (which are per car load: mu(4 Fz) Fz)."""
    c0, c1 = coeffs
    return c0, N_TYRES * c1


def _cap_y(tyre, fz_wheel):
    """A wheel's pure lateral capacity mu_y(Fz) Fz [N] at its own load."""
    return tyre.mu_y(N_TYRES * fz_wheel) * fz_wheel


def _tyres(t):
    """(front, rear) tyres from [vehicle.tyre] with optional front/rear override tables."""
    if not isinstance(t, dict):
        raise VehicleError("vehicle.tyre must be a table")
    names = [f.name for f in fields(Tyre)]
    check_keys(t, names + ["front", "rear"], "[vehicle.tyre]", VehicleError)
    base = {k: _number(v, f"vehicle.tyre.{k}") for k, v in t.items() if k in names}
    Tyre(**base)  # a bad shared value is named as vehicle.tyre.<key>
    out = []
    for axle in ("front", "rear"):
        over = t.get(axle, {})
        if not isinstance(over, dict):
            raise VehicleError(f"vehicle.tyre.{axle} must be a table")
        check_keys(over, names, f"[vehicle.tyre.{axle}]", VehicleError)
        vals = dict(base, **{k: _number(v, f"vehicle.tyre.{axle}.{k}") for k, v in over.items()})
        try:
            out.append(Tyre(**vals))
        except VehicleError as exc:  # then an override is bad: name it so
            raise VehicleError(str(exc).replace("vehicle.tyre.", f"vehicle.tyre.{axle}.")
                               ) from None
    return tuple(out)


def vehicle_from_dict(d: dict):
    """Point-mass ``Vehicle`` or ``TwoTrackVehicle`` by the table's ``model`` key."""
    model = d.get("model", "point_mass") if isinstance(d, dict) else None
    if model == "two_track":
        return TwoTrackVehicle.from_dict(d)
    if model == "point_mass":
        return Vehicle.from_dict(d)
    if model is None:
        raise VehicleError("[vehicle] must be a table")
    raise VehicleError(f"vehicle.model = {model!r}: allowed: 'point_mass', 'two_track'")


def vehicle_from_toml(path):
    """Either vehicle model from a TOML file with a ``[vehicle]`` table."""
    data = _io.read_toml(path, VehicleError)
    if "vehicle" not in data:
        raise VehicleError(f"{path}: no [vehicle] table")
    try:
        return vehicle_from_dict(data["vehicle"])
    except VehicleError as exc:
        raise VehicleError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------- envelope
S_POWER = 2.0  # the s grid clusters at the lateral limit: s = 1 - (1 - t)^S_POWER, t uniform
#                 (table_grip's lookup assumes 2)


def s_of_t(t):
    """Grid coordinate t in [0, 1] (uniform) -> s = |ay| / ay_max in [0, 1], clustered at s = 1
    where the limiting axle and the driven/braked wheels change (kinks in the envelope)."""
    return 1.0 - (1.0 - np.asarray(t, dtype=float)) ** S_POWER


AY_SMOOTH = 1e-2  # m/s^2: |ay| ~ sqrt(ay^2 + d^2) in the CasADi expressions (smooth at 0;
#                   off by d^2 / (2 |ay|), i.e. < 1e-4 m/s^2 from |ay| = 0.5 m/s^2 up)


@dataclass(frozen=True, eq=False)
class Envelope:
    """The quasi-steady-state envelope of a two-track car (see the module docstring).

    v_grid (nv,) [m/s]; s_grid (ns,): s = |ay| / ay_max(v) in [0, 1] (``s_of_t`` of a
    uniform t); ay_max (nv,) [m/s^2] at v_grid; ay_grid (nv, ns) [m/s^2]: the lateral
    accelerations of the grid points; fx_drive_max, fx_brake_max (nv, ns) [N]: the
    tyre-limited drive and braking force capacities there (positive; no powertrain, no
    resistances). v_lat, ay_lat: the finer grid of the lateral-limit spline. weight = m g,
    k_aero = 1/2 rho cla: Fz(v) = weight + k_aero v^2.
    """

    v_grid: np.ndarray
    s_grid: np.ndarray
    ay_max: np.ndarray
    fx_drive_max: np.ndarray
    fx_brake_max: np.ndarray
    v_lat: np.ndarray
    ay_lat: np.ndarray
    weight: float
    k_aero: float
    build_time: float = 0.0

    @property
    def ay_grid(self) -> np.ndarray:
        return self.s_grid[None, :] * self.ay_max[:, None]

    @property
    def v_max(self) -> float:
        return float(self.v_grid[-1])

    def normal_load(self, v):
        return self.weight + self.k_aero * v * v

    def _q(self, fx):
        return (fx / self.normal_load(self.v_grid)[:, None]) ** 2

    # --------------------------------------------------------------- CasADi
    @cached_property
    def _splines(self):
        import casadi as ca

        vals = {}
        for key, fx in (("drive", self.fx_drive_max), ("brake", self.fx_brake_max)):
            vals[key] = ca.interpolant(f"q_{key}", "bspline", [self.v_grid, self.s_grid],
                                       self._q(fx).ravel(order="F"))
        vals["ay"] = ca.interpolant("ay_limit", "bspline", [self.v_lat], self.ay_lat)
        return vals

    def casadi_expressions(self, v, ay):
        """CasADi expressions at speed v and lateral acceleration ay (either sign): a dict with
        ay_limit; u = (ay / ay_limit)^2 (u <= 1 is the lateral limit, a smooth row); s, the
        grid coordinate |ay| / ay_limit (|ay| smoothed over AY_SMOOTH); q_drive, q_brake, the
        squared normalised capacities (fx within the capacity: (fx / normal_load)^2 <= q);
        normal_load; fx_drive, fx_brake [N] (0 beyond the lateral limit). v is clipped to the
        grid, s to 1 (the B-splines are 0 outside their grid)."""
        import casadi as ca

        sp = self._splines
        vc = ca.fmin(ca.fmax(v, 0.0), self.v_max)
        aylim = sp["ay"](vc)
        u = (ay / aylim) ** 2
        s = ca.sqrt(ay * ay + AY_SMOOTH ** 2) / aylim
        sc = ca.fmin(s, 1.0)
        fz = self.weight + self.k_aero * vc * vc
        out = {"ay_limit": aylim, "u": u, "s": s, "normal_load": fz}
        inside = ca.if_else(u <= 1.0, 1.0, 0.0)
        for key in ("drive", "brake"):
            q = sp[key](ca.vertcat(vc, sc))
            out[f"q_{key}"] = q
            out[f"fx_{key}"] = inside * fz * ca.sqrt(ca.fmax(q, 0.0))
        return out

    def casadi_functions(self) -> dict:
        """CasADi Functions (built once): ay_limit(v); lateral_usage(v, ay)
        = (ay / ay_limit(v))^2; q_drive(v, ay), q_brake(v, ay); fx_drive(v, ay),
        fx_brake(v, ay) [N]; drive_usage(v, ay, fx) = (fx / Fz(v))^2 - q_drive(v, ay) (<= 0
        within the envelope), brake_usage(v, ay, fx) likewise. Usable in SX and MX graphs."""
        return self._functions

    @cached_property
    def _functions(self):
        import casadi as ca

        v, ay, fx = ca.SX.sym("v"), ca.SX.sym("ay"), ca.SX.sym("fx")
        e = self.casadi_expressions(v, ay)
        fz = e["normal_load"]
        fns = {"ay_limit": ca.Function("ay_limit", [v], [e["ay_limit"]], ["v"], ["ay_limit"]),
               "lateral_usage": ca.Function("lateral_usage", [v, ay], [e["u"]], ["v", "ay"],
                                            ["u"])}
        for key in ("drive", "brake"):
            fns[f"q_{key}"] = ca.Function(f"q_{key}", [v, ay], [e[f"q_{key}"]], ["v", "ay"],
                                          [f"q_{key}"])
            fns[f"fx_{key}"] = ca.Function(f"fx_{key}", [v, ay], [e[f"fx_{key}"]], ["v", "ay"],
                                           [f"fx_{key}"])
            fns[f"{key}_usage"] = ca.Function(f"{key}_usage", [v, ay, fx],
                                              [(fx / fz) ** 2 - e[f"q_{key}"]],
                                              ["v", "ay", "fx"], ["usage"])
        # on the grid coordinates (v, s), for the QSS tables
        s = ca.SX.sym("s")
        vc = ca.fmin(ca.fmax(v, 0.0), self.v_max)
        for key in ("drive", "brake"):
            fns[f"_q_{key}_vs"] = ca.Function(f"q_{key}_vs", [v, s],
                                              [self._splines[key](ca.vertcat(vc, s))])
        return fns

    # --------------------------------------------------------------- numpy
    def _eval(self, name, *args):
        args = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args))
        shape = args[0].shape
        if args[0].size == 0:
            return np.zeros(shape)
        out = self._functions[name](*(a.reshape(1, -1) for a in args))
        return np.asarray(out, dtype=float).reshape(shape)

    def ay_limit(self, v):
        """Lateral acceleration limit [m/s^2] at speed v (numpy, vectorised)."""
        return self._eval("ay_limit", v)

    def fx_drive(self, v, ay):
        """Tyre drive force capacity [N] at (v, ay) (numpy, vectorised; 0 beyond the limit)."""
        return self._eval("fx_drive", v, ay)

    def fx_brake(self, v, ay):
        """Tyre braking force capacity [N] at (v, ay) (positive; 0 beyond the limit)."""
        return self._eval("fx_brake", v, ay)

    def apex_speed(self, kappa, cap):
        """Largest speed v <= cap with v^2 |kappa| <= ay_limit(v) from standstill up (the first
        crossing, on the B-splines' lateral limit)."""
        cap = float(min(cap, self.v_max))
        return _first_crossing(kappa, self.ay_limit, np.append(self.v_lat[self.v_lat < cap], cap))


def _first_crossing(kappa, ay_limit, grid):
    """Largest v <= grid[-1] with v^2 |kappa| <= ay_limit(v) from standstill up, vectorised over
    kappa: a scan of ``grid`` for the first speed beyond the limit, then bisection (48
    halvings) between it and the grid speed before."""
    kappa = np.abs(np.asarray(kappa, dtype=float))
    k = kappa.ravel()
    over = grid[None, :] ** 2 * k[:, None] > ay_limit(grid)[None, :]
    idx = np.nonzero(over.any(axis=1))[0]
    j = over[idx].argmax(axis=1)
    lo, hi, kk = grid[np.maximum(j - 1, 0)], grid[j], k[idx]
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        ok = mid * mid * kk <= ay_limit(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    out = np.full(k.shape, float(grid[-1]))
    out[idx] = lo
    return out.reshape(kappa.shape)


def qss_tables(car: "TwoTrackVehicle", v_max: float, dv: float = 0.4, nt: int = 161) -> dict:
    """Tables of the exact envelope for the QSS kernel: speeds 0, dv, 2 dv, ... up to v_max
    (+ 2 dv); the lateral coordinate t = 0 .. 1 uniform in nt points, s = s_of_t(t) (clustered
    at the limit like the envelope grid). Keys: dv, dt, AY (nv,) [m/s^2] (the closed-form
    lateral limit), XD, XB (nv, nt) [N]: the drive / brake force capacities, each solved
    exactly at its table point (the force solve of ``build_envelope``). Near the lateral limit
    a capacity goes as sqrt(1 - s), which is linear in t, so ``table_grip``'s bilinear lookup
    is accurate there too: the QSS and the OCP (``envelope_rows``) drive on the same envelope
    to ~1e-4 of the normal load on the bundled cars. About 0.3 s per car; cached by the
    solver."""
    v = np.arange(0.0, float(v_max) + 2 * dv, dv)
    t = np.linspace(0.0, 1.0, nt)
    aymax = car.lateral_limit(v)
    V = np.repeat(v[:, None], nt, axis=1)
    AY = s_of_t(t)[None, :] * aymax[:, None]
    tables = {"dv": float(dv), "dt": float(t[1] - t[0]), "AY": np.ascontiguousarray(aymax)}
    for key, sign in (("XD", 1.0), ("XB", -1.0)):
        tables[key] = np.ascontiguousarray(_max_force(car, V, AY, sign))
    return tables


def table_grips(tables, v, ay, key):
    """``table_grip`` over arrays (numpy), with |ay| held at the tabulated lateral limit:
    tables = (dv, dt, AY, XD, XB) as the QSS caches them, v [m/s], ay [m/s^2], key "XD"
    (drive) or "XB" (braking). The OCP's warm start takes a two-track car's grips from here:
    the grips of the QSS lap it starts from, 100x faster than the exact solve."""
    dv, dt, AY, XD, XB = tables
    X = XD if key == "XD" else XB
    v = np.asarray(v, dtype=float)
    x = v / dv
    n, ns = AY.shape[0], X.shape[1]
    k0 = x.astype(int)
    k = np.minimum(k0, n - 2)
    f = np.where(k0 >= n - 1, 1.0, x - k)
    aylim = AY[k] * (1.0 - f) + AY[k + 1] * f
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(aylim > 0, np.abs(np.asarray(ay, dtype=float)) / aylim, 1.0)
    y = (1.0 - np.sqrt(1.0 - np.minimum(s, 1.0))) / dt
    j = np.minimum(y.astype(int), ns - 2)
    g = y - j
    return ((X[k, j] * (1.0 - g) + X[k, j + 1] * g) * (1.0 - f)
            + (X[k + 1, j] * (1.0 - g) + X[k + 1, j + 1] * g) * f)


def table_grip(w, kappa, dv, dt, AY, X):
    """Longitudinal tyre force left [N] at a node with speed^2 w and curvature kappa, from the
    tables of ``qss_tables`` (X: XD for drive, XB for braking): bilinear in (v, t),
    s = w |kappa| / ay_limit(v), t = 1 - sqrt(1 - s) (S_POWER = 2); 0 at or beyond the lateral
    limit. Written for numba (the QSS kernel's ``_node_grip`` for a two-track car)."""
    v = math.sqrt(w)
    x = v / dv
    k = int(x)
    n = AY.shape[0]
    if k >= n - 1:
        k = n - 2
        f = 1.0
    else:
        f = x - k
    aylim = AY[k] * (1.0 - f) + AY[k + 1] * f
    ay = w * abs(kappa)
    if ay >= aylim:
        return 0.0
    y = (1.0 - math.sqrt(1.0 - ay / aylim)) / dt
    j = int(y)
    ns = X.shape[1]
    if j >= ns - 1:
        j = ns - 2
    g = y - j
    return ((X[k, j] * (1.0 - g) + X[k, j + 1] * g) * (1.0 - f)
            + (X[k + 1, j] * (1.0 - g) + X[k + 1, j + 1] * g) * f)


def _max_force(car, v, ay, sign):
    """Largest |F| (F = sign |F|) reached from 0 with the envelope feasible all the way, per
    grid point: a scan of SCAN steps up to an upper bound of any tyre capacity, then bisection
    between the last feasible and the first infeasible step."""
    fz = car.normal_load(v)
    mu_peak = 0.0
    for t in (car.tyre_front, car.tyre_rear):  # mu is linear in the load: extreme at an end
        mu_peak = np.maximum(mu_peak, np.maximum(_mu_x(t, 0.0 * fz), _mu_x(t, fz)))
    fhi = 1.01 * np.maximum(mu_peak, 0.0) * fz  # sum of the 4 wheels' mu Fz: no force beyond
    lo = np.zeros_like(fz)
    hi = fhi.copy()
    found = np.zeros(fz.shape, dtype=bool)
    for k in range(1, SCAN + 1):
        fk = fhi * (k / SCAN)
        bad = ~car._feasible(v, ay, sign * fk) & ~found
        hi = np.where(bad, fk, hi)
        found |= bad
        lo = np.where(found, lo, fk)
    for _ in range(BISECT):
        mid = 0.5 * (lo + hi)
        ok = car._feasible(v, ay, sign * mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo


def build_envelope(car: TwoTrackVehicle, nv: int = NV, ns: int = NS,
                   v_max: float | None = None) -> Envelope:
    """Solve the envelope on an nv x ns grid (speeds 0 .. v_max, default 1.05 x the speed cap,
    so that bounds on the speed stay inside the splines)."""
    if not car._numeric():
        raise VehicleError("the two-track envelope needs numeric vehicle parameters (got a "
                           "symbolic one: rebuild the envelope per parameter value)")
    if nv < 4 or ns < 4:
        raise VehicleError(f"envelope grid {nv} x {ns}: need at least 4 x 4 points")
    t0 = _time.perf_counter()
    v_max = 1.05 * car.speed_cap if v_max is None else float(v_max)
    v = np.linspace(0.0, v_max, nv)
    s = s_of_t(np.linspace(0.0, 1.0, ns))
    aymax = car.lateral_limit(v)
    if not np.all(np.isfinite(aymax) & (aymax > 0)):
        raise VehicleError("vehicle: no finite positive lateral limit (check the tyre)")
    V = np.repeat(v[:, None], ns, axis=1)
    AY = s[None, :] * aymax[:, None]
    fd = _max_force(car, V, AY, 1.0)
    fb = _max_force(car, V, AY, -1.0)
    v_lat = np.linspace(0.0, v_max, LAT_REFINE * (nv - 1) + 1)
    return Envelope(v_grid=v, s_grid=s, ay_max=aymax, fx_drive_max=fd, fx_brake_max=fb,
                    v_lat=v_lat, ay_lat=car.lateral_limit(v_lat), weight=float(car.mass * G),
                    k_aero=float(0.5 * car.aero.rho * car.aero.cla),
                    build_time=_time.perf_counter() - t0)


@lru_cache(maxsize=32)
def _cached_envelope(car, nv, ns):
    return build_envelope(car, nv, ns)


def load_two_track(path) -> TwoTrackVehicle:
    """Two-track vehicle from a TOML file path."""
    return TwoTrackVehicle.from_toml(Path(path))
