"""The two-track envelope tabulated on a (v, s) grid, s = |ay| / ay_max(v), with smooth CasADi
B-splines of q = (F / Fz(v))^2 for plots and for a differentiable g-g-v surface of one's own
(docs/two_track.md, "The B-spline envelope"). The solvers do not use it: the OCP has the
closed-form rows (``rows``), the QSS its tables of the exact force solve (``olap.qss.tables``)."""
from __future__ import annotations

import time as _time
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from ...errors import VehicleError
from ..base import G
from .solve import SOLVE_MODULES, first_crossing, max_force

NV, NS = 30, 40  # default envelope grid: speeds x normalised lateral accelerations
LAT_REFINE = 8  # the 1-D lateral limit spline has LAT_REFINE x finer speed steps
S_POWER = 2.0  # the s grid clusters at the lateral limit: s = 1 - (1 - t)^S_POWER, t uniform
AY_SMOOTH = 1e-2  # m/s^2: |ay| ~ sqrt(ay^2 + d^2) in the CasADi expressions (smooth at 0;
#                   off by d^2 / (2 |ay|), i.e. < 1e-4 m/s^2 from |ay| = 0.5 m/s^2 up)


def s_of_t(t):
    """Grid coordinate t in [0, 1] (uniform) -> s = |ay| / ay_max in [0, 1], clustered at s = 1
    where the limiting axle and the driven/braked wheels change (kinks in the envelope)."""
    return 1.0 - (1.0 - np.asarray(t, dtype=float)) ** S_POWER


@dataclass(frozen=True, eq=False)
class Envelope:
    """The quasi-steady-state envelope of a two-track car (docs/two_track.md).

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
        return first_crossing(kappa, self.ay_limit, np.append(self.v_lat[self.v_lat < cap], cap))


def build_envelope(car, nv: int = NV, ns: int = NS, v_max: float | None = None) -> Envelope:
    """Solve the envelope of a ``TwoTrackVehicle`` ``car`` on an nv x ns grid (speeds 0 ..
    v_max, default 1.05 x the speed cap, so that bounds on the speed stay inside the
    splines)."""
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
    fd = max_force(car, V, AY, 1.0)
    fb = max_force(car, V, AY, -1.0)
    v_lat = np.linspace(0.0, v_max, LAT_REFINE * (nv - 1) + 1)
    return Envelope(v_grid=v, s_grid=s, ay_max=aymax, fx_drive_max=fd, fx_brake_max=fb,
                    v_lat=v_lat, ay_lat=car.lateral_limit(v_lat), weight=float(car.mass * G),
                    k_aero=float(0.5 * car.aero.rho * car.aero.cla),
                    build_time=_time.perf_counter() - t0)


# what the envelope's arrays depend on besides the car and the grid (its disk cache's key)
ENVELOPE_MODULES = ("olap.vehicle.two_track.envelope",) + SOLVE_MODULES
_ARRAYS = ("v_grid", "s_grid", "ay_max", "fx_drive_max", "fx_brake_max", "v_lat", "ay_lat",
           "weight", "k_aero")


@lru_cache(maxsize=32)
def cached_envelope(car, nv, ns):
    """``build_envelope(car, nv, ns)`` once: in the process by the car, and on disk
    (``olap.util.diskcache``) by a hash of the car's figures, the grid and the code of
    ENVELOPE_MODULES. A fresh process's first two-track OCP asks for it (its structure,
    ``inner_wheel_limits``): 70 ms to solve on the LMP3, ~1 ms to read."""
    from ...util import diskcache

    key = diskcache.key("two_track.envelope", car, int(nv), int(ns),
                     diskcache.source_digest(*ENVELOPE_MODULES))

    def compute():
        env = build_envelope(car, nv, ns)
        return {n: np.asarray(getattr(env, n), dtype=float) for n in _ARRAYS}

    a = diskcache.cached("envelope", key, _ARRAYS, compute)
    return Envelope(**{n: np.ascontiguousarray(a[n]) for n in _ARRAYS[:-2]},
                    weight=float(a["weight"]), k_aero=float(a["k_aero"]))
