"""A hybrid's stint deploy allowance (``deploy_energy_per_stint_mj``, issue 33) split over a
carried stint's laps: per-lap deploy caps E_k that minimise the stint's time

    min  sum_k T_k(E_k)   s.t.  sum_k E_k <= A,   0 <= E_k <= U_k              (the split)

(A the allowance [J], U_k the per-lap cap ``deploy_energy_per_lap``; lap k a carried lap,
from the states the laps before leave). Its KKT condition: the marginal value
g_k = -dT_k/dE_k [s/J] is one multiplier nu on every lap with 0 < E_k < U_k (g_k >= nu at
U_k, g_k <= nu at 0). A lap's g_k is the multiplier of the E_deploy counter's bound at its
last node: the objective is f = T / t_s and the variable E / s_E (t_s = ``time_scale``, s_E
the counter's scale), so dT/dE = -lam_x t_s / s_E (``lap_marginal``; on the LMDh car at
Estoril it matches a 0.02 MJ secant of the lap time to 1 %).

Method (``plan_allowance``): start from the even split min(A / N, U), solve the carried
stint (one round: N laps on the one built NLP), read each lap's g_k and deployed energy; a
lap whose cap does not bind (another limit does, e.g. the SOC window's floor) gives back what
it did not deploy (its bound for the next round is what it deployed); then a projected Newton
step E_k + (g_k - nu) / |h_k|, nu by bisection so that sum E_k = A within the bounds, h_k =
dg_k/dE_k the secant of the lap's two last rounds (the first round's: g / (A / N), a short
step). Stop when the KKT condition holds: the marginals of the laps whose cap binds below
the per-lap cap agree to ``SPREAD_TOL``, and no allowance is left unspent that such a lap
could take (what the laps held by another limit gave back); or when, from round 2 (the
secants measured), the step's predicted gain sum (g_k dE_k - h_k dE_k^2 / 2) is below
``GAIN_TOL``
(converged), or after ``ROUNDS`` rounds (not converged: said in the result). The result is
the fastest round's (never slower than the even split, round 1).

A lap the SOC window holds (its floor binds, not its cap) is fed by the same charge as the
laps before it: the marginals of the caps do not price that (each lap's OCP leaves its end
SOC free), so no lap before a held lap takes more of the allowance (``room``): energy a
held lap gives back is not moved forward to drain the pack it runs on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ROUNDS = 4  # carried stints at most (each N laps on the one NLP)
# the multiplier matches a secant of the lap time to ~1 % (module docstring): marginals that
# agree to 2 % are equal to what they are measured to
SPREAD_TOL = 0.02
GAIN_TOL = 1e-3  # s: a step predicted to save less than IPOPT's tolerance on a lap time
# the first step's |dg/dE| in units of g / (A / N): a lap's marginal measured to fall 3 % for
# 0.02 MJ more of 0.6 MJ (the LMDh car at Estoril: a near-linear T(E)); 0.25 steps a 1 %
# spread of the marginals by 4 % of the even share, a step the next round's secants correct
FIRST_CURVATURE = 0.25
ACTIVE_TOL = 1e-4  # a cap binds when the lap deploys within this fraction of it


@dataclass(frozen=True)
class AllowancePlan:
    """The split: per lap its deploy cap [J], deployed energy [J] and marginal g [s/J]; the
    carried stint of the last round (``stint``), the rounds, whether the marginals agreed
    (``converged``), their relative spread and each round's (caps, total time [s])."""

    caps: tuple
    deployed: tuple
    marginals: tuple
    stint: object
    rounds: int
    converged: bool
    spread: float
    history: tuple
    allowance: float
    binding: bool  # False: N x the per-lap cap is within the allowance (each lap its cap)
    kept: int = 1  # the round whose laps these are (the fastest)
    reason: str = ""  # why the rounds stopped

    def describe(self) -> str:
        """One line: the total against the allowance, the rounds, the marginals' spread."""
        total = sum(self.deployed)
        if not self.binding:
            return (f"deployed {total / 1e6:.3f} MJ of the stint's allowance "
                    f"{self.allowance / 1e6:.3f} MJ: it does not bind (laps x the per-lap cap "
                    f"is within it)")
        spread = "-" if not math.isfinite(self.spread) else f"{100 * self.spread:.1f} %"
        held = [i + 1 for i, (c, e) in enumerate(zip(self.caps, self.deployed))
                if e < c * (1.0 - ACTIVE_TOL)]
        return (f"deployed {total / 1e6:.3f} MJ of the stint's allowance "
                f"{self.allowance / 1e6:.3f} MJ; {self.rounds} round(s), {self.reason}; "
                f"round {self.kept} the fastest, its marginals' spread {spread} on the laps "
                f"their cap binds"
                + (f"; another limit holds lap(s) {', '.join(map(str, held))} below the cap"
                   if held else ""))


def lap_marginal(lap, track) -> float:
    """g = -dT/dE [s/J] of the lap's deploy cap: the multiplier of the E_deploy counter's
    bound at the last node (module docstring), 0 where it does not bind; NaN without the
    lap's solution."""
    from ...ocp.lap_ocp import time_scale

    sol = lap.solution
    if sol is None:
        return math.nan
    scale = lap.vehicle.powertrain_states().scale("E_deploy")
    lam = float(sol.lam_x[sol.nlp.layout["E_deploy"][-1]])
    return max(lam * time_scale(track) / scale, 0.0)


