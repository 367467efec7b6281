"""Minimum-time optimal control of a car on a discretised track (IPOPT via CasADi).

The problem, in the spatial domain (arc length s of the centre line as independent variable):

    minimise    T = sum_i 2 ds sigma_i / (v_i + v_i+1)                     (lap time)
    states      v (speed); free line also n (lateral offset), xi (heading error)
    controls    fd, fb >= 0 (tyre drive / brake force, constant per segment); free line ay
                (at the nodes); with energy planning on an electric car fb = fbm + fr,
                its mechanical and regenerative shares, both >= 0. A quasi-static car's
                fixed-line minimum-time problem carries no force controls: its net force
                F = fd - fb is the one the dynamics ask, and the rows bound F (drive) and -F
                (brake), so fd + fb <= grip reads |F| <= grip (``layout.Layout.net``)
    dynamics    M (v_i+1^2 - v_i^2) / (2 ds sigma_i) = F_i - kd vbar_i^2 - c_i, F_i = fd_i - fb_i
                (a dynamic car's tyre force along the path: ``ocp_tangential_force``)
                n'  = sigma sin(xi),  xi' = sigma ay / v^2 - kappa        (trapezoidal)
                sigma = (1 - n kappa) / cos(xi), per segment the mean of its two nodes
    path        node:    (a_i / Fx_max(v_i))^2 + (m ay_i / Fy_max(v_i))^2 <= 1, a_i >= 0
                         (a: the grip the lateral force leaves, eq. 13; eq. 9-10 at a = 0)
                segment: fd_i + fb_i <= (a_i + a_i+1) / 2 (trapezoidal grip over the segment)
                         powertrain envelope at vbar (eq. 5, 8b)
                bounds:  -w_right + w/2 <= n <= w_left - w/2, 1 - n kappa >= 0.1
    boundary    closed lap: periodic; sprint: v_0 = start speed
    planning    E = sum_i store_power(fd_i vm_i, fr_i vm_i) dt_i <= budget, 0 <= fr <= fb,
                fr vm_i <= P_cap (regen_power; a fuel-cut engine's friction at the wheels), vm_i
                = (v_i + v_i+1)/2; or minimise E with T <= cap (``planning="min_energy"``).
                store_power: the car's loss chain (``olap.ocp.chain_terms``; constant
                efficiencies: fd_i L_i / eta - eta_regen fr_i L_i). E is the store energy on
                the force variables: its smooth upper bound (fd >= max(fd - fb, 0)), equal to
                it where fd fb = 0 and fr is at its cap, as at every optimum where E binds

with M = m + m_f, vbar^2 the mean of the segment's nodes' v^2, L_i = ds sigma_i, and on the fixed
line n = xi = 0, ay = v^2 kappa. This is the QSS's discretisation (``olap.qss``)
exactly, so the QSS lap is a feasible point and the warm start, and the OCP lap time is <= the
QSS's.

A two-track car (``olap.vehicle.two_track``) drives on its own envelope, in closed form: each node has
a drive grip a_i and a braking grip ab_i (with ideal brakes also the front axle's part abf_i),
and the rows of ``TwoTrackVehicle.envelope_rows`` hold at (v_i, ay_i, a_i) and
(v_i, ay_i, -ab_i): every loaded wheel inside its own friction ellipse under the load transfer
its force causes, each axle holding its yaw-balanced share of m ay. The segment rows become
fd_i <= (a_i + a_i+1)/2 and fb_i <= (ab_i + ab_i+1)/2. The QSS reads the same envelope from
exactly solved tables, so its lap is feasible here to their interpolation (~1e-4 of the load).

The scheme is second-order in ds (trapezoidal grip, resistance and powertrain at the segment's
mean v^2; trapezoidal n, xi).

The NLP is built once per problem shape: one SX function of a segment and its exact derivatives,
mapped over all segments (``Function.map``), with the global gradient, Jacobian and Hessian
assembled from the mapped blocks by constant sparse index maps. Vehicle parameters are NLP
parameters, so ``LapOCP.solve(vehicle=...)`` re-solves a changed car without rebuilding.

The car decides its own part: its node variables and segment controls, rows, tangential
force, objective terms, channels, bounds, guess, warm start, NLP parameters and structure
(``ocp_node_variables``, ``ocp_segment_variables``, ``ocp_scales``, ``ocp_path_rows``,
``ocp_tangential_force``, ``ocp_objective_terms``, ``ocp_channels``, ``ocp_node_bounds``,
``ocp_node_guess``, ``ocp_warm_start_from``, ``parameter_names``, ``structure_key``, ``serves``:
``olap.vehicle.point_mass`` for the point mass, ``olap.vehicle.two_track.rows`` for the two-track car,
``olap.vehicle.dynamic.rows`` for the dynamic car, whose rows sit at each segment's midpoint). The modules:

* ``layout``: the decision variables by name (``Layout``), the segment's data;
* ``transcription``: one segment: decision variables, objective, dynamics, path constraints;
* ``lap_ocp``: ``LapOCP``: boundary conditions and bounds, initial guess, solve,
  post-processing;
* ``nlp``: the built NLP, its cache, ``OCPSolution`` (``Lap.solution``);
* ``assembly``: the mapped sparse assembly; ``native``: its segment functions compiled by
  the machine's C compiler and cached on disk; ``ipopt``: the IPOPT plumbing;
* ``budget``: the budgeted solve and the minimum-energy lap; ``solve``: ``solve_ocp``.
"""

from .budget import MIN_ENERGY_TIME_FACTOR, minimum_energy, solve_with_budget
from .ipopt import DEFAULT_IPOPT
from .lap_ocp import (SIGMA_MIN, SLOWER_TOL, V_FLOOR, XI_MAX, LapOCP, energy_scale,
                      initial_guess, parameter_names, time_scale, variable_bounds)
from .layout import V_SCALE, Layout
from .nlp import MAP_THREADS, NLP, PLANNING, OCPSolution, cached_build
from .nlp import cached_build as _build  # bench/bench_ocp.py clears its cache
from .solve import solve_ocp

__all__ = ["DEFAULT_IPOPT", "MAP_THREADS", "MIN_ENERGY_TIME_FACTOR", "NLP", "PLANNING",
           "SIGMA_MIN", "SLOWER_TOL", "V_FLOOR", "V_SCALE", "XI_MAX", "Layout", "LapOCP",
           "OCPSolution", "cached_build", "energy_scale", "initial_guess", "minimum_energy",
           "parameter_names", "solve_ocp", "solve_with_budget", "time_scale",
           "variable_bounds"]
