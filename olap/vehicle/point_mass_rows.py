"""The point mass's side of the minimum-time OCP (``olap.ocp``): its NLP parameters and
structure, its node variable, its constraint rows, their bounds and their warm start. A mixin of
``olap.vehicle.Vehicle``; the two-track car implements the same methods
(``olap.vehicle.two_track.rows``), and the OCP calls nothing else of either model.

The point mass has one node variable, the longitudinal grip the lateral force leaves,
a = Fx_max sqrt(1 - (m ay / Fy_max)^2) (eq. 13), held by two rows: the friction ellipse at the
segment's end node and the trapezoidal grip over the segment.
"""
from __future__ import annotations

import math

import numpy as np

from . import powertrain as _powertrain

PARAMS = ("mass", "rotating_mass", "aero.cda", "aero.cla", "aero.rho", "tyre.frr", "tyre.fz0",
          "tyre.pdx1", "tyre.pdx2", "tyre.pdy1", "tyre.pdy2", "tyre.pdy3", "tyre.gamma",
          "tyre.lambda_mux", "tyre.lambda_muy")  # every number of the car's chassis and tyre
GRADIENT_PARAMS = ("mass", "aero.cda", "aero.cla", "tyre.frr", "tyre.pdx1", "tyre.pdx2",
                   "tyre.pdy1", "tyre.pdy2")  # gradients' default (with the power parameter)


class PointMassRows:
    """The OCP interface of ``Vehicle`` (the methods every vehicle model implements)."""

    # the car's QSS lap is a feasible point of its fixed-line OCP (the same discretisation and
    # limits): a converged OCP lap slower than it is a false convergence
    qss_feasible_in_ocp = True
    # its tangential force is fd - fb and its rows bound them from above: a fixed-line
    # minimum-time NLP carries its net force alone (``olap.ocp.layout.Layout.net``)
    ocp_net_force = True

    # ------------------------------------------------------------------ the NLP's shape
    def structure_key(self) -> tuple:
        """What the built NLP depends on beyond its parameter values: the model and the
        powertrain's constants (``olap.vehicle.powertrain.structure_key``)."""
        return ("point_mass", _powertrain.structure_key(self.powertrain))

    def serves(self, key) -> bool:
        """Whether an NLP built for this car's structure solves a car of structure ``key``:
        only the same structure."""
        return key == self.structure_key()

    def parameter_names(self) -> tuple:
        """The vehicle parameters that are NLP parameters (a re-solve with other values needs
        no rebuild): mass, aero and tyre, and the powertrain's (``olap.vehicle.powertrain``)."""
        return PARAMS + _powertrain.parameter_names(self.powertrain)

    def default_gradient_parameters(self) -> tuple:
        """The parameters ``olap.gradients`` differentiates by default: mass, cda, cla, frr,
        pdx1, pdx2, pdy1, pdy2 and the power (``max_power``, an ICE's ``torque_factor``)."""
        return GRADIENT_PARAMS + (_powertrain.POWER_PARAMETER[self.powertrain.kind],)

    # ------------------------------------------------------------------ rows
    def ocp_node_variables(self, line) -> tuple:
        """The car's own node variables, forces in units of m g: ("a",), the longitudinal
        grip the lateral force leaves (eq. 13), the same for driving and braking (any
        ``line``)."""
        return ("a",)

    def ocp_segment_variables(self, line) -> tuple:
        """The car's own segment controls beyond fd, fb: none."""
        return ()

    def ocp_scales(self, line) -> dict:
        """Scales of the car's own variables (the NLP holds value / scale): none beyond the
        default, a force in units of m g."""
        return {}

    def ocp_tangential_force(self, car, seg, line):
        """The segment's net tyre force along the path [N] for its dynamics row (eq. 1):
        fd - fb (the point mass has no other tyre force along its path)."""
        return seg.fd - seg.fb

    def ocp_objective_terms(self, car, seg, line):
        """The car's own terms of the segment's objective: none (0.0)."""
        return 0.0

    def ocp_channels(self, car, seg, line) -> dict:
        """Per-segment channels of an optimal lap the car adds ({name: expression}): none."""
        return {}

    def ocp_failure_hint(self, track, line):
        """Why an OCP of this car on ``track`` may have failed, when the car can tell (a line
        beyond its limits), for the lap's message; else None."""
        return None

    def ocp_warm_start(self, track, line):
        """The lap an OCP of this car starts from by default: its QSS lap (``olap.qss``)."""
        from ..qss import solve_qss

        return solve_qss(track, self)

    def ocp_path_rows(self, car, seg, line) -> list:
        """Rows (expression, lower, upper) of one segment: the friction ellipse at its end
        node bounds the grip a left by the lateral force, (a1 / Fx_max(v1))^2 +
        (m ay1 / Fy_max(v1))^2 <= 1 (eq. 13; with a >= 0 also the pure lateral limit, eq.
        9-10), and the segment's force is within the trapezoidal mean of its nodes' grip,
        (fd + fb - (a0 + a1) / 2) / (m g) <= 0; with its net force F alone (``seg.net``)
        |F| <= (a0 + a1) / 2, two rows. ``car``: this car with CasADi symbols for its NLP
        parameters; ``seg`` (``olap.ocp.transcription.SegmentState``): its nodes node0,
        node1 (v [m/s], w = v^2, ay [m/s^2], kappa [1/m] and grips [N]) and its drive and
        brake force fd, fb [N] (``seg.drive``, ``seg.brake``: F and -F with the net force)."""
        from . import G

        node0, node1 = seg.node0, seg.node1
        mg = car.mass * G
        grip = 0.5 * (node0.a + node1.a)
        forces = (seg.drive, seg.brake) if seg.net else (seg.fd + seg.fb,)
        return [(car.friction_usage(node1.v, node1.a, car.mass * node1.ay), -math.inf, 1.0)] + \
            [((f - grip) / mg, -math.inf, 0.0) for f in forces]

    def ocp_node_bounds(self, line, kappa, start=None) -> dict:
        """Bounds (lower, upper) of the node variables over the nodes of curvature ``kappa``
        [1/m], in SI units: v [m/s] up to the speed cap, the grip a [N] >= 0. ``start``:
        (v0 [m/s], fy0 [N]), a sprint's first node, where no segment's ellipse row bounds the
        grip: a0 <= Fx_max sqrt(1 - (fy0 / Fy_max)^2) there (eq. 13)."""
        hi = np.full(len(kappa), np.inf)
        if start is not None:
            hi[0] = float(self.longitudinal_limit(*start))
        return {"v": (0.0, self.speed_cap), "a": (0.0, hi)}

    def ocp_node_guess(self, lap, v, ay) -> dict:
        """The node variables [N] of a warm start at its node speeds v [m/s] and lateral
        accelerations ay [m/s^2]: the exact grip a = longitudinal_limit(v, m ay) (eq. 13),
        whatever lap it comes from."""
        return {"a": self.longitudinal_limit(v, self.mass * ay)}
