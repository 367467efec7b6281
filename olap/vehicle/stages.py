"""The loss chain's stages of a vehicle file: ``[vehicle.powertrain.engine_map]``,
``[vehicle.powertrain.fuel]``, ``[vehicle.powertrain.machine]`` and
``[vehicle.powertrain.battery]`` (``olap.vehicle.chain`` has the models).

Units in the file (each converted to SI here):

* ``engine_map``: ``model = "willans"`` with ``displacement_l`` [L] or ``displacement``
  [m^3]; ``indicated_efficiency`` (eta_i) or ``brake_efficiency`` at the rated point (the
  torque curve's maximum power, torque_factor included; eta_i then follows from the friction
  there, ``WillansEngine.from_brake_efficiency``); ``fmep = [a, b, c]`` in **bar** with n in
  1000 rpm (default Heywood 1988 eq. 13.15, [0.97, 0.15, 0.05]); ``overrun = "cut" | "idle"``
  (default "cut"). ``model = "table"``: ``rpm``, ``torque`` [N m] and ``efficiency`` (brake, a
  row per rpm) or ``bsfc`` [g/kWh] (needs the fuel's heating value).
* ``fuel``: a name (``"gasoline"``, ``"diesel"``, ``"ethanol"``: ``FUELS``) or a table with
  ``name`` and/or ``lower_heating_value`` [MJ/kg] and ``density`` [kg/m^3].
* ``machine``: ``loss = [a, b, c]`` (kW per machine: P_in = a P^2 + b P + c), ``machines``,
  optional ``inverter = [a, b, c]`` (the same form); or ``efficiency`` and optional
  ``regen_efficiency``.
* ``battery``: ``voltage`` [V, open circuit], ``resistance`` [ohm, the pack's], optional
  ``capacity_kwh``.

One figure in one place: ``engine_efficiency`` with an ``engine_map``, ``fuel_energy_density``
with a ``fuel``, or ``drive_efficiency``/``regen_efficiency`` with a ``machine`` is an error
naming both (which one holds would be a guess). Errors are ``VehicleError``s naming the key
and what is allowed.
"""
from __future__ import annotations

import numpy as np

from ..errors import VehicleError, check_keys
from .chain import (RPM, Battery, ElectricMachine, EngineMap, Fuel, WillansEngine)
from .states_file import STATE_KEYS, parse_states

STAGE_KEYS = {"ice": ("engine_map", "fuel"), "electric": ("machine", "battery", "thermal"),
              "hybrid": ("engine_map", "fuel", "machine", "battery", "thermal", "hybrid")}
W = "vehicle.powertrain"
BAR = 1.0e5  # Pa
HEYWOOD_FMEP_BAR = (0.97, 0.15, 0.05)  # Heywood 1988 eq. 13.15, bar, n in 1000 rpm
# Lower heating value [MJ/kg] and density [kg/m^3] of named fuels: JEC Well-to-Wheels report
# v5 (2020), fuel properties table (market fuels: EN 228 gasoline E5, EN 590 diesel B7, ethanol)
FUELS = {"gasoline": (43.2, 745.0), "diesel": (43.1, 832.0), "ethanol": (26.8, 794.0)}


def _num(val, where):
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not np.isfinite(val):
        raise VehicleError(f"{where} = {val!r}: must be a finite number")
    return float(val)


def _numbers(val, where, n=None):
    if not isinstance(val, list) or (n is not None and len(val) != n):
        what = f"an array of {n} numbers" if n else "an array of numbers"
        raise VehicleError(f"{where} = {val!r}: must be {what}")
    return tuple(_num(x, f"{where}[{i}]") for i, x in enumerate(val))


def _table(val, key):
    if not isinstance(val, dict):
        raise VehicleError(f"{W}.{key} = {val!r}: must be a table ([{W}.{key}])")
    return val


