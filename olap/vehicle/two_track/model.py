"""The two-track car: its data and parsing, its loads and wheel forces, its braking model and
its exact limits (docs/two_track.md for the model and its assumptions). The OCP's rows are in
``rows`` (a mixin of ``TwoTrackVehicle``), the exact force solve in ``solve``, the QSS tables in
``tables`` and the B-spline envelope in ``envelope``."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import cached_property

import numpy as np

from ...util.numeric import is_number, is_symbolic
from ...errors import VehicleError, check_keys
from ..aero import Aero
from ..base import MASS_RULES, G, VehicleBase
from ..parse import axle_tables, check_numbers, number, parse_powertrain, sub_table
from ..point_mass import Vehicle
from ..powertrain import PowerLimited
from ..tyre import N_TYRES, Tyre
from .envelope import NS, NV, Envelope, cached_envelope
from .rows import EnvelopeRows
from .solve import SOLVE_MODULES, TOL, differential_split, first_crossing, force_capacity, max_force
from .wheels import cap_y, mu_x, mu_y, wheel_coeffs

DRIVEN = ("rear", "front", "all")
DIFFERENTIALS = ("open", "locked", "limited_slip")
DIFF_KEYS = ("differential", "bias_ratio", "locking_torque")  # in [vehicle.powertrain]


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
class TwoTrackVehicle(EnvelopeRows, VehicleBase):
    """Two-track race car; the fields of every model (``olap.vehicle.base.VehicleBase``: name,
    mass, rotating_mass, width, aero) plus the chassis, a tyre per axle (per tyre, as ``olap.vehicle.tyre.Tyre``), the driven axle(s) and their differential, the
    brake balance and the aero balance. The model, its file schema and its assumptions:
    docs/two_track.md.

    differential: "open" (equal drive force left and right), "locked" (any split, both wheels
    driving) or "limited_slip" with bias_ratio (the torque bias ratio TBR >= 1: a wheel carries
    at most TBR x the other's force) or locking_torque [N m] (the largest torque difference
    between an axle's wheels; over the powertrain's wheel_radius, a force difference)."""

    chassis: Chassis = field(default_factory=Chassis)
    tyre_front: Tyre = field(default_factory=Tyre)
    tyre_rear: Tyre = field(default_factory=Tyre)
    powertrain: object = field(default_factory=PowerLimited)
    driven: str = "rear"
    brake_front_fraction: object = "ideal"  # float in [0, 1], or "ideal"
    front_downforce_fraction: object = None  # None: chassis.front_weight_fraction
    differential: str = "open"  # "open", "locked" or "limited_slip"
    bias_ratio: object = None  # limited_slip: torque bias ratio >= 1 ...
    locking_torque: object = None  # ... or the locking torque [N m]
    model = "two_track"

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
        self._check_differential()
        if self._numeric():
            self._check_grip()

    def _check_differential(self):
        """The differential's keys (docs/two_track.md, "Differential"): a known kind, a
        limited-slip one with exactly one of bias_ratio (a number >= 1) and locking_torque (a
        number >= 0 [N m], with a powertrain that has a wheel_radius), neither for the others.
        Symbolic (CasADi) values are not checked."""
        w = "vehicle.powertrain"
        kind = self.differential
        if not isinstance(kind, str) or kind not in DIFFERENTIALS:
            raise VehicleError(f"{w}.differential = {kind!r}: allowed: "
                               f"{', '.join(repr(k) for k in DIFFERENTIALS)}")
        given = [k for k in ("bias_ratio", "locking_torque") if getattr(self, k) is not None]
        if kind != "limited_slip" and given:
            raise VehicleError(f"{w}.{given[0]} = {getattr(self, given[0])!r}: needs "
                               f"differential = 'limited_slip' (the car's differential is "
                               f"{kind!r})")
        if kind != "limited_slip":
            return
        if len(given) != 1:
            what = ("give one of them, not both" if given else "missing")
            raise VehicleError(f"{w}.differential = 'limited_slip' needs exactly one of "
                               f"{w}.bias_ratio (torque bias ratio >= 1) and "
                               f"{w}.locking_torque (N m): {what}")
        key = given[0]
        val = getattr(self, key)
        rule = ("a finite number >= 1 (the torque bias ratio: the wheel with more grip carries "
                "at most bias_ratio x the other's drive force)" if key == "bias_ratio" else
                "a finite number >= 0 (N m: the largest drive torque difference between an "
                "axle's wheels)")
        if not (is_number(val) or is_symbolic(val)):
            raise VehicleError(f"{w}.{key} = {val!r}: must be {rule}")
        if is_number(val) and not (math.isfinite(val) and val >= (1 if key == "bias_ratio"
                                                                     else 0)):
            raise VehicleError(f"{w}.{key} = {val!r}: must be {rule}")
        if key == "locking_torque" and not hasattr(self.powertrain, "wheel_radius"):
            raise VehicleError(
                f"{w}.locking_torque: turning the torque into a force needs the powertrain's "
                f"wheel_radius, and type = {self.powertrain.kind!r} has none; use "
                f"{w}.bias_ratio, or a powertrain with a wheel_radius (type = 'electric' or "
                f"'ice')")

    def _numeric(self) -> bool:
        vals = [self.mass, self.aero.cla, self.aero.rho, self.aero_front_fraction]
        vals += [getattr(self.chassis, f.name) for f in fields(Chassis)]
        for t in (self.tyre_front, self.tyre_rear):
            vals += [getattr(t, f.name) for f in fields(Tyre)]
        if not isinstance(self.brake_front_fraction, str):
            vals.append(self.brake_front_fraction)
        vals += [x for x in (self.bias_ratio, self.locking_torque) if x is not None]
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
            mux, muy = mu_x(tyre, fw), mu_y(tyre, fw)
            bad = np.nonzero((mux <= 0.05) | (muy <= 0.05))[0]
            if len(bad):
                k = bad[0]
                raise VehicleError(
                    f"vehicle.tyre ({axle}): the friction coefficient falls to "
                    f"{min(mux[k], muy[k]):.3g} at {v[k]:.0f} m/s (load {fw[k]:.0f} N per tyre, "
                    f"{fw[k] / tyre.fz0:.1f} x fz0); check pdx1/pdx2/pdy1/pdy2 and fz0")

    # ------------------------------------------------------------------ construction
    # from_toml, from_dict: through the one loader (VehicleBase), insisting on model = "two_track"
    @classmethod
    def _from_table(cls, d: dict) -> "TwoTrackVehicle":
        """Build from the ``[vehicle]`` table (nested dicts; its model already checked by
        ``olap.vehicle.load_vehicle``); the schema: docs/two_track.md (``table_fields``)."""
        return cls(**table_fields(d))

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
    def n_driven(self) -> int:
        return 4 if self.driven == "all" else 2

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

    # ------------------------------------------------------------------ loads and forces
    def axle_loads(self, v, fx, gz=G):
        """(front, rear) axle normal loads [N] at speed v with total tyre longitudinal force
        fx [N] (drive > 0): weight, downforce and the longitudinal load transfer fx h / L; the
        weight m gz at an apparent vertical acceleration gz [m/s^2] (a 3D road's; g)."""
        ch = self.chassis
        fl = self.downforce(v)
        kf = self.aero_front_fraction
        dz = fx * ch.cog_height / ch.wheelbase
        wgt = self.mass * gz
        return (ch.front_weight_fraction * wgt + kf * fl - dz,
                (1 - ch.front_weight_fraction) * wgt + (1 - kf) * fl + dz)

    def tyre_loss_loads(self, v, ay, fx=0.0) -> list:
        """The four wheels' normal loads [N] (fr, fl, rr, rl, as ``wheel_loads``), numpy or
        CasADi, for the tyres' losses (``olap.vehicle.tyre_losses``)."""
        zf, zr = self.axle_loads(v, fx)
        df, dr = self.lateral_transfer(ay)
        return [0.5 * zf + df, 0.5 * zf - df, 0.5 * zr + dr, 0.5 * zr - dr]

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
        cf = cap_y(tf, fzp[0]) + cap_y(tf, fzp[1])
        cr = cap_y(tr, fzp[2]) + cap_y(tr, fzp[3])
        wf = self.chassis.front_weight_fraction
        m_ay = self.mass * np.abs(ay)
        with np.errstate(divide="ignore", invalid="ignore"):
            rf = np.where(cf > 0, wf * m_ay / cf, np.inf)
            rr = np.where(cr > 0, (1 - wf) * m_ay / cr, np.inf)
        kf = np.sqrt(np.maximum(1.0 - rf * rf, 0.0))
        kr = np.sqrt(np.maximum(1.0 - rr * rr, 0.0))
        xcap = np.stack([np.maximum(mu_x(tf, fzp[0]), 0) * fzp[0] * kf,
                         np.maximum(mu_x(tf, fzp[1]), 0) * fzp[1] * kf,
                         np.maximum(mu_x(tr, fzp[2]), 0) * fzp[2] * kr,
                         np.maximum(mu_x(tr, fzp[3]), 0) * fzp[3] * kr])
        ok = (fz.min(axis=0) >= -1e-9 * self.mass * G) & (rf <= 1 + TOL) & (rr <= 1 + TOL)
        return fz, rf, rr, xcap, ok

    def _drive_capacity(self, xcap):
        """Open differentials: the drive force of the driven wheels, n_driven x the weakest."""
        if self.driven == "rear":
            return 2.0 * np.minimum(xcap[2], xcap[3])
        if self.driven == "front":
            return 2.0 * np.minimum(xcap[0], xcap[1])
        return 4.0 * xcap.min(axis=0)

    def _feasible(self, v, ay, fx):
        """True where the total tyre force fx (drive > 0, brake < 0) is within the envelope."""
        v, ay, fx = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, ay, fx)))
        drive = self._drive_ok(v, ay, np.maximum(fx, 0.0))
        return np.where(fx >= 0, drive, self._brake_ok(v, ay, np.maximum(-fx, 0.0)))

    def _drive_ok(self, v, ay, drive):
        """True where a total drive force ``drive`` >= 0 [N] is within the envelope: open
        differentials, the weakest driven wheel's capacity (``_drive_capacity``); otherwise a
        split the differential allows that keeps every wheel in its ellipse with the yaw
        moment balanced (``olap.vehicle.two_track.solve.differential_split``)."""
        if self.differential == "open":
            _, _, _, xcap, ok = self._state(v, ay, drive)
            return ok & (self._drive_capacity(xcap) >= drive)
        return differential_split(self, v, ay, drive)[0]

    # ------------------------------------------------------------------ the differential
    def _axle_drive(self, drive):
        """(front, rear) axle drive forces [N] of a total ``drive``: the driven axle takes it
        all, or half each with all-wheel drive (a 50/50 centre differential). Arithmetic only."""
        if self.driven == "rear":
            return 0.0 * drive, drive
        if self.driven == "front":
            return drive, 0.0 * drive
        return 0.5 * drive, 0.5 * drive

    @property
    def locking_force(self):
        """A locking-torque differential's largest drive force difference between an axle's
        wheels, locking_torque / wheel_radius [N] (None for another differential)."""
        if self.locking_torque is None:
            return None
        return self.locking_torque / self.powertrain.wheel_radius

    def _split_bound(self, F):
        """The largest |x| the differential allows an axle driving with F >= 0 [N], x the
        right-minus-left drive force: locked F (both wheels drive), a bias ratio TBR
        (TBR - 1) / (TBR + 1) F (the larger wheel force <= TBR x the smaller), a locking force
        dF min(dF, F); open 0. numpy."""
        if self.differential == "open":
            return 0.0 * F
        if self.differential == "locked":
            return F
        if self.bias_ratio is not None:
            return (self.bias_ratio - 1.0) / (self.bias_ratio + 1.0) * F
        return np.minimum(self.locking_force, F)

    def _drive_axles(self, v, ay, drive, split):
        """Driving with a total ``drive`` [N] and the splits (x_front, x_rear) [N] (each axle's
        right-minus-left drive force, 0 where not driven): per axle (front, rear) the figures of
        ``_axle_figures``, its drive force F, its split x and its lateral force Fy from the
        yaw balance with the split's moment, Delta = -sum (track / 2) x (docs/two_track.md,
        "Differential"). Arithmetic only (numpy or CasADi)."""
        axles = self._axle_figures(v, ay, drive)
        delta = 0.0
        for ax, F, x in zip(axles, self._axle_drive(drive), split):
            ax["F"], ax["x"] = F, x
            delta = delta - 0.5 * ax["track"] * x
        return self._yaw_balance(axles, ay, delta)

    def drive_split(self, v, fy, drive):
        """(front, rear): each axle's right-minus-left drive force [N] at (v, fy) with a total
        drive force ``drive`` [N]: 0 for an open differential or an axle without drive, else
        the split of the model (docs/two_track.md, "Differential"). numpy."""
        v, fy, drive = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, fy, drive)))
        if self.differential == "open":
            return np.zeros_like(drive), np.zeros_like(drive)
        _, xf, xr = differential_split(self, v, fy / self.mass, np.maximum(drive, 0.0))
        return xf, xr

    # ------------------------------------------------------------------ braking
    def _axle_figures(self, v, ay, fx):
        """Per axle (front, rear) a dict at total longitudinal tyre force fx [N] (drive > 0):
        load z, lateral transfer d (signed), track, the wheel coefficients cx = (c0, c1) of
        mu_x(Fz) Fz = c0 Fz + c1 Fz^2, the wheels' pure capacities X0p, X0m (mu_x Fz Fz at
        loads z/2 +- d: the right wheel, then the left), Y0p, Y0m (mu_y Fz Fz) and their sums
        SX, SY. Arithmetic only (numpy or CasADi)."""
        ch = self.chassis
        zf, zr = self.axle_loads(v, fx)
        df, dr = self.lateral_transfer(ay)
        axles = []
        for tyre, z, d, track in ((self.tyre_front, zf, df, ch.track_front),
                                  (self.tyre_rear, zr, dr, ch.track_rear)):
            lp, lm = 0.5 * z + d, 0.5 * z - d
            # the sums and the difference in the quadratic forms c0 Fz + c1 Fz^2 (fewer
            # operations for the OCP's derivatives): X0p + X0m = c0 z + c1 (z^2/2 + 2 d^2),
            # X0p - X0m = 2 d (c0 + c1 z)
            cx0, cx1 = wheel_coeffs(tyre.longitudinal_coeffs())
            cy0, cy1 = wheel_coeffs(tyre.lateral_coeffs())
            sq = 0.5 * z * z + 2.0 * d * d
            axles.append({"z": z, "d": d, "track": track, "cx": (cx0, cx1),
                          "X0p": mu_x(tyre, lp) * lp, "X0m": mu_x(tyre, lm) * lm,
                          "SX": cx0 * z + cx1 * sq, "Y0p": cap_y(tyre, lp),
                          "Y0m": cap_y(tyre, lm), "SY": cy0 * z + cy1 * sq})
        return axles

    def _yaw_balance(self, axles, ay, delta):
        """The axles' lateral forces Fy (set in ``axles``, returned) that balance the yaw
        moment Delta [N m] of the left/right split of the longitudinal forces: a Fy_f - b Fy_r
        = Delta, Fy_f + Fy_r = m ay (docs/two_track.md, "Yaw balance")."""
        ch = self.chassis
        L = ch.wheelbase
        axles[0]["Fy"] = (self.mass * ay * ch.b + delta) / L
        axles[1]["Fy"] = (self.mass * ay * ch.a - delta) / L
        return axles

    def _brake_axles(self, v, ay, b_front, b_rear):
        """Braking with axle forces b_front, b_rear >= 0 [N]. Per axle (front, rear) the
        figures of ``_axle_figures`` (load z, lateral transfer d, the wheels' pure capacities
        X0p, X0m, Y0p, Y0m and their sums SX, SY), the braking force B and the lateral force
        Fy. Each braked wheel takes the axle's force in proportion to its capacity (both
        wheels reach their limits together), so the heavier wheel brakes harder; the yaw
        moment of that, Delta = sum (track/2) B (X0p - X0m) / SX, is taken up by the axles'
        lateral forces: a Fy_f - b Fy_r = Delta, Fy_f + Fy_r = m ay (docs/two_track.md,
        "Braking" and "Yaw balance"). Arithmetic only (numpy or CasADi)."""
        axles = self._axle_figures(v, ay, -(b_front + b_rear))
        delta = 0.0
        for ax, B in zip(axles, (b_front, b_rear)):
            cx0, cx1 = ax["cx"]
            ax["B"] = B
            delta = delta + ax["track"] * B * ax["d"] * (cx0 + cx1 * ax["z"]) / ax["SX"]
        return self._yaw_balance(axles, ay, delta)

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
        (drive > 0, braking < 0), shared as the model shares them (driving with a differential
        that is not open: its split, ``drive_split``, with the yaw balance). Returns a dict of
        arrays stacked in the order of ``WHEELS``: fx, fy, fz [N], usage (fx/(mu_x fz))^2
        + (fy/(mu_y fz))^2 (<= 1 inside every wheel's ellipse), x, y: wheel positions from the
        CoG [m] (x forward, y left; ay > 0 turns left, so the outer wheels are on the right),
        and yaw_moment [N m] about the CoG."""
        v, ay, fx = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, ay, fx)))
        fz, rf, rr, xcap, ok = self._state(v, ay, fx)
        fzp = np.maximum(fz, 0.0)
        tf, tr = self.tyre_front, self.tyre_rear
        ch = self.chassis
        wf = ch.front_weight_fraction
        capy = np.stack([cap_y(tf, fzp[0]), cap_y(tf, fzp[1]),
                         cap_y(tr, fzp[2]), cap_y(tr, fzp[3])])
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
        mux = np.stack([mu_x(tf, fzp[0]), mu_x(tf, fzp[1]), mu_x(tr, fzp[2]),
                        mu_x(tr, fzp[3])])
        if self.differential != "open" and np.any(fx >= 0):  # the differential's split
            drv, xf, xr = differential_split(self, v, ay, drive)
            f_front, f_rear = self._axle_drive(drive)
            delta = -0.5 * (ch.track_front * xf + ch.track_rear * xr)  # the split's moment
            fyf, fyr = (ax["Fy"] for ax in self._yaw_balance([{}, {}], ay, delta))
            with np.errstate(divide="ignore", invalid="ignore"):
                fyd = np.stack([fyf * capy[0], fyf * capy[1], fyr * capy[2], fyr * capy[3]]) / \
                    np.stack([capy[0] + capy[1]] * 2 + [capy[2] + capy[3]] * 2)
                rfd = np.abs(fyf) / (capy[0] + capy[1])
                rrd = np.abs(fyr) / (capy[2] + capy[3])
            fxd = 0.5 * np.stack([f_front + xf, f_front - xf, f_rear + xr, f_rear - xr])
            driving = fx >= 0
            fxw = np.where(driving, fxd, fxw)
            fy = np.where(driving, np.nan_to_num(fyd), fy)
            rf, rr = np.where(driving, rfd, rf), np.where(driving, rrd, rr)
            ok = np.where(driving, drv, ok)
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

    def lap_channels(self, v, ay, fx, gz=G) -> dict:
        """Per-node diagnostics for a lap's CSV: each wheel's normal load [N] and friction
        usage (fx/(mu_x fz))^2 + (fy/(mu_y fz))^2 (<= 1 inside its ellipse) from
        ``wheel_forces``, wheels by position: front right, front left, rear right, rear left
        (y < 0 is right; the outer wheels in a left turn, ay > 0, are the right ones). On a 3D
        road at the nodes' apparent vertical accelerations gz [m/s^2], ay the tyres' lateral
        acceleration (``at_load``)."""
        if gz is G:
            w = self.wheel_forces(v, ay, fx)
        else:
            gz = np.asarray(gz, dtype=float)
            w = self.at_load(gz).wheel_forces(v, np.asarray(ay, dtype=float) * G / gz, fx)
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
                if np.ndim(k):  # a car at per-node loads (``at_load``): its mass an array
                    lift = np.where(k > 0, 0.5 * z / np.where(k > 0, k, 1.0), np.inf)
                else:
                    lift = 0.5 * z / k if k > 0 else np.inf
            out = np.minimum(out, np.minimum(root, lift))
        return out

    # ------------------------------------------------------------------ exact limits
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
        return np.where(inside, max_force(self, v, np.minimum(ay, lim), sign), 0.0)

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
        return first_crossing(kappa, self.lateral_limit, np.linspace(0.0, cap, 257))

    def ay_max(self, v):
        """Lateral acceleration limit at speed v [m/s^2] (closed form, ``lateral_limit``)."""
        return self.lateral_limit(v)

    def qss_grip(self) -> tuple:
        """The grip the QSS kernel drives on (``olap.qss.tables`` tabulates it): ("envelope",
        self), the exact envelope: ``lateral_limit(v)`` and ``force_capacity(v, ay, sign)``,
        computed by the code of ``envelope_code``."""
        return "envelope", self

    def qss_road_grip(self) -> tuple:
        """The grip the QSS drives on over a 3D road: ("road_envelope", self), the envelope at
        each node's apparent vertical acceleration (``at_load``; the g-g-g-v tables of
        ``olap.qss.road.road_envelope_grip``)."""
        return "road_envelope", self

    road_frame = True  # its OCP rows read the road frame's gz and ay_tyre (``at_load``)

    def at_load(self, gz):
        """This car at apparent vertical acceleration gz [m/s^2] (a 3D road: the normal load
        of its mass m gz, ``olap.track.road``): the car of mass m gz / g on a flat road. Every
        load and force of the envelope is a force (the weight m g, the lateral force m ay,
        the longitudinal fx, the downforce), so the car at gz with its tyres' lateral force
        m ay is this one at lateral acceleration ay g / gz: its envelope in newtons is this
        car's at gz. gz a number, a numpy array (one car per node) or a CasADi expression; the
        copy is not checked again (a vehicle file's checks hold for the car at g) and holds
        none of this car's cached figures."""
        import copy

        car = copy.copy(self)
        for key in [k for k in car.__dict__
                    if isinstance(getattr(type(car), k, None), cached_property)]:
            del car.__dict__[key]
        object.__setattr__(car, "mass", self.mass * gz / G)
        return car

    envelope_code = SOLVE_MODULES  # the modules whose code computes the envelope (cache keys)

    def force_capacity(self, v, ay, sign):
        """The largest drive (sign 1) or braking (sign -1) tyre force [N] reached from 0 within
        the exact envelope at speeds v [m/s] and lateral accelerations ay [m/s^2] within the
        lateral limit: ``max_force`` to the last bit, faster (``solve.force_capacity``)."""
        return force_capacity(self, v, ay, sign)

    def grip_limits(self, v, fy):
        """(drive, brake) tyre force left [N] with a lateral force fy [N] at speed v [m/s]: the
        exact envelope, driving and braking apart (``drive_limit``, ``brake_limit``)."""
        return self.drive_limit(v, fy), self.brake_limit(v, fy)

    def simpler_model(self):
        """The next simpler model of this car, for model comparisons: its point mass
        (``to_point_mass``)."""
        return self.to_point_mass()

    # ------------------------------------------------------------------ envelope
    def envelope(self, nv: int = NV, ns: int = NS) -> "Envelope":
        """The (v, ay) envelope on a grid with its B-splines, built once per vehicle and grid
        (cached)."""
        return cached_envelope(self, int(nv), int(ns))


def table_fields(d: dict) -> dict:
    """The fields of a ``TwoTrackVehicle`` of its ``[vehicle]`` table (nested dicts, its model
    already checked; the schema: docs/two_track.md), every key and value checked: VehicleErrors
    name the key and what is allowed. The dynamic car's reader builds on it."""
    top = {"name", "mass", "rotating_mass", "width", "model", "aero", "chassis", "tyre",
           "powertrain", "brakes"}
    check_keys(d, top, "[vehicle] (model = 'two_track')", VehicleError)
    for key, what in (("mass", "total mass in kg"), ("chassis", "[vehicle.chassis] table")):
        if key not in d:
            raise VehicleError(f"[vehicle]: missing key '{key}' ({what})")
    scalars = {k: number(d[k], f"vehicle.{k}") for k in ("mass", "rotating_mass", "width")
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
        kf = number(kf, "vehicle.aero.front_downforce_fraction")
    aero = sub_table({"aero": aero_d}, "aero", Aero)
    # chassis: all geometry required, the roll-stiffness split defaults to 50/50
    ch = d["chassis"]
    if not isinstance(ch, dict):
        raise VehicleError("vehicle.chassis must be a table")
    check_keys(ch, [f.name for f in fields(Chassis)], "[vehicle.chassis]", VehicleError)
    for f in fields(Chassis):
        if f.name not in ch and f.name != "roll_stiffness_front_fraction":
            raise VehicleError(f"[vehicle.chassis]: missing key '{f.name}'")
    chassis = sub_table(d, "chassis", Chassis)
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
    diff = {k: pt.pop(k) for k in DIFF_KEYS if k in pt}
    for k in ("bias_ratio", "locking_torque"):
        if k in diff:
            diff[k] = number(diff[k], f"vehicle.powertrain.{k}")
    powertrain = parse_powertrain(pt, extra_keys=("driven",) + DIFF_KEYS)
    # brakes
    br = d.get("brakes", {})
    if not isinstance(br, dict):
        raise VehicleError("vehicle.brakes must be a table")
    check_keys(br, ["front_fraction"], "[vehicle.brakes]", VehicleError)
    bf = br.get("front_fraction", "ideal")
    if not isinstance(bf, str):
        bf = number(bf, "vehicle.brakes.front_fraction")
    return dict(name=name, aero=aero, chassis=chassis, tyre_front=tyre_front,
                tyre_rear=tyre_rear, powertrain=powertrain, driven=driven,
                brake_front_fraction=bf, front_downforce_fraction=kf, **diff, **scalars)


def _tyres(t):
    """(front, rear) tyres from [vehicle.tyre] with optional front/rear override tables."""
    if not isinstance(t, dict):
        raise VehicleError("vehicle.tyre must be a table")
    names = [f.name for f in fields(Tyre)]
    check_keys(t, names + ["front", "rear"], "[vehicle.tyre]", VehicleError)
    return axle_tables(t, names, Tyre, "")

