"""Quasi-steady-state lap simulation: forward/reverse passes with the friction ellipse
(seed paper sections 2.2-2.3, eq. 7-13).

1. Apex speeds: the pure-lateral limit at every node (``olap.qss.tables.apex_speeds``: the
   point mass's closed form, ``Vehicle.apex_speed``, or a two-track car's tabulated limit).
2. Forward pass (eq. 8, 13): over segment i the acceleration is constant and the tractive force
   is min(drive envelope at the segment's mean speed (v^2 = mean of its nodes' v^2), the
   trapezoidal mean over its two nodes of the grip left by the lateral force,
   Fx_max sqrt(1 - (Fy/Fy_max)^2) at each node's own speed), and the resistance kd v^2 + c is
   taken at the mean v^2:
   M (v_i+1^2 - v_i^2) / (2 ds_i) = Fx - kd (v_i^2 + v_i+1^2)/2 - c,  M = m + m_f,
   solved for v_i+1 within [0, apex speed] (Newton steps, else a bracketing root finder,
   Illinois), always on the side where the force available covers the force needed.
3. Reverse pass (eq. 12, 13): the same from each segment's end node backwards, with the braking
   force of the ellipse, drag, rolling and grade all decelerating.
4. The profile is the node-wise minimum. A closed lap starts both passes at the slowest apex and
   repeats them until the speed at the start node is periodic (the segment into it feasible to
   SEAM_FORCE).

Evaluating the limits at the segment's mean speed makes the scheme second-order accurate in ds
(on Spa: 0.10 % between ds = 5 m and 1 m, 0.02 % between 2 m and 1 m).
Constant acceleration per segment makes v^2 linear in s; the segment time is
2 ds_i / (v_i + v_i+1), ds_i = s_i+1 - s_i the segment's own length (segment tables have a
non-uniform mesh, ``olap.track``).
The same discretisation, with the same evaluation points, is the fixed-line OCP's (``olap.ocp``),
so a QSS lap is a feasible point of the OCP and its warm start: the force F the final profile
implies on every segment (``olap.lap.make_lap``'s), also where the two passes meet, is within
the trapezoidal grip of its nodes and the drive envelope at its mean v^2 to round-off, since
each step ends on its feasible side (``kernel._step``, ``kernel.passes``) and the point mass's
tables lie below the vehicle's limits (``olap.qss.tables.vehicle_tables``). A two-track car meets its envelope tables the
same way (they are within ~1e-4 m g of its exact envelope).

Each segment's equation is solved by Newton steps on its exact derivative (the grip tables
are linear in v per cell), from the last step's d(v^2)/ds: 1.9 evaluations a step on Spa
against 4.1 of the former fixed-point iterations, to 1e-13 of the root instead of 1e-10. The
step hands its end node's grip to the next step, and the first forward and reverse passes run
interleaved (``kernel.passes``).

The modules: ``kernel``, the sequential passes and the grip lookups they read; ``tables``, a
car's grip tabulated for them (the car gives it through ``qss_grip()``, ``olap.model``). The
passes run compiled by numba (cached on disk, ``kernel.compiled_passes``); without numba (or
with ``OLAP_NO_NUMBA=1``) the same Python functions run, with identical results to ~1e-12. Loading
the compiled kernel costs a process ~0.6 s, so a process's first laps run in Python until
they have cost about as much (``PYTHON_BUDGET``; ``solve_qss(use_numba=...)`` decides).
"""
from __future__ import annotations

import os
import time as _time
from functools import lru_cache

import numpy as np

from ..errors import OlapError
from ..lap import Lap, make_lap, segment_grade
from ..model import VehicleModel
from . import kernel
from ..errors import SolverError
from .road import road_apex_speeds, road_envelope_apex, road_envelope_grip, road_grip
from .tables import TABLE_DV, apex_speeds, drive_table, vehicle_tables

MAX_LAPS = 200  # passes of a closed lap that no corner limits, until its profile is periodic


@lru_cache(maxsize=None)
def numba_available() -> bool:
    """Whether the compiled kernel can be had: numba installed and OLAP_NO_NUMBA unset (checked
    without importing numba)."""
    import importlib.util

    return not os.environ.get("OLAP_NO_NUMBA") and importlib.util.find_spec("numba") is not None


@lru_cache(maxsize=None)
def _kernels(compiled: bool) -> dict:
    """The passes for each grip model ("ellipse", "envelope"): ``olap.qss.kernel.passes``, in
    pure Python or compiled by numba (``kernel.compiled_passes``, numba imported on first use;
    installed but broken: pure Python)."""
    if not compiled:
        return {model: kernel.passes for model in kernel.GRIPS}
    try:
        return {model: kernel.compiled_passes(model) for model in kernel.GRIPS}
    except Exception:  # noqa: BLE001 - numba installed but broken: pure Python
        return _kernels(False)


