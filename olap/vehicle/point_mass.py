"""The point-mass car of the seed paper (section 2.1): its data and file, the limits the solvers
ask it for, and its side of the minimum-time OCP.

* ``tyre_limits(v)`` -> (Fx_max, Fy_max): pure longitudinal and pure lateral tyre force at speed
  v [N] (eq. 3, 4 with the load Fz = m g + F_L of eq. 8a, 10b);
* ``friction_usage(v, fx, fy)``: the friction ellipse (Fx/Fx_max)^2 + (Fy/Fy_max)^2, <= 1 inside
  (eq. 13);
* ``drive_force(v)`` and ``drive_constraints(v, f)``: the powertrain envelope (eq. 5, 8b);
* ``resistance(v, grade)`` = kd v^2 + c(grade): drag, rolling resistance frr Fz, grade (eq. 1, 6,
  8c);
* ``apex_speed(kappa)``: the pure-lateral speed limit (eq. 9-10, solved in closed form);
* the OCP's rows, bounds, guess and NLP structure (``structure_key``, ``ocp_path_rows``, ...):
  one node variable, the longitudinal grip the lateral force leaves,
  a = Fx_max sqrt(1 - (m ay / Fy_max)^2) (eq. 13), held by two rows: the friction ellipse at
  the segment's end node and the trapezoidal grip over the segment.

Every formula uses arithmetic operators only, so it evaluates on floats, numpy arrays and CasADi
expressions; ``with_params`` swaps numbers for CasADi symbols so the OCP can re-solve (and
differentiate) without rebuilding. What every model shares is ``olap.vehicle.base.VehicleBase``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import VehicleError, check_keys
from ..util.numeric import is_number
from . import powertrain as _powertrain
from .aero import Aero
from .base import MASS_RULES, G, VehicleBase
from .parse import check_numbers, number, parse_powertrain, sub_table
from .powertrain import PowerLimited
from .tyre import Tyre

PARAMS = ("mass", "rotating_mass", "aero.cda", "aero.cla", "aero.rho", "tyre.frr", "tyre.fz0",
          "tyre.pdx1", "tyre.pdx2", "tyre.pdy1", "tyre.pdy2", "tyre.pdy3", "tyre.gamma",
          "tyre.lambda_mux", "tyre.lambda_muy")  # every number of the car's chassis and tyre
GRADIENT_PARAMS = ("mass", "aero.cda", "aero.cla", "tyre.frr", "tyre.pdx1", "tyre.pdx2",
                   "tyre.pdy1", "tyre.pdy2")  # gradients' default (with the power parameter)


@dataclass(frozen=True)
class Vehicle(VehicleBase):
    """Point-mass race car (seed paper section 2.1). SI units throughout.

    The fields of every model (``VehicleBase``: name, mass [kg], rotating_mass m_f [kg], width
    [m], aero), the tyre (``olap.vehicle.tyre.Tyre``, one for the car's load shared by four)
    and the powertrain.
    """

    tyre: Tyre = field(default_factory=Tyre)
    powertrain: object = field(default_factory=PowerLimited)
    model = "point_mass"
    road_frame = True  # its rows read the road frame's gz and ay_tyre (a 3D road in the OCP)

    def __post_init__(self):
        check_numbers(self, "vehicle", MASS_RULES)
        if all(is_number(x) for x in (self.mass, self.tyre.pdx2, self.tyre.pdy2,
                                      self.aero.cla, self.tyre.fz0)):
            self._check_grip()

    def _check_grip(self):
        """mu_x and mu_y must stay positive at every load the car can see: from the static load
        up to the load at its flat top speed (with pdx2, pdy2 < 0 they fall with load). Beyond
        it the solvers treat vanished grip as none left. The normal load must stay positive up
        to the top speed too (aerodynamic lift, cla < 0, smaller than the weight)."""
        fx0, fy0 = self.tyre_limits(0.0)
        if fy0 <= 0 or fx0 <= 0:
            raise VehicleError(
                "vehicle.tyre: the friction coefficients are <= 0 at the static load "
                f"(mu_x = {fx0 / (self.mass * G):.3g}, mu_y = {fy0 / (self.mass * G):.3g}); "
                "check pdx1/pdx2/pdy1/pdy2 and fz0")
        top = self.top_speed
        cap = self.speed_cap
        if self.normal_load(cap) <= 0:
            v0 = math.sqrt(self.mass * G / (0.5 * self.aero.rho * -self.aero.cla))
            raise VehicleError(
                f"vehicle.aero.cla = {self.aero.cla!r}: the aerodynamic lift exceeds the car's "
                f"weight from {v0:.0f} m/s, below its speed cap {cap:.0f} m/s (top speed "
                f"{top:.0f} m/s; the car would take off); allowed: cla > "
                f"{-2 * self.mass * G / (self.aero.rho * cap**2):.3g} m^2 for this car "
                f"(< 0 is lift)")
        v = np.linspace(0.0, top, 200)
        fz = self.normal_load(v)
        mux, muy = self.tyre.mu_x(fz), self.tyre.mu_y(fz)
        bad = np.nonzero((mux <= 0.05) | (muy <= 0.05))[0]
        if len(bad):
            k = bad[0]
            raise VehicleError(
                f"vehicle.tyre: the friction coefficient falls to {min(mux[k], muy[k]):.3g} at "
                f"{v[k]:.0f} m/s (load {fz[k]:.0f} N, {fz[k] / 4 / self.tyre.fz0:.1f} x fz0 per "
                f"tyre), below the car's top speed {top:.0f} m/s; pdx2/pdy2 "
                f"({self.tyre.pdx2}, {self.tyre.pdy2}) are too negative for this downforce")

    # ------------------------------------------------------------------ construction
    @classmethod
    def file_model(cls):
        """The model ``Vehicle.from_toml`` / ``from_dict`` insist on: none (they read any
        registered model: a two-track file gives a TwoTrackVehicle); a subclass's own."""
        return None if cls is Vehicle else cls.model

    @classmethod
    def _from_table(cls, d: dict) -> "Vehicle":
        """A point mass from its ``[vehicle]`` table (the model already checked by
        ``load_vehicle``)."""
        top = {"name", "mass", "rotating_mass", "width", "model", "aero", "tyre", "powertrain"}
        check_keys(d, top, "[vehicle]", VehicleError)
        for key in ("mass",):
            if key not in d:
                raise VehicleError(f"[vehicle]: missing key '{key}' (total mass in kg)")
        scalars = {k: number(d[k], f"vehicle.{k}") for k in ("mass", "rotating_mass", "width")
                   if k in d}
        aero = sub_table(d, "aero", Aero)
        tyre = sub_table(d, "tyre", Tyre)
        powertrain = parse_powertrain(d.get("powertrain", {}))
        name = d.get("name", "car")
        if not isinstance(name, str):
            raise VehicleError("vehicle.name: must be a string")
        return cls(name=name, aero=aero, tyre=tyre, powertrain=powertrain, **scalars)

    # ------------------------------------------------------------------ limits
    def tyre_limits(self, v, gz=G):
        """(Fx_max, Fy_max) = (mu_x Fz, mu_y Fz) [N] at speed v [m/s] (eq. 3, 4), the load Fz
        at apparent vertical acceleration gz [m/s^2] (``normal_load``; g on a flat road)."""
        fz = self.normal_load(v, gz)
        return self.tyre.mu_x(fz) * fz, self.tyre.mu_y(fz) * fz

    def friction_usage(self, v, fx, fy, gz=G):
        """(fx/Fx_max)^2 + (fy/Fy_max)^2: the friction ellipse of eq. 13, <= 1 is feasible
        (at the load of apparent vertical acceleration gz [m/s^2])."""
        fxm, fym = self.tyre_limits(v, gz)
        return (fx / fxm) ** 2 + (fy / fym) ** 2

    def lap_channels(self, v, ay, fx, gz=G) -> dict:
        """Per-node diagnostics for a lap's CSV at speed v [m/s], lateral acceleration ay
        [m/s^2] (on a 3D road the tyres', with banking's gravity) and tyre force fx [N]
        (drive > 0) at apparent vertical acceleration gz [m/s^2]: the friction-ellipse usage of
        eq. 13 (<= 1 inside the ellipse, to the discretisation: fx is the mean of the constant
        forces of the two segments that meet at the node)."""
        return {"usage": self.friction_usage(v, fx, self.mass * np.asarray(ay), gz)}

    def longitudinal_limit(self, v, fy, gz=G):
        """Tyre force left for driving or braking with a lateral force fy [N] (eq. 13), numpy,
        at apparent vertical acceleration gz [m/s^2]."""
        fxm, fym = self.tyre_limits(v, gz)
        r = np.minimum(np.abs(fy) / fym, 1.0)
        return fxm * np.sqrt(1.0 - r * r)

    def resistance_coeffs(self, grade=0.0):
        """(kd, c) with resistance = kd v^2 + c: kd = 1/2 rho (cda + frr cla) (drag plus the
        rolling resistance of the downforce), c = m g (frr cos(zeta) + sin(zeta)) (eq. 1, 8c)."""
        kd = 0.5 * self.aero.rho * (self.aero.cda + self.tyre.frr * self.aero.cla)
        if is_number(grade) or isinstance(grade, np.ndarray):
            cos, sin = np.cos(grade), np.sin(grade)
        else:
            import casadi

            cos, sin = casadi.cos(grade), casadi.sin(grade)
        return kd, self.mass * G * (self.tyre.frr * cos + sin)

    def apex_speed(self, kappa):
        """Pure-lateral speed limit at curvature kappa [1/m] (eq. 9-10), in closed form.

        m v^2 |kappa| = Fy_max(Fz), Fz = m g + k v^2, Fy_max = c0 Fz + c1 Fz^2, a quadratic in
        u = v^2: c1 k^2 u^2 + (2 c1 k W + c0 k - m|kappa|) u + (c0 W + c1 W^2) = 0, W = m g.
        The smallest positive root; where there is none (downforce outgrows the demand) or it
        exceeds ``speed_cap``, the cap.
        """
        kappa = np.abs(np.asarray(kappa, dtype=float))
        c0, c1 = self.tyre.lateral_coeffs()
        k = 0.5 * self.aero.rho * self.aero.cla
        W = self.mass * G
        A = c1 * k * k
        B = 2.0 * c1 * k * W + c0 * k - self.mass * kappa
        C = c0 * W + c1 * W * W
        cap = self.speed_cap
        disc = B * B - 4.0 * A * C
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # no root: the cap
            den = -B + np.sqrt(np.maximum(disc, 0.0))
            u = np.where((disc >= 0) & (den > 0), 2.0 * C / den, np.inf)
        return np.minimum(np.sqrt(u), cap)

    def ay_max(self, v):
        """Pure lateral acceleration limit at speed v [m/s^2]."""
        return self.tyre_limits(v)[1] / self.mass

    def qss_grip(self) -> tuple:
        """The grip the QSS kernel drives on (``olap.qss.tables`` tabulates it): ("ellipse",
        self), the friction ellipse (eq. 13) between the pure longitudinal and lateral tyre
        forces ``tyre_limits(v)`` (eq. 3, 4)."""
        return "ellipse", self

    def qss_road_grip(self) -> tuple:
        """The grip the QSS drives on over a 3D road (``olap.qss.road``): ("road_ellipse",
        self), the friction ellipse of eq. 13 at the road's normal load (``road_grip_coeffs``)."""
        return "road_ellipse", self

    def road_grip_coeffs(self) -> tuple:
        """(k, cx0, cx1, cy0, cy1): downforce k v^2 [N] (eq. 6b, k = 1/2 rho cla) and the
        tyres' quadratic forms Fx_max = cx0 Fz + cx1 Fz^2, Fy_max = cy0 Fz + cy1 Fz^2 [N]
        (eq. 3-4, ``Tyre.longitudinal_coeffs``, ``lateral_coeffs``)."""
        cx0, cx1 = self.tyre.longitudinal_coeffs()
        cy0, cy1 = self.tyre.lateral_coeffs()
        return (0.5 * self.aero.rho * self.aero.cla, float(cx0), float(cx1), float(cy0),
                float(cy1))

    def grip_limits(self, v, fy):
        """(drive, brake) tyre force left [N] with a lateral force fy [N] at speed v [m/s]:
        the friction ellipse of eq. 13, the same both ways (numpy, vectorised)."""
        left = self.longitudinal_limit(v, fy)
        return left, left

    # ------------------------------------------------------------------ the NLP's shape
    def structure_key(self) -> tuple:
        """What the built NLP depends on beyond its parameter values: the model and the
        powertrain's constants (``olap.vehicle.powertrain.structure_key``)."""
        return ("point_mass", _powertrain.structure_key(self.powertrain))

    def parameter_names(self) -> tuple:
        """The vehicle parameters that are NLP parameters (a re-solve with other values needs
        no rebuild): mass, aero and tyre, and the powertrain's (``olap.vehicle.powertrain``)."""
        return PARAMS + _powertrain.parameter_names(self.powertrain)

    def default_gradient_parameters(self) -> tuple:
        """The parameters ``olap.gradients`` differentiates by default: mass, cda, cla, frr,
        pdx1, pdx2, pdy1, pdy2 and the power (``max_power``, an ICE's ``torque_factor``)."""
        return GRADIENT_PARAMS + (_powertrain.POWER_PARAMETER[self.powertrain.kind],)

    # ------------------------------------------------------------------ rows
    def ocp_node_variables(self, line) -> tuple:
        """The car's own node variables, forces in units of m g: ("a",), the longitudinal
        grip the lateral force leaves (eq. 13), the same for driving and braking (any
        ``line``)."""
        return ("a",)

    def ocp_path_rows(self, car, seg, line) -> list:
        """Rows (expression, lower, upper) of one segment: the friction ellipse at its end
        node bounds the grip a left by the lateral force, (a1 / Fx_max(v1))^2 +
        (m ay1 / Fy_max(v1))^2 <= 1 (eq. 13; with a >= 0 also the pure lateral limit, eq.
        9-10), and the segment's force is within the trapezoidal mean of its nodes' grip,
        (fd + fb - (a0 + a1) / 2) / (m g) <= 0; with its net force F alone (``seg.net``)
        |F| <= (a0 + a1) / 2, two rows. ``car``: this car with CasADi symbols for its NLP
        parameters; ``seg`` (``olap.ocp.transcription.SegmentState``): its nodes node0,
        node1 (v [m/s], w = v^2, ay [m/s^2], kappa [1/m] and grips [N]) and its drive and
        brake force fd, fb [N] (``seg.drive``, ``seg.brake``: F and -F with the net force).
        On a 3D road the ellipse is at the node's road-frame load m gz + downforce with the
        tyres' lateral force m ay_tyre (banking's gravity: ``olap.ocp.road_frame``; g and ay
        on a flat road)."""
        node0, node1 = seg.node0, seg.node1
        mg = car.mass * G
        grip = 0.5 * (node0.a + node1.a)
        forces = (seg.drive, seg.brake) if seg.net else (seg.fd + seg.fb,)
        usage = car.friction_usage(node1.v, node1.a, car.mass * node1.ay_tyre, node1.gz)
        return [(usage, -math.inf, 1.0)] + \
            [((f - grip) / mg, -math.inf, 0.0) for f in forces]

    def ocp_node_bounds(self, line, kappa, start=None, road=None) -> dict:
        """Bounds (lower, upper) of the node variables over the nodes of curvature ``kappa``
        [1/m], in SI units: v [m/s] up to the speed cap, the grip a [N] >= 0. ``start``:
        (v0 [m/s], fy0 [N][, gz0 m/s^2 on a 3D road]), a sprint's first node, where no
        segment's ellipse row bounds the grip: a0 <= Fx_max sqrt(1 - (fy0 / Fy_max)^2) there
        (eq. 13). ``road`` (a 3D road's node terms): its ellipse rows hold the speeds, no
        bound needed."""
        hi = np.full(len(kappa), np.inf)
        if start is not None:
            hi[0] = float(self.longitudinal_limit(*start))  # (v0, fy0[, gz0])
        return {"v": (0.0, self.speed_cap), "a": (0.0, hi)}

    def ocp_node_guess(self, lap, v, ay, grips=None, gz=G, ay_path=None) -> dict:
        """The node variables [N] of a warm start at its node speeds v [m/s] and lateral
        accelerations ay [m/s^2] (on a 3D road the tyres', ``ay_tyre``) at apparent vertical
        accelerations gz [m/s^2]: the exact grip a = longitudinal_limit(v, m ay, gz) (eq.
        13), whatever lap it comes from (a QSS lap's table ``grips`` are not used)."""
        return {"a": self.longitudinal_limit(v, self.mass * ay, gz)}
