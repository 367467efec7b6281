"""The powertrain states' figures as parameters of sweeps and gradients: the keys of the
vehicle file's ``[vehicle.powertrain.battery]``, ``[vehicle.powertrain.thermal]`` and
``[vehicle.powertrain.hybrid]`` tables, by their dotted file names and in the file's units
(``powertrain.battery.cells_series``, ``powertrain.thermal.loops.drive.flow`` [kg/s],
``powertrain.thermal.machine.t_start_c`` [degC], ``powertrain.hybrid.deploy_power_max_kw``).

The states are structure of the OCP (their rows are built from the numbers), so a car with
another figure gets an NLP of its own, except the start values (``soc_start``, every
``t_start_c``), which are bounds of the built NLP (``PowertrainStates.with_start``).

* ``cells_series``, ``cells_parallel``: the same cells in another count. The pack's
  open-circuit voltage scales with the cells in series, its charge with those in parallel,
  its resistance with N_s / N_p and the cells' heat capacity with N_s N_p (per cell given or
  not); the car's mass is not changed (sweep ``mass`` with it).
* ``voltage``, ``resistance``: the pack's, for the chain's stage and the state alike (not
  with a ``voltage_table`` or a ``cell_resistance``, which set them); a charge the file gave
  as ``capacity_kwh`` stays that energy (Q = capacity_kwh / V_oc, as the parser has it).
* ``heat_capacity`` of the battery is the pack's (its ``cell_heat_capacity`` x cells).
* ``ambient_c``: the air the radiators and the air-cooled masses reject to; the start
  temperatures stay as they were (a file without ``t_start_c`` starts at its ambient: set
  those with it).

SI inside: a temperature in degC or a power in kW is converted here, as the file's parser
converts it (``olap.vehicle.states_file``, ``olap.vehicle.hybrid.RULE_UNITS``).
"""
from __future__ import annotations

import math
from dataclasses import replace

from ..errors import VehicleError
from .battery_state import CELSIUS

PREFIXES = ("powertrain.battery.", "powertrain.thermal.", "powertrain.hybrid.")
BATTERY = ("soc_start", "soc_min", "soc_max", "cells_series", "cells_parallel", "voltage",
           "resistance", "max_current", "max_charge_current", "max_power")
MASS = ("heat_capacity", "conductance", "t_start_c", "t_max_c")
LOOP = ("heat_capacity", "radiator_conductance", "flow", "t_start_c", "t_max_c")
INTEGER = ("cells_series", "cells_parallel")


def _states(vehicle):
    return vehicle.powertrain_states()


def is_state_figure(vehicle, name: str) -> bool:
    """Whether ``name`` (with or without ``vehicle.``) names a states' figure of a car that
    has powertrain states (a car without them keeps ``Vehicle.get``'s own names)."""
    name = name.removeprefix("vehicle.")
    return _states(vehicle) is not None and name.startswith(PREFIXES)


def figure_names(vehicle) -> tuple:
    """Every states' figure of ``vehicle`` (the module docstring's keys it has)."""
    st = _states(vehicle)
    if st is None:
        return ()
    out = []
    if st.battery is not None:
        out += [f"powertrain.battery.{k}" for k in BATTERY]
    if st.thermal is not None:
        out.append("powertrain.thermal.ambient_c")
        out += [f"powertrain.thermal.{m.name}.{k}" for m in st.thermal.masses for k in MASS]
        out += [f"powertrain.thermal.loops.{lp.name}.{k}" for lp in st.thermal.loops
                for k in LOOP if k != "flow" or lp.flow is not None]
    rules = getattr(vehicle.powertrain, "rules", None)
    if rules is not None:
        from .hybrid import RULE_UNITS

        out += [f"powertrain.hybrid.{k}" for k, (f, _, _) in RULE_UNITS.items()
                if math.isfinite(getattr(rules, f))]
    return tuple(out)


def _unknown(vehicle, name):
    raise VehicleError(f"unknown powertrain state figure '{name}'; allowed: "
                       f"{', '.join(figure_names(vehicle))}")


def _where(vehicle, name):
    """(kind, object, key): "battery" | "mass" | "loop" | "ambient" | "rule"."""
    if name not in figure_names(vehicle):
        _unknown(vehicle, name)
    st = _states(vehicle)
    parts = name.split(".")
    if parts[1] == "battery":
        return "battery", st.battery, parts[2]
    if parts[1] == "hybrid":
        return "rule", vehicle.powertrain.rules, parts[2]
    if parts[2] == "ambient_c":
        return "ambient", st.thermal, "ambient_c"
    if parts[2] == "loops":
        return "loop", next(lp for lp in st.thermal.loops if lp.name == parts[3]), parts[4]
    return "mass", st.thermal.mass(parts[2]), parts[3]


def figure_value(vehicle, name: str) -> float:
    """The figure ``name``'s value in the file's unit (degC, kW, MJ, kg/h, ...)."""
    name = name.removeprefix("vehicle.")
    kind, obj, key = _where(vehicle, name)
    start = _states(vehicle).start()
    if kind == "rule":
        from .hybrid import RULE_UNITS

        field, unit, _ = RULE_UNITS[key]
        return float(getattr(obj, field)) / unit
    if kind == "ambient":
        return obj.ambient - CELSIUS
    if key == "soc_start":
        return float(start["soc"])
    if key == "t_start_c":
        return float(start[obj.state]) - CELSIUS
    if key == "t_max_c":
        return obj.t_max - CELSIUS
    return float(getattr(obj, key))