def parse_fuel(val) -> Fuel:
    """The fuel of ``[vehicle.powertrain] fuel = "name"`` or of its ``[...fuel]`` table."""
    where = f"{W}.fuel"
    if isinstance(val, str):
        val = {"name": val}
    t = _table(val, "fuel")
    check_keys(t, ("name", "lower_heating_value", "density"), f"[{where}]", VehicleError)
    lhv, rho = None, None
    if "name" in t:
        name = t["name"]
        if name not in FUELS:
            raise VehicleError(f"{where}.name = {name!r}: allowed: "
                               f"{', '.join(repr(k) for k in FUELS)} (or lower_heating_value "
                               f"[MJ/kg] and density [kg/m3])")
        lhv, rho = FUELS[name]
    elif not {"lower_heating_value", "density"} <= set(t):
        raise VehicleError(f"[{where}]: give name (one of {', '.join(FUELS)}) or both "
                           f"lower_heating_value [MJ/kg] and density [kg/m3]")
    if "lower_heating_value" in t:
        lhv = _num(t["lower_heating_value"], f"{where}.lower_heating_value")
        if not 5.0 <= lhv <= 150.0:
            raise VehicleError(f"{where}.lower_heating_value = {lhv:g}: implausible; allowed: "
                               f"5 to 150 MJ/kg (gasoline 43.2, methanol 19.9, hydrogen 120); "
                               f"J/kg for MJ/kg?")
    if "density" in t:
        rho = _num(t["density"], f"{where}.density")
        if not 0.05 <= rho <= 2000.0:
            raise VehicleError(f"{where}.density = {rho:g}: implausible; allowed: 0.05 to "
                               f"2000 kg/m3 (gasoline 745); kg/L for kg/m3?")
    return Fuel(lower_heating_value=lhv * 1e6, density=rho)


def rated_point(ice) -> tuple:
    """(power [W], rpm) of the torque curve's maximum power, torque_factor included, up to
    the rev limit (the curve interpolated linearly, as ``ICE`` does, on a 1 rpm grid)."""
    n = np.arange(ice.rpm[0], min(ice.rpm[-1], ice.rpm_limit) + 1.0, 1.0)
    p = ice.torque_factor * np.interp(n, ice.rpm, ice.torque) * n * RPM
    k = int(np.argmax(p))
    return float(p[k]), float(n[k])


def parse_engine_map(val, ice, fuel: Fuel):
    """The engine of ``[vehicle.powertrain.engine_map]`` for the ICE ``ice`` (its rated
    point) burning ``fuel`` (a BSFC table's heating value)."""
    where = f"{W}.engine_map"
    t = dict(_table(val, "engine_map"))
    model = t.pop("model", None)
    if model == "willans":
        return _willans(t, ice, where)
    if model == "table":
        check_keys(t, ("rpm", "torque", "efficiency", "bsfc"), f"[{where}] (model = 'table')",
                   VehicleError)
        for key in ("rpm", "torque"):
            if key not in t:
                raise VehicleError(f"[{where}] (model = 'table'): missing key '{key}'")
        if ("efficiency" in t) == ("bsfc" in t):
            raise VehicleError(f"[{where}] (model = 'table'): give efficiency (brake, a row per "
                               f"rpm) or bsfc [g/kWh], one of them")
        rpm, torque = _numbers(t["rpm"], f"{where}.rpm"), _numbers(t["torque"], f"{where}.torque")
        key = "efficiency" if "efficiency" in t else "bsfc"
        rows = t[key]
        if not isinstance(rows, list):
            raise VehicleError(f"{where}.{key}: must be an array of rows (one per rpm)")
        grid = tuple(_numbers(r, f"{where}.{key}[{i}]") for i, r in enumerate(rows))
        if key == "bsfc":
            return EngineMap.from_bsfc(rpm, torque, grid, fuel)
        return EngineMap(rpm=rpm, torque=torque, efficiency=grid)
    raise VehicleError(f"{where}.model = {model!r}: allowed: 'willans' (a Willans line with "
                       f"friction from fmep), 'table' (efficiency or bsfc over rpm and torque)")


