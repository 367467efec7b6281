"""A built NLP, its cache, and a solution of it.

The NLP is built once per problem shape: the track's geometry (a fingerprint of its arrays,
so a track loaded again from the same file finds it), the line, the car's structure
(``vehicle.structure_key()``: what the expressions bake in; every other number of the car is
an NLP parameter), the regularisation, the planning mode and the threads.
"""
from __future__ import annotations

import hashlib
import time as _time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from . import ipopt, native
from .layout import Layout, segment_data

PLANNING = (None, "budget", "min_energy")  # what the running sum q counts
MAP_THREADS = 1  # threads evaluating the mapped segment functions: serial is faster on 2
#                 loaded cores (Spa, 2 m, min of 3: fixed line 0.66 vs 0.75 s, free 2.37 vs 2.51 s)


@dataclass(eq=False)
class NLP:
    """A built NLP: the IPOPT solver, its symbolic problem ({"x", "p", "f", "g"}, MX), the
    derivative Functions, the rows' bounds, the variable layout, the symbolic segment it was
    mapped from and the template car of its structure."""

    solver: object
    problem: dict
    derivatives: dict  # grad_f, jac_g, hess_lag: CasADi Functions
    lbg: np.ndarray
    ubg: np.ndarray
    layout: Layout
    line: str
    planning: str | None
    param_names: tuple
    build_time: float
    segment: object  # olap.ocp.transcription.Segment
    vehicle: object  # the template car (its structure; parameters are symbols in segment.car)
    data: object  # (len(DATA), nseg) DM: the segments' data d
    variants: dict = field(default_factory=dict)  # solvers with other IPOPT options
    ipopt_defaults: dict = field(default_factory=dict)  # the options ``solver`` was built with
    derived: dict = field(default_factory=dict)  # functions other modules derive, built once
    native: bool = False  # its segment functions run as native code (olap.ocp.native)

    @property
    def closed(self) -> bool:
        return self.layout.closed

    @property
    def regen(self) -> bool:
        return "fr" in self.layout

    def parameters(self, vehicle) -> np.ndarray:
        """The NLP parameter values p of ``vehicle``."""
        return np.array([float(vehicle.get(n)) for n in self.param_names])


def _dropped():
    return None


@dataclass(frozen=True, eq=False)
class OCPSolution:
    """The solver state of a solved OCP lap (``Lap.solution``): the NLP, the primal x, the
    multipliers of the bounds lam_x and of the rows lam_g, the parameter values p, and the
    energy budget [J] or time cap [s] it was solved with (``limit``; None: none). It holds an
    in-process NLP: a lap sent to another process (pickled) arrives with ``solution=None``;
    copies share it."""

    nlp: NLP
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    p: np.ndarray
    limit: float | None = None

    def __reduce__(self):  # pickles as None: the NLP (CasADi, threads) stays in its process
        return (_dropped, ())

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def track_fingerprint(track) -> tuple:
    """What the NLP takes of a track: closed or not, the nominal step, and a hash of the
    arc lengths, curvatures and grades, and of a 3D road's banking, normal curvature and
    torsion (a track loaded twice from one file has one)."""
    h = hashlib.blake2b(digest_size=16)
    road = (track.banking, track.kappa_n, track.torsion) if getattr(track, "is_3d", False) \
        else ()
    for a in (track.s, track.kappa, track.grade) + road:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return (bool(track.closed), float(track.ds), h.hexdigest())


@dataclass(frozen=True)
class NLPKey:
    """The cache key of a built NLP (the fields that compare), with the track and the car
    the first build takes its data and its template from (``track``, ``vehicle``: not
    compared)."""

    track_id: tuple
    line: str
    structure: tuple
    regularisation: float
    planning: str | None
    threads: int
    native: bool  # compiled segment functions (olap.ocp.native) or CasADi's virtual machine
    track: object = field(compare=False, repr=False)
    vehicle: object = field(compare=False, repr=False)

    @classmethod
    def of(cls, track, vehicle, line, regularisation, planning, threads=MAP_THREADS):
        return cls(track_id=track_fingerprint(track), line=line,
                   structure=vehicle.structure_key(), regularisation=float(regularisation),
                   planning=planning, threads=int(threads), native=native.enabled(),
                   track=track, vehicle=vehicle)


def build(key: NLPKey) -> NLP:
    """Build the NLP of ``key``: the layout, the segment (``olap.ocp.transcription``), the
    mapped assembly (``olap.ocp.assembly``) and the IPOPT solver. With planning a running sum
    q of the segments' store energy ("budget") or time ("min_energy") keeps the KKT matrix
    banded: the budget or cap is a bound on the last q."""
    import casadi as ca

    from .assembly import assemble
    from .chain_terms import takes_braking
    from .transcription import segment

    t0 = _time.perf_counter()
    track, vehicle = key.track, key.vehicle
    # the braking share the powertrain takes: with planning, or with powertrain states (the
    # battery charges by it)
    regen = takes_braking(vehicle.powertrain) and (
        key.planning is not None or vehicle.powertrain_states() is not None)
    layout = Layout.of(vehicle, key.line, key.planning, regen, track.n_segments, track.closed)
    seg = segment(vehicle, layout, key.line, key.regularisation, key.planning,
                  road=bool(getattr(track, "is_3d", False)))
    data = ca.DM(segment_data(track))
    asm = assemble(seg, layout.local, data, layout.nx, key.threads, key.native)
    defaults = dict(ipopt.LINE_IPOPT[key.line])
    if getattr(track, "is_3d", False):  # (a flat road's options as before the 3D road)
        defaults.update(ipopt.ROAD_IPOPT)
    return NLP(solver=ipopt.solver(asm.problem, asm.derivatives, defaults), problem=asm.problem,
               ipopt_defaults=defaults,
               derivatives=asm.derivatives, lbg=asm.lbg, ubg=asm.ubg, layout=layout,
               line=key.line, planning=key.planning, param_names=vehicle.parameter_names(),
               build_time=_time.perf_counter() - t0, segment=seg, vehicle=vehicle, data=data,
               native=key.native)


cached_build = lru_cache(maxsize=16)(build)  # by NLPKey: a parameter change reuses the NLP
