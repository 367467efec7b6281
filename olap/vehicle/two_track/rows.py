"""The OCP's view of the two-track envelope: closed-form constraint rows, each <= 0, that hold
exactly where a drive and a braking force are within the envelope (docs/two_track.md, "The
OCP's rows"), the facts about a car that decide which rows it needs, and the car's side of the
OCP interface (its NLP parameters and structure, node variables, rows, bounds and warm start;
``olap.vehicle.point_mass`` has the point mass's, ``olap.vehicle.base`` the defaults every
quasi-static car shares). A mixin of ``TwoTrackVehicle``: the methods use
its loads (``axle_loads``, ``lateral_transfer``), its braking model (``_brake_axles``), its
differential's split (``_drive_axles``, ``drive_split``) and its envelope grid."""
from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from ...errors import VehicleError
from .. import powertrain as _powertrain
from ..base import G
from .wheels import mu_x, mu_y, wheel_coeffs

LIFT_MARGIN = 0.98  # slides_before_lift: an axle's grip at zero inner load below 98 % of need
AY_BOUND = 1.5  # the free line's |ay| bound, x the largest lateral limit
INNER_SMOOTH = 1e-4  # |d| ~ sqrt(d^2 + e^2) - e, e = INNER_SMOOTH m g: the OCP's inner wheel
#                      load is smooth where ay changes sign (~1 N, ay ~ 0.01 m/s^2 for a race car)

_TYRE = ("frr", "fz0", "pdx1", "pdx2", "pdy1", "pdy2", "pdy3", "gamma", "lambda_mux",
         "lambda_muy")
PARAMS = (("mass", "rotating_mass", "aero.cda", "aero.cla", "aero.rho")
          + tuple(f"chassis.{k}" for k in (
              "cog_height", "wheelbase", "front_weight_fraction", "track_front", "track_rear",
              "roll_stiffness_front_fraction"))
          + tuple(f"tyre_{axle}.{k}" for axle in ("front", "rear") for k in _TYRE))
GRADIENT_PARAMS = ("mass", "aero.cda", "aero.cla", "chassis.cog_height",
                   "chassis.front_weight_fraction", "chassis.roll_stiffness_front_fraction",
                   "tyre_front.pdy1", "tyre_rear.pdy1", "tyre_rear.pdx1")


