"""A lap's powertrain states as post-processing: the battery's state of charge and the
temperatures (``olap.vehicle.powertrain_states``) integrated forward along any lap (a QSS
lap, a lap of a car without its states in its OCP) from the chain's powers of the energy
functional (``olap.lap.energy``: the hub power with the tyres' losses, the braking power the
chain takes back), by the same implicit midpoint step the OCP's rows hold. An OCP lap of a car
with states has them from its solution (``olap.ocp.powertrain_states``) and is not integrated
again.

The channels (``CHANNELS``), at the lap's points: ``soc`` [-], ``T_<state>_degC`` (degC at
this edge, K inside), and per segment (the segment after each point, the last point the
closing segment's or the last) ``battery_current_A``, ``battery_voltage_V`` (at the
terminals), ``battery_heat_W``, ``machine_heat_W``, ``inverter_heat_W``,
``terminal_power_W``.
"""
from __future__ import annotations

import numpy as np

from ..vehicle.battery_state import CELSIUS
from ..vehicle.powertrain_states import is_counter, node_channel

SEGMENT_CHANNELS = {"current": "battery_current_A", "voltage": "battery_voltage_V",
                    "battery_heat": "battery_heat_W", "machine": "machine_heat_W",
                    "inverter": "inverter_heat_W", "terminal": "terminal_power_W",
                    "deploy": "deploy_power_W", "harvest": "harvest_power_W"}


def node_value(name: str, values):
    """A state's values [SI] in its channel's unit (a temperature in degC)."""
    values = np.asarray(values, float)
    return values if name == "soc" or is_counter(name) else values - CELSIUS


def lap_inputs(lap, vehicle) -> tuple:
    """({INPUTS: (nseg,) W}, dt (nseg,) [s]) of a lap: the electric chain's powers
    (``LossChain.electric_flows`` of the powertrain's ``electric_chain``) at the hub and
    braking powers of ``olap.lap.energy``, the hub power's electric share the powertrain's
    (``electric_hub_power``: all of it, or a hybrid's machine's; a hybrid's OCP lap its own
    ``deploy_N``) at the segments' mean speeds."""
    from .energy import energy

    pw, pt = energy(lap, vehicle).powers, vehicle.powertrain
    dt = np.diff(np.asarray(lap.t, float))
    v = np.asarray(lap.v, float)
    vm = (0.5 * (v[:-1] + v[1:]))[:len(dt)]
    share = lap.channels.get("deploy_N")  # a hybrid's OCP lap: its machine's force
    hub = pt.electric_hub_power(np.asarray(pw["hub"], float) + 0.0 * dt, vm) if share is None \
        else np.asarray(share, float)[:len(dt)] * vm
    brake = np.asarray(pw["brake"], float) + 0.0 * dt
    if "regen_N" in lap.channels:  # the braking share the lap's strategy harvests (a QSS lap's
        # deployment, ``olap.qss.deployment``; an OCP lap's own fr)
        brake = np.minimum(brake, np.asarray(lap.channels["regen_N"], float)[:len(dt)] * vm)
    flows = pt.electric_chain.electric_flows(hub, brake)
    return {k: np.asarray(v, float) + 0.0 * dt for k, v in flows.items()}, dt


def integrate_lap(lap, vehicle=None, x_start: dict | None = None):
    """({state: (nseg + 1,) SI values}, {output or input: (nseg,) values}) of ``lap`` for
    ``vehicle`` (default the lap's), from ``x_start`` (default the car's start values);
    None for a car without states."""
    vehicle = vehicle or lap.vehicle
    states = vehicle.powertrain_states()
    if states is None:
        return None
    u, dt = lap_inputs(lap, vehicle)
    nodes, outs = states.integrate(u, dt, x_start)
    return nodes, {**outs, **u}


def state_channels(lap, vehicle=None, x_start: dict | None = None) -> dict:
    """The lap's state channels (module docstring), {} for a car without states or a lap that
    has them already (an OCP lap's own)."""
    vehicle = vehicle or getattr(lap, "vehicle", None)
    if vehicle is None or vehicle.powertrain_states() is None or len(lap.v) < 2:
        return {}
    if any(node_channel(k) in lap.channels for k in vehicle.powertrain_states().names):
        return {}
    nodes, segs = integrate_lap(lap, vehicle, x_start)
    return channels_of(nodes, segs, lap.closed)


def channels_of(nodes: dict, segs: dict, closed: bool) -> dict:
    """Lap channels from node values {state: SI} and segment values {key: ...} (module
    docstring; a closed lap's last point takes the first segment's, a sprint's its last)."""
    out = {node_channel(k): node_value(k, a) for k, a in nodes.items()}
    for key, name in SEGMENT_CHANNELS.items():
        if key in segs:
            a = np.asarray(segs[key], float)
            out[name] = np.concatenate([a, a[:1] if closed else a[-1:]])
    return out


def state_summary(lap) -> list:
    """[(what, value, limit, unit, held)] of a lap with states: the SOC at its end against
    its window, each temperature's peak against its limit (degC); [] without states."""
    vehicle = getattr(lap, "vehicle", None)
    states = None if vehicle is None else vehicle.powertrain_states()
    if states is None:
        return []
    return summary_of({**lap.channels, **state_channels(lap)}, states)


def summary_of(ch: dict, states) -> list:
    """``state_summary``'s rows of a lap's channels ``ch`` (its state channels among them:
    a lap CSV's columns) for the car's ``states``."""
    rows = []
    for name, (lo, hi) in states.bounds().items():
        values = np.asarray(ch[node_channel(name)], float)
        if is_counter(name):
            rows.append((f"{name[2:]} energy", float(values[-1]), hi, "J",
                         bool(values.max() <= hi * (1 + 1e-6))))
        elif name == "soc":
            rows.append(("final SOC", float(values[-1]), (lo, hi), "-",
                         bool(np.all(values >= lo - 1e-6) and np.all(values <= hi + 1e-6))))
        else:
            peak = float(values.max())
            rows.append((f"peak {name}", peak, hi - CELSIUS, "degC",
                         bool(peak <= hi - CELSIUS + 1e-3)))
    return rows


__all__ = ["SEGMENT_CHANNELS", "channels_of", "integrate_lap", "is_counter", "lap_inputs",
           "node_channel",
           "state_channels", "state_summary", "summary_of"]
