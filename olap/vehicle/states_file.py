"""The powertrain states of a vehicle file (``olap.vehicle.powertrain_states``): the state
of charge from ``[vehicle.powertrain.battery]``'s state keys, the temperatures from
``[vehicle.powertrain.thermal]``. Without them a car has no states and every lap is as before.

Units in the file (each converted to SI here):

* ``battery`` (besides ``voltage`` [V], ``resistance`` [ohm] and ``capacity_kwh``):
  ``soc_start`` (turns the state on), ``soc_min``, ``soc_max`` (the window, default [0, 1]),
  ``cells_series``, ``cells_parallel``, the charge ``capacity_ah`` of the pack or
  ``cell_capacity_ah`` (times cells_parallel; default capacity_kwh over the open-circuit
  voltage: Q = E / V_oc), ``voltage_table = {soc = [...], voltage = [...]}`` (the pack's V_oc
  over SOC, replacing ``voltage`` in the state), ``cell_resistance = [r0, r1]`` (ohm, ohm/K:
  R_cell = r0 + r1 T [degC], the pack's R_cell N_s / N_p), ``max_current``,
  ``max_charge_current`` [A], ``max_power`` [W at the terminals], ``t_ref_c`` [degC: the cells'
  temperature without a thermal state, default 25].
* ``thermal``: ``ambient_c`` [degC]; a table per component ``machine``, ``inverter``,
  ``battery`` with ``heat_capacity`` [J/K per unit; the battery's ``cell_heat_capacity``
  times its cells instead], ``conductance`` [W/K per unit, hA to its coolant], ``t_max_c``,
  ``t_start_c`` (default ambient_c) [degC] and ``coolant`` (a loop's name, default "ambient");
  ``[...thermal.loops.<name>]`` with ``heat_capacity`` [J/K] or ``mass`` [kg] (times
  ``specific_heat`` [J/(kg K)], default 4181: water), ``radiator_conductance`` [W/K],
  optional ``flow`` [kg/s], ``t_max_c`` and ``t_start_c`` [degC].

Errors are ``VehicleError``s naming the key and what is allowed.
"""
from __future__ import annotations

import math

from ..errors import VehicleError, check_keys
from .battery_state import CELSIUS, BatteryState
from .powertrain_states import PowertrainStates
from .thermal import COMPONENTS, CoolantLoop, Thermal, ThermalMass

W = "vehicle.powertrain"
STATE_KEYS = ("soc_start", "soc_min", "soc_max", "cells_series", "cells_parallel",
              "capacity_ah", "cell_capacity_ah", "voltage_table", "cell_resistance",
              "max_current", "max_charge_current", "max_power", "t_ref_c")
MASS_KEYS = ("heat_capacity", "cell_heat_capacity", "conductance", "t_start_c", "t_max_c",
             "coolant")
LOOP_KEYS = ("heat_capacity", "mass", "specific_heat", "radiator_conductance", "flow",
             "t_start_c", "t_max_c")


def _num(t, key, where, default=None):
    val = t.get(key, default)
    if isinstance(val, bool) or not isinstance(val, (int, float)) or math.isnan(val):
        if val is None:
            raise VehicleError(f"[{where}]: missing key '{key}'")
        raise VehicleError(f"{where}.{key} = {val!r}: must be a number")
    return float(val)


def _int(t, key, where):
    val = t.get(key, 1)
    if isinstance(val, bool) or not isinstance(val, int) or val < 1:
        raise VehicleError(f"{where}.{key} = {val!r}: must be an integer >= 1 (cells)")
    return val


def _numbers(val, where):
    if not isinstance(val, list) or not all(isinstance(x, (int, float)) and
                                            not isinstance(x, bool) for x in val):
        raise VehicleError(f"{where} = {val!r}: must be an array of numbers")
    return tuple(float(x) for x in val)


def parse_battery_state(t: dict, battery) -> BatteryState | None:
    """The battery's state of charge from ``[vehicle.powertrain.battery]`` ``t`` (its state
    keys, STATE_KEYS; None without ``soc_start``), on the chain's ``battery`` (its voltage
    and resistance)."""
    where = f"{W}.battery"
    given = [k for k in STATE_KEYS if k in t]
    if not given:
        return None
    if "soc_start" not in t:
        raise VehicleError(f"[{where}]: {', '.join(given)} need soc_start (the state of "
                           f"charge at the start, in [0, 1])")
    kw = {k: _num(t, k, where) for k in ("soc_start", "soc_min", "soc_max", "max_current",
                                         "max_charge_current", "max_power") if k in t}
    ns, npar = _int(t, "cells_series", where), _int(t, "cells_parallel", where)
    if "voltage_table" in t:
        vt = t["voltage_table"]
        if not isinstance(vt, dict) or set(vt) != {"soc", "voltage"}:
            raise VehicleError(f"{where}.voltage_table: must be a table {{soc = [...], "
                               f"voltage = [...]}} (the pack's open-circuit voltage, V)")
        kw["voltage_table"] = (_numbers(vt["soc"], f"{where}.voltage_table.soc"),
                               _numbers(vt["voltage"], f"{where}.voltage_table.voltage"))
    if "cell_resistance" in t:
        kw["cell_resistance"] = _numbers(t["cell_resistance"], f"{where}.cell_resistance")
    if "t_ref_c" in t:
        kw["t_ref"] = _num(t, "t_ref_c", where) + CELSIUS
    kw["capacity"] = _charge(t, battery, kw.get("voltage_table"), npar, where)
    return BatteryState(voltage=battery.voltage, resistance=battery.resistance,
                        cells_series=ns, cells_parallel=npar, **kw)