def _kernel(use_numba: bool | None, model: str = "ellipse"):
    """The passes of grip ``model``: compiled unless ``use_numba`` is False or numba is not
    available (``numba_available``)."""
    return _kernels(use_numba is not False and numba_available())[model]


# The first calls of a process run the pure-Python kernel: loading the compiled one costs
# ~0.6 s once per process (numba's import and start-up, the kernel read from numba's cache),
# ~100 QSS laps of a 4 km track in Python. Automatic (``use_numba=None``) runs Python until
# that much Python kernel time is spent (the next lap included, by its nodes), then numba: at
# most twice the cost of the better choice in hindsight, whatever the process does next.
PYTHON_BUDGET = 0.5  # s of pure-Python kernel time per process before the compiled kernel
# The same rule when numba's cache does not hold the kernel yet (``kernel_cached``): then the
# compiled kernel costs its compile, ~3 s a grip model on a quiet 2-core machine and 10-20 s on
# a loaded one (a bare `olap solve` in a fresh install paid 19 s of a 30 s call for it), so
# Python runs until it has cost about that much. A bare `olap solve` (~0.6 s of Python: its
# mesh check's three laps and the lap) then never compiles; a long run compiles once, and
# every later process loads the kernel from numba's cache.
COLD_PYTHON_BUDGET = 5.0  # s of pure-Python kernel time before compiling the kernel
PY_NODE_TIME = {"ellipse": 16e-6, "envelope": 35e-6,  # s per node, both passes (Spa, 1 m)
                "road_ellipse": 20e-6, "road_envelope": 70e-6}


class _Tier:
    """The process's account of the automatic choice: Python kernel time spent [s], whether
    the compiled kernel has been loaded."""

    python_s = 0.0
    compiled = False


def _auto_compiled(use_numba: bool | None, model: str, nodes: int) -> bool:
    """Whether ``solve_qss`` runs the compiled kernel (see ``PYTHON_BUDGET``; with numba's cache
    cold, ``COLD_PYTHON_BUDGET``)."""
    if use_numba is False or not numba_available():
        return False
    if use_numba or _Tier.compiled:
        return True
    budget = PYTHON_BUDGET if kernel_cached(model) else COLD_PYTHON_BUDGET
    return _Tier.python_s + nodes * PY_NODE_TIME[model] > budget


def _cached_mark(model: str):
    """The file that says numba's cache holds the compiled kernel of grip ``model`` (written
    after a compiled lap): in olap's cache folder (``olap.util.diskcache``), named by a hash
    of the kernel's source, numba's and Python's versions and NUMBA_CACHE_DIR; None with
    olap's cache off."""
    import sys
    from importlib import metadata

    from ..util import diskcache

    base = diskcache.cache_dir()
    if base is None:
        return None
    try:
        version = metadata.version("numba")
    except metadata.PackageNotFoundError:
        version = "?"
    k = diskcache.key("qss.kernel", model, version, sys.version_info[:2],
                      os.environ.get("NUMBA_CACHE_DIR", ""),
                      diskcache.source_digest(kernel.__name__))
    return base / "numba" / f"qss-{model}-{k}"


@lru_cache(maxsize=None)
def kernel_cached(model: str) -> bool:
    """Whether numba's cache holds the compiled kernel of grip ``model``, as far as olap knows
    (``_cached_mark``; olap's cache off: assumed so, loading costs ~0.6 s). Once per process."""
    mark = _cached_mark(model)
    return mark is None or mark.is_file()


def _mark_cached(model: str) -> None:
    """After a compiled lap: numba's cache holds the kernel of ``model`` (``_cached_mark``)."""
    if kernel_cached(model):
        return
    mark = _cached_mark(model)
    try:
        from ..util.fileio import write_text_atomic

        write_text_atomic(mark, "numba cache=True holds olap.qss.kernel for this model\n")
    except (OSError, OlapError):  # a cache folder that cannot be written: a cold start each time
        pass
    kernel_cached.cache_clear()


