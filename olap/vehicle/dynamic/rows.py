"""The dynamic car's side of the minimum-time OCP (``olap.ocp``): its node states sideslip beta,
yaw rate r and steer angle delta, its segment controls, and the rows that make the car a
dynamic double-track model (docs/dynamic.md, "The OCP").

Every segment is evaluated at its midpoint (the means of its nodes' beta, r, delta, ay and
speed; its own constant acceleration and forces): the wheel loads from the load transfer of the
midpoint's accelerations, each wheel's slip angle from the kinematics, its lateral force from
the Magic Formula (peak: the reduced-Pacejka mu_y Fz of the quasi-static car), its
longitudinal force from the drive and brake forces as the driveline and brakes share them, each
wheel inside its friction ellipse, and the three balances: along the path (the transcription's
dynamics row, with ``ocp_tangential_force``), normal to it, and in yaw, with beta and r
integrated by the midpoint rule. A mixin of ``olap.vehicle.dynamic.DynamicVehicle``.
"""
from __future__ import annotations

import math

import numpy as np

from .. import powertrain as _powertrain
from ..base import G
from ..two_track.wheels import cap_y, mu_x, mu_y

BETA_MAX = 0.5  # rad: bound on the sideslip (a race car's stays below ~0.15)
YAW_RATE_MAX = 4.0  # rad/s: bound on the yaw rate
SCALES = {"beta": 0.1, "r": 1.0, "delta": 0.1, "kb": 1.0}  # the NLP holds value / scale
STEER_REG = 1e-3  # objective weight of the steering's change per segment, ((d1 - d0) / 0.1)^2
OVERLAP_REG = 0.1  # objective weight of driving and braking at once, fd fb / (m g)^2
AY_REG = 0.1  # objective weight of the lateral acceleration's change, ((ay1 - ay0) / g)^2
DYNAMIC_PARAMS = ("chassis.yaw_inertia", "mf_front.b", "mf_front.c", "mf_front.e", "mf_rear.b",
                  "mf_rear.c", "mf_rear.e", "steering.max_rate")
WHEEL_NAMES = ("fl", "fr", "rl", "rr")
KAPPA = tuple(f"kappa_{w}" for w in WHEEL_NAMES)  # a combined-slip tyre's wheel slip ratios
KAPPA_SCALE = 0.1
# m/s^2: the warm start's least apparent vertical acceleration (``ocp_node_guess``)
GZ_GUESS_FLOOR = 0.1 * G
# the simple Pacejka tyre's figures that are NLP parameters (its mu_min decides the graph's
# shape, its frr is the reduced twin's: tyre_front.frr)
SLIP_PARAMS = ("reference_load_1", "reference_load_2", "mu_x_max_1", "mu_x_max_2", "mu_y_max_1",
               "mu_y_max_2", "kappa_max_1", "kappa_max_2", "lambda_max_1", "lambda_max_2", "qx",
               "qy")