def plan_allowance(run, track, laps: int, allowance: float, cap: float) -> AllowancePlan:
    """The split of ``allowance`` [J] over ``laps`` laps, each within ``cap`` [J] (module
    docstring); ``run(caps)``: the carried stint of those per-lap caps (a ``CarriedStint``;
    a lap that fails raises)."""
    cap = min(cap, allowance)
    if laps * cap <= allowance * (1.0 + 1e-12):
        st = run([cap] * laps)
        return _result(st, track, [cap] * laps, 1, True, 0.0, ((tuple([cap] * laps),
                                                                 float(st.times.sum())),),
                       allowance, binding=False)
    caps = np.full(laps, allowance / laps)
    history, last, best = [], None, None
    for k in range(1, ROUNDS + 1):
        st = run(list(caps))
        g = np.array([lap_marginal(x, track) for x in st.laps])
        used = np.array([float(np.asarray(x.channels["E_deploy_J"])[-1]) for x in st.laps])
        history.append((tuple(caps), float(st.times.sum())))
        if not np.all(np.isfinite(g)):  # a lap without its solution: secants are not kept
            return _result(st, track, caps, k, False, math.nan, history, allowance)
        binds = used >= caps * (1.0 - ACTIVE_TOL)
        upper = np.where(binds, cap, used)  # a lap another limit holds gives back the unused
        room = binds & (caps < cap * (1.0 - ACTIVE_TOL))  # laps that would take more
        held = np.array(["soc" in r[4] for r in st.rows])  # the SOC window holds the lap
        room &= ~(np.cumsum(held[::-1])[::-1] > held)  # (no lap before it takes more)
        spread = _spread(g[room & (caps > ACTIVE_TOL * cap)])
        freed = allowance - float(np.minimum(caps, upper).sum())
        h = _curvature(caps, g, last, allowance / laps)
        new, gain = _step(caps, g, h, upper, allowance)
        kkt = spread <= SPREAD_TOL and (freed <= ACTIVE_TOL * allowance or not room.any())
        if best is None or history[-1][1] < best[0].times.sum():
            best = (st, caps, spread, k)
        small = last is not None and gain < GAIN_TOL  # (a gain of measured secants)
        if kkt or small or k == ROUNDS:
            reason = (f"the marginals agree to {100 * SPREAD_TOL:g} %" if kkt else
                      f"another step would gain {1e3 * max(gain, 0.0):.2f} ms (< "
                      f"{1e3 * GAIN_TOL:g} ms)" if small else
                      f"not converged after {ROUNDS} rounds")
            st, caps, spread, kept = best  # the fastest round (round 1: the even split)
            return _result(st, track, caps, k, kkt or small, spread, history, allowance,
                           kept=kept, reason=reason)
        last, caps = (caps, g), new
    raise AssertionError("unreachable")


def _spread(g) -> float:
    """(max - min) / mean of the marginals ``g`` (0 for fewer than two)."""
    if len(g) < 2 or np.mean(g) <= 0:
        return 0.0
    return float((g.max() - g.min()) / np.mean(g))


def _curvature(caps, g, last, share):
    """|dg/dE| per lap [s/J^2]: the secant of the last two rounds where the cap moved and g
    fell with it, else FIRST_CURVATURE g / share (a first step)."""
    mean = max(float(np.mean(g)), 1e-12)
    h = np.full(len(caps), FIRST_CURVATURE * mean / share)
    if last is not None:
        c0, g0 = last
        dc = caps - c0
        ok = np.abs(dc) > 1e-3 * share
        sec = np.where(ok, -(g - g0) / np.where(ok, dc, 1.0), 0.0)
        h = np.where(ok & (sec > 1e-6 * mean / share), sec, h)
    return h


def _step(caps, g, h, upper, allowance):
    """(new caps, predicted gain [s]): E_k + (g_k - nu) / h_k within [0, upper_k], nu by
    bisection so that their sum is the allowance (or every lap at its bound below it)."""
    def at(nu):
        return np.clip(caps + (g - nu) / h, 0.0, upper)

    if at(0.0).sum() <= allowance:  # every lap at its bound within the allowance
        new = at(0.0)
    else:
        lo, hi = 0.0, float(g.max() + np.max(h * caps)) + 1e-12
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if at(mid).sum() > allowance else (lo, mid)
        new = at(hi)
    step = new - caps  # T_k(E + dE) ~ T_k - g_k dE + h_k dE^2 / 2 (h = -dg/dE = T'')
    return new, float(np.sum(g * step - 0.5 * h * step ** 2))


def _result(st, track, caps, rounds, converged, spread, history, allowance, binding=True,
            kept=1, reason=""):
    return AllowancePlan(
        caps=tuple(float(c) for c in caps),
        deployed=tuple(float(np.asarray(x.channels["E_deploy_J"])[-1]) for x in st.laps),
        marginals=tuple(lap_marginal(x, track) for x in st.laps), stint=st, rounds=rounds,
        converged=converged, spread=spread, history=tuple(history), allowance=allowance,
        binding=binding, kept=kept, reason=reason)


__all__ = ["AllowancePlan", "GAIN_TOL", "ROUNDS", "SPREAD_TOL", "lap_marginal",
           "plan_allowance"]