def _charge(t, battery, table, npar, where) -> float:
    """The pack's charge Q [A s]: capacity_ah, cell_capacity_ah x cells_parallel, or the
    energy capacity over the open-circuit voltage (its mean over a table's SOC)."""
    if "capacity_ah" in t and "cell_capacity_ah" in t:
        raise VehicleError(f"[{where}]: capacity_ah and cell_capacity_ah both given; give one")
    for key, factor in (("capacity_ah", 1), ("cell_capacity_ah", npar)):
        if key in t:
            q = _num(t, key, where)
            if not q > 0:
                raise VehicleError(f"{where}.{key} = {q:g}: must be > 0 (Ah)")
            return q * factor * 3600.0
    if battery.capacity is None:
        raise VehicleError(f"[{where}]: a state of charge needs its capacity: capacity_kwh, "
                           f"capacity_ah or cell_capacity_ah")
    if table:
        soc, volt = table
        v_mean = sum(0.5 * (volt[i] + volt[i + 1]) * (soc[i + 1] - soc[i])
                     for i in range(len(soc) - 1)) / (soc[-1] - soc[0])
    else:
        v_mean = battery.voltage
    return battery.capacity / v_mean


def parse_thermal(t, machines: int, battery: BatteryState | None) -> Thermal:
    """The thermal network of ``[vehicle.powertrain.thermal]`` (module docstring):
    ``machines`` units of the machine and of the inverter; the battery's cells from
    ``battery``."""
    where = f"{W}.thermal"
    if not isinstance(t, dict):
        raise VehicleError(f"{where} = {t!r}: must be a table ([{where}])")
    check_keys(t, ("ambient_c", "loops") + COMPONENTS, f"[{where}]", VehicleError)
    ambient = _num(t, "ambient_c", where) + CELSIUS
    loops = t.get("loops", {})
    if not isinstance(loops, dict):
        raise VehicleError(f"{where}.loops: must be a table of loops ([{where}.loops.<name>])")
    out = []
    for name, sub in loops.items():
        w = f"{where}.loops.{name}"
        check_keys(sub, LOOP_KEYS, f"[{w}]", VehicleError)
        if ("heat_capacity" in sub) == ("mass" in sub):
            raise VehicleError(f"[{w}]: give heat_capacity [J/K] or mass [kg], one of them")
        cp = _num(sub, "specific_heat", w, 4181.0)
        cap = _num(sub, "heat_capacity", w) if "heat_capacity" in sub else \
            _num(sub, "mass", w) * cp
        out.append(CoolantLoop(name=name, heat_capacity=cap, specific_heat=cp,
                               radiator_conductance=_num(sub, "radiator_conductance", w),
                               flow=_num(sub, "flow", w) if "flow" in sub else None,
                               t_start=_num(sub, "t_start_c", w, ambient - CELSIUS) + CELSIUS,
                               t_max=_num(sub, "t_max_c", w) + CELSIUS))
    masses = [_mass(t[name], name, f"{where}.{name}", ambient, machines, battery)
              for name in COMPONENTS if name in t]
    if not masses:
        raise VehicleError(f"[{where}]: give at least one of [{where}.machine], "
                           f"[{where}.inverter], [{where}.battery]")
    return Thermal(ambient=ambient, masses=tuple(masses), loops=tuple(out))


def _mass(sub, name, w, ambient, machines, battery) -> ThermalMass:
    if not isinstance(sub, dict):
        raise VehicleError(f"{w} = {sub!r}: must be a table ([{w}])")
    check_keys(sub, MASS_KEYS, f"[{w}]", VehicleError)
    if name == "battery":
        if battery is None:
            raise VehicleError(f"[{w}] heats by the battery's current: give "
                               f"[{W}.battery] its soc_start (a state of charge)")
        if ("heat_capacity" in sub) == ("cell_heat_capacity" in sub):
            raise VehicleError(f"[{w}]: give heat_capacity [J/K, the pack's] or "
                               f"cell_heat_capacity [J/K], one of them")
        cells = battery.cells_series * battery.cells_parallel
        cap = _num(sub, "heat_capacity", w) if "heat_capacity" in sub else \
            _num(sub, "cell_heat_capacity", w) * cells
        count = 1
    else:
        if "cell_heat_capacity" in sub:
            raise VehicleError(f"{w}.cell_heat_capacity: the battery's; allowed here: "
                               f"heat_capacity [J/K per unit]")
        cap, count = _num(sub, "heat_capacity", w), machines
    coolant = sub.get("coolant", "ambient")
    if not isinstance(coolant, str):
        raise VehicleError(f"{w}.coolant = {coolant!r}: must be a loop's name or 'ambient'")
    return ThermalMass(name=name, heat_capacity=cap, conductance=_num(sub, "conductance", w),
                       t_start=_num(sub, "t_start_c", w, ambient - CELSIUS) + CELSIUS,
                       t_max=_num(sub, "t_max_c", w) + CELSIUS, sink=coolant, count=count)


def parse_states(stages: dict, machines: int, battery) -> PowertrainStates | None:
    """The powertrain states of the electric ``stages`` ({key: file value}; ``battery`` the
    chain's parsed one or None); None when the file asks for none."""
    b = None
    if "battery" in stages and battery is not None:
        b = parse_battery_state(stages["battery"], battery)
    th = parse_thermal(stages["thermal"], machines, b) if "thermal" in stages else None
    if b is None and th is None:
        return None
    return PowertrainStates(battery=b, thermal=th)


__all__ = ["STATE_KEYS", "parse_battery_state", "parse_states", "parse_thermal"]
