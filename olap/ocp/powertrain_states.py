"""The powertrain's states in the OCP: the battery's state of charge and the temperatures
(``olap.vehicle.powertrain_states``, declared by the car: ``vehicle.powertrain_states()``).

Variables (``olap.ocp.layout.Layout.states``): each segment holds each state's value at its
end, x ends with their values at the first node ("<name>_init", fixed to the car's start
values), and a segment's local vector carries the previous segment's (``Local.x_prev``), as
the planning running sum does: the matrix stays banded and a closed lap's states are not
periodic (the lap ends where its SOC and temperatures have got to).

Rows per segment (``state_rows``): the implicit midpoint step of the group's dynamics, its
CasADi Function built once per group (``segment_function``), x1 - x0 = dt f((x0 + x1) / 2, u)
with the segment's electric powers u (``segment_inputs``: the chain's terminal power and the
machines' and inverters' heat at the hub power fd vm and the braking power taken fr vm,
vm = (v0 + v1) / 2, over its time dt), scaled by the state's scale and by nseg (a step's
change is O(1 / nseg) of the lap's); then the battery's current and power limits. The SOC
window and the temperature limits are bounds of the variables at every node
(``state_bounds``): the optimum derates itself where a limit binds.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..lap.states import SEGMENT_CHANNELS, integrate_lap, node_channel, node_value
from ..vehicle.powertrain_states import INPUTS, OUTPUTS, segment_function
from .chain_terms import mean_speed


def segment_inputs(car, st) -> dict:
    """{INPUTS: W} of a segment (module docstring): the chain without a cap on the
    recovered power (the NLP's row fr vm <= regen_power caps it, as the energy row's)."""
    pt = car.powertrain
    chain = replace(pt.electric_chain, regen_power=math.inf)
    vm = mean_speed(st.node0.v, st.node1.v)
    return chain.electric_flows(pt.electric_drive(st) * vm, st.fr * vm)


def state_rows(rows, states, car, st, loc) -> dict:
    """The segment's state rows (module docstring), added to ``rows``; returns its channels
    ({SEGMENT_CHANNELS name: expression})."""
    import casadi as ca

    names = states.names
    x0 = ca.vertcat(*(loc.x_prev[k] for k in names))
    x1 = ca.vertcat(*(loc.u[k] for k in names))
    u = segment_inputs(car, st)
    res, out = segment_function(states)(x0, x1, ca.vertcat(*(u[k] for k in states.inputs)),
                                        st.dt)
    for i in range(len(names)):
        rows.add(res[i] * st.nseg, 0.0, 0.0)
    channels = {SEGMENT_CHANNELS[k]: u[k] for k in INPUTS}
    if states.battery is not None:
        outs = {k: out[i] for i, k in enumerate(OUTPUTS)}
        rows.extend(states.battery.limit_rows(u["terminal"], outs["current"]))
        channels.update({SEGMENT_CHANNELS[k]: outs[k] for k in OUTPUTS})
    return channels


def state_bounds(lay, states, lbx, ubx) -> None:
    """The SOC window and the temperature limits at every node, the first node fixed at the
    start values, the last within the group's ``end_limits`` (in place, scaled)."""
    start = states.start()
    for name, (lo, hi) in states.bounds().items():
        sc = states.scale(name)
        lbx[lay[name]], ubx[lay[name]] = lo / sc, hi / sc
        init = lay[f"{name}_init"]
        lbx[init] = ubx[init] = start[name] / sc
        end = states.end_value(name, start[name])  # a rule's end (a hybrid's net SOC)
        if end is not None:
            lbx[lay[name][-1]] = ubx[lay[name][-1]] = end / sc
    for name, hi in states.end_limits:  # a reserve at the lap's last node
        last = lay[name][-1]
        ubx[last] = min(ubx[last], hi / states.scale(name))
        lbx[last] = min(lbx[last], ubx[last])


def state_guess(x, lay, track, vehicle, lap) -> None:
    """The states of a warm start, in place: ``lap`` integrated forward
    (``olap.lap.states.integrate_lap``) on its own points, interpolated to the track's,
    within their bounds."""
    states = vehicle.powertrain_states()
    nodes = integrate_lap(lap, vehicle)[0]  # (another car's lap, a twin's: its forces)
    bounds, start = states.bounds(), states.start()
    for name in states.names:
        sc = states.scale(name)
        lo, hi = bounds[name]
        values = np.clip(np.interp(track.s, lap.s, nodes[name]), lo, hi)
        x[lay[name]] = values[1:lay.nseg + 1] / sc
        x[lay[f"{name}_init"]] = start[name] / sc


def state_channels(lay, states, x) -> dict:
    """The states' node channels of a solution ``x`` ({"soc": ..., "T_<...>_degC": ...})."""
    return {node_channel(k): node_value(k, lay.state_nodes(x, k) * states.scale(k))
            for k in states.names}


__all__ = ["segment_inputs", "state_bounds", "state_channels", "state_guess", "state_rows"]