def _willans(t, ice, where):
    allowed = ("displacement_l", "displacement", "indicated_efficiency", "brake_efficiency",
               "fmep", "overrun")
    check_keys(t, allowed, f"[{where}] (model = 'willans')", VehicleError)
    if ("displacement_l" in t) == ("displacement" in t):
        raise VehicleError(f"[{where}]: give displacement_l [L] or displacement [m3], one of "
                           f"them")
    vd = (_num(t["displacement_l"], f"{where}.displacement_l") * 1e-3 if "displacement_l" in t
          else _num(t["displacement"], f"{where}.displacement"))
    if ("indicated_efficiency" in t) == ("brake_efficiency" in t):
        raise VehicleError(f"[{where}]: give indicated_efficiency or brake_efficiency (at the "
                           f"rated point, the torque curve's maximum power), one of them")
    fmep = tuple(x * BAR for x in _numbers(t.get("fmep", list(HEYWOOD_FMEP_BAR)),
                                           f"{where}.fmep", 3))
    overrun = t.get("overrun", "cut")
    if "indicated_efficiency" in t:
        return WillansEngine(displacement=vd, fmep=fmep, overrun=overrun,
                             indicated_efficiency=_num(t["indicated_efficiency"],
                                                       f"{where}.indicated_efficiency"))
    eta_b = _num(t["brake_efficiency"], f"{where}.brake_efficiency")
    if not 0 < eta_b < 1:
        raise VehicleError(f"{where}.brake_efficiency = {eta_b:g}: must be in (0, 1)")
    power, rpm = rated_point(ice)
    return WillansEngine.from_brake_efficiency(vd, eta_b, power, rpm, fmep=fmep,
                                               overrun=overrun)


def parse_machine(val) -> ElectricMachine:
    """The machines of ``[vehicle.powertrain.machine]``."""
    where = f"{W}.machine"
    t = _table(val, "machine")
    check_keys(t, ("loss", "machines", "inverter", "efficiency", "regen_efficiency"),
               f"[{where}]", VehicleError)
    kw = {}
    for key in ("loss", "inverter"):
        if key in t:
            kw[key] = _numbers(t[key], f"{where}.{key}", 3)
    for key in ("efficiency", "regen_efficiency"):
        if key in t:
            kw[key] = _num(t[key], f"{where}.{key}")
    if "machines" in t:
        m = t["machines"]
        if isinstance(m, bool) or not isinstance(m, int):
            raise VehicleError(f"{where}.machines = {m!r}: must be an integer >= 1")
        kw["machines"] = m
    return ElectricMachine(**kw)


def parse_battery(val) -> Battery:
    """The battery of ``[vehicle.powertrain.battery]``."""
    where = f"{W}.battery"
    t = _table(val, "battery")
    check_keys(t, ("voltage", "resistance", "capacity_kwh") + STATE_KEYS, f"[{where}]",
               VehicleError)
    for key in ("voltage", "resistance"):
        if key not in t:
            raise VehicleError(f"[{where}]: missing key '{key}' (voltage [V, open circuit], "
                               f"resistance [ohm, the pack's])")
    cap = t.get("capacity_kwh")
    return Battery(voltage=_num(t["voltage"], f"{where}.voltage"),
                   resistance=_num(t["resistance"], f"{where}.resistance"),
                   capacity=None if cap is None else _num(cap, f"{where}.capacity_kwh") * 3.6e6)


def conflicts(kind: str, given: set, stages: dict) -> None:
    """A VehicleError where a stage and the constant it replaces are both given."""
    pairs = {"ice": (("engine_map", "engine_efficiency"), ("fuel", "fuel_energy_density")),
             "electric": (("machine", "drive_efficiency"), ("machine", "regen_efficiency"))}
    for stage, const in pairs.get(kind, ()):
        if stage in stages and const in given:
            raise VehicleError(f"[{W}]: {const} and [{W}.{stage}] both given; give one of "
                               f"them (the {stage} replaces {const})")


