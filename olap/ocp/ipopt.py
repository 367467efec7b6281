"""IPOPT plumbing: the default options, solver variants for other options (built once per
NLP from the same symbolic problem), CasADi's bundled OpenBLAS on one thread, and Ctrl-C
during a solve reaching the caller as ``KeyboardInterrupt``."""
from __future__ import annotations

from contextlib import contextmanager
from functools import lru_cache

from .. import progress as _progress  # the live iteration line (olap.progress)
from ..errors import SolverError

DEFAULT_IPOPT = {
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    # from a (near-)feasible QSS warm start a monotone barrier from mu = 0.01 takes the fewest
    # iterations (Spa, ds = 5 m, free line: 36 vs 51 adaptive); the retry uses adaptive
    "mu_strategy": "monotone",
    "mu_init": 1e-2,
    # no iterative refinement step unless the residual asks for one: a back-solve less per
    # iteration (Spa, 2 m, callgrind: fixed line -14 %, free line -9.5 % of the instructions
    # of a solve; the same iterations and laps)
    "min_refinement_steps": 0,
    # MUMPS's working space: 100 % above its own estimate instead of IPOPT's 1000 %. The
    # 11x workspace was allocated and touched at every factorisation (page faults: wall above
    # CPU); the same iterations and laps, bit for bit (Spa, 2 m, 310 kW LMP3, min of 3: fixed
    # line solve 0.39-0.40 -> 0.36 s, free line 1.83-1.87 -> 1.61 s; 10 and 50 % the same
    # figures). Should MUMPS need more, IPOPT raises it and factorises again (its -9 retry).
    "mumps_mem_percent": 100,
    "max_iter": 500,
    "tol": 1e-6,
    "acceptable_tol": 1e-4,
    "print_level": 0,
    "sb": "yes",
}
# the second attempt's barrier (its barrier_tol_factor IPOPT's own: the retry is the attempt
# of before the fixed line's 300 below, unchanged)
RETRY_IPOPT = {"mu_strategy": "adaptive", "mu_init": 1e-1, "barrier_tol_factor": 10.0}
# per line, over DEFAULT_IPOPT: the fixed line starts from a QSS lap within ~0.1 % of its
# optimum, where a lower first barrier saves iterations (Spa, Monza, Norisring, Budapest,
# Suzuka, Sakhir at 2 m, three cars: 18 against 19 iterations on average, none more than one
# worse; on the free line, whose line the QSS does not know, it costs: Spa 47 against 38).
# Fixed line, barrier_tol_factor 300 (IPOPT's 10): each barrier problem is left once its error
# is below 300 mu, the next mu sooner; from the near-optimal QSS start the early barrier
# problems need not be solved tightly (the last one is, to tol). Spa, Monza, Norisring,
# Budapest, Suzuka, Sakhir at 2 m, LMP3 with 310 kW: 102 -> 90 iterations (none worse; Spa
# 20 -> 17: solve 0.51 -> 0.44 s, min of 3); electric prototype, 4 of them: 71 -> 59;
# two-track LMP3, 3 of them: 54 -> 48; laps within 4e-7 of the default's. 100: 94, 1000: 87
# (Spa 18); on the free line it costs (Spa 39 -> 40 at 100, 65 at 1000).
# bench/robustness.py (LMP3, 25 circuits x ds 5, 2 m x both lines; 100 of 100 converged
# before and after): fixed line 849 -> 755 iterations, no lap changed (to the ms shown).
# Free line: no change. mu_init 3e-2 saved iterations (six circuits at 2 m, 310 kW: 214 ->
# 201, Spa 39 -> 34, solve 1.92 -> 1.62 s) but lands Montreal at 5 m (LMP3) in another local
# optimum, 94.570 against 94.551 s; so do 2e-2, 5e-2 and 1e-1: the free line's lap depends on
# the barrier path, and the default keeps today's laps. So does a bound on the point mass's
# ay (1.1-10 x its largest lateral limit, never reached; IPOPT's first steps reach 15 g on
# Spa's straights, where the friction row's linearisation hardly holds ay): 1823 -> 1679
# iterations over bench/robustness.py's 50 free-line runs (Spa 2 m 39 -> 33), but Montreal at
# 5 m lands in a slower optimum at its hairpin (94.570 s, a 7 m/s apex) and Shanghai at 2 m
# +3e-6, whatever the bound and mu_init.
# Fixed line, bound pushes of 1e-4 (IPOPT's 1e-2): the QSS start holds many speeds at their
# apex bounds and grips at 0; IPOPT's push moves each into the interior by 1e-2 of its scale,
# ~0.5 m/s at an apex, which puts the force rows (the dynamics) out by up to ~2-4 m g there,
# iterations of short steps to win back. With the net force alone (``layout.Layout.net``),
# bench/robustness.py's circuits, fixed line, 25 x ds 5, 2 m: LMP3 710 -> 717 iterations
# (755 before the net force), two-track LMP3 883 -> 778 (837); laps within 3.7e-7 of before
# the net force. Spa 2 m, 310 kW LMP3: point mass 17 -> 17, two-track 20 -> 16. 1e-3 saved as
# many (706, 781) but left the two-track car on Estoril at 5 m where the gradients misread
# the active set (tests/test_two_track_solvers: dT/d cog_height 0.343 against 0.486).
# Free line, first_hessian_perturbation 1 (IPOPT's 1e-4): its Hessian is indefinite on the
# first iterations, and the first inertia correction lands at 1 (Spa, 2 m: IPOPT's ramp 1e-4,
# 1e-2, 1 cost two more factorisations, the same steps after): Spa 2 m, 310 kW LMP3, the same
# 39 iterations and lap to every digit, 14.81 -> 14.38 G instructions (callgrind, IPOPT's
# call). bench/robustness.py's 50 free-line runs: LMP3 1823 -> 1831 iterations (7 circuits
# take other steps), two-track LMP3 1918 -> 1839; every lap within 2.4e-7.
LINE_IPOPT = {"fixed": {"mu_init": 1e-3, "barrier_tol_factor": 300.0, "bound_push": 1e-4,
                        "bound_frac": 1e-4}, "free": {"first_hessian_perturbation": 1.0}}
