"""The powertrain's states as one declared group: the battery's state of charge
(``olap.vehicle.battery_state``) and the temperatures of the thermal network
(``olap.vehicle.thermal``), with their bounds, scales, start values and their dynamics.

The inputs per segment are the electric chain's powers (``LossChain.electric_flows``, W):
the battery's terminal power and the heat of the machines and of the inverters. The states
x = (SOC, T_machine, T_inverter, T_battery, T_coolant_<loop>, ...) follow dx/dt = f(x, u):

    dSOC/dt = -I(P_t, SOC, T_battery) / Q,      C dT/dt = Q_loss - hA (T - T_sink), ...

over a segment of time dt by the implicit midpoint rule (A-stable, second order, exact for a
constant current's linear SOC):

    x1 - x0 = dt f((x0 + x1) / 2, u)                                        (``step``)

which the OCP takes as equality rows (``segment_function``: one CasADi Function per group,
built once) and a lap's post-processing solves forward, segment by segment (``integrate``).
SI units: SOC [-], T [K], power [W], time [s].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from ..errors import SolverError, VehicleError

# W: LossChain.electric_flows' keys (the machine's electric input driving, "deploy", and its
# output harvesting, "harvest": the inputs of a hybrid's per-lap energy counters)
INPUTS = ("terminal", "machine", "inverter", "deploy", "harvest")
OUTPUTS = ("current", "voltage", "battery_heat")  # A, V, W at the segment's midpoint
T_SCALE = 100.0  # K: the NLP holds T / T_SCALE
STEP_TOL = 1e-12  # the forward integration's fixed point, on the scaled states
STEP_ITER = 60


@dataclass(frozen=True)
class PowertrainStates:
    """The group (module docstring): ``battery`` (a ``BatteryState``, or None: no SOC) and
    ``thermal`` (a ``Thermal``, or None: no temperatures)."""

    battery: object | None = None
    thermal: object | None = None
    # {name: value} replacing the file's start values (``with_start``: a lap of a stint
    # starting where the last ended); not part of the NLP's structure (no compare, no hash):
    # the OCP takes the start values as bounds
    start_values: tuple = field(default=(), compare=False, hash=False)
    # {name: upper bound at the lap's last node} (``with_start``'s ``end``: a reserve a
    # stint's lap leaves for the next), likewise no part of the structure
    end_limits: tuple = field(default=(), compare=False, hash=False)
    # energy counters of a hybrid's rules per lap: ((name, input, cap [J]), ...): the state
    # E = int u[input] dt [J] from 0 at the lap's start, within [0, cap] at every node
    counters: tuple = ()
    # the net SOC change a lap must end with (SOC_end = SOC_start + soc_net: the last node's
    # bounds), or None: free
    soc_net: float | None = None

    def __post_init__(self):
        if self.battery is None and self.thermal is None:
            raise VehicleError("vehicle.powertrain: powertrain states need a battery with a "
                               "state of charge or a [vehicle.powertrain.thermal] table")
        if self.thermal is not None and self.thermal.mass("battery") is not None \
                and self.battery is None:
            raise VehicleError("[vehicle.powertrain.thermal.battery] heats by the battery's "
                               "current: give [vehicle.powertrain.battery] its soc_start (a "
                               "state of charge)")

    @property
    def names(self) -> tuple:
        """The state names, in order: "soc" (with a battery), then the temperatures."""
        return ("soc",) * (self.battery is not None) + \
            (self.thermal.states if self.thermal is not None else ()) + \
            tuple(name for name, _, _ in self.counters)

    @property
    def inputs(self) -> tuple:
        """The inputs the group's step takes (INPUTS' keys): the chain's terminal power and
        heat, then each counter's input."""
        return INPUTS[:3] + tuple(inp for _, inp, _ in self.counters)

    def scale(self, name) -> float:
        """The NLP's scale of state ``name``: 1 for SOC, T_SCALE for a temperature, a
        counter's cap [J]."""
        caps = {name: cap if cap > 0 else 1e6 for name, _, cap in self.counters}  # a 0
        # cap (no deployment: deploy_energy_per_lap_mj or _per_stint_mj = 0) in MJ
        return 1.0 if name == "soc" else caps[name] if name in caps else T_SCALE

    def bounds(self) -> dict:
        """{name: (lo, hi)} at every node: the SOC window, each temperature's limit."""
        out = {}
        if self.battery is not None:
            out["soc"] = (self.battery.soc_min, self.battery.soc_max)
        if self.thermal is not None:
            out.update({k: (-math.inf, hi) for k, (_, hi) in self.thermal.limits().items()})
        out.update({name: (0.0, cap) for name, _, cap in self.counters})
        return out

    def start(self) -> dict:
        """{name: value at the lap's first node}: soc_start, the start temperatures (or the
        values of ``with_start``)."""
        out = {}
        if self.battery is not None:
            out["soc"] = self.battery.soc_start
        if self.thermal is not None:
            out.update({k: lo for k, (lo, _) in self.thermal.limits().items()})
        out.update(dict(self.start_values))
        out.update({name: 0.0 for name, _, _ in self.counters})  # per lap: from 0
        return out

    def end_value(self, name, start):
        """The value ``name`` must end a lap at, or None: SOC = start + ``soc_net``."""
        return start + self.soc_net if name == "soc" and self.soc_net is not None else None

    def with_start(self, values: dict, tol: float = 1e-6, end: dict | None = None):
        """The group starting at ``values`` {name: SI value} (the others as they were), each
        within its bounds (a value beyond one by at most ``tol`` of its scale, a solved lap's
        end at IPOPT's bound relaxation, is clipped onto it; further is a VehicleError);
        ``end``: {name: upper bound [SI] at the lap's last node} (None: as it was)."""
        bounds, out = self.bounds(), dict(self.start_values)
        counted = {name for name, _, _ in self.counters}
        for name, val in values.items():
            if name in counted:  # a rule's counter starts every lap at 0
                continue
            if name not in bounds:
                raise VehicleError(f"powertrain state {name!r}: allowed: {', '.join(self.names)}")
            lo, hi = bounds[name]
            slack = tol * self.scale(name)
            if not lo - slack <= val <= hi + slack:
                raise VehicleError(f"powertrain state {name} = {val:g} at the start: must be "
                                   f"within [{lo:g}, {hi:g}] (SI: K for a temperature)")
            out[name] = float(min(max(val, lo), hi))
        ends = self.end_limits if end is None else tuple(sorted(
            (k, float(v)) for k, v in end.items() if k in bounds))
        return replace(self, start_values=tuple(sorted(out.items())), end_limits=ends)

    def battery_temperature(self, x: dict):
        """T of the cells [K]: their state, else the battery's ``t_ref``."""
        if self.thermal is not None and "T_battery" in x:
            return x["T_battery"]
        return self.battery.t_ref

    def rates(self, x: dict, u: dict):
        """({name: dx/dt}, {output: value}) at states ``x`` and inputs ``u`` (INPUTS, W)."""
        out, rate = {}, {}
        heat = {"machine": u["machine"], "inverter": u["inverter"], "battery": 0.0}
        if self.battery is not None:
            b, tb = self.battery, self.battery_temperature(x)
            current = b.current(u["terminal"], x["soc"], tb)
            rate["soc"] = b.soc_rate(current)
            heat["battery"] = b.heat(current, tb)
            out = {"current": current, "voltage": b.terminal_voltage(current, x["soc"], tb),
                   "battery_heat": heat["battery"]}
        if self.thermal is not None:
            rate.update(self.thermal.rates(x, heat))
        rate.update({name: u[inp] for name, inp, _ in self.counters})
        return rate, out

    def step(self, x0: dict, x1: dict, u: dict, dt):
        """(residuals, outputs) of the implicit midpoint step (module docstring): {name:
        (x1 - x0 - dt f(xm, u)) / scale}, xm = (x0 + x1) / 2, and the outputs at xm."""
        xm = {k: 0.5 * (x0[k] + x1[k]) for k in self.names}
        rate, out = self.rates(xm, u)
        res = {k: (x1[k] - x0[k] - dt * rate[k]) / self.scale(k) for k in self.names}
        return res, out

    def integrate(self, u: dict, dt, x_start: dict | None = None):
        """The states forward over segments of times ``dt`` (n,) [s] with inputs ``u``
        {INPUTS: (n,) arrays, W} from ``x_start`` (default ``start()``): ({name: (n + 1,)
        node values}, {output: (n,) segment values}), each step the implicit midpoint rule
        (``step``) solved by its fixed point (contracting for dt below twice the fastest time
        constant; a segment where it does not converge is a SolverError naming it)."""
        dt = np.asarray(dt, float)
        n = len(dt)
        x = dict(x_start or self.start())
        nodes = {k: np.empty(n + 1) for k in self.names}
        outs = {k: np.zeros(n) for k in (OUTPUTS if self.battery is not None else ())}
        for k in self.names:
            nodes[k][0] = x[k]
        for i in range(n):
            ui = {k: float(u[k][i]) if k in u else 0.0 for k in INPUTS}  # (none: 0 W)
            x1 = dict(x)
            for _ in range(STEP_ITER):
                xm = {k: 0.5 * (x[k] + x1[k]) for k in self.names}
                rate, out = self.rates(xm, ui)
                new = {k: x[k] + dt[i] * float(rate[k]) for k in self.names}
                err = max(abs(new[k] - x1[k]) / self.scale(k) for k in self.names)
                x1 = new
                if err <= STEP_TOL:
                    break
            else:
                raise SolverError(f"powertrain states: segment {i} ({dt[i]:.3g} s) does not "
                                  f"converge; a finer mesh (a smaller ds)")
            for k in out:
                outs[k][i] = float(out[k])
            x = x1
            for k in self.names:
                nodes[k][i + 1] = x[k]
        return nodes, outs

    def battery_stage(self, flows: dict, dt, x_start: dict | None = None) -> tuple:
        """(R I^2, V_oc I) [W] per segment: the battery's loss and chemical power along the
        terminal power ``flows["terminal"]`` (and the heat inputs, for the cells' R(T)), the
        states integrated forward from ``x_start`` (``integrate``: the same model, step and
        start as the lap's SOC). P_t = V_oc I - R I^2 at each segment's midpoint state, so
        the chemical power is P_t + R I^2, and its sum times dt is Q times the integral of
        V_oc over the SOC drawn (V_oc Q dSOC at a constant V_oc)."""
        heat = self.integrate(flows, dt, x_start)[1]["battery_heat"]
        return heat, np.asarray(flows["terminal"], float) + heat


