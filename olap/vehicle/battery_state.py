"""The battery as a state: its state of charge along the lap.

The pack is ``cells_series`` x ``cells_parallel`` cells, an open-circuit voltage V_oc(SOC)
behind an internal resistance R(T) (the Thevenin model without its RC branches, as
``olap.vehicle.chain.Battery``; TUM mintime's battery, Herrmann et al. 2020). A terminal power
P_t [W] (> 0 discharging) draws the current

    I = 2 P_t / (V_oc + sqrt(V_oc^2 - 4 R P_t))          [A]   (P_t = V_oc I - R I^2)

(the stable root: no cancellation at small P_t), the charge leaves at

    dSOC/dt = -I / Q                                     [1/s]

with Q the pack's charge [C = A s], and the resistance heats the cells by R I^2 [W]. V_oc is a
constant or a table over SOC (linear between its points, held beyond them); R a constant (the
pack's) or, per cell, R_cell(T) = r0 + r1 (T - 273.15 K) (mintime's cell resistance over
temperature: r0 = 0.0013871 ohm, r1 = 7.5133e-6 ohm/K), the pack's R = R_cell N_s / N_p, at the
battery's temperature state when the car has one (``olap.vehicle.thermal``), else at
``t_ref``. Limits: the SOC window [soc_min, soc_max], the current (discharge ``max_current``,
charge ``max_charge_current``, A) and the terminal power (``max_power``, W).

SI units inside: A, V, ohm, C, W, K. Every function takes numpy arrays or CasADi expressions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import VehicleError
from ..util.numeric import is_symbolic

CELSIUS = 273.15  # K at 0 degC
W = "vehicle.powertrain.battery"


def ops(*xs):
    """numpy, or CasADi when any argument is a CasADi expression."""
    if any(is_symbolic(x) for x in xs):
        import casadi

        return casadi
    return np


def _bad(key, value, rule):
    raise VehicleError(f"{W}.{key} = {value!r}: must be {rule}")


@dataclass(frozen=True)
class BatteryState:
    """The state-of-charge model of a pack (module docstring). ``capacity``: Q [A s];
    ``voltage``: V_oc [V] (pack) when ``voltage_table`` is empty, else the table
    ((soc, ...), (V, ...)); ``resistance``: the pack's R [ohm] when ``cell_resistance`` is
    empty, else (r0 [ohm], r1 [ohm/K]) per cell; ``t_ref`` [K]: the cells' temperature
    without a thermal state."""

    capacity: float
    soc_start: float
    voltage: float
    resistance: float
    soc_min: float = 0.0
    soc_max: float = 1.0
    voltage_table: tuple = ()
    cell_resistance: tuple = ()
    cells_series: int = 1
    cells_parallel: int = 1
    max_current: float = math.inf
    max_charge_current: float = math.inf
    max_power: float = math.inf
    t_ref: float = CELSIUS + 25.0

    def __post_init__(self):
        for key in ("soc_start", "soc_min", "soc_max"):
            val = getattr(self, key)
            if not (math.isfinite(val) and 0.0 <= val <= 1.0):
                _bad(key, val, "in [0, 1] (a state of charge)")
        if not self.soc_min < self.soc_max:
            raise VehicleError(f"{W}: soc_min = {self.soc_min:g} must be below soc_max = "
                               f"{self.soc_max:g} (the SOC window, in [0, 1])")
        if not self.soc_min <= self.soc_start <= self.soc_max:
            raise VehicleError(f"{W}.soc_start = {self.soc_start:g}: must be within the SOC "
                               f"window [soc_min, soc_max] = [{self.soc_min:g}, "
                               f"{self.soc_max:g}]")
        for key in ("cells_series", "cells_parallel"):
            val = getattr(self, key)
            if isinstance(val, bool) or not isinstance(val, int) or val < 1:
                _bad(key, val, "an integer >= 1 (cells)")
        for key in ("capacity", "max_current", "max_charge_current", "max_power"):
            val = getattr(self, key)
            if not val > 0:
                _bad(key, val, "> 0")
        if not (math.isfinite(self.voltage) and self.voltage > 0):
            _bad("voltage", self.voltage, "> 0 (V, open circuit)")
        if not (math.isfinite(self.resistance) and self.resistance >= 0):
            _bad("resistance", self.resistance, ">= 0 (ohm, the pack's)")
        if self.voltage_table:
            soc, volt = self.voltage_table
            if len(soc) < 2 or len(soc) != len(volt) or np.any(np.diff(soc) <= 0) \
                    or min(soc) < 0 or max(soc) > 1 or min(volt) <= 0:
                raise VehicleError(f"{W}.voltage_table: soc (strictly increasing, in [0, 1]) and "
                                   f"voltage (> 0 V, the pack's) of the same length >= 2")
        if self.cell_resistance and (len(self.cell_resistance) != 2
                                     or self.pack_resistance(self.t_ref) <= 0):
            _bad("cell_resistance", list(self.cell_resistance),
                 "[r0 (ohm), r1 (ohm/K)]: R_cell = r0 + r1 (T - 0 degC) > 0")

    # ------------------------------------------------------------------ the model
    def open_circuit(self, soc):
        """V_oc [V] at ``soc``: the constant, or the table (linear, held beyond its ends)."""
        if not self.voltage_table:
            return self.voltage + 0.0 * soc
        xs, ys = (np.asarray(a, float) for a in self.voltage_table)
        m = ops(soc)
        if m is np:
            return np.interp(soc, xs, ys)
        s = m.fmin(m.fmax(soc, xs[0]), xs[-1])
        return m.pw_lin(s, m.DM(xs), m.DM(ys))

    def pack_resistance(self, temp):
        """R [ohm] of the pack at the cells' temperature ``temp`` [K]."""
        if not self.cell_resistance:
            return self.resistance + 0.0 * temp
        r0, r1 = self.cell_resistance
        return (r0 + r1 * (temp - CELSIUS)) * self.cells_series / self.cells_parallel

    def current(self, p_terminal, soc, temp):
        """I [A] drawing the terminal power ``p_terminal`` [W] (> 0 discharging) at ``soc``
        and ``temp`` [K]: 2 P / (V + sqrt(V^2 - 4 R P)) (the root under the square is held >= 0:
        P beyond the matched load V^2 / (4 R), which the OCP's current row keeps out)."""
        m = ops(p_terminal, soc, temp)
        v, r = self.open_circuit(soc), self.pack_resistance(temp)
        disc = v * v - 4.0 * r * p_terminal
        root = m.sqrt(m.fmax(disc, 0.0)) if m is not np else np.sqrt(np.maximum(disc, 0.0))
        return 2.0 * p_terminal / (v + root)

    def soc_rate(self, current):
        """dSOC/dt [1/s] = -I / Q."""
        return -current / self.capacity

    def heat(self, current, temp):
        """R I^2 [W]: the cells' loss, at ``temp`` [K]."""
        return self.pack_resistance(temp) * current * current

    def terminal_voltage(self, current, soc, temp):
        """V_oc - R I [V]."""
        return self.open_circuit(soc) - self.pack_resistance(temp) * current

    def limit_rows(self, p_terminal, current) -> list:
        """(expr, lo, hi) rows of the limits, scaled to O(1): -I_charge <= I <= I_max, and
        P_t <= P_max (a limit that is infinite is no row)."""
        rows = []
        if math.isfinite(self.max_current) or math.isfinite(self.max_charge_current):
            scale = min(self.max_current, self.max_charge_current)
            rows.append((current / scale, -self.max_charge_current / scale,
                         self.max_current / scale))
        if math.isfinite(self.max_power):
            rows.append((p_terminal / self.max_power, -math.inf, 1.0))
        return rows


__all__ = ["BatteryState", "CELSIUS", "ops"]