def with_stages(powertrain, stages: dict, given: set):
    """``powertrain`` with its chain's stages from the sub-tables ``stages`` ({key: value of
    the file}); ``given``: the keys of its own table (for ``conflicts``)."""
    from dataclasses import replace

    kind = powertrain.kind
    allowed = STAGE_KEYS.get(kind, ())
    for key in stages:
        if key not in allowed:
            raise VehicleError(f"[{W}.{key}]: not a stage of a type = '{kind}' powertrain "
                               f"(allowed: {', '.join(allowed) or 'none'})")
    conflicts(kind, given, stages)
    if kind == "hybrid":
        return hybrid_stages(powertrain, stages)
    out = {}
    if kind == "ice":
        out.update(engine_stages(powertrain, stages))
    elif kind == "electric":
        if "machine" in stages:
            out["machine"] = parse_machine(stages["machine"])
        if "battery" in stages:
            out["battery"] = parse_battery(stages["battery"])
        if "battery" in stages or "thermal" in stages:  # the states (olap.vehicle.states_file)
            machine = out.get("machine", powertrain.machine)
            states = parse_states(stages, machine.machines if machine else 1,
                                  out.get("battery"))
            if states is not None:
                out["states"] = states
    return replace(powertrain, **out) if out else powertrain


def engine_stages(powertrain, stages: dict) -> dict:
    """{"fuel", "engine_map"}: the combustion engine's stages of ``stages`` where given (an
    ICE's or a hybrid's), the map read with the fuel it burns (the file's, else the
    powertrain's own)."""
    out = {}
    fuel = parse_fuel(stages["fuel"]) if "fuel" in stages else None
    if fuel is not None:
        out["fuel"] = fuel
    if "engine_map" in stages:
        out["engine_map"] = parse_engine_map(stages["engine_map"], powertrain,
                                             fuel or powertrain.chain.fuel)
    return out


def hybrid_stages(powertrain, stages: dict):
    """A hybrid's stages (``olap.vehicle.hybrid``): the ICE's engine map and fuel, the
    machine (required), the battery with its SOC state (required), the thermal states, and
    the rules of ``[vehicle.powertrain.hybrid]`` (their energy counters as states), checked
    for a lap that can meet them (``check_feasible``)."""
    from dataclasses import replace

    from .hybrid import COUNTERS, check_feasible, parse_rules

    for key in ("machine", "battery"):
        if key not in stages:
            raise VehicleError(f"[{W}] (type = 'hybrid'): missing [{W}.{key}] (the electric "
                               f"machine's loss model, the battery with soc_start)")
    out = {"rules": parse_rules(stages.get("hybrid", {}))}
    out.update(engine_stages(powertrain, stages))
    if "engine_map" in stages:
        if "rpm" in stages["engine_map"] and np.isfinite(out["rules"].fuel_flow_max):
            raise VehicleError(f"[{W}.hybrid].fuel_flow_max_kg_h needs a Willans engine_map "
                               f"(model = 'willans') or none: a table's fuel flow has no "
                               f"smooth form in the OCP")
    out["machine"] = parse_machine(stages["machine"])
    out["battery"] = parse_battery(stages["battery"])
    states = parse_states(stages, out["machine"].machines, out["battery"])
    if states is None or states.battery is None:
        raise VehicleError(f"[{W}.battery] (type = 'hybrid'): give soc_start (the SOC is a "
                           f"state: the rules hold it per lap)")
    rules = out["rules"]
    counters = tuple((name, inp, rules.energy_cap(rule)) for name, inp, rule in COUNTERS
                     if np.isfinite(rules.energy_cap(rule)))
    out["states"] = replace(states, counters=counters, soc_net=rules.soc_net_per_lap)
    pt = replace(powertrain, **out)
    check_feasible(pt)
    return pt