class DynamicRows:
    """The OCP interface of ``DynamicVehicle`` (the methods every vehicle model implements)."""

    # the QSS lap is the steady state's (the quasi-static twin's), not a feasible point of the
    # dynamic OCP (it has no transients): an optimal lap may be slower than it
    qss_feasible_in_ocp = False
    # it may brake while it drives (its yaw control), and its tangential force is not fd - fb:
    # its NLP carries both force variables (``olap.ocp.layout.Layout.net``)
    ocp_net_force = False

    # ------------------------------------------------------------------ the NLP's shape
    def structure_key(self) -> tuple:
        """What the built NLP depends on beyond its parameter values: the powertrain's
        constants, the driven wheels, the differential, the brakes (ideal or a fixed balance),
        whether the aero balance follows the weight, and whether a wheel can lift before its
        axle slides (its load rows)."""
        key = ("dynamic", _powertrain.structure_key(self.powertrain), self.driven,
               self.differential, self._ideal_brakes, self.front_downforce_fraction is None,
               self.quasi_static.slides_before_lift)
        if self._combined:  # the slip tyres' own rows, and their floors' shapes
            key += (("pacejka_simple", self.slip_front.mu_min, self.slip_rear.mu_min),)
        if self.brake_max_force is not None:
            key += ("brake_max_force",)
        return key

    def serves(self, key) -> bool:
        """Whether an NLP built for this car's structure solves a car of structure ``key``:
        only the same structure (not the two-track car's looser rule)."""
        return key == self.structure_key()

    def parameter_names(self) -> tuple:
        """The NLP parameters: the two-track car's (mass, aero, chassis, tyres, balances,
        powertrain, differential), the yaw inertia, the Magic-Formula shapes and the steering
        rate limit; the fixed brake balance too (the dynamic car's brakes are not split by
        capacity)."""
        names = tuple(super().parameter_names())
        if not self._ideal_brakes and "brake_front_fraction" not in names:
            names += ("brake_front_fraction",)
        names += DYNAMIC_PARAMS
        if self._combined:
            names += tuple(f"slip_{axle}.{k}" for axle in ("front", "rear") for k in SLIP_PARAMS)
        if self.brake_max_force is not None:
            names += ("brake_max_force",)
        return names

    def default_gradient_parameters(self) -> tuple:
        """The two-track car's defaults and the yaw inertia."""
        return tuple(super().default_gradient_parameters()) + ("chassis.yaw_inertia",)

    @property
    def _ideal_brakes(self) -> bool:
        return isinstance(self.brake_front_fraction, str)

    @property
    def _combined(self) -> bool:
        """Whether the tyres are the combined-slip simple Pacejka tyres (``slip_front``,
        ``slip_rear``): each wheel then has its own longitudinal slip ratio."""
        return self.slip_front is not None

    # ------------------------------------------------------------------ variables
    def ocp_node_variables(self, line) -> tuple:
        """The car's own node states: sideslip beta [rad], yaw rate r [rad/s], steer angle
        delta [rad] (any ``line``)."""
        return ("beta", "r", "delta")

    def ocp_segment_variables(self, line) -> tuple:
        """The car's own segment controls: with ideal brakes kb, the front axle's share of the
        braking force; with a differential that is not open, the left-minus-right drive force
        of each driven axle, dd_front, dd_rear [N]."""
        out = ("kb",) * self._ideal_brakes
        if self.differential != "open":
            out += tuple(f"dd_{axle}" for axle in self._driven_axles)
        return out + KAPPA * self._combined

    def ocp_scales(self, line) -> dict:
        """beta, delta in units of 0.1 rad, r in rad/s, kb as it is, the slip ratios kappa
        in units of 0.1 (dd: a force, m g)."""
        return dict(SCALES, **{k: KAPPA_SCALE for k in KAPPA})

    @property
    def _driven_axles(self) -> tuple:
        return {"rear": ("rear",), "front": ("front",), "all": ("front", "rear")}[self.driven]

    # ------------------------------------------------------------------ the midpoint
    def _midpoint(self, car, seg, line) -> dict:
        """The segment's midpoint: speed vm = (v0 + v1) / 2, sideslip, yaw rate, steer angle and
        lateral acceleration (means of the nodes), the tangential acceleration a, the body-frame
        accelerations, the four wheels' loads Fz, slip angles, Magic-Formula shapes s = Fy / D
        and forces, and the body's forces and yaw moment [N, N m]. Wheels in the order front
        left, front right, rear left, rear right (x forward, y left). Arithmetic and
        sin/cos/atan only (CasADi)."""
        cached = seg.__dict__.get("_dynamic_midpoint")
        if cached is not None and cached[0] is car:
            return cached[1]
        out = self._midpoint_of(car, seg)
        object.__setattr__(seg, "_dynamic_midpoint", (car, out))  # one graph per segment
        return out

    def _midpoint_of(self, car, seg) -> dict:
        import casadi as ca

        n0, n1, u = seg.node0, seg.node1, seg.own
        vm = 0.5 * (n0.v + n1.v)
        beta = 0.5 * (n0.beta + n1.beta)
        r = 0.5 * (n0.r + n1.r)
        delta = 0.5 * (n0.delta + n1.delta)
        ay = 0.5 * (n0.ay + n1.ay)
        # the road frame (olap.ocp.road_frame): the tyres' lateral acceleration with banking's
        # gravity and the apparent vertical acceleration; ay and G on a flat road
        ay_tyre, gz = ay, G
        if seg.road:
            ay_tyre, gz = 0.5 * (n0.ay_tyre + n1.ay_tyre), 0.5 * (n0.gz + n1.gz)
        a = seg.accel
        cb, sb = ca.cos(beta), ca.sin(beta)
        ax_b = a * cb - ay_tyre * sb
        ay_b = a * sb + ay_tyre * cb
        kd, c = car.resistance_coeffs(seg.grade)
        zf, zr = car.axle_loads(vm, car.mass_long * ax_b + kd * seg.wbar + c, gz)
        df, dr = car.lateral_transfer(ay_b)
        ch = car.chassis
        fz = (0.5 * zf - df, 0.5 * zf + df, 0.5 * zr - dr, 0.5 * zr + dr)
        xs = (ch.a, ch.a, -ch.b, -ch.b)
        ys = (0.5 * ch.track_front, -0.5 * ch.track_front, 0.5 * ch.track_rear,
              -0.5 * ch.track_rear)
        fx = self._wheel_longitudinal(car, seg.fd, seg.fb, u)
        cd, sd = ca.cos(delta), ca.sin(delta)
        out = {"vm": vm, "beta": beta, "r": r, "delta": delta, "ay": ay, "ay_tyre": ay_tyre,
               "a": a,
               "fz": fz, "fx": fx, "alpha": [], "s": [], "fy": [], "capx": []}
        if self._combined:  # the tyres' own longitudinal forces, at the wheels' slip ratios
            out.update(driveline=fx, fx=[], kappa=[u[k] for k in KAPPA], rho=[])
        fxb = fyb = mz = 0.0
        for k in range(4):
            front = k < 2
            tyre = car.tyre_front if front else car.tyre_rear
            mf = car.mf_front if front else car.mf_rear
            steer = delta if front else 0.0
            alpha = steer - ca.atan((vm * sb + r * xs[k]) / (vm * cb - r * ys[k]))
            if self._combined:
                fy = self._slip_wheel(car, k, fz[k], alpha, out)
                s = fy / (mu_y(tyre, fz[k]) * fz[k])
            else:
                s = mf.shape(alpha)
                fy = cap_y(tyre, fz[k]) * s
            cs, ss = (cd, sd) if front else (1.0, 0.0)
            gx = fx[k] * cs - fy * ss  # the wheel's force in the body frame
            gy = fx[k] * ss + fy * cs
            fxb, fyb = fxb + gx, fyb + gy
            mz = mz + xs[k] * gy - ys[k] * gx
            out["alpha"].append(alpha)
            out["s"].append(s)
            out["fy"].append(fy)
            out["capx"].append(mu_x(tyre, fz[k]) * fz[k])
        out.update(fxb=fxb, fyb=fyb, mz=mz, ft=fxb * cb + fyb * sb, fn=-fxb * sb + fyb * cb)
        return out

    def _slip_wheel(self, car, k, fz, alpha, out):
        """Wheel k's simple-Pacejka forces at its load fz [N], slip angle alpha [rad] and slip
        ratio kappa (``olap.vehicle.pacejka_simple``): its longitudinal force appended to
        out["fx"] (it replaces the driveline's, which a row equates to it), its combined slip
        to out["rho"]; returns its lateral force [N]."""
        tyre = car.slip_front if k < 2 else car.slip_rear
        kappa = out["kappa"][k]
        fxt, fy = tyre.forces(fz, kappa, alpha)
        out["fx"].append(fxt)
        out["rho"].append(tyre.normalised(fz, kappa, alpha)[2])
        return fy

    def _wheel_longitudinal(self, car, fd, fb, u):
        """The four wheels' longitudinal forces [N] (drive > 0) from the segment's drive and
        brake forces: the drive split equally between the driven axles and, by the
        differential, between their wheels (open: equally; otherwise by the control dd, left
        minus right); the brakes by the balance (fixed, or the control kb with ideal brakes),
        equally between an axle's wheels (one brake pressure per axle)."""
        drive, brake = self._wheel_drive_brake(car, fd, fb, u)
        return tuple(d - b for d, b in zip(drive, brake))

    def _wheel_drive_brake(self, car, fd, fb, u):
        """(drive, brake): the four wheels' drive and braking forces [N], both >= 0, of
        ``_wheel_longitudinal``."""
        axles = self._driven_axles
        share = fd / len(axles)
        drive = {"front": (0.0, 0.0), "rear": (0.0, 0.0)}
        for axle in axles:
            dd = u[f"dd_{axle}"] if f"dd_{axle}" in u else 0.0
            drive[axle] = (0.5 * (share + dd), 0.5 * (share - dd))
        kb = u["kb"] if self._ideal_brakes else car.brake_front_fraction
        bf, br = 0.5 * kb * fb, 0.5 * (1.0 - kb) * fb
        return drive["front"] + drive["rear"], (bf, bf, br, br)

    # ------------------------------------------------------------------ rows
    def ocp_tangential_force(self, car, seg, line):
        """The tyres' net force along the path at the segment's midpoint [N]: the body force
        (longitudinal and lateral wheel forces, the front ones turned by the steer angle)
        projected on the velocity, Fx_b cos(beta) + Fy_b sin(beta). Below fd - fb by the
        tyres' cornering drag."""
        return self._midpoint(car, seg, line)["ft"]

    def ocp_path_rows(self, car, seg, line) -> list:
        """Rows (expression, lower, upper) of one segment, at its midpoint (``_midpoint``):

        * normal balance: (m ay_tyre - F_n) / (m g) = 0, F_n the tyres' force normal to the
          path (ay_tyre = ay on a flat road; on a 3D road with gravity's component across the
          path, and the wheel loads at the midpoint's apparent vertical acceleration gz:
          ``olap.ocp.road_frame``);
        * yaw: (I_z (r1 - r0) / dt - M_z) / (m g L) = 0, dt = ds sigma / vm;
        * sideslip: beta1 - beta0 - dt (ay / vm - r) = 0 (the course turns at ay / v, the body
          at r);
        * each wheel inside its friction ellipse, (Fx / (mu_x Fz))^2 + s^2 <= 1 with s = Fy /
          D the Magic Formula's shape, as (Fx^2 - (mu_x Fz)^2 (1 - s^2)) / (m g)^2 <= 0;
        * each wheel's slip angle on the Magic Formula's rising branch, |phi(alpha)| <= phi
          at the peak (beyond it a tyre gives less force and more drag: never faster, and a
          non-convex region the solver need not search);
        * wheel loads >= 0 where a wheel could lift before its axle slides;
        * the steering rate, |delta1 - delta0| <= max_rate dt;
        * a limited-slip differential's |dd| <= (TBR - 1) / (TBR + 1) x the axle's drive, or
          <= locking_torque / wheel_radius."""
        mid = self._midpoint(car, seg, line)
        mg = car.mass * G
        ch = car.chassis
        L = ch.wheelbase
        n0, n1 = seg.node0, seg.node1
        dt = seg.dt  # ds sigma / vm
        rows = [((car.mass * mid["ay_tyre"] - mid["fn"]) / mg, 0.0, 0.0),
                ((car.yaw_inertia * (n1.r - n0.r) / dt - mid["mz"]) / (mg * L), 0.0, 0.0),
                (n1.beta - n0.beta - dt * (mid["ay"] / mid["vm"] - mid["r"]), 0.0, 0.0)]
        if self._combined:
            rows += self._slip_rows(car, seg, mid, mg)
        else:
            for k in range(4):
                rows.append(((mid["fx"][k] ** 2 - mid["capx"][k] ** 2 * (1.0 - mid["s"][k] ** 2))
                             / (mg * mg), -math.inf, 0.0))
            for k in range(4):  # the rising branch: |phi(alpha)| <= phi at the peak
                mf = car.mf_front if k < 2 else car.mf_rear
                rows.append((mf.argument(mid["alpha"][k]) / mf.peak_argument, -1.0, 1.0))
        if not self.quasi_static.slides_before_lift:
            rows += [(-mid["fz"][k] / mg, -math.inf, 0.0) for k in range(4)]
        rate = car.steering.max_rate * dt
        rows += [(n1.delta - n0.delta - rate, -math.inf, 0.0),
                 (n0.delta - n1.delta - rate, -math.inf, 0.0)]
        rows += self._differential_rows(car, seg, mg)
        if self.brake_max_force is not None:
            rows.append(((seg.fb - car.brake_max_force) / mg, -math.inf, 0.0))
        return rows

    def _slip_rows(self, car, seg, mid, mg) -> list:
        """A combined-slip car's wheel rows: each wheel's tyre force equals what the driveline
        and the brakes give it, (Fx + brake) (1 + kappa) = drive (the drive's power T omega
        with omega R = v (1 + kappa): the driveline's force fd, whose power fd v the
        powertrain's rows bound, is the tyre's force times 1 + kappa; a brake torque is the
        tyre's force), and each wheel's combined slip on the rising branch, rho <= rho* of the
        larger of its Q (beyond it both forces fall)."""
        import casadi as ca

        drive, brake = self._wheel_drive_brake(car, seg.fd, seg.fb, seg.own)
        rows = []
        for k in range(4):
            fxt, kappa = mid["fx"][k], mid["kappa"][k]
            rows.append((((fxt + brake[k]) * (1.0 + kappa) - drive[k]) / mg, 0.0, 0.0))
        for k in range(4):
            tyre = car.slip_front if k < 2 else car.slip_rear
            peak = ca.fmax(tyre.peak_rho(tyre.qx), tyre.peak_rho(tyre.qy))
            rows.append((mid["rho"][k] / peak, -math.inf, 1.0))
        return rows

    def _differential_rows(self, car, seg, mg) -> list:
        """A limited-slip differential's bound on each driven axle's left-minus-right drive
        force dd, as two rows; none for open (no dd) and locked (dd free)."""
        if self.differential != "limited_slip":
            return []
        rows = []
        share = seg.fd / len(self._driven_axles)
        for axle in self._driven_axles:
            dd = seg.own[f"dd_{axle}"]
            if self.bias_ratio is not None:
                tbr = car.bias_ratio
                lim = (tbr - 1.0) / (tbr + 1.0) * share
            else:
                lim = car.locking_force
            rows += [((dd - lim) / mg, -math.inf, 0.0), ((-dd - lim) / mg, -math.inf, 0.0)]
        return rows

    def ocp_objective_terms(self, car, seg, line):
        """Three small regularisations. The midpoint rule sees the nodes' steer angle and
        lateral acceleration through their means only, which leaves an alternating mode of
        each free (the node ay's, through the free line's trapezoidal heading, even pays:
        Berlin 0.4 % faster with ay zigzagging by 60 m/s^2 between nodes): STEER_REG
        ((delta1 - delta0) / 0.1)^2 and AY_REG ((ay1 - ay0) / g)^2 pick the smooth ones
        (AY_REG 0.1 against 0.01 changes Berlin's lap by 8e-5 and ends the zigzag). And
        OVERLAP_REG fd fb / (m g)^2 for driving and braking at once: where that changes
        nothing an interior-point solver returns the middle of the tie, fd and fb both large
        (burning energy in the brakes); where it helps (a yaw moment from braking while
        driving) it stays, at a small price."""
        mg2 = seg.mg * seg.mg
        out = STEER_REG * ((seg.node1.delta - seg.node0.delta) / SCALES["delta"]) ** 2 + \
            OVERLAP_REG * seg.fd * seg.fb / mg2
        if line == "free":  # (the fixed line's ay = v^2 kappa is no free variable)
            out = out + AY_REG * ((seg.node1.ay - seg.node0.ay) / G) ** 2
        return out

    def ocp_channels(self, car, seg, line) -> dict:
        """Per-segment channels of an optimal lap, at the segment's midpoint: sideslip
        beta_rad, yaw rate r_radps, steer angle delta_rad, the tyres' cornering drag
        tyre_drag_N = fd - fb - F_t [N] (the work the energy functional adds as its "tyre"
        term), the front and rear slip angles (mean of an axle's wheels) and each wheel's
        friction usage; with combined-slip tyres each wheel's slip ratio kappa_fl ... and
        slip_drag_N [N], the part of tyre_drag_N the driven wheels' slip takes (the energy's
        "tyre slip")."""
        mid = self._midpoint(car, seg, line)
        out = {"beta_rad": mid["beta"], "r_radps": mid["r"], "delta_rad": mid["delta"],
               "tyre_drag_N": seg.fd - seg.fb - mid["ft"],
               "alpha_front_rad": 0.5 * (mid["alpha"][0] + mid["alpha"][1]),
               "alpha_rear_rad": 0.5 * (mid["alpha"][2] + mid["alpha"][3])}
        for k, pos in enumerate(WHEEL_NAMES):
            capx = mid["capx"][k]
            out[f"usage_{pos}"] = (mid["fx"][k] / capx) ** 2 + mid["s"][k] ** 2
            if self._combined:
                out[f"kappa_{pos}"] = mid["kappa"][k]
        if self._combined:  # the drive's slip: drive - (Fx + brake) = drive kappa / (1 + kappa)
            drive, _ = self._wheel_drive_brake(car, seg.fd, seg.fb, seg.own)
            out["slip_drag_N"] = sum(d * kap / (1.0 + kap) for d, kap in zip(drive, mid["kappa"]))
        return out

    # ------------------------------------------------------------------ bounds and guess
    def ocp_node_bounds(self, line, kappa, start=None, road=None) -> dict:
        """Bounds (lower, upper), SI units: v up to the speed cap; a free line's |ay| <= the
        quasi-static car's ``ay_bound``; |beta| <= BETA_MAX, |r| <= YAW_RATE_MAX, |delta| <=
        steering.max_angle; kb in [0, 1]; dd free (its rows bound a limited-slip one); the
        same on a 3D road (``road``)."""
        out = {"v": (0.0, self.speed_cap), "beta": (-BETA_MAX, BETA_MAX),
               "r": (-YAW_RATE_MAX, YAW_RATE_MAX),
               "delta": (-self.steering.max_angle, self.steering.max_angle)}
        if line == "free":
            out["ay"] = (-self.quasi_static.ay_bound, self.quasi_static.ay_bound)
        if self._ideal_brakes:
            out["kb"] = (0.0, 1.0)
        if self._combined:  # (the rising-branch rows bound them tighter)
            out.update({k: (-0.5, 0.5) for k in KAPPA})
        return out

    def ocp_node_guess(self, lap, v, ay, grips=None, gz=G, ay_path=None) -> dict:
        """The warm start's states from a lap's speeds v [m/s] and lateral accelerations ay
        [m/s^2] at the nodes: the steady-state yaw rate r = ay / v; each axle's lateral force
        from the yaw balance (m ay b / L front, m ay a / L rear) and its slip angle from the
        Magic Formula inverted on its rising branch at the wheels' loads; then beta = b r / v -
        alpha_rear and delta = alpha_front + beta + a r / v (the bicycle's kinematics). kb: the
        static front weight share. ``grips`` (of a QSS lap's tables) are not the dynamic car's
        variables: unused.

        On a 3D road ay is the tyres' lateral acceleration ay_tyre (the axles' forces) and
        ``ay_path`` the path's own (the course turns at ay_path / v, so r = ay_path / v: the
        sideslip row's steady state; ay_tyre / v would put it out by dt gy / v per segment),
        and the loads are those of the apparent vertical acceleration gz [m/s^2] per node,
        held at GZ_GUESS_FLOOR or more where it is lower: over a crest at speed gz (without
        the downforce) may reach 0 or below, where the lateral limit of the car at that load
        (``at_load``, a car of mass m gz / g) is meaningless and the guess's yaw rate, sideslip
        and steer angle were at their bounds (Catalunya 3D's crest at 3.4 km, the F1 car at
        90 m/s: 128 IPOPT iterations from there, 63 with the floor and the path's yaw rate, 39
        with ``olap.ocp.ipopt.ROAD_IPOPT`` too; bench/bench_f1.py, docs/performance.md)."""
        v = np.maximum(np.asarray(v, float), 1.0)
        ay = np.asarray(ay, float)
        ch = self.chassis
        lim = self.quasi_static.lateral_limit(v)
        if gz is not G:  # at each node's load (the car of mass m gz / g: ``at_load``)
            gz = np.maximum(np.asarray(gz, float), GZ_GUESS_FLOOR)
            lim = self.quasi_static.at_load(gz).lateral_limit(v) * gz / G
        ay = np.clip(ay, -lim, lim)
        r = ay / v if ay_path is None else np.asarray(ay_path, float) / v
        zf, zr = self.axle_loads(v, 0.0, gz)
        df, dr = self.lateral_transfer(ay)
        dfront = cap_y(self.tyre_front, 0.5 * zf - df) + cap_y(self.tyre_front, 0.5 * zf + df)
        drear = cap_y(self.tyre_rear, 0.5 * zr - dr) + cap_y(self.tyre_rear, 0.5 * zr + dr)
        L = ch.wheelbase
        alpha_f = self.mf_front.slip_of(self.mass * ay * ch.b / L / dfront * 0.999)
        alpha_r = self.mf_rear.slip_of(self.mass * ay * ch.a / L / drear * 0.999)
        beta = ch.b * r / v - alpha_r
        delta = alpha_f + beta + ch.a * r / v
        out = {"beta": np.clip(beta, -BETA_MAX, BETA_MAX), "r": r,
               "delta": np.clip(delta, -self.steering.max_angle, self.steering.max_angle)}
        if self._ideal_brakes:
            out["kb"] = ch.front_weight_fraction
        if self._combined:
            out.update({k: 0.0 for k in KAPPA})
        return out

    def ocp_failure_hint(self, track, line):
        """On the fixed line: the centre line's tightest radius R where its kinematic steer
        angle atan(L / R) exceeds the steering's lock (the car cannot follow that line), else
        None."""
        if line != "fixed":
            return None
        k = np.abs(np.asarray(track.kappa, float))
        i = int(np.argmax(k))
        need = math.atan(self.chassis.wheelbase * k[i])
        if need <= self.steering.max_angle:
            return None
        return (f"the centre line's tightest radius, {1 / k[i]:.1f} m at s = {track.s[i]:.0f} "
                f"m, needs a steer angle of ~{need:.2f} rad (atan(L / R)), beyond "
                f"steering.max_angle = {self.steering.max_angle:g} rad: drive the free line")

    def ocp_warm_start_from(self, line) -> tuple:
        """Which lap an OCP of this car starts from by default, for the OCP to solve
        (``olap.ocp.lap_ocp.default_warm_start``): ("ocp", the quasi-static twin), the twin's
        optimal lap on the same line (from its own default, its QSS lap), so that the dynamic
        OCP starts near its optimum; the twin's own default if that solve fails."""
        return "ocp", self.quasi_static