def is_counter(name: str) -> bool:
    """Whether state ``name`` is a hybrid rule's energy counter ("E_deploy", "E_harvest")."""
    return name.startswith("E_")


def node_channel(name: str) -> str:
    """The lap channel of state ``name``: "soc", "E_<...>_J" or "T_<...>_degC"."""
    return name if name == "soc" else f"{name}_J" if is_counter(name) else f"{name}_degC"


@lru_cache(maxsize=16)
def segment_function(states: PowertrainStates):
    """The CasADi Function of one segment's step, built once per group: (x0, x1 [the states
    scaled, ``scale``], u [the group's ``inputs``, W], dt [s]) -> (residuals, outputs [OUTPUTS, with a
    battery])."""
    import casadi as ca

    n = len(states.names)
    x0, x1 = ca.SX.sym("x0", n), ca.SX.sym("x1", n)
    u, dt = ca.SX.sym("u", len(states.inputs)), ca.SX.sym("dt")

    def named(z):
        return {k: z[i] * states.scale(k) for i, k in enumerate(states.names)}

    res, out = states.step(named(x0), named(x1), {k: u[i] for i, k in enumerate(states.inputs)},
                           dt)
    outs = [out[k] for k in OUTPUTS if k in out] or [ca.SX(0)]
    return ca.Function("powertrain_states", [x0, x1, u, dt],
                       [ca.vertcat(*(res[k] for k in states.names)), ca.vertcat(*outs)])


__all__ = ["INPUTS", "OUTPUTS", "PowertrainStates", "T_SCALE", "is_counter", "node_channel",
           "segment_function"]
