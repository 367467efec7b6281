"""Fitting one figure of the loss chain to a measured consumption (``olap fit --fuel-per-lap``):
only when asked, and labelled as a fit; the default prediction fits nothing to fuel.

A chain figure (an engine's efficiency, the fuel's heating value, a machine's loss, ...) does
not change the lap: the car drives the same speed profile, only its store energy moves. So the
fit solves the lap once and then the one equation

    energy(lap, car(p)).store = E_measured

for the parameter p by Brent's method (``scipy.optimize.brentq``) on a bracket around its
value (``bracket``), the store monotone in p. A measured fuel in litres is the store energy of
that volume of the car's fuel (``powertrain.chain.fuel``); a kWh figure is the store's own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ProblemError

# the chain's figures a fuel fit may move: they leave the lap as it is
CHAIN_PREFIXES = ("powertrain.engine_map.", "powertrain.fuel.", "powertrain.machine.",
                  "powertrain.battery.")
CHAIN_KEYS = ("powertrain.engine_efficiency", "powertrain.fuel_energy_density")


@dataclass(frozen=True)
class ChainFit:
    """A fitted chain figure: ``param`` from ``initial`` to ``value``; ``measured`` and
    ``predicted`` (before the fit) store energies [J], ``litres`` of the fitted car."""

    param: str
    initial: float
    value: float
    measured: float
    predicted: float
    litres: float | None
    vehicle: object

    def table(self) -> str:
        """The fit's lines for the console, labelled as a fit."""
        kwh = 3.6e6
        lines = ["FIT of one chain figure to the measured consumption (a fit, not a "
                 "prediction):",
                 f"  measured store energy  {self.measured / kwh:8.3f} kWh",
                 f"  predicted (unfitted)   {self.predicted / kwh:8.3f} kWh "
                 f"({100 * (self.predicted / self.measured - 1):+.1f} %)",
                 f"  {self.param}: {self.initial:.6g} -> {self.value:.6g} (fitted)"]
        if self.litres is not None:
            lines.append(f"  fitted car: {self.litres:.3f} L per lap")
        return "\n".join(lines)


def check_chain_param(vehicle, name: str) -> float:
    """The value of chain figure ``name``; a ProblemError unless it is one (``CHAIN_KEYS``,
    ``CHAIN_PREFIXES``) the car has as a number."""
    name = name.removeprefix("vehicle.")
    ok = name in CHAIN_KEYS or name.startswith(CHAIN_PREFIXES)
    val = None
    if ok:
        try:
            val = vehicle.get(name)
        except Exception:  # an unknown name: say what is allowed below
            val = None
    if not ok or isinstance(val, bool) or not isinstance(val, (int, float)):
        from ..vehicle import numeric_parameters

        allowed = [p for p in numeric_parameters(vehicle)
                   if p in CHAIN_KEYS or p.startswith(CHAIN_PREFIXES)]
        raise ProblemError(f"--fuel-per-lap --param {name}: not a figure of this car's loss "
                           f"chain; allowed: {', '.join(allowed) or 'none'} (the figures that "
                           f"leave the lap as it is)")
    replaced = {"powertrain.engine_efficiency": "engine_map",
                "powertrain.fuel_energy_density": "fuel"}.get(name)
    if replaced and getattr(vehicle.powertrain, replaced, None) is not None:
        raise ProblemError(f"--fuel-per-lap --param {name}: the car's [vehicle.powertrain."
                           f"{replaced}] replaces it; fit a figure of that table (e.g. "
                           f"powertrain.engine_map.indicated_efficiency)")
    return float(val)


def bracket(name: str, value: float) -> tuple:
    """Where the root is searched: value / 4 to 4 value, an efficiency within (0, 1)."""
    lo, hi = value / 4.0, value * 4.0
    if "efficiency" in name.rsplit(".", 1)[-1]:
        hi = min(hi, 0.9999)
    return min(lo, hi), max(lo, hi)


def fit_chain_figure(lap, vehicle, name: str, measured: float, tyre_losses=True) -> ChainFit:
    """The ``ChainFit`` of chain figure ``name`` to the store energy ``measured`` [J] on
    ``lap`` (module docstring)."""
    from scipy.optimize import brentq

    from ..lap.energy import energy

    p0 = check_chain_param(vehicle, name)
    name = name.removeprefix("vehicle.")
    if not (math.isfinite(measured) and measured > 0):
        raise ProblemError(f"--fuel-per-lap: the measured energy must be > 0, got {measured!r}")

    def store(p):
        return energy(lap, vehicle.with_params({name: p}), tyre_losses=tyre_losses).store

    e0 = store(p0)
    lo, hi = bracket(name, p0)
    f_lo, f_hi = store(lo) - measured, store(hi) - measured
    if f_lo * f_hi > 0:
        raise ProblemError(f"--fuel-per-lap: no {name} in [{lo:.4g}, {hi:.4g}] gives "
                           f"{measured / 3.6e6:.3f} kWh (it gives {store(lo) / 3.6e6:.3f} to "
                           f"{store(hi) / 3.6e6:.3f} kWh): a figure that far off means another "
                           f"loss is missing, or the measurement is not per lap")
    p = brentq(lambda x: store(x) - measured, lo, hi, xtol=1e-12 * p0, rtol=1e-12)
    car = vehicle.with_params({name: p})
    e = energy(lap, car, tyre_losses=tyre_losses)
    return ChainFit(param=name, initial=p0, value=float(p), measured=float(measured),
                    predicted=float(e0), litres=e.fuel_litres, vehicle=car)


def measured_store(text: str, vehicle) -> float:
    """The store energy [J] of ``--fuel-per-lap TEXT``: litres ("2.0", "2.0L") of the car's
    fuel, or kWh ("19.2kWh")."""
    s = str(text).strip().lower().replace(" ", "")
    unit = "kwh" if s.endswith("kwh") else "l"
    num = s[:-3] if unit == "kwh" else s.removesuffix("l")
    try:
        val = float(num)
    except ValueError:
        raise ProblemError(f"--fuel-per-lap {text!r}: expected litres (2.0, 2.0L) or kWh "
                           f"(19.2kWh)") from None
    if not (math.isfinite(val) and val > 0):
        raise ProblemError(f"--fuel-per-lap {text!r}: must be a positive amount")
    if unit == "kwh":
        return val * 3.6e6
    fuel = vehicle.powertrain.chain.fuel
    if fuel is None:
        raise ProblemError(f"--fuel-per-lap {text!r}: litres, but the car has no fuel (an "
                           f"electric car: give kWh, e.g. 3.1kWh)")
    return val * fuel.energy_density
