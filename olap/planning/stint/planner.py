"""Energy planning over a stint or a race: per-lap budgets from one energy allowance.

The problem (``docs/stint.md`` has the derivation). N laps k = 0 .. N-1 of one closed track;
lap k is driven by the car after k laps:

    m_k = m_0 - c sum_{j<k} E_j       c = rho_fuel / e_fuel [kg/J] (ICE: the fuel burnt off;
                                      rho_fuel [kg/L], e_fuel the fuel's energy [J/L]; 0 for a
                                      battery)
    lambda_k = lambda_0 (1 - d)^k     grip decay d per lap on every lambda_mux, lambda_muy

A lap is *free* (its store-energy budget E_k is planned) or *capped*: a fixed lap time (a
safety car: the minimum-energy lap within that time, ``olap.ocp.budget.minimum_energy``) or a
speed cap over a stretch of the lap (pit lane, slow zone: the minimum-time lap under it). A
capped lap consumes what it needs, C_k(m_k). With A the allowance [J]:

    minimise  sum_k T_k(E_k; m_k, lambda_k)  subject to  sum_free E_k + sum_capped C_k <= A

T_k(E) is lap k's minimum time within the budget E (its Pareto curve, ``olap.planning``) and
g_k = -dT_k/dE >= 0 its marginal value of energy: the multiplier of the lap's budget bound.

Optimality (KKT, with the mass a state of the stint and p_k its adjoint, the time that one kg
less from lap k on saves):

    g_k + c p_(k+1) = nu          every free lap on a budget (the marginal value, equal)
    g_k = 0, c p_(k+1) >= nu      a free lap flat out
    p_k = a_k + (1 - c b_k) p_(k+1),  p_N = 0,
    a_k = dT_k/dm + nu b_k,  b_k = dE_k/dm (0 on a budget; a flat-out or capped lap's own)

nu [s/J] is the common multiplier of the allowance; c p_(k+1) is the *mass credit* of lap k:
fuel burnt on lap k lightens every later lap, so early laps are worth a little more energy.
Without fuel burn-off (c = 0) the condition is the plain one, g_k = nu on every free lap.

The solution (``stint``):

1. capped laps are solved at the predicted masses (their energy and, on an ICE car, its mass
   derivative);
2. a few *anchor* car states (the first, middle and last free laps: ``anchors``) get a Pareto
   curve each: the flat-out lap, then budgets around the expected share, warm-started one from
   the other on one built NLP (mass and grip are NLP parameters), with d/dm of the time and
   energy by a finite difference on an ICE car. Lap k's curve is interpolated between its
   anchors in the lap index, as the marginal value against the budget's fraction of the lap's
   flat-out energy (whose mass dependence is kept);
3. the allocation: a monotone 1-D search (bisection) on nu, each lap's budget the inverse of
   its marginal curve at nu - c p_(k+1); iterated with the masses it implies until they are a
   fixed point (``Stint.history``: the largest mass change per iteration, kg);
4. every lap is solved exactly, in order, at the mass left by the exact energies of the laps
   before it (the small differences to the plan are shared over the budgets still to come, so
   that the allowance is met), and reported with its own multiplier. The spread of those
   multipliers (``Stint.marginal_spread``) is a diagnostic, not a target: the discrete front
   is piecewise smooth, its multiplier a subgradient that scatters by a few per cent on a
   coarse mesh (``docs/stint.md``), so the budgets are not chased after it.

Baselines (``compare=True``), solved exactly the same way:

* ``equal``: the same budget on every free lap, (A - capped) / n_free; a lap that needs less
  leaves the rest unused;
* ``flat_out``: flat out as long as the energy left covers the lap and, for every later lap, its
  minimum energy (the least energy that finishes the lap within ``MIN_ENERGY_TIME_FACTOR`` x its
  flat-out time, olap's minimum-energy lap); the lap that cannot gets what is left above that
  reserve, every later lap then runs its minimum-energy lap and the last free lap the rest. If
  the allowance cannot even cover that, the strategy is reported infeasible.

Every lap is a flying lap of the closed track (periodic; the first lap's standing start and
the pit stop's stationary time are not modelled). Lift-and-coast distance: the length of the
segments where both the drive and the brake force are below ``COAST_FORCE`` x m g.
Energies are store energy (``olap.lap.energy.store_energy``): fuel for an ICE, battery (net of
regeneration) for an electric car; J inside, kWh and litres at the edges.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, replace

import numpy as np

from ...errors import InfeasibleError, ProblemError, SolverError
from ...lap.energy import KWH, energy
from ...ocp import LapOCP
from ...ocp.budget import MIN_ENERGY_TIME_FACTOR
from .output import Stint, StintLap, Strategy, coast_distance
from .settings import GRIP_PARAMETERS, StintSpec, make_spec

DEFAULT_ANCHORS = 3  # car states with a Pareto curve of their own (first, middle, last free lap)
SAMPLE_STEP = 0.02  # spacing of a curve's budgets, as fractions of the flat-out lap's energy
SAMPLE_OFFSETS = (2, 1, 0, -1, -2)  # budgets at f0 + SAMPLE_STEP x these (f0 the equal share)
MASS_STEP = 0.005  # relative mass step of the finite differences d/dm (ICE only)
NEAR_IPOPT = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}  # IPOPT from the
#   solution of a nearby problem: on Estoril's LMP3 (ds = 5 m) the next lap of a stint (-1.2 kg,
#   -0.1 % budget) took 16 iterations against 36, a 12 kg step 23 against 56; a 2 % budget step
#   took more (54 against 47), so the budget sweeps of a curve keep IPOPT's defaults
FIXED_POINT_TOL = 1e-6  # kg: the allocation and the masses agree to this
MAX_FIXED_POINT = 50
EXPECTED_SAVING = 0.25  # below 1 - 2 x this of the flat-out energy, the minimum-energy lap is
#                        solved before the curves (an infeasible budget fails slowly)
NONBINDING_MARGIN = 0.01  # an allowance above (1 + this) x the flat-out stint's energy needs
#                          no curves (every lap flat out; the exact laps' energy is within it)
ENERGY_TOL = 1e-3  # a stint may exceed its allowance by this fraction (IPOPT's tolerances)


# ============================================================================ the model
@dataclass
class _Anchor:
    """A car state with a Pareto curve: lap index k, mass, car, the flat-out lap (E, T) and
    budget samples {fraction: (E, T, g, lap)}, with d/dm of the flat-out time and energy and of
    the time at a budget (ICE; 0 otherwise)."""

    k: int
    mass: float
    car: object
    free: object
    e_free: float
    t_free: float
    samples: dict = field(default_factory=dict)
    dtdm_free: float = 0.0
    dedm_free: float = 0.0
    dtdm_budget: float = 0.0
    e_min: float | None = None
    min_lap: object = None

    def fractions_and_g(self):
        """(x ascending, g) of the curve: budget fractions of the flat-out energy, with
        (1, 0); g made non-increasing in x (a convex front; IPOPT's round-off aside)."""
        items = sorted((e / self.e_free, g) for e, _, g, _ in self.samples.values())
        x = np.array([f for f, _ in items] + [1.0])
        g = np.array([max(v, 0.0) for _, v in items] + [0.0])
        g = np.maximum.accumulate(g[::-1])[::-1]
        return x, g

    def nearest_sample(self, f):
        if not self.samples:
            return self.free
        key = min(self.samples, key=lambda q: abs(q - f))
        return self.samples[key][3]


def _curve_at(x, g, f):
    """g at fractions f of an anchor's curve (x ascending ending at 1): linear in between, 0 at
    and above 1, extrapolated with the first segment's slope below x[0]."""
    f = np.asarray(f, float)
    out = np.interp(f, x, g)
    if len(x) >= 2:
        slope = (g[1] - g[0]) / (x[1] - x[0])
        out = np.where(f < x[0], g[0] + slope * (f - x[0]), out)
    return np.where(f >= 1.0, 0.0, out)


@dataclass
class _LapModel:
    """A free lap's interpolated curve: budgets E (ascending, the last the flat-out energy) and
    marginal values g (non-increasing), and the derivatives in mass."""

    E: np.ndarray
    g: np.ndarray
    e_free: float
    t_free: float
    dtdm_free: float
    dedm_free: float
    dtdm_budget: float
    e_min: float | None

    def budget_at(self, target):
        """The budget where g = target [s/J]: flat out (e_free) for target <= 0; below the
        lowest sample on the first segment's line."""
        if target <= 0.0:
            return self.e_free
        E, g = self.E, self.g
        if target <= g[0]:
            return float(np.interp(target, g[::-1], E[::-1]))
        slope = (g[1] - g[0]) / (E[1] - E[0]) if len(E) > 1 and E[1] != E[0] else -1.0
        if not slope < 0:
            slope = -g[0] / E[0] if g[0] > 0 else -1.0 / E[-1]
        return float(max(E[0] + (target - g[0]) / slope, 1e-9 * self.e_free))


def speed_cap_profile(track, cap, start, end) -> np.ndarray:
    """The speed cap [m/s] at each point of ``track.s``: ``cap`` from ``start`` to ``end`` [m],
    none (``np.inf``) elsewhere (``LapOCP``'s ``speed_cap``)."""
    s = track.s
    return np.where((s >= start - 1e-9) & (s <= end + 1e-9), float(cap), np.inf)


# ============================================================================ the planner
class _Planner:
    """The solves of one stint (its OCPs, car states, counters); internal to ``stint``."""

    def __init__(self, track, vehicle, spec: StintSpec, line, regularisation, ipopt, retry,
                 anchors, progress):
        if not track.closed:
            raise ProblemError(f"stint: {track.name} is an open sprint; a stint drives laps of "
                               f"a closed circuit")
        self.track, self.vehicle, self.spec = track, vehicle, spec
        self.N = spec.laps
        self.kw = dict(line=line, regularisation=regularisation)
        self.ipopt, self.retry = dict(ipopt or {}), retry
        self.n_anchors = anchors
        self.say = progress or (lambda text: None)
        self.solves = 0
        pt = vehicle.powertrain
        self.burns = pt.kind == "ice" and spec.fuel_density > 0
        self.c = spec.fuel_density / (pt.fuel_energy_density * KWH) if self.burns else 0.0
        self.grip_names = [n for n in vehicle.parameter_names()
                           if n.rsplit(".", 1)[-1] in GRIP_PARAMETERS]
        if spec.grip_decay > 0 and not self.grip_names:
            raise ProblemError(f"grip_decay: {vehicle.name} has no grip factors "
                               f"({', '.join(GRIP_PARAMETERS)}) to decay")
        self.grip0 = {n: float(vehicle.get(n)) for n in self.grip_names}
        self.m0 = float(vehicle.mass)
        self.capped = spec.capped_by_lap()
        for c in spec.capped:
            if c.speed_cap is not None and c.start >= track.length:
                raise ProblemError(f"capped laps {list(c.laps)}: a speed cap from "
                                   f"{c.start:g} m is beyond the lap ({track.length:.0f} m)")
        self.free = [k for k in range(self.N) if k not in self.capped]
        self.budget_ocp = LapOCP(track, vehicle, planning="budget", **self.kw)
        self._min_ocp = None
        self._cap_ocp = {}

    # ------------------------------------------------------------------ car states
    def grip(self, k) -> float:
        return (1.0 - self.spec.grip_decay) ** k

    def car(self, k, mass):
        vals = {"mass": float(mass)}
        f = self.grip(k)
        if f != 1.0:
            vals.update({n: v * f for n, v in self.grip0.items()})
        return self.vehicle.with_params(vals)

    def masses(self, E) -> np.ndarray:
        """m_k at the start of each lap for lap energies E [J] (ICE: fuel burnt off)."""
        burnt = np.concatenate([[0.0], np.cumsum(E)[:-1]]) * self.c
        return self.m0 - burnt

    # ------------------------------------------------------------------ solves
    def _solve(self, ocp, car, warm, near, retry=None, **limit):
        """One OCP solve. ``near``: the warm start is a solution of a nearby problem (the lap
        before, a small mass step, the same budget on a nearby car): IPOPT starts with a small
        barrier and bound push (NEAR_IPOPT, under the user's options), and on a failure once
        more with the user's options alone. ``retry``: the OCP's retry policy (default: the
        stint's)."""
        retry = self.retry if retry is None else retry
        opts = dict(NEAR_IPOPT, **self.ipopt) if near else self.ipopt
        lap = ocp.solve(car, warm_start=warm, ipopt=opts, retry=retry, **limit)
        self.solves += 1
        if near and not lap.success:
            lap = ocp.solve(car, warm_start=warm, ipopt=self.ipopt, retry=retry, **limit)
            self.solves += 1
        return lap

    def free_lap(self, car, warm, near=False):
        return self._solve(self.budget_ocp, car, warm, near)

    def budget_lap(self, car, budget, warm, near=False, retry=None):
        return self._solve(self.budget_ocp, car, warm, near, retry, energy_budget=budget)

    def min_energy_lap(self, car, cap, warm, near=False):
        if self._min_ocp is None:
            self._min_ocp = LapOCP(self.track, self.vehicle, planning="min_energy", **self.kw)
        return self._solve(self._min_ocp, car, warm, near, time_cap=cap)

    def capped_lap(self, k, car, warm, near=False):
        c = self.capped[k]
        if c.time is not None:
            return self.min_energy_lap(car, c.time, warm, near)
        key = (c.speed_cap, c.start, c.end)
        if key not in self._cap_ocp:
            # the minimum-time problem (built for planning, no budget: the lap's energy is its
            # own) under the cap
            self._cap_ocp[key] = LapOCP(self.track, self.vehicle, planning="budget",
                                        speed_cap=speed_cap_profile(self.track, *key), **self.kw)
        return self._solve(self._cap_ocp[key], car, warm, near)

    def _failed(self, lap, what):
        raise SolverError(f"{what} did not converge: {lap.message}")

    # ------------------------------------------------------------------ the stint's laps
    def stint_lap(self, k, car, lap, budget, credit=0.0) -> StintLap:
        e = energy(lap, car)
        kind = self.capped[k].kind if k in self.capped else "free"
        g = None
        if kind == "free":
            g = max(-float(lap.info.get("dT_dE", 0.0) or 0.0), 0.0) if budget is not None \
                else 0.0
        return StintLap(number=k + 1, kind=kind, mass=float(car.mass), grip=self.grip(k),
                        budget=budget, energy=e.store, fuel_litres=e.fuel_litres,
                        time=lap.time, marginal=g, credit=float(credit),
                        coast=coast_distance(lap),
                        regen=e.regen, lap=lap)

    # ------------------------------------------------------------------ 1. capped laps
    def solve_capped(self, masses, warm):
        """{k: (E, lap, dE/dm, dT/dm)} of the capped laps at ``masses``."""
        out = {}
        for k in sorted(self.capped):
            c = self.capped[k]
            car = self.car(k, masses[k])
            if c.time is not None and c.time < warm.time * (1 - 1e-9):
                raise ProblemError(f"lap {k + 1}: fixed time {c.time:g} s is faster than the "
                                   f"car's flat-out lap ({warm.time:.3f} s); allowed: at least "
                                   f"that")
            lap = self.capped_lap(k, car, warm)
            if not lap.success:
                hint = "" if c.time is None else \
                    f" (is {c.time:g} s within what lap {k + 1}'s car can do?)"
                self._failed(lap, f"capped lap {k + 1} ({c.describe()}){hint}")
            e = energy(lap, car).store
            dedm = dtdm = 0.0
            if self.burns:
                h = MASS_STEP * car.mass
                car2 = self.car(k, masses[k] + h)
                lap2 = self.capped_lap(k, car2, lap, near=True)
                if lap2.success:
                    dedm = (energy(lap2, car2).store - e) / h
                    dtdm = (lap2.time - lap.time) / h
            out[k] = (e, lap, dedm, dtdm, float(masses[k]))
            self.say(f"  capped lap {k + 1} ({c.describe()}): {lap.time:.3f} s, "
                     f"{e / KWH:.4f} kWh")
        return out

    # ------------------------------------------------------------------ 2. anchors
    def anchor_laps(self, masses) -> list:
        """The free laps whose car states get a curve: one if all free laps' states are equal,
        else the first, the last and evenly between (``anchors``)."""
        F = self.free
        same = all(abs(masses[k] - masses[F[0]]) < 1e-9 and self.grip(k) == self.grip(F[0])
                   for k in F)
        n = 1 if same else min(self.n_anchors, len(F))
        if n == 1:
            return [F[0]]
        return sorted({F[round(i * (len(F) - 1) / (n - 1))] for i in range(n)})

    def build_anchor(self, k, mass, warm, near=False) -> _Anchor:
        """The anchor of lap k's car at ``mass``: its flat-out lap (from ``warm``; ``near``: a
        nearby car's flat-out lap) and, on an ICE car, d/dm of its time and energy."""
        car = self.car(k, mass)
        free = self.free_lap(car, warm, near)
        if not free.success:
            self._failed(free, f"the flat-out lap of lap {k + 1}'s car ({mass:.1f} kg)")
        a = _Anchor(k=k, mass=float(mass), car=car, free=free, e_free=energy(free, car).store,
                    t_free=free.time)
        if self.burns:
            h = MASS_STEP * mass
            car2 = self.car(k, mass + h)
            lap2 = self.free_lap(car2, free, near=True)
            if lap2.success:
                a.dtdm_free = (lap2.time - free.time) / h
                a.dedm_free = (energy(lap2, car2).store - a.e_free) / h
        self.say(f"  car of lap {k + 1} ({mass:.1f} kg, grip {100 * self.grip(k):.2f} %): "
                 f"flat out {free.time:.3f} s, {a.e_free / KWH:.4f} kWh")
        return a

    def sample(self, a: _Anchor, fractions, mass_derivative=False, like=None):
        """Budget solves of anchor ``a`` at ``fractions`` of its flat-out energy, in descending
        order, each warm-started from the nearest solved one above it, or (``like``: another
        anchor) from that anchor's solve at the same fraction."""
        for f in sorted(fractions, reverse=True):
            if any(abs(f - q) < 1e-6 for q in a.samples):
                continue
            above = [q for q in a.samples if q > f]
            twin = None if like is None else like.samples.get(f)
            warm = twin[3] if twin else a.samples[min(above)][3] if above else a.free
            budget = f * a.e_free
            # first without the retry: a budget below the minimum energy is told apart by the
            # minimum-energy lap (as olap.ocp.budget.solve_with_budget does)
            lap = self.budget_lap(a.car, budget, warm, near=twin is not None, retry=False)
            if not lap.success:
                self.check_feasible(a, budget)
                lap = self.budget_lap(a.car, budget, warm)
                if not lap.success:
                    self._failed(lap, f"the budget {budget / KWH:.4f} kWh on lap {a.k + 1}'s car")
            g = max(-float(lap.info.get("dT_dE", 0.0)), 0.0)
            a.samples[f] = (budget, lap.time, g, lap)
        if mass_derivative and self.burns and a.samples:
            f0 = sorted(a.samples)[len(a.samples) // 2]
            budget, t, _, lap = a.samples[f0]
            h = MASS_STEP * a.mass
            car2 = self.car(a.k, a.mass + h)
            lap2 = self.budget_lap(car2, budget, lap, near=True)
            if lap2.success:
                a.dtdm_budget = (lap2.time - t) / h

    def check_feasible(self, a, budget):
        """``InfeasibleError`` if ``budget`` [J] is below the minimum energy of anchor ``a``'s
        car (the least energy that finishes a lap within MIN_ENERGY_TIME_FACTOR x its flat-out
        time, olap's minimum-energy lap)."""
        if a.min_lap is None:
            a.min_lap = self.min_energy_lap(a.car, MIN_ENERGY_TIME_FACTOR * a.t_free, a.free)
        low = a.min_lap
        if low.success:
            e_min = energy(low, a.car).store
            if budget < e_min * (1 + 1e-3):
                n = len(self.free)
                raise InfeasibleError(
                    f"the allowance {self.spec.allowance / KWH:.3f} kWh is too small: lap "
                    f"{a.k + 1}'s car would get {budget / KWH:.4f} kWh, below the "
                    f"{e_min / KWH:.4f} kWh it needs to finish a lap within "
                    f"{MIN_ENERGY_TIME_FACTOR:g} x its flat-out time ({n} free laps need about "
                    f"{n * e_min / KWH:.2f} kWh at least)")

    def lap_models(self, anchors, masses) -> dict:
        """{k: _LapModel} of the free laps, interpolated between their anchors in the lap index
        (the marginal value against the fraction of the lap's flat-out energy; the flat-out
        energy corrected for the lap's mass against the anchors' by dE/dm)."""
        ks = [a.k for a in anchors]
        curves = [a.fractions_and_g() for a in anchors]
        out = {}
        for k in self.free:
            j = int(np.clip(np.searchsorted(ks, k, side="right") - 1, 0, len(ks) - 1))
            j2 = min(j + 1, len(ks) - 1)
            w = 0.0 if j2 == j else (k - ks[j]) / (ks[j2] - ks[j])
            w = float(np.clip(w, 0.0, 1.0))
            a, b = anchors[j], anchors[j2]

            def mix(name):
                return (1 - w) * getattr(a, name) + w * getattr(b, name)

            x = np.unique(np.concatenate([curves[j][0], curves[j2][0]]))
            g = (1 - w) * _curve_at(*curves[j], x) + w * _curve_at(*curves[j2], x)
            g = np.maximum.accumulate(np.maximum(g, 0.0)[::-1])[::-1]
            e_free = mix("e_free") + mix("dedm_free") * (masses[k] - mix("mass"))
            e_min = None if a.e_min is None or b.e_min is None else mix("e_min")
            out[k] = _LapModel(E=x * e_free, g=g, e_free=e_free, t_free=mix("t_free"),
                               dtdm_free=mix("dtdm_free"), dedm_free=mix("dedm_free"),
                               dtdm_budget=mix("dtdm_budget"), e_min=e_min)
        return out

    # ------------------------------------------------------------------ 3. allocation
    def allocate(self, models, capped, nu):
        """Budgets {k: E or None (flat out)}, lap energies E_k and credits c p_(k+1) for the
        multiplier ``nu`` [s/J], by the backward recursion of the adjoint p."""
        E = np.zeros(self.N)
        credit = np.zeros(self.N)
        budgets = {}
        p = 0.0
        for k in reversed(range(self.N)):
            credit[k] = self.c * p
            if k in capped:
                e, _, dedm, dtdm, _ = capped[k]
                E[k] = e
                a_k, b_k = dtdm + nu * dedm, dedm
            else:
                m = models[k]
                target = nu - credit[k]
                if target <= 0.0:
                    E[k], budgets[k] = m.e_free, None
                    a_k, b_k = m.dtdm_free + nu * m.dedm_free, m.dedm_free
                else:
                    E[k] = budgets[k] = m.budget_at(target)
                    a_k, b_k = m.dtdm_budget, 0.0
            p = a_k + (1.0 - self.c * b_k) * p
        return budgets, E, credit

    def solve_nu(self, models, capped):
        """nu with sum E_k(nu) = A (0 when the flat-out stint fits), by bisection: each E_k is
        non-increasing in nu."""
        A = self.spec.allowance
        budgets, E, credit = self.allocate(models, capped, 0.0)
        if E.sum() <= A:
            return 0.0, budgets, E, credit
        hi = max(float(m.g[0]) for m in models.values()) or 1e-6 / KWH
        for _ in range(200):
            if self.allocate(models, capped, hi)[1].sum() < A:
                break
            hi *= 2.0
        lo = 0.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if self.allocate(models, capped, mid)[1].sum() > A:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-12 * hi:
                break
        budgets, E, credit = self.allocate(models, capped, hi)
        return hi, budgets, E, credit

    def fixed_point(self, anchors, capped, E):
        """The allocation and the masses it implies, iterated to a fixed point. Returns (nu,
        budgets, E, credit, masses, models, history: the largest mass change per iteration)."""
        history = []
        masses = self.masses(E)
        for _ in range(MAX_FIXED_POINT):
            models = self.lap_models(anchors, masses)
            cap = {k: (e + dedm * (masses[k] - m_at), lap, dedm, dtdm, m_at)
                   for k, (e, lap, dedm, dtdm, m_at) in capped.items()}
            nu, budgets, E, credit = self.solve_nu(models, cap)
            new = self.masses(E)
            change = float(np.max(np.abs(new - masses)))
            history.append(change)
            masses = new
            if change <= FIXED_POINT_TOL:
                break
        models = self.lap_models(anchors, masses)
        return nu, budgets, E, credit, masses, models, tuple(history)

    # ------------------------------------------------------------------ 4. exact laps
    def exact_pass(self, name, budgets, need, warm, credits=None, absorb="spread",
                   capped_warm=None) -> Strategy:
        """Every lap solved in order at the mass the exact energies before it leave. budgets:
        {free k: J or None (flat out)}; need: the planned energy of every lap [J]; the
        difference between the energy left and the planned need of the laps to come is shared
        equally over the remaining free laps on a budget (``absorb="spread"``), or only a
        shortfall (``"shortfall"``, over every remaining free lap). warm: {k: lap} or None."""
        A = self.spec.allowance
        used, mass, laps = 0.0, self.m0, []
        prev = None  # the last free lap: the next one starts from it
        for k in range(self.N):
            car = self.car(k, mass)
            start = (warm or {}).get(k)
            if k in self.capped:
                w = start or (capped_warm or {}).get(k)
                lap = self.capped_lap(k, car, w or prev, near=w is not None)
                budget = None
            else:
                budget = budgets.get(k)
                d = (A - used) - float(np.sum(need[k:]))
                rest = [j for j in self.free if j >= k and budgets.get(j) is not None]
                if absorb == "shortfall":
                    rest = [j for j in self.free if j >= k] if d < 0 else []
                elif d < 0 and not rest:
                    rest = [j for j in self.free if j >= k]
                if k in rest:
                    budget = (need[k] if budget is None else budget) + d / len(rest)
                w = start or prev
                lap = self.free_lap(car, w, w is not None) if budget is None else \
                    self.budget_lap(car, budget, w, w is not None)
                prev = lap if lap.success else prev
            x = self.stint_lap(k, car, lap, budget, 0.0 if credits is None else credits[k])
            laps.append(x)
            if not lap.success:
                what = f"lap {k + 1}" + ("" if budget is None else
                                         f" (budget {budget / KWH:.4f} kWh)")
                return Strategy(name=name, laps=tuple(laps), allowance=A, success=False,
                                status="lap_failed", message=f"{what}: {lap.message}")
            used += x.energy
            mass -= self.c * x.energy
        return _checked(name, laps, A)

    def marginal_spread(self, strategy, credits) -> float:
        """(max - min) / mean of the exact marginal values g_k + credit_k over the free laps on
        a budget that binds (g from each lap's multiplier): 0 at the exact optimum of a smooth
        front. The discrete front is piecewise smooth (a node switching between drive and
        coast is a kink), so its multiplier is a subgradient that scatters around the common
        value: a few per cent at ds = 5 to 10 m (docs/stint.md)."""
        on = [x for x in strategy.laps if x.kind == "free" and x.budget is not None
              and x.marginal is not None and x.marginal > 0]
        if len(on) < 2:
            return 0.0
        e = np.array([x.marginal + credits[x.number - 1] for x in on])
        return float((e.max() - e.min()) / max(np.mean(e), 1e-30))


def _checked(name, laps, A) -> Strategy:
    total = sum(x.energy for x in laps)
    if total > A * (1 + ENERGY_TOL):
        return Strategy(name=name, laps=tuple(laps), allowance=A, success=False,
                        status="over_allowance",
                        message=f"the laps use {total / KWH:.4f} kWh, above the allowance "
                                f"{A / KWH:.4f} kWh")
    return Strategy(name=name, laps=tuple(laps), allowance=A, success=True, status="ok",
                    message=f"{len(laps)} laps, {total / KWH:.4f} of {A / KWH:.4f} kWh")


# ============================================================================ the API
def stint(track, vehicle, *, laps: int, energy: float | None = None,
          fuel_litres: float | None = None, fuel_density: float | None = None, grip_decay=0.0,
          capped=(), line: str | None = None, regularisation: float | None = None,
          ipopt: dict | None = None, retry: bool | None = None,
          anchors: int = DEFAULT_ANCHORS, compare: bool = True, progress=None,
          start: dict | None = None, loop_reserve: float | None = None) -> Stint:
    """Plan a stint of ``vehicle`` on ``track``: ``stint(track, vehicle, laps=N, energy=J |
    fuel_litres=L, ...)`` (``olap.problem.Problem.stint``: with a problem file's [stint]
    settings and its [solver] line, IPOPT options, regularisation and retry).

    Minimises the total time of ``laps`` laps within the allowance (``energy`` [J of store
    energy] or, for an ICE car, ``fuel_litres`` [L]); see the module docstring for the
    problem, its optimality condition and the method. ``fuel_density`` [kg/L] (ICE; default
    DEFAULT_FUEL_DENSITY; 0 for no burn-off): the mass lap k's car sheds; ``grip_decay``: the
    grip lost per lap (a fraction of lambda_mu, or a text like "0.2%/lap"); ``capped``:
    ``CappedLap`` s (laps with a fixed time or a speed cap); ``anchors``: the car states with a
    Pareto curve of their own; ``compare``: also solve the "equal energy per lap" and "flat out
    until empty" strategies; ``line`` ("fixed", the default, or "free"), ``regularisation``
    (1e-3), ``ipopt`` and ``retry`` (True): the OCP's. ``progress(text)`` is told each step.

    A car with powertrain states (``vehicle.powertrain_states()``: SOC, temperatures, a
    hybrid's counters) carries them from lap to lap instead (``olap.planning.stint.states``):
    each lap the minimum-time lap from where the last ended, ``start`` {state: SI, K for a
    temperature} over the car's own start values, each lap ending with its coolant loops
    ``loop_reserve`` [K] below their limit (default ``olap.planning.carried.LOOP_RESERVE``);
    an allowance or a capped lap on such a car is refused (a ``ProblemError`` saying why),
    no baselines are solved; a hybrid's ``deploy_energy_per_stint_mj`` is split over the laps
    (``olap.planning.stint.allowance``; a lap failing then an ``InfeasibleError``). A lap that fails gives a plan with ``success=False``, the laps
    before it and a message naming the lap and the limit it starts nearest to.

    An allowance below what the laps need raises ``InfeasibleError``; a lap that does not
    converge gives a plan with ``success=False`` and the lap's IPOPT status. Ctrl-C stops at
    once (``KeyboardInterrupt``).
    """
    spec = make_spec(vehicle, laps=laps, energy=energy, fuel_litres=fuel_litres,
                     fuel_density=fuel_density, grip_decay=grip_decay, capped=capped,
                     start=start, loop_reserve=loop_reserve)
    if spec.allowance is None:  # a car with powertrain states: its laps carry them
        from .states import carried_plan

        return carried_plan(track, vehicle, spec, line=line or "fixed",
                            regularisation=1e-3 if regularisation is None else regularisation,
                            ipopt=ipopt, retry=True if retry is None else retry,
                            progress=progress)
    if not (isinstance(anchors, int) and not isinstance(anchors, bool) and anchors >= 1):
        raise ProblemError(f"anchors = {anchors!r}: must be a whole number >= 1")
    return plan(track, vehicle, spec, line=line or "fixed",
                regularisation=1e-3 if regularisation is None else regularisation,
                ipopt=ipopt, retry=True if retry is None else retry, anchors=anchors,
                compare=compare, progress=progress)


def plan(track, vehicle, spec: StintSpec, *, line="fixed", regularisation=1e-3, ipopt=None,
         retry=True, anchors=DEFAULT_ANCHORS, compare=True, progress=None) -> Stint:
    """Plan the stint ``spec`` (``stint`` checks and builds it)."""
    t0 = _time.perf_counter()
    P = _Planner(track, vehicle, spec, line, regularisation, ipopt, retry, anchors, progress)
    say, N, A = P.say, P.N, spec.allowance
    from ...qss import solve_qss

    qss = solve_qss(track, P.car(0, P.m0))
    say("planning: the flat-out lap and the capped laps")
    first = P.build_anchor(P.free[0] if P.free else 0, P.m0, qss)
    # predicted energies: capped laps at predicted masses, free laps an equal share of the rest
    E = np.full(N, A / N)
    capped = P.solve_capped(P.masses(E), first.free) if P.capped else {}
    if P.free:
        E[P.free] = (A - sum(c[0] for c in capped.values())) / len(P.free)
    for k, c in capped.items():
        E[k] = c[0]
    if not P.free:  # every lap capped: nothing to plan
        st = P.exact_pass("plan", {}, E, {k: c[1] for k, c in capped.items()})
        return _result(P, st, {}, 0.0, False, (), 0.0, t0)
    masses = P.masses(E)
    anchor_k = P.anchor_laps(masses)
    say(f"car states with a Pareto curve: laps {', '.join(str(k + 1) for k in anchor_k)}")
    anchors = [first if k == first.k and abs(masses[k] - first.mass) < 1e-9 else None
               for k in anchor_k]
    warm = first.free
    for i, k in enumerate(anchor_k):
        if anchors[i] is None:
            anchors[i] = P.build_anchor(k, masses[k], warm, near=True)
        warm = anchors[i].free
    models = P.lap_models(anchors, masses)
    e_free = sum(models[k].e_free for k in P.free)
    a_free = A - sum(c[0] for c in capped.values())
    if a_free <= 0:
        raise InfeasibleError(f"the allowance {A / KWH:.3f} kWh is used up by the capped laps "
                              f"({(A - a_free) / KWH:.3f} kWh); nothing is left for the "
                              f"{len(P.free)} free laps")
    f0 = a_free / e_free
    if f0 < 1.0 + NONBINDING_MARGIN:  # binds, or nearly: the curves are needed
        say(f"the allowance {'binds' if f0 < 1 else 'nearly binds'}: {100 * f0:.1f} % of the "
            f"flat-out energy on the free laps")
        f0 = min(f0, 1.0 - SAMPLE_STEP)
        if f0 < 1.0 - 2 * EXPECTED_SAVING:  # far below flat out: the minimum energy first
            P.check_feasible(anchors[0], f0 * anchors[0].e_free)
        fr = [f0 + SAMPLE_STEP * o for o in SAMPLE_OFFSETS]
        fr = [f for f in fr if 0 < f < 1 - SAMPLE_STEP / 2]
        while len(fr) < 3:
            fr.append(min(fr or [1 - SAMPLE_STEP]) - SAMPLE_STEP)
        for i, a in enumerate(anchors):
            P.sample(a, [f for f in fr if f > 0], mass_derivative=True,
                     like=anchors[i - 1] if i else None)
            say(f"  curve of lap {a.k + 1}: " + ", ".join(
                f"{q * 100:.0f} % {v[1]:.3f} s {v[2] * KWH:.3f} s/kWh"
                for q, v in sorted(a.samples.items(), reverse=True)))
    history = []
    for _ in range(6):  # extend the curves where the allocation falls below their samples
        nu, budgets, E, credit, masses, models, hist = P.fixed_point(anchors, capped, E)
        history.append(hist)
        low = _below_samples(P, anchors, models, budgets)
        if not low:
            break
        for i, f in low.items():
            P.sample(anchors[i], [f - SAMPLE_STEP / 2])
    binding = nu > 0
    say(f"allocation: marginal value {nu * KWH:.4f} s/kWh; fixed point on the masses in "
        f"{len(history[-1])} iteration(s) (last change {history[-1][-1]:.1e} kg)")
    k0 = P.free[0]
    start = anchors[0].nearest_sample((budgets.get(k0) or models[k0].e_free) / models[k0].e_free)
    say("solving every lap exactly")
    st = P.exact_pass("plan", budgets, E.copy(), {k0: start}, credit,
                      capped_warm={k: c[1] for k, c in capped.items()})
    spread = P.marginal_spread(st, credit) if st.success else math.nan
    warm_laps = {x.number - 1: x.lap for x in st.laps}
    baselines = {}
    share = a_free / len(P.free)
    if compare and st.success and not binding and \
            share >= max(x.energy for x in st.laps if x.kind == "free"):
        for name in ("equal", "flat_out"):  # the share covers every lap flat out: so do these
            baselines[name] = replace(st, name=name)
    elif compare and st.success:
        say("baseline: equal energy per lap")
        eq = {k: share for k in P.free}
        need_eq = np.array([share if k in eq else x.energy for k, x in enumerate(st.laps)])
        baselines["equal"] = P.exact_pass("equal", eq, need_eq, warm_laps, absorb="shortfall")
        say("baseline: flat out until empty")
        baselines["flat_out"] = _flat_out(P, anchors, models, st, masses)
    return _result(P, st, baselines, nu, binding, tuple(history), spread, t0)


def _below_samples(P, anchors, models, budgets) -> dict:
    """{anchor index: fraction} where a budgeted lap's fraction of its flat-out energy lies below
    its anchors' lowest sample by more than a quarter step (the curve is extrapolated there)."""
    ks = [a.k for a in anchors]
    out = {}
    for k, b in budgets.items():
        if b is None:
            continue
        f = b / models[k].e_free
        j = int(np.clip(np.searchsorted(ks, k, side="right") - 1, 0, len(ks) - 1))
        for i in {j, min(j + 1, len(ks) - 1)}:
            lowest = min(anchors[i].samples) if anchors[i].samples else 1.0
            if f < lowest - SAMPLE_STEP / 4:
                out[i] = min(out.get(i, f), f)
    return out


def _flat_out(P, anchors, models, plan_st, masses) -> Strategy:
    """The "flat out until empty" baseline (module docstring): flat out while the energy left
    covers the lap and the later laps' minimum energy, then one lap on what is left above that
    reserve, then minimum-energy laps, the last free lap on the rest."""
    A = P.spec.allowance
    a0 = anchors[0]
    if a0.min_lap is None or not a0.min_lap.success:  # the reserve of the later laps: the
        #   first anchor's minimum energy, the other laps' in proportion to their flat-out energy
        start = a0.samples[min(a0.samples)][3] if a0.samples else a0.free
        a0.min_lap = P.min_energy_lap(a0.car, MIN_ENERGY_TIME_FACTOR * a0.t_free, start)
    low = a0.min_lap
    if not low.success:
        return Strategy(name="flat_out", laps=(), allowance=A, success=False,
                        status="lap_failed",
                        message=f"the minimum-energy lap of lap {a0.k + 1}'s car: {low.message}")
    for a in anchors:
        a.e_min = energy(low, a0.car).store * a.e_free / a0.e_free
    models = P.lap_models(anchors, masses)
    plan_laps = {x.number - 1: x for x in plan_st.laps}
    reserve_of = {k: (models[k].e_min if k in models else plan_laps[k].energy)
                  for k in range(P.N)}
    last_free = P.free[-1]
    used, mass, laps, mode = 0.0, P.m0, [], "flat"
    prev = {"free": None, "min": None}  # the last solve of each NLP: the next one starts there
    for k in range(P.N):
        car = P.car(k, mass)
        left = A - used
        reserve = sum(reserve_of[j] for j in range(k + 1, P.N))
        budget = None
        if k in P.capped:
            lap = P.capped_lap(k, car, plan_laps[k].lap, near=True)
        elif mode == "flat":
            lap = P.free_lap(car, prev["free"] or plan_laps[k].lap, near=prev["free"] is not None)
            prev["free"] = lap
            if lap.success and left - energy(lap, car).store < reserve:
                mode, budget = "limp", left - reserve
        elif k == last_free:
            budget = left - sum(reserve_of[j] for j in range(k + 1, P.N) if j in P.capped)
        else:
            lap = P.min_energy_lap(car, MIN_ENERGY_TIME_FACTOR * models[k].t_free,
                                   prev["min"] or a0.min_lap, near=True)
            prev["min"] = lap
        if budget is not None:
            if budget <= 0:
                return Strategy(name="flat_out", laps=tuple(laps), allowance=A, success=False,
                                status="infeasible",
                                message=f"out of energy on lap {k + 1}: the allowance does not "
                                        f"cover the later laps' minimum energy")
            lap = P.budget_lap(car, budget, plan_laps[k].lap)
        x = P.stint_lap(k, car, lap, budget)
        laps.append(x)
        if not lap.success:
            status = "infeasible" if budget is not None and budget < reserve_of[k] else \
                "lap_failed"
            return Strategy(name="flat_out", laps=tuple(laps), allowance=A, success=False,
                            status=status, message=f"lap {k + 1}: {lap.message}")
        used += x.energy
        mass -= P.c * x.energy
    return _checked("flat_out", laps, A)


def _result(P, st, baselines, nu, binding, history, spread, t0) -> Stint:
    kind = {"ice": "fuel", "electric": "battery"}.get(P.vehicle.powertrain.kind, "wheel")
    return Stint(plan=st, baselines=baselines, spec=P.spec, nu=float(nu), binding=bool(binding),
                 history=history, marginal_spread=float(spread),
                 solves=P.solves, wall_time=_time.perf_counter() - t0,
                 track_name=P.track.name, vehicle_name=P.vehicle.name, store=kind,
                 fuel_burn=P.burns)
