"""The lap-time / energy front: the minimum lap time against the energy budget (``pareto``,
solved by ``olap.ocp.budget``), with a QSS heuristic to compare with (``capped_power_lap``).

Budgets are store energy per lap [J] (fuel energy for ``ice``, battery energy for ``electric``,
wheel energy / efficiency for ``power``) through the car's loss chain, as the OCP's energy row
counts it (``olap.ocp.chain_terms``; for a chain of constant efficiencies the same as
``olap.lap.energy.store_energy``): the fractions are of the unconstrained lap's row.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

from ..lap.energy import KWH, energy
from ..errors import SolverError, VehicleError
from ..lap import Lap
from ..ocp import LapOCP
from ..ocp.budget import planner
from ..vehicle.powertrain import POWER_PARAMETER
from ..qss import solve_qss


@dataclass(frozen=True)
class ParetoPoint:
    """One point of the front: the budget [J], the lap, its energy and its marginal value."""

    budget: float
    lap: Lap
    store: float  # J, from olap.lap.energy on the solved lap
    dT_dE: float | None  # s/J from the budget constraint's multiplier

    @property
    def time(self):
        return self.lap.time

    @property
    def seconds_per_kwh(self):
        """Lap time saved by one more kWh at this point [s/kWh] (>= 0)."""
        return None if self.dT_dE is None else max(-self.dT_dE * KWH, 0.0) + 0.0  # no -0.0


@dataclass(frozen=True)
class Pareto:
    """Lap time against energy budget; ``unconstrained`` is the minimum-time lap."""

    unconstrained: Lap
    energy_unconstrained: float
    points: list = field(default_factory=list)

    def to_dataframe(self):
        """The front as a pandas DataFrame (``olap.frames``), one row per budget: budget_pct
        (of the unconstrained lap's energy), budget_kWh, energy_kWh, lap_time_s, delta_s (to the
        unconstrained lap), s_per_kWh, status, success; attrs: the unconstrained lap's time and
        energy and label."""
        from ..frames import frame

        pts, t0 = self.points, self.unconstrained.time
        return frame({"budget_pct": [100 * p.budget / self.energy_unconstrained for p in pts],
                      "budget_kWh": [p.budget / KWH for p in pts],
                      "energy_kWh": [p.store / KWH for p in pts],
                      "lap_time_s": [p.time for p in pts],
                      "delta_s": [p.time - t0 for p in pts],
                      "s_per_kWh": [p.seconds_per_kwh for p in pts],
                      "status": [p.lap.status for p in pts],
                      "success": [bool(p.lap.success) for p in pts]},
                     {"unconstrained_time_s": t0,
                      "unconstrained_energy_kWh": self.energy_unconstrained / KWH,
                      "label": self.unconstrained.label})

    def table(self) -> str:
        lines = [f"{'budget %':>9}{'budget kWh':>12}{'energy kWh':>12}{'lap time s':>12}"
                 f"{'delta s':>9}{'s per kWh':>11}  status"]
        t0 = self.unconstrained.time
        for p in self.points:
            spk = p.seconds_per_kwh
            lines.append(f"{100 * p.budget / self.energy_unconstrained:>9.1f}"
                         f"{p.budget / KWH:>12.4f}{p.store / KWH:>12.4f}{p.time:>12.3f}"
                         f"{p.time - t0:>+9.3f}{'' if spk is None else f'{spk:11.2f}'}"
                         f"  {p.lap.status}")
        return "\n".join(lines)


def pareto(track, vehicle, *, budgets=None, fractions=(1.0, 0.95, 0.9, 0.85, 0.8),
           line: str = "fixed", regularisation: float = 1e-3, ipopt: dict | None = None,
           progress=None, workers: int | None = None, retry: bool = True,
           include=()) -> Pareto:
    """Sweep energy budgets [J] (default: ``fractions`` of the unconstrained lap's energy) and
    return lap time against energy.

    Budgets that do not bind return the unconstrained lap. The others are shared out to
    ``workers`` processes (default: 2 when there are more than two budgets, on a 2-core
    machine); each worker builds the NLP once and warm-starts every budget from its previous
    one (the first from the unconstrained lap). ``workers=1`` runs them here, in order.
    ``include``: more budgets [J] solved besides those (e.g. a problem's own budget).
    ``progress(point)`` is called as each point is solved (in the order they finish).
    ``ipopt`` (IPOPT options) and ``retry`` apply to every solve. A Ctrl-C stops the workers
    at once and raises ``KeyboardInterrupt``.
    """
    n_cpu = os.cpu_count() or 1
    pool = None
    if workers is None:
        workers = min(2, n_cpu) if (budgets is None and len(fractions) > 3) or \
            (budgets is not None and len(budgets) > 3) else 1
    if workers > 1:  # start the workers now: their start-up and their NLP's build overlap
        pool = ProcessPoolExecutor(max_workers=workers)  # the unconstrained solve
        warmups = [pool.submit(_warm_up, track, vehicle, line, regularisation)
                   for _ in range(workers)]
    try:
        free = LapOCP(track, vehicle, line=line, regularisation=regularisation).solve(
            vehicle, ipopt=ipopt, retry=retry)  # from the OCP's own warm start
        if not free.success:
            raise SolverError(f"the unconstrained lap did not converge: {free.message}")
        e0 = energy(free, vehicle).store  # what the budgets constrain (LapOCP meets it)
        if budgets is None:
            budgets = [f * e0 for f in fractions]
        budgets = sorted({*budgets, *include}, reverse=True)
        slack = [b for b in budgets if b >= e0]
        tight = [b for b in budgets if b < e0]
        points = [ParetoPoint(budget=b, lap=free, store=e0, dT_dE=0.0) for b in slack]
        if progress:
            for pt in points:
                progress(pt)
        args = (track, vehicle, line, regularisation, ipopt, retry)
        if pool is None or len(tight) < 2:
            points += _front_chunk(*args, free, tight, progress=progress)
        else:
            for w in warmups:
                w.result()
            # one evaluation thread per worker: the workers already share the cores; each
            # worker solves one budget per task, in order, warm-started from its previous one
            # (the laps cross the process boundary without their solver state, Lap.solution)
            futures = [pool.submit(_front_chunk, *args, free, tight[k::workers], 1)
                       for k in range(workers)]
            parts = []
            for fut in as_completed(futures):
                part = fut.result()
                parts += part
                if progress:
                    for pt in part:
                        progress(pt)
            points += sorted(parts, key=lambda p: -p.budget)
    except BaseException:  # Ctrl-C or an error: stop the workers now, not after their work
        if pool is not None:
            _stop(pool)
            pool = None
        raise
    finally:
        if pool is not None:
            pool.shutdown()
    return Pareto(unconstrained=free, energy_unconstrained=e0, points=points)


def _stop(pool):
    """Shut a process pool down at once: pending tasks cancelled, running workers killed."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()


def _warm_up(track, vehicle, line, regularisation):
    """Build the budget NLP a worker solves on (kept by olap.ocp's cache of built NLPs in the
    worker's process) before the work arrives, while the main process solves the unconstrained
    lap."""
    planner(track, vehicle, line, regularisation, threads=1).nlp
    return os.getpid()


def _front_chunk(track, vehicle, line, regularisation, ipopt, retry, warm, budgets,
                 threads=None, progress=None):
    """Budgets solved in order on one NLP, each warm-started from the previous."""
    ocp = planner(track, vehicle, line, regularisation, threads=threads)
    out = []
    for b in budgets:
        lap = ocp.solve(vehicle, warm_start=warm, ipopt=ipopt, retry=retry, energy_budget=b)
        out.append(ParetoPoint(budget=b, lap=lap, store=energy(lap, vehicle).store,
                               dT_dE=lap.info.get("dT_dE")))
        if progress:
            progress(out[-1])
        if lap.success:
            warm = lap
    return out


def _power_key(vehicle):
    return POWER_PARAMETER[vehicle.powertrain.kind]


MIN_POWER_FACTOR = 0.01  # the weakest power cap the heuristic tries first


def capped_power_lap(track, vehicle, budget: float, *, tol: float = 1e-4) -> Lap:
    """QSS heuristic for a budget: the largest power cap (a factor on ``max_power``, or on the
    torque for ICE) whose flat-out QSS lap uses at most ``budget`` [J]. Returns that lap with
    ``info['power_factor']``.

    Only cars that exist are searched: below some factor the drive force no longer overcomes
    the resistance (the vehicle cannot be built) or the QSS lap fails; the weakest car that
    still laps bounds the search. If even that one needs more than the budget, the lap comes
    back with ``success=False``, status ``'infeasible'`` and the energy it needs."""
    key = _power_key(vehicle)
    base = float(vehicle.get(key))

    def run(f):  # (lap, store energy) of the car with the cap f, or None if it cannot lap
        try:
            car = vehicle.with_params({key: base * f})
        except VehicleError:
            return None
        lap = solve_qss(track, car)
        return (lap, energy(lap, car).store) if lap.success else None

    top = run(1.0)
    if top is None:
        raise SolverError(f"the QSS lap of {vehicle.name} does not succeed; no power cap to "
                          f"search")
    if top[1] <= budget:
        return _tag(top[0], 1.0)
    lo, low = MIN_POWER_FACTOR, run(MIN_POWER_FACTOR)
    if low is None:  # the weakest car that laps: bisect on existence (monotone in the cap)
        bad, good, best = lo, 1.0, top
        while good - bad > tol:
            mid = 0.5 * (bad + good)
            res = run(mid)
            if res is None:
                bad = mid
            else:
                good, best = mid, res
        lo, low = good, best
    if low[1] > budget:
        return _tag(low[0], lo, ok=False, need=low[1])
    hi = 1.0
    while hi - lo > tol:  # the largest cap within the budget (energy grows with the cap)
        mid = 0.5 * (lo + hi)
        res = run(mid)
        if res is not None and res[1] <= budget:
            lo, low = mid, res
        else:
            hi = mid
    return _tag(low[0], lo)


def _tag(lap, factor, ok=True, need=None):
    from dataclasses import replace

    info = dict(lap.info, power_factor=factor)
    if ok:
        return replace(lap, info=info, method="qss-capped",
                       message=f"QSS with the power capped at {100 * factor:.1f} %")
    return replace(lap, info=info, method="qss-capped", success=False, status="infeasible",
                   message=f"even the weakest car that still laps (power capped at "
                           f"{100 * factor:.2f} %) needs {need / KWH:.3f} kWh, above the "
                           f"budget")