def solve_qss(track, vehicle: VehicleModel, *, use_numba: bool | None = None) -> Lap:
    """Quasi-steady-state lap of ``vehicle`` on ``track`` (eq. 7-13); see the module docstring.

    A sprint whose start speed is above what the car can brake down to before the first
    corner comes back with ``success=False`` and status ``'infeasible'``.

    use_numba: True runs the compiled kernel, False the pure-Python one (the same laps to
    ~1e-12), None (default) chooses: Python for a process's first laps, until they have cost
    about what loading the compiled kernel does (``PYTHON_BUDGET``), then compiled.
    """
    from .deployment import rule_based_lap

    return rule_based_lap(track, vehicle,
                          lambda powertrain: _passes_lap(track, vehicle, powertrain, use_numba))


def _passes_lap(track, vehicle, powertrain, use_numba) -> Lap:
    """The QSS lap of ``vehicle`` with the drive envelope of ``powertrain`` (its own, or a
    variant of it: a hybrid's deployment, ``olap.qss.deployment``; the grip tables are the
    car's either way)."""
    t0 = _time.perf_counter()
    closed = track.closed
    M = track.n_segments if closed else track.n_segments + 1
    kappa = np.ascontiguousarray(track.kappa[:M], dtype=float)
    cap = vehicle.speed_cap
    model, grip, FD = vehicle_tables(vehicle, cap)
    if powertrain is not vehicle.powertrain:
        FD = drive_table(powertrain, cap)
    if track.is_3d:  # the grip at each node's own load (olap.qss.road); kernel key: the index
        model, grip, vapex = _road(track, vehicle, cap, M)
        kappa = np.arange(M, dtype=float)
    else:
        vapex = np.ascontiguousarray(apex_speeds(vehicle, kappa, model, grip, cap),
                                     dtype=float)
    kd, cseg = vehicle.resistance_coeffs(segment_grade(track))
    cseg = np.ascontiguousarray(cseg, dtype=float)
    v_start = float(track.start_speed or 0.0) if not closed else 0.0
    dseg = np.ascontiguousarray(np.diff(track.s), dtype=float)  # segment lengths [m]
    compiled = _auto_compiled(use_numba, model, M)
    t_kernel = _time.perf_counter()
    fw, rv, laps = _kernels(compiled)[model](kappa, cseg, vapex, dseg, float(kd),
                                             float(vehicle.mass_long), float(vehicle.mass),
                                             TABLE_DV, grip, FD, closed, v_start, MAX_LAPS)
    if compiled:
        _Tier.compiled = True
        _mark_cached(model)
    else:
        _Tier.python_s += _time.perf_counter() - t_kernel
    v = np.minimum(fw, rv)
    if closed:
        v = np.concatenate([v, v[:1]])
    success, status, message = True, "ok", "QSS forward/reverse passes"
    if laps > MAX_LAPS:
        success, status = False, "not_periodic"
        message = (f"the closed-lap speed profile did not become periodic in {MAX_LAPS} passes "
                   f"(no corner limits the car)")
    if not closed and v_start > rv[0] + 1e-6:
        success, status = False, "infeasible"
        where = _first_limit(track, vehicle, vapex)
        message = (f"start speed {v_start:.2f} m/s ({v_start * 3.6:.1f} km/h) is above the "
                   f"{rv[0]:.2f} m/s ({rv[0] * 3.6:.1f} km/h) from which the car can still "
                   f"brake for {where}")
    channels = {"v_apex_mps": np.concatenate([vapex, vapex[:1]]) if closed else vapex}
    lap = make_lap(track, vehicle, v, method="qss", success=success, status=status,
                   message=message, solve_time=_time.perf_counter() - t0, channels=channels)
    return lap  # (on a 3D road its load and usage at the road frame's: olap.lap.make_lap)


def _road(track, vehicle, cap, nodes):
    """(model, grip, apex speeds) of ``vehicle`` at the first ``nodes`` nodes of the 3D road
    ``track`` (``olap.qss.road``: a point mass's "road_ellipse", a two-track car's
    "road_envelope" g-g-g-v tables); the car's ``qss_road_grip`` raises where its model has
    none."""
    kind, car = vehicle.qss_road_grip()
    if kind == "road_ellipse":
        grip = road_grip(car, track, nodes)
        vapex = road_apex_speeds(track, grip, cap)
    elif kind == "road_envelope":
        grip = road_envelope_grip(car, track, nodes, cap)
        vapex = road_envelope_apex(track, grip, cap)
    else:
        raise SolverError(f"{type(vehicle).__name__}.qss_road_grip(): kind {kind!r}; allowed: "
                          f"'road_ellipse', 'road_envelope'")
    return kind, grip, np.ascontiguousarray(vapex)


def _first_limit(track, vehicle, vapex):
    i = int(np.argmin(vapex[: max(2, len(vapex) // 2)]))
    return f"the corner at s = {track.s[i]:.0f} m (apex speed {vapex[i]:.1f} m/s)"