# over those on a 3D road (``track.is_3d``): no least-squares estimate of the rows' first
# multipliers (IPOPT's constr_mult_init_max 1000: the estimate is used when no multiplier
# exceeds it), they start at 0. On Catalunya 3D (fastest-lap's catalunya_3d.xml, 5 m, free
# line) the estimate sent the F1 car's quasi-static twin's first step to multipliers of ~5e11
# on the heading rows of its long banked right-hander (s ~ 3.05 km), its Hessian to a
# regularisation of 1e12 and 40 iterations of short steps: 93 iterations and 8.3 s of CPU
# against 30 and 1.0 s, the same lap (76.970 s); the dynamic car from the twin's lap 63 -> 39
# iterations (76.628 s both). On the flat twin it costs (31 -> 33, dynamic 56 -> 66): flat
# roads keep IPOPT's estimate. bench/bench_3d.py measures every model.
ROAD_IPOPT = {"constr_mult_init_max": 0.0}
# over those for a planning NLP (an energy budget or a time cap; ``call``): IPOPT's own barrier
# stop test. From the previous budget's lap the 300 saved nothing (Spa 2 m, electric
# prototype, the four budgets of the Pareto front: 138 against 139 iterations), and it moves
# the laps at a budget within IPOPT's bound relaxation (1e-8): a lap of tests/test_stint.py
# then ends 1e-8 above its budget and the equal-energy baseline's budgets differ by 1e-8
# (the test asks 1e-9; at 100 it passes but two budgets' energies coincide, a divide by zero
# in stint's slopes). A variant solver, built once per planning NLP (~12 ms on Spa at 2 m).
# From the previous budget's lap (or the unconstrained one), which breaks the new budget:
# mu_init 1e-2 with bound pushes of 0.1 (IPOPT's 1e-2) moves the start further inside the
# bounds, and the constraint multipliers take the bound multipliers' step (alpha_for_y
# "bound-mult"; IPOPT's "primal", whose short early steps left them behind). Electric
# prototype, fixed line, the Pareto front's four budgets in its two chains: Spa 147 -> 124
# iterations, Monza 110 -> 93, Budapest 93 -> 79, Norisring 92 -> 77; the LMP3 on Spa 105 ->
# 91; free line at 5 m, Spa 112 -> 98, Budapest 108 -> 93; the same laps (within 3e-7). Each
# alone saved less (bound-mult 147 -> 140, with mu_init 1e-2 130).
# The rows' first multipliers at 0 (constr_mult_init_max 0, as on a 3D road), not IPOPT's
# least-squares estimate: from a lap that breaks its budget the estimate starts the energy
# row's running sum at multipliers that make the Hessian indefinite (regularisations of up to
# 1e2 on the first iterations, Spa 2 m, the LMP3's Willans engine). The four budgets 95 ... 80 %
# each from the minimum-time lap, fixed line, 2 m: LMP3 Spa 122 -> 107 iterations, Monza
# 119 -> 95, Budapest 147 -> 102; electric prototype Spa 175 -> 156, Monza 117 -> 99,
# Budapest 173 -> 135; the same laps (to 1e-4 s shown); the constant chain of before the loss
# chain gained nothing (91 -> 91).
PLANNING_IPOPT = {"barrier_tol_factor": 10.0, "mu_init": 1e-2, "alpha_for_y": "bound-mult",
                  "bound_push": 0.1, "bound_frac": 0.1, "constr_mult_init_max": 0.0}