def with_figures(vehicle, values: dict):
    """``vehicle`` with the states' figures ``values`` {name: value in the file's unit} set,
    each checked as the file's parser checks it (a VehicleError naming the key)."""
    for name, value in values.items():
        vehicle = _with_figure(vehicle, name.removeprefix("vehicle."), value)
    return vehicle


def _with_figure(vehicle, name, value):
    kind, obj, key = _where(vehicle, name)
    st = _states(vehicle)
    if key in INTEGER:
        if float(value) != int(value) or value < 1:
            raise VehicleError(f"vehicle.{name} = {value!r}: must be an integer >= 1 (cells)")
        value = int(value)
    else:
        value = float(value)
    if key == "soc_start":
        return vehicle.with_state_start({"soc": value})
    if key == "t_start_c":
        return vehicle.with_state_start({obj.state: value + CELSIUS})
    pt = vehicle.powertrain
    if kind == "rule":
        return replace(vehicle, powertrain=_with_rule(pt, key, value))
    if kind == "battery":
        pt = _with_battery(pt, st, key, value)
    else:
        th = st.thermal
        if kind == "ambient":
            th = replace(th, ambient=value + CELSIUS)
        else:
            new = replace(obj, **({"t_max": value + CELSIUS} if key == "t_max_c" else
                                  {key: value}))
            group = "loops" if kind == "loop" else "masses"
            th = replace(th, **{group: tuple(new if x is obj else x
                                             for x in getattr(th, group))})
        pt = replace(pt, states=replace(st, thermal=th))
    return replace(vehicle, powertrain=pt)


def _with_battery(pt, st, key, value):
    """The powertrain with battery figure ``key`` set on the state and, where it has it, the
    chain's stage (module docstring)."""
    b, chain_b = st.battery, pt.battery
    if key in INTEGER:
        ratio = value / getattr(b, key)
        series = ratio if key == "cells_series" else 1.0
        parallel = ratio if key == "cells_parallel" else 1.0
        table = b.voltage_table and (b.voltage_table[0],
                                     tuple(v * series for v in b.voltage_table[1]))
        b = replace(b, **{key: value}, voltage=b.voltage * series,
                    resistance=b.resistance * series / parallel,
                    capacity=b.capacity * parallel, voltage_table=table)
        chain_b = replace(chain_b, voltage=chain_b.voltage * series,
                          resistance=chain_b.resistance * series / parallel,
                          capacity=None if chain_b.capacity is None else
                          chain_b.capacity * series * parallel)
        th = st.thermal
        cells = th is not None and th.mass("battery")
        if cells:
            th = replace(th, masses=tuple(replace(m, heat_capacity=m.heat_capacity * series
                                                  * parallel) if m is cells else m
                                          for m in th.masses))
        st = replace(st, thermal=th)
    elif key in ("voltage", "resistance"):
        given = {"voltage": "voltage_table", "resistance": "cell_resistance"}[key]
        if getattr(b, given):
            raise VehicleError(f"vehicle.powertrain.battery.{key}: has no effect on this "
                               f"car: its {given} sets it")
        derived = chain_b.capacity is not None and \
            math.isclose(b.capacity, chain_b.capacity / b.voltage, rel_tol=1e-12)
        b = replace(b, **{key: value})
        chain_b = replace(chain_b, **{key: value})
        if key == "voltage" and derived:  # Q = capacity_kwh / V_oc, as the file's parser
            b = replace(b, capacity=chain_b.capacity / value)
    else:
        b = replace(b, **{key: value})
    return replace(pt, battery=chain_b, states=replace(st, battery=b))


def _with_rule(pt, key, value):
    """A hybrid with rule ``key`` (file units) set, its energy counters and the feasibility
    check as the file's parser has them (``olap.vehicle.stages.hybrid_stages``)."""
    from .hybrid import COUNTERS, RULE_UNITS, check_feasible

    field, unit, positive = RULE_UNITS[key]
    if not (math.isfinite(value) and value >= 0 and (value > 0 or not positive)):
        raise VehicleError(f"vehicle.powertrain.hybrid.{key} = {value!r}: must be a finite "
                           f"number {'> 0' if positive else '>= 0'}")
    rules = replace(pt.rules, **{field: value * unit})
    counters = tuple((name, inp, rules.energy_cap(rule)) for name, inp, rule in COUNTERS
                     if math.isfinite(rules.energy_cap(rule)))
    out = replace(pt, rules=rules, states=replace(pt.states, counters=counters))
    check_feasible(out)
    return out





def with_parameters(vehicle, values: dict):
    """``vehicle`` with dotted parameters ``values`` set: the states' figures
    (``with_figures``, the file's units) and every other one by ``vehicle.with_params``."""
    figures = {k: v for k, v in values.items() if is_state_figure(vehicle, k)}
    rest = {k: v for k, v in values.items() if k not in figures}
    return with_figures(vehicle.with_params(rest) if rest else vehicle, figures)


def parameter_value(vehicle, name: str) -> float:
    """A dotted parameter's value: a states' figure's in its file unit, else ``vehicle.get``."""
    if is_state_figure(vehicle, name):
        return figure_value(vehicle, name)
    return vehicle.get(name.removeprefix("vehicle."))
__all__ = ["INTEGER", "PREFIXES", "figure_names", "figure_value", "is_state_figure", "parameter_value",
           "with_figures", "with_parameters"]
