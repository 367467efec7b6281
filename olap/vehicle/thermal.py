"""Lumped thermal models of the electric powertrain: machines, inverters, battery cells and
the coolant loops that carry their heat to a radiator (TUM mintime's level of detail, Herrmann
et al. 2020, "Minimum race-time planning-strategy for an autonomous electric racecar", its
powertrain_src; the structure rewritten here, not its code).

Every component is one thermal mass (``ThermalMass``), its heat capacity C [J/K] at one
temperature T [K], heated by its losses Q [W] and cooled by a conductance hA [W/K] to its sink
(a coolant loop, or the ambient air):

    C dT/dt = Q - hA (T - T_sink)                                   (per unit; ``count`` units)

A coolant loop (``CoolantLoop``) is one mass of fluid m c_p [J/K] at one temperature T_c,
heated by every unit it cools and cooled by its radiator to the ambient T_amb:

    m c_p dT_c/dt = sum_units count hA (T - T_c) - G_rad (T_c - T_amb)

with the radiator's conductance G_rad = eps mdot c_p, eps = 1 - exp(-UA / (mdot c_p)) (the
effectiveness of a heat exchanger whose air side is at T_amb, NTU = UA / (mdot c_p):
Incropera, Fundamentals of Heat and Mass Transfer, 7th ed., eq. 11.35 with C_r = 0), or UA
itself without a flow (a well-mixed loop). A mass's step response at constant Q and T_sink is
T(t) = T_inf + (T0 - T_inf) exp(-t hA / C), T_inf = T_sink + Q / hA (the test's closed form).

Temperatures K inside (degC only in the file), powers W, conductances W/K, capacities J/K.
The rates take numpy arrays or CasADi expressions alike.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import VehicleError

COMPONENTS = ("machine", "inverter", "battery")  # the masses a powertrain heats, by its losses
W = "vehicle.powertrain.thermal"


def _positive(where, key, value, unit):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise VehicleError(f"{where}.{key} = {value!r}: must be > 0 ({unit})")


@dataclass(frozen=True)
class ThermalMass:
    """One component (``name`` in COMPONENTS): ``heat_capacity`` C [J/K] and ``conductance``
    hA [W/K] to its ``sink`` (a loop's name or "ambient") per unit, ``count`` identical units
    sharing its losses equally (the machines, their inverters), its start temperature and its
    limit [K]."""

    name: str
    heat_capacity: float
    conductance: float
    t_start: float
    t_max: float
    sink: str = "ambient"
    count: int = 1

    def __post_init__(self):
        where = f"{W}.{self.name}"
        if self.name not in COMPONENTS:
            raise VehicleError(f"[{where}]: not a component; allowed: {', '.join(COMPONENTS)}")
        _positive(where, "heat_capacity", self.heat_capacity, "J/K")
        _positive(where, "conductance", self.conductance, "W/K, hA to its coolant")
        check_start(where, self.t_start, self.t_max)

    @property
    def state(self) -> str:
        return f"T_{self.name}"


@dataclass(frozen=True)
class CoolantLoop:
    """A coolant loop ``name``: its fluid's ``heat_capacity`` m c_p [J/K], its radiator's
    ``radiator_conductance`` UA [W/K] to the air, the mass ``flow`` [kg/s] through the
    radiator (None: a well-mixed loop, G_rad = UA) of a fluid of ``specific_heat`` [J/(kg K)],
    its start temperature and its limit [K]."""

    name: str
    heat_capacity: float
    radiator_conductance: float
    t_start: float
    t_max: float
    flow: float | None = None
    specific_heat: float = 4181.0

    def __post_init__(self):
        where = f"{W}.loops.{self.name}"
        _positive(where, "heat_capacity", self.heat_capacity, "J/K, m c_p of the fluid")
        _positive(where, "radiator_conductance", self.radiator_conductance, "W/K, UA")
        _positive(where, "specific_heat", self.specific_heat, "J/(kg K)")
        if self.flow is not None:
            _positive(where, "flow", self.flow, "kg/s")
        check_start(where, self.t_start, self.t_max)

    @property
    def state(self) -> str:
        return f"T_coolant_{self.name}"

    @property
    def radiator(self) -> float:
        """G_rad [W/K]: eps mdot c_p, eps = 1 - exp(-UA / (mdot c_p)); UA without a flow."""
        if self.flow is None:
            return self.radiator_conductance
        cap = self.flow * self.specific_heat
        return cap * (1.0 - math.exp(-self.radiator_conductance / cap))


def check_start(where, t_start, t_max):
    """A VehicleError unless 0 K < t_start <= t_max (named in degC)."""
    if not (math.isfinite(t_max) and t_max > 0):
        raise VehicleError(f"{where}.t_max_c = {t_max - 273.15:g}: must be a temperature "
                           f"above -273.15 degC")
    if not (math.isfinite(t_start) and 0 < t_start <= t_max):
        raise VehicleError(f"{where}.t_start_c = {t_start - 273.15:g}: must be at most its "
                           f"limit t_max_c = {t_max - 273.15:g} degC")


@dataclass(frozen=True)
class Thermal:
    """The thermal network (module docstring): ``ambient`` T_amb [K], the ``masses`` and the
    ``loops`` they are cooled by."""

    ambient: float
    masses: tuple
    loops: tuple = ()

    def __post_init__(self):
        if not (math.isfinite(self.ambient) and self.ambient > 0):
            raise VehicleError(f"{W}.ambient_c = {self.ambient - 273.15:g}: must be above "
                               f"-273.15 degC")
        names = {loop.name for loop in self.loops}
        for m in self.masses:
            if m.sink != "ambient" and m.sink not in names:
                raise VehicleError(f"{W}.{m.name}.coolant = {m.sink!r}: allowed: "
                                   f"{', '.join(repr(n) for n in sorted(names) + ['ambient'])}")
        if len({m.name for m in self.masses}) != len(self.masses):
            raise VehicleError(f"[{W}]: a component given twice")

    @property
    def states(self) -> tuple:
        """The state names, masses first: T_machine, ..., T_coolant_<loop>, ..."""
        return tuple(m.state for m in self.masses) + tuple(loop.state for loop in self.loops)

    def mass(self, name):
        """The ThermalMass of component ``name``, or None."""
        return next((m for m in self.masses if m.name == name), None)

    def limits(self) -> dict:
        """{state: (t_start, t_max)} [K]."""
        out = {m.state: (m.t_start, m.t_max) for m in self.masses}
        out.update({loop.state: (loop.t_start, loop.t_max) for loop in self.loops})
        return out

    def rates(self, temps: dict, heat: dict) -> dict:
        """{state: dT/dt [K/s]} at the temperatures ``temps`` {state: T [K]} with the losses
        ``heat`` {component: Q [W], all its units together} (module docstring)."""
        sink_t = {loop.name: temps[loop.state] for loop in self.loops}
        into = {loop.name: 0.0 for loop in self.loops}
        out = {}
        for m in self.masses:
            t_sink = self.ambient if m.sink == "ambient" else sink_t[m.sink]
            flow = m.conductance * (temps[m.state] - t_sink)  # per unit [W]
            out[m.state] = (heat[m.name] / m.count - flow) / m.heat_capacity
            if m.sink != "ambient":
                into[m.sink] = into[m.sink] + m.count * flow
        for loop in self.loops:
            rad = loop.radiator * (temps[loop.state] - self.ambient)
            out[loop.state] = (into[loop.name] - rad) / loop.heat_capacity
        return out


__all__ = ["COMPONENTS", "CoolantLoop", "Thermal", "ThermalMass", "check_start"]