# CasADi's own options of the solver: no gradient of the Lagrangian in p (lam_p, which nothing
# here reads) and so no 'nlp_grad' function, the reverse-mode derivative of f and g that
# nlpsol otherwise builds when it is created (the solve never calls it): creating the solver
# of a two-track car's fixed line on Spa at 2 m 45 -> 2 ms in a fresh process, and the native
# code needs no adjoints of f and g (olap.ocp.native)
NLPSOL_OPTIONS = {"calc_lam_p": False, "no_nlp_grad": True}


@lru_cache(maxsize=1)
def _single_thread_blas() -> bool:
    """Run CasADi's bundled OpenBLAS (MUMPS's dense kernels) on one thread, unless the user set
    OPENBLAS_NUM_THREADS. The KKT systems here are banded and their dense fronts tiny; OpenBLAS's
    worker threads only spin against the thread-mapped function evaluations (Spa at 2 m, fixed
    line: 1.59 -> 1.21 s on 2 cores). Only CasADi's private copy is touched, not numpy's. Once
    per process; True if it was applied."""
    import ctypes
    import os

    import casadi as ca

    if "OPENBLAS_NUM_THREADS" in os.environ:
        return False
    path = os.path.join(os.path.dirname(ca.__file__), "libcasadi-tp-openblas.so.0")
    try:
        ctypes.CDLL(path).openblas_set_num_threads(1)
    except (OSError, AttributeError):  # another platform or build: leave it as it is
        return False
    return True


# glibc's malloc: blocks up to this size come from the heap, and freed memory stays with the
# process until this much lies free at the heap's top: glibc's own rule (trim at twice the
# mmap threshold) with its dynamic thresholds' 32 and 64 MiB raised to cover a two-track free
# line's workspace at 0.5 m on Spa (~220 MiB); a larger one is mapped afresh, as before
MALLOC_MMAP_THRESHOLD = 256 << 20  # bytes
MALLOC_TRIM_THRESHOLD = 512 << 20  # bytes
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (<malloc.h>)


@lru_cache(maxsize=1)
def _reuse_freed_memory() -> bool:
    """Let glibc's malloc keep MUMPS's working space between factorisations. MUMPS allocates its
    workspace at every factorisation and frees it after; above glibc's largest dynamic mmap
    threshold (32 MiB) each allocation is a fresh mmap, every page of it a page fault, and the
    kernel zeroes it again. Spa, 2 m, the two-track LMP3's free line (a 56 MiB workspace):
    ~190,000 page faults and 0.35-0.45 s of system time a solve, 2.35-2.41 -> 2.01-2.02 s
    (min of 4); at 1 m, point mass 3.72 -> 2.93 s, two-track car 5.26 -> 4.76 s; the same
    iterations and laps. Below 32 MiB glibc already reuses the memory (nothing changes
    there). The price: up to MALLOC_TRIM_THRESHOLD of freed memory stays with the process.
    Process-wide, set once (MALLOC_MMAP_THRESHOLD, MALLOC_TRIM_THRESHOLD); left alone
    where the user configured malloc (MALLOC_MMAP_THRESHOLD_, MALLOC_TRIM_THRESHOLD_ or a
    glibc.malloc tunable in GLIBC_TUNABLES) or the C library is not glibc (Linux only). True if
    applied."""
    import ctypes
    import os
    import sys

    if not sys.platform.startswith("linux"):
        return False
    if any(k in os.environ for k in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")) \
            or "glibc.malloc" in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # glibc's, and with it glibc's mallopt parameters
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MALLOC_MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, MALLOC_TRIM_THRESHOLD))


