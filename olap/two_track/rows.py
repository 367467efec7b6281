"""The OCP's view of the two-track envelope: closed-form constraint rows, each <= 0, that hold
exactly where a drive and a braking force are within the envelope (docs/two_track.md, "The
OCP's rows"), and the facts about a car that decide which rows it needs. A mixin of
``TwoTrackVehicle``: the methods use its loads (``axle_loads``, ``lateral_transfer``), its
braking model (``_brake_axles``) and its envelope grid."""
from __future__ import annotations

from functools import cached_property

import numpy as np

from ..errors import VehicleError
from ..vehicle import G
from .wheels import _mu_x, _mu_y, _wheel_coeffs

LIFT_MARGIN = 0.98  # slides_before_lift: an axle's grip at zero inner load below 98 % of need
AY_BOUND = 1.5  # the free line's |ay| bound, x the largest lateral limit
INNER_SMOOTH = 1e-4  # |d| ~ sqrt(d^2 + e^2) - e, e = INNER_SMOOTH m g: the OCP's inner wheel
#                      load is smooth where ay changes sign (~1 N, ay ~ 0.01 m/s^2 for a race car)


class EnvelopeRows:
    """``envelope_rows`` and its helpers, mixed into ``TwoTrackVehicle``."""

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
        the inner-wheel load rows. Arithmetic only (numpy or CasADi)."""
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