class EnvelopeRows:
    """``envelope_rows`` and its helpers, and the OCP interface (the methods every vehicle
    model implements, as ``olap.vehicle.point_mass.Vehicle``; the rest are
    ``olap.vehicle.base.VehicleBase``'s), mixed into ``TwoTrackVehicle``."""

    # ------------------------------------------------------------------ the NLP's shape
    def structure_key(self) -> tuple:
        """What the built NLP depends on beyond its parameter values: the powertrain's
        constants (``olap.vehicle.powertrain.structure_key``), the driven wheels, the differential
        (its kind, and for a limited-slip one whether it has a bias ratio or a locking torque,
        which are parameters), the brakes ("ideal", all front or all rear, or a fixed balance
        that is a parameter), whether the aero balance follows the weight, and which rows the
        car needs (``inner_wheel_limits``, ``slides_before_lift``)."""
        bf = self.brake_front_fraction
        brakes = bf if isinstance(bf, str) or bf in (0, 1) else "fixed"
        return ("two_track", _powertrain.structure_key(self.powertrain), self.driven,
                self._differential_key, brakes, self.front_downforce_fraction is None,
                self.inner_wheel_limits, self.slides_before_lift)

    @property
    def _differential_key(self):
        """The differential in the NLP's structure: "open", "locked", or ("limited_slip",
        "bias_ratio" | "locking_torque")."""
        if self.differential != "limited_slip":
            return self.differential
        return ("limited_slip", "bias_ratio" if self.bias_ratio is not None
                else "locking_torque")

    def serves(self, key) -> bool:
        """Whether an NLP built for this car's structure solves a car of structure ``key``: the
        same, or one whose rows this NLP holds and more (both wheels' rows serve a car whose
        inner wheel limits; load rows serve a car that slides before a wheel lifts)."""
        built = self.structure_key()
        if built == key:
            return True
        if key[0] != "two_track" or len(built) != len(key):
            return False
        *b, b_inner, b_slides = built
        *k, k_inner, k_slides = key
        return b == k and (k_inner or not b_inner) and (k_slides or not b_slides)

    def file_key(self, name: str) -> str:
        """The dotted TOML path of parameter ``name`` in a two-track vehicle file
        (docs/two_track.md): a tyre's 'tyre_front.X' is [vehicle.tyre.front] X, the aero
        balance [vehicle.aero] front_downforce_fraction, the brake balance [vehicle.brakes]
        front_fraction, a limited-slip differential's bias ratio or locking torque
        [vehicle.powertrain] bias_ratio, locking_torque; the rest as named."""
        self.get(name)
        head, dot, tail = name.partition(".")
        if head in ("tyre_front", "tyre_rear") and dot:
            return f"vehicle.tyre.{head.removeprefix('tyre_')}.{tail}"
        special = {"front_downforce_fraction": "vehicle.aero.front_downforce_fraction",
                   "brake_front_fraction": "vehicle.brakes.front_fraction",
                   "bias_ratio": "vehicle.powertrain.bias_ratio",
                   "locking_torque": "vehicle.powertrain.locking_torque"}
        return special.get(name, "vehicle." + name)

    def parameter_names(self) -> tuple:
        """The vehicle parameters that are NLP parameters: mass, aero, chassis and both tyres,
        the aero balance, a fixed brake balance in (0, 1) and a limited-slip differential's
        bias ratio or locking torque where the car has them, and the powertrain's
        (``olap.vehicle.powertrain``)."""
        base = PARAMS
        if self.front_downforce_fraction is not None:
            base += ("front_downforce_fraction",)
        bf = self.brake_front_fraction
        if not isinstance(bf, str) and 0 < bf < 1:
            base += ("brake_front_fraction",)
        base += tuple(k for k in ("bias_ratio", "locking_torque") if getattr(self, k) is not None)
        return base + _powertrain.parameter_names(self.powertrain)

    def default_gradient_parameters(self) -> tuple:
        """The parameters ``olap.gradients`` differentiates by default: mass, cda, cla, the CoG
        height, the weight and roll-stiffness splits, the tyres' pdy1 and the rear pdx1, and
        the power (``max_power``, an ICE's ``torque_factor``)."""
        return GRADIENT_PARAMS + (_powertrain.POWER_PARAMETER[self.powertrain.kind],)

    # ------------------------------------------------------------------ the OCP's rows
    def ocp_node_variables(self, line) -> tuple:
        """The car's own node variables, forces in units of m g, in order: with ideal brakes
        abf, the front axle's part of the braking grip; ab, the braking grip; a, the drive
        grip; with a differential that is not open, split_front and/or split_rear, each driven
        axle's right-minus-left drive force at the grip a (any ``line``)."""
        ideal = isinstance(self.brake_front_fraction, str)
        return ("abf",) * ideal + ("ab", "a") + self._split_names

    @property
    def _split_names(self) -> tuple:
        """The node variables of the differential's split: one per driven axle, none open."""
        if self.differential == "open":
            return ()
        return {"rear": ("split_rear",), "front": ("split_front",),
                "all": ("split_front", "split_rear")}[self.driven]

    qss_feasible_in_ocp = True  # to the QSS tables' interpolation (SLOWER_TOL)

    def ocp_path_rows(self, car, seg, line) -> list:
        """Rows (expression, lower, upper) of one segment: the envelope at its end node,
        ``envelope_rows(v1, ay1, a1, ab1, abf1) <= 0`` (every loaded wheel inside its friction
        ellipse under the load transfer, driving at F = a1 and braking at F = -ab1), and the
        segment's forces within the trapezoidal mean of its nodes' grips,
        (fd - (a0 + a1) / 2) / (m g) <= 0 and (fb - (ab0 + ab1) / 2) / (m g) <= 0. ``car``:
        this car with CasADi symbols for its NLP parameters (``self`` decides which rows);
        ``seg`` (``olap.ocp.transcription.SegmentState``): its nodes node0, node1 (v [m/s],
        w = v^2, ay [m/s^2], kappa [1/m] and grips [N]) and the drive and brake force its rows
        bound, ``seg.drive``, ``seg.brake`` [N] (fd, fb; F and -F with the net force alone).

        With a differential that is not open, the node's split variables (``_split_names``)
        enter the rows (``envelope_rows``' ``split``).

        The fixed line knows |ay| = v^2 |kappa| (kappa is data): one row for an axle's inner
        wheel, and no rear lateral row (the bounds hold each node's speed at its lateral
        limit); a free line's ay changes sign: both wheels get their rows (the kink where the
        inner wheel changes side stays out of the expressions). Load rows only for a car that
        could lift a wheel before sliding; beyond the lateral limit the rows' formulas turn
        over (spurious feasible points at absurd ay): ``ocp_node_bounds`` keeps ay off them.

        On a 3D road (``seg.road``) the envelope is the car's at the node's apparent vertical
        acceleration gz with its tyres' lateral acceleration ay_tyre (``at_load``: the car of
        mass m gz / g at ay_tyre g / gz, ``olap.ocp.road_frame``); ay_tyre changes sign with
        the speed on a banked bend, so the inner wheel's |d| is smoothed (no exact |ay| from
        the curvature's sign); the fixed line's speeds are bounded at the lateral limit of each
        node's load (``ocp_node_bounds``), in place of the rear lateral row as on a flat
        road."""
        import casadi as ca

        node0, node1 = seg.node0, seg.node1
        mg = car.mass * G
        fixed = line == "fixed"
        road = seg.road
        ay_abs = node1.w * ca.fabs(node1.kappa) if fixed and not road else None
        split = tuple(node1.get(f"split_{axle}", 0.0) for axle in ("front", "rear"))
        at, ay = (car.at_load(node1.gz), node1.ay_tyre * G / node1.gz) if road else \
            (car, node1.ay)
        env = at.envelope_rows(node1.v, ay, node1.a, node1.ab, node1.get("abf"),
                               fixed and self.inner_wheel_limits, not self.slides_before_lift,
                               ay_abs, lateral_row=not fixed, split=split)
        return [(row, -math.inf, 0.0) for row in env] + [
            ((seg.drive - 0.5 * (node0.a + node1.a)) / mg, -math.inf, 0.0),
            ((seg.brake - 0.5 * (node0.ab + node1.ab)) / mg, -math.inf, 0.0)]

    def ocp_node_bounds(self, line, kappa, start=None, road=None) -> dict:
        """Bounds (lower, upper) of the node variables over the nodes of curvature ``kappa``
        [1/m], in SI units: the grips [N] >= 0; on the fixed line v [m/s] up to each node's
        pure-lateral limit ``apex_speed(kappa)`` (the envelope's rear lateral row, which also
        keeps the loads physical), on a free line up to the speed cap with |ay| <= ``ay_bound``
        [m/s^2] (far from the rows' spurious region). ``start``: (v0 [m/s], fy0 [N][, gz0
        [m/s^2] on a 3D road]), a sprint's first node, where no segment's rows bound the
        grips: a0 <= drive_limit, ab0 and abf0 <= brake_limit there (exact, ``at_load``).
        ``road``: a 3D road's node terms (``olap.track.road.node_road``): the fixed line's
        speeds up to the lateral limit at each node's load (``road_apex_speeds``)."""
        n = len(kappa)
        if line != "fixed":
            vmax = self.speed_cap
        elif road is None:
            vmax = self.apex_speed(kappa)
        else:
            vmax = self.road_apex_speeds(kappa, road)
        out = {"v": (0.0, vmax)}
        if line == "free":
            out["ay"] = (-self.ay_bound, self.ay_bound)
        a_hi, ab_hi = np.full(n, np.inf), np.full(n, np.inf)
        if start is not None:
            v0, fy0, *gz0 = start
            at = self.at_load(gz0[0]) if gz0 else self  # (the same lateral force fy0 [N])
            a_hi[0] = float(at.drive_limit(v0, fy0))
            ab_hi[0] = float(at.brake_limit(v0, fy0))
        out.update(a=(0.0, a_hi), ab=(0.0, ab_hi))
        if "abf" in self.ocp_node_variables(line):
            out["abf"] = (0.0, ab_hi)  # no segment ends at a sprint's start: abf <= ab there
        return out

    def road_apex_speeds(self, kappa, road) -> np.ndarray:
        """The fixed line's apex speeds [m/s] on a 3D road: per node the largest v <= the
        speed cap up to which the tyres' |v^2 kappa + gy| stays within the lateral limit of
        the car at the node's load gz = gz_static + v^2 kappa_n (``at_load``;
        ``lateral_limit`` in its own mass's units, times gz / g), ``road`` the nodes' terms
        (``olap.track.road.node_road``): the first crossing on 257 speeds, then 50 bisections
        in its step (~1e-13 of it). 0 where the car cannot stand (the QSS says where)."""
        kappa = np.asarray(kappa, dtype=float)
        n = len(kappa)
        gz0, kn, gy = (np.asarray(road[k][:n], dtype=float) for k in ("gz", "kappa_n", "gy"))

        def fits(v):
            gz = gz0 + v * v * kn
            with np.errstate(divide="ignore", invalid="ignore"):
                lim = self.at_load(np.maximum(gz, 1e-9)).lateral_limit(v) * gz / G
            return (gz > 0) & (np.abs(v * v * kappa + gy) <= lim)

        cap = float(self.speed_cap)
        grid = np.linspace(0.0, cap, 257)
        first = np.full(n, len(grid))
        for k in range(len(grid) - 1, -1, -1):
            first = np.where(fits(np.full(n, grid[k])), first, k)
        out = np.full(n, cap)
        cut = first < len(grid)
        lo = grid[np.maximum(first - 1, 0)]
        hi = grid[np.minimum(first, len(grid) - 1)]
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            ok = fits(mid)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        out[cut] = np.where(first[cut] > 0, lo[cut], 0.0)
        return out

    def ocp_node_guess(self, lap, v, ay, grips=None, gz=G, ay_path=None) -> dict:
        """The node variables [N] of a warm start at its node speeds v [m/s] and lateral
        accelerations ay [m/s^2]. From the car's own QSS lap ``grips``, the grips of the tables
        it drove on (``olap.qss.tables.node_grips``, |ay| held within their lateral limit):
        the lap is consistent with them, and it can sit a hair beyond a node's exact lateral
        limit, where the exact grips are zero (a guess with those took Estoril's fixed line 24
        IPOPT iterations instead of 20). Otherwise (``grips`` None) the exact grips at |ay|
        within the lateral limit. With ideal brakes abf = ``brake_split(v, m ay, ab)``; with a
        differential that is not open its split at the grip a (``drive_split``). On a 3D road
        (``gz`` [m/s^2] per node, ``ay`` the tyres' lateral acceleration) the exact grips of
        the car at each node's load (``at_load``; the table grips are the flat road's: not
        used)."""
        if gz is not G:
            at = self.at_load(np.asarray(gz, dtype=float))
            lim = at.lateral_limit(v) * np.asarray(gz, dtype=float) / G
            fy = self.mass * np.clip(ay, -lim, lim)
            out = at.ocp_node_guess(lap, v, fy / at.mass)
            return out
        if grips is not None:
            a, ab = grips
        else:
            lim = self.lateral_limit(v)
            fy = self.mass * np.clip(ay, -lim, lim)
            a, ab = self.drive_limit(v, fy), self.brake_limit(v, fy)
        out = {"a": a, "ab": ab}
        if isinstance(self.brake_front_fraction, str):
            out["abf"] = self.brake_split(v, self.mass * ay, ab)
        if self._split_names:
            xf, xr = self.drive_split(v, self.mass * ay, a)
            for name in self._split_names:
                out[name] = xf if name == "split_front" else xr
        return out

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
            c0, c1 = wheel_coeffs(tyre.lateral_coeffs())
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
                      lift_rows=None, ay_abs=None, lateral_row=True, split=None):
        """The envelope as smooth constraint rows, each <= 0 (the OCP's node grip constraints):
        a drive force ``drive`` >= 0 and a braking force ``brake`` >= 0 [N] are both within the
        envelope at (v, ay) exactly when every row is <= 0. The rows and why they have their
        form: docs/two_track.md, "The OCP's rows".

        Driving: r^2 - 1 <= 0 for an axle without drive, (f / (mu_x(Fz_w) Fz_w))^2 + r^2 - 1
        <= 0 for each driven wheel (with load rows: (f^2 - (mu_x Fz_w)^2 (1 - r^2)) / (m g)^2
        <= 0). Braking: (B / SX)^2 + (Fy / SY)^2 - 1 <= 0 per axle (``_brake_axles``). Ideal
        brakes: ``brake_front`` [N], the front axle's part, with brake_front <= brake.

        ``lateral_row=False`` leaves the rear axle's pure lateral row to the caller (the
        fixed-line OCP bounds each node's speed instead). ``inner_only`` (default
        ``self.inner_wheel_limits``): one row at the inner wheel's load Z/2 - |d| (|d|
        smoothed over INNER_SMOOTH, or ``ay_abs``, an exact |ay|, where the caller has one)
        instead of a row per wheel. ``lift_rows`` (default: not ``self.slides_before_lift``):
        the inner-wheel load rows.

        A differential that is not open (docs/two_track.md, "Differential"): ``split`` =
        (x_front, x_rear) [N], each axle's right-minus-left drive force (numpy: default the
        model's, ``drive_split``); the driven wheels drive with (F +- x) / 2, the yaw balance
        takes up the split's moment, each driven wheel gets its row (``inner_only`` does not
        apply) and the differential its rows (``_differential_rows``). Arithmetic only (numpy
        or CasADi)."""
        mg = self.mass * G
        if inner_only is None and self.differential == "open":  # (not open: both wheels)
            inner_only = self.inner_wheel_limits
        if lift_rows is None:
            lift_rows = not self.slides_before_lift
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
        if self.differential == "open":
            rows += self._open_rows(v, ay, drive, inner_only, lift_rows, absd_of, mg)
        else:
            if split is None:
                split = self.drive_split(v, self.mass * np.asarray(ay, dtype=float), drive)
            rows += self._split_rows(v, ay, drive, split, lift_rows, absd_of, mg)
        # braking
        bf, br = self._brake_forces_symbolic(brake, brake_front)
        for k, ax in enumerate(self._brake_axles(v, ay, bf, br)):
            rows.append((ax["B"] / ax["SX"]) ** 2 + (ax["Fy"] / ax["SY"]) ** 2 - 1.0)
            if lift_rows and k == 1:
                rows.append((absd_of(k, ax["d"]) - 0.5 * ax["z"]) / mg)
        if isinstance(self.brake_front_fraction, str):
            rows.append((brake_front - brake) / mg)
        return rows

    def _open_rows(self, v, ay, drive, inner_only, lift_rows, absd_of, mg):
        """The driving rows of open differentials: an axle without drive holds laterally,
        r^2 - 1 <= 0; each driven wheel (or only the inner one, ``inner_only``), with the
        equal force f, stays in its ellipse, (f / (mu_x(Fz) Fz))^2 + r^2 - 1 <= 0 (with load
        rows (f^2 - (mu_x Fz Fz)^2 (1 - r^2)) / (m g)^2 <= 0, and the front load row)."""
        rows = []
        for k, ((z, d, tyre, r), f) in enumerate(zip(self._axles(v, ay, drive),
                                                     self._drive_shares(drive))):
            absd = absd_of(k, d)
            if f is None:
                rows.append(r * r - 1.0)
            else:
                loads = (0.5 * z - absd,) if inner_only else (0.5 * z + d, 0.5 * z - d)
                cx0, cx1 = wheel_coeffs(tyre.longitudinal_coeffs())
                for load in loads:
                    cap = (cx0 + cx1 * load) * load  # mu_x(Fz) Fz
                    if lift_rows:  # loads may reach 0: no division by them
                        rows.append((f * f - cap * cap * (1.0 - r * r)) / (mg * mg))
                    else:
                        rows.append((f / cap) ** 2 + r * r - 1.0)
            if lift_rows and k == 0:
                rows.append((absd - 0.5 * z) / mg)
        return rows

    def _split_rows(self, v, ay, drive, split, lift_rows, absd_of, mg):
        """The driving rows of a differential that is not open, with the splits (x_front,
        x_rear) [N]: an axle without drive holds laterally, r^2 - 1 <= 0; each driven wheel,
        driving with f = (F +- x) / 2 at load z/2 +- d, stays in its ellipse, (f / (mu_x Fz
        Fz))^2 + r^2 - 1 <= 0 (with load rows (f^2 - (mu_x Fz Fz)^2 (1 - r^2)) / (m g)^2 <= 0),
        r = Fy / SY with the lateral forces of the yaw balance (``_drive_axles``); then the
        differential's rows. The front load row with load rows, as for the open car."""
        rows = []
        for k, ax in enumerate(self._drive_axles(v, ay, drive, split)):
            z, d = ax["z"], ax["d"]
            r = ax["Fy"] / ax["SY"]
            if f"split_{('front', 'rear')[k]}" in self._split_names:  # a driven axle
                cx0, cx1 = ax["cx"]
                f_right, f_left = 0.5 * (ax["F"] + ax["x"]), 0.5 * (ax["F"] - ax["x"])
                for load, f in ((0.5 * z + d, f_right), (0.5 * z - d, f_left)):
                    cap = (cx0 + cx1 * load) * load  # mu_x(Fz) Fz
                    if lift_rows:  # loads may reach 0: no division by them
                        rows.append((f * f - cap * cap * (1.0 - r * r)) / (mg * mg))
                    else:
                        rows.append((f / cap) ** 2 + r * r - 1.0)
                rows += self._differential_rows(f_right, f_left, ax["x"], mg)
            else:
                rows.append(r * r - 1.0)
            if lift_rows and k == 0:
                rows.append((absd_of(k, d) - 0.5 * z) / mg)
        return rows

    def _differential_rows(self, f_right, f_left, x, mg):
        """The split's rows, each <= 0, of an axle's wheels driving with f_right, f_left [N]
        (x = f_right - f_left): locked, both wheels drive (-f / (m g) <= 0); a bias ratio TBR,
        each wheel at most TBR x the other (f_right - TBR f_left) / (m g) <= 0 and the mirror;
        a locking force dF, both wheels drive and (+-x - dF) / (m g) <= 0. Linear, smooth."""
        if self.differential == "locked":
            return [-f_right / mg, -f_left / mg]
        if self.bias_ratio is not None:
            tbr = self.bias_ratio
            return [(f_right - tbr * f_left) / mg, (f_left - tbr * f_right) / mg]
        lock = self.locking_force
        return [-f_right / mg, -f_left / mg, (x - lock) / mg, (-x - lock) / mg]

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
        """True when no inner wheel can lift while its axle holds laterally, whatever the speed
        and the longitudinal force: per axle mu_y 2 h lambda / track < share (with 2 % margin)
        for every |ay| up to ``ay_bound``, the per-axle static rollover threshold
        (docs/two_track.md, "Wheel lift"). Then the OCP's rows need no load rows. Numeric
        vehicles only."""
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
            mu = max(float(mu_y(tyre, 0.0)), float(mu_y(tyre, load)))  # linear in load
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
            slope = 2.0 * mu_x(tyre, fmax) - mu_x(tyre, 0.0)
            if not slope > 0:
                return False
        return True