def solver(problem, derivatives, options, callback=None):
    """An IPOPT solver of ``problem`` with its exact ``derivatives`` and ``options`` over
    DEFAULT_IPOPT; ``callback``: CasADi's iteration_callback (``olap.progress``)."""
    import casadi as ca

    _single_thread_blas()
    _reuse_freed_memory()
    extra = {} if callback is None else {"iteration_callback": callback}
    return ca.nlpsol("lap_ocp", "ipopt", problem,
                     {"ipopt": dict(DEFAULT_IPOPT, **options), "print_time": False,
                      "error_on_fail": False, **NLPSOL_OPTIONS, **derivatives, **extra})


def call(nlp, x0, p, lbx, ubx, lbg, ubg, ipopt_opts, **multipliers):
    """Run IPOPT on ``nlp`` (an ``olap.ocp.nlp.NLP``); other options than the defaults use a
    solver variant built (once) from the same symbolic problem. ``multipliers``: lam_x0,
    lam_g0 to start from (none by default: ``olap.ocp.lap_ocp.warm_start_point``). Returns
    (solution dict, stats). The options are over the NLP's own defaults
    (``nlp.ipopt_defaults``: ``LINE_IPOPT`` of its line), which its solver was built with,
    and for a planning NLP ``PLANNING_IPOPT`` over them (a variant)."""
    solver_ = nlp.solver
    if ipopt_opts and not isinstance(ipopt_opts, dict):
        raise SolverError(f"ipopt options must be a table of IPOPT options, got "
                          f"{ipopt_opts!r}")
    planning = PLANNING_IPOPT if getattr(nlp, "planning", None) is not None else {}
    ipopt_opts = {**nlp.ipopt_defaults, **planning, **(ipopt_opts or {})}
    if ipopt_opts != nlp.ipopt_defaults:
        key = tuple(sorted(ipopt_opts.items()))
        if key not in nlp.variants:
            try:
                nlp.variants[key] = solver(nlp.problem, nlp.derivatives, ipopt_opts)
            except RuntimeError as exc:
                detail = str(exc).strip().splitlines()[-1]
                detail = detail.split(": ", 1)[-1] if ": " in detail else detail
                raise SolverError(f"[solver] ipopt: {detail} (see the IPOPT options "
                                  f"reference)") from None
        solver_ = nlp.variants[key]
    with _interrupts() as interrupted, \
            _progress.ipopt_solve(nlp, solver_, ipopt_opts, lbg, ubg, solver) as solver_:
        # (progress hook: the same solver with an iteration callback inside ipopt_lines)
        sol = solver_(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **multipliers)
    if interrupted:  # CasADi turns Ctrl-C into an IPOPT failure: it is the user's stop
        raise KeyboardInterrupt
    return sol, solver_.stats()


@contextmanager
def _interrupts():
    """Notice a Ctrl-C (SIGINT) during an IPOPT call. CasADi checks for signals between
    iterations, catches the KeyboardInterrupt and returns the solve as failed
    ("NonIpopt_Exception_Thrown"), which would read as an unconverged lap and be retried; the
    yielded list is non-empty after such an interrupt, so the caller re-raises it. Only the main
    thread can handle signals; elsewhere this does nothing."""
    import signal
    import threading

    hits = []
    if threading.current_thread() is not threading.main_thread():
        yield hits
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN or previous is None:  # Ctrl-C ignored here (or not Python's)
        yield hits
        return

    def handler(signum, frame):
        hits.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield hits
    finally:
        signal.signal(signal.SIGINT, previous)
