"""The loss chain from the energy store to the road: each stage a model of its own losses.

A lap's energy is a balance (``olap.lap.energy``): the store (fuel tank or battery) gives

    E_store = W_wheel + L_tyre + L_driveline + L_engine            (a combustion engine)
    E_store = W_wheel + L_tyre + L_driveline + L_machine + L_battery - R   (electric)

with W_wheel the work of the road forces on the car (inertia, aero, rolling, grade and, for a
car whose tyres slip sideways, cornering drag: seed paper eq. 1-2), L_tyre the tyres'
longitudinal slip loss, L_driveline the gearbox and final drive's, L_engine what the engine
burns beyond its brake work, L_machine the electric machines' and inverters', L_battery the
battery's internal resistance, and R the braking energy a regenerating car puts back. Every
stage maps the power it delivers to the power it draws, per segment of a lap, on numpy arrays
or CasADi expressions (the OCP's energy row uses the same functions):

* ``Driveline``: P_in = P_out / eta (constant, or one efficiency per gear).
* ``ConstantEngine``: P_fuel = P_brake / eta_engine, the seed paper's eq. 14-15.
* ``WillansEngine``: the Willans line (Guzzella & Sciarretta, Vehicle Propulsion Systems, 3rd
  ed. 2013, sec. 3.4: P_fuel = (P_brake + P_0(omega)) / e(omega)): a constant indicated
  efficiency eta_i and the friction power P_f = fmep(n) V_d n / 120 of a four-stroke engine
  (one power stroke every two revolutions, n in rpm), with the friction mean effective
  pressure fmep(n) = a + b (n / 1000) + c (n / 1000)^2 (Heywood, Internal Combustion Engine
  Fundamentals, 1988, eq. 13.15: 0.97 + 0.15 N + 0.05 N^2 bar, N in 1000 rpm, total friction
  including pumping at wide-open throttle of SI engines). On overrun (no brake power asked)
  the fuel is cut (``overrun = "cut"``, the usual deceleration fuel cut-off) or the engine
  burns what its friction needs (``"idle"``).
* ``EngineMap``: a brake-efficiency table over engine speed and torque (or a BSFC table),
  interpolated bilinearly.
* ``Fuel``: fuel mass and volume from the lower heating value and the density.
* ``ElectricMachine``: P_in = a P_out^2 + b P_out + c per machine [kW] (the input-output loss
  fit of TUM's minimum-time optimiser, Herrmann et al. 2020), or a constant efficiency; as a
  generator the same loss at the power it converts.
* ``Battery``: open-circuit voltage V and internal resistance R: the terminal power P_t draws
  the current I = (V - sqrt(V^2 - 4 R P_t)) / (2 R) (P_t < 0 charges), the chemical power
  V I and the loss R I^2 (the Thevenin model without its RC branches).

Tyre losses need the tyres' loads and are the car's (``slip_loss``, ``slip_from_force``
here are the formulas the models use): the longitudinal slip of a driven tyre, kappa, makes its
contact patch slide, P_slip = F_x v kappa (SAE J670 slip ratio, wheel speed v (1 + kappa)).

SI units inside: power W, energy J, speed m/s, engine speed rpm only as a table axis, fuel
density kg/m^3, heating value J/kg. Everything is a frozen dataclass; functions are pure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import VehicleError
from ..util.numeric import is_number, is_symbolic

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
KW = 1000.0


def _ops(*xs):
    """numpy, or CasADi when any argument is a CasADi expression."""
    if any(is_symbolic(x) for x in xs):
        import casadi

        return casadi
    return np


def _fmax(a, b):
    m = _ops(a, b)
    return m.fmax(a, b) if m is not np else np.maximum(a, b)


def _check(cond, where, key, value, rule):
    if is_number(value) and not cond:
        raise VehicleError(f"{where}.{key} = {value!r}: must be {rule}")


# ============================================================================ fuel
GASOLINE_LHV = 43.2e6  # J/kg, EN 228 gasoline (JEC Well-to-Wheels report v5, 2020, fuel table)
GASOLINE_DENSITY = 745.0  # kg/m^3, the same source


@dataclass(frozen=True)
class Fuel:
    """A liquid fuel: ``lower_heating_value`` [J/kg] and ``density`` [kg/m^3]. Engine
    efficiencies are defined on the lower heating value (the water of combustion leaves as
    vapour), so fuel energy / LHV is the fuel's mass."""

    lower_heating_value: float = GASOLINE_LHV
    density: float = GASOLINE_DENSITY

    def __post_init__(self):
        w = "vehicle.powertrain.fuel"
        _check(math.isfinite(self.lower_heating_value) and self.lower_heating_value > 0, w,
               "lower_heating_value", self.lower_heating_value, "> 0 (J/kg)")
        _check(math.isfinite(self.density) and self.density > 0, w, "density", self.density,
               "> 0 (kg/m3)")

    @classmethod
    def from_energy_density(cls, kwh_per_litre: float, density: float = GASOLINE_DENSITY):
        """The fuel whose litre holds ``kwh_per_litre`` (a table's one figure, e.g. the seed
        paper's 9.6111 kWh/L), at ``density``."""
        return cls(lower_heating_value=kwh_per_litre * 3.6e6 / (density * 1e-3),
                   density=density)

    @property
    def energy_density(self) -> float:
        """Energy per litre [J/L]."""
        return self.lower_heating_value * self.density * 1e-3

    def mass(self, energy):
        """Fuel mass [kg] holding ``energy`` [J]."""
        return energy / self.lower_heating_value

    def litres(self, energy):
        """Fuel volume [L] holding ``energy`` [J]."""
        return energy / self.energy_density


# ============================================================================ driveline
@dataclass(frozen=True)
class Driveline:
    """Gearbox and final drive: P_in = P_out / eta, ``efficiency`` one number or one per gear
    (1st gear first). The loss is a fraction of the torque carried (tooth friction), which
    keeps the stage linear in power."""

    efficiency: float | tuple = 0.9604

    def __post_init__(self):
        effs = self.efficiency if isinstance(self.efficiency, tuple) else (self.efficiency,)
        for e in effs:
            _check(is_number(e) and 0 < e <= 1, "vehicle.powertrain", "driveline_efficiency",
                   e, "an efficiency in (0, 1]")

    def eta(self, gear=None):
        """The efficiency in ``gear`` (1-based, numpy int array; ignored for one number)."""
        if not isinstance(self.efficiency, tuple):
            return self.efficiency
        table = np.asarray(self.efficiency, float)
        g = np.clip(np.asarray(gear, int) - 1, 0, len(table) - 1)
        return table[g]

    def power_in(self, power_out, gear=None):
        """Power the driveline draws [W] to deliver ``power_out`` >= 0 at the hubs."""
        return power_out / self.eta(gear)


# ============================================================================ engines
@dataclass(frozen=True)
class ConstantEngine:
    """One brake efficiency at every speed and load (seed paper eq. 14-15: 30 % advised by the
    LMP3's engine manufacturer). No fuel without brake work."""

    efficiency: float = 0.30
    model = "constant"

    def __post_init__(self):
        _check(is_number(self.efficiency) and 0 < self.efficiency <= 1, "vehicle.powertrain",
               "engine_efficiency", self.efficiency, "an efficiency in (0, 1]")

    def fuel_power(self, brake_power, rpm=None, firing=None):
        """Fuel power [W] (lower heating value) for ``brake_power`` >= 0 [W]."""
        return brake_power / self.efficiency


@dataclass(frozen=True)
class WillansEngine:
    """The Willans line: P_fuel = (P_b + P_f(n)) / eta_i while the engine fires (module
    docstring). displacement [m^3]; indicated_efficiency eta_i (gross, on the lower heating
    value); fmep (a, b, c) [Pa]: fmep(n) = a + b n/1000 + c (n/1000)^2, n [rpm] (Heywood 1988,
    eq. 13.15, is (0.97e5, 0.15e5, 0.05e5)); overrun: "cut" (no fuel while no brake power is
    asked: deceleration fuel cut-off) or "idle" (the engine still burns P_f / eta_i)."""

    displacement: float
    indicated_efficiency: float
    fmep: tuple = (0.97e5, 0.15e5, 0.05e5)
    overrun: str = "cut"
    model = "willans"

    def __post_init__(self):
        w = "vehicle.powertrain.engine_map"
        _check(math.isfinite(self.displacement) and 0 < self.displacement < 0.05, w,
               "displacement", self.displacement, "in (0, 0.05) m3 (litres / 1000)")
        _check(0 < self.indicated_efficiency < 1, w, "indicated_efficiency",
               self.indicated_efficiency, "in (0, 1)")
        if len(self.fmep) != 3:
            raise VehicleError(f"{w}.fmep = {list(self.fmep)!r}: must be [a, b, c] in Pa "
                               f"(fmep = a + b n/1000 + c (n/1000)^2, n in rpm)")
        for x in self.fmep:
            _check(math.isfinite(x) and x >= 0, w, "fmep", list(self.fmep),
                   "three numbers >= 0 (Pa)")
        if self.overrun not in ("cut", "idle"):
            raise VehicleError(f"{w}.overrun = {self.overrun!r}: allowed: 'cut' (fuel cut-off "
                               f"on overrun), 'idle' (the engine keeps firing)")

    def friction_mep(self, rpm):
        """Friction mean effective pressure [Pa] at engine speed ``rpm``."""
        a, b, c = self.fmep
        k = rpm / 1000.0
        return a + b * k + c * k * k

    def friction_power(self, rpm):
        """Friction power [W]: fmep V_d n / 120 (a four-stroke engine fires every second
        revolution: work fmep V_d per cycle, n / 120 cycles a second)."""
        return self.friction_mep(rpm) * self.displacement * rpm / 120.0

    def fuel_power(self, brake_power, rpm, firing=None):
        """Fuel power [W] for ``brake_power`` >= 0 [W] at ``rpm``. ``firing``: 1 where the
        engine fires, 0 on overrun (default: where brake_power > 0, or everywhere with
        overrun = "idle"); the OCP passes a smooth 0-1 factor of its own."""
        if firing is None:
            firing = 1.0 if self.overrun == "idle" else (np.asarray(brake_power) > 0) * 1.0
        return (brake_power + self.friction_power(rpm) * firing) / self.indicated_efficiency

    @classmethod
    def from_brake_efficiency(cls, displacement, brake_efficiency, rated_power, rated_rpm,
                              fmep=(0.97e5, 0.15e5, 0.05e5), overrun="cut"):
        """The engine whose brake efficiency at its rated point (``rated_power`` [W] at
        ``rated_rpm``, full load) is ``brake_efficiency``: eta_i = eta_b (P_b + P_f) / P_b."""
        probe = cls(displacement=displacement, indicated_efficiency=0.5, fmep=tuple(fmep),
                    overrun=overrun)
        pf = float(probe.friction_power(rated_rpm))
        eta_i = brake_efficiency * (rated_power + pf) / rated_power
        if not 0 < eta_i < 1:
            raise VehicleError(f"vehicle.powertrain.engine_map: a brake efficiency of "
                               f"{brake_efficiency:g} at {rated_power / KW:.0f} kW and "
                               f"{rated_rpm:.0f} rpm with {pf / KW:.0f} kW of friction needs an "
                               f"indicated efficiency of {eta_i:.3f}, outside (0, 1)")
        return cls(displacement=displacement, indicated_efficiency=eta_i, fmep=tuple(fmep),
                   overrun=overrun)


@dataclass(frozen=True)
class EngineMap:
    """A brake-efficiency map over engine speed [rpm] and brake torque [N m]: ``efficiency[i][j]``
    at ``rpm[i]``, ``torque[j]`` (bilinear; held at the table's edges). No fuel on overrun
    (``overrun = "cut"``) or the efficiency's ... there is none at zero torque, so overrun is
    always a cut here."""

    rpm: tuple
    torque: tuple
    efficiency: tuple  # of tuples, len(rpm) x len(torque)
    model = "table"

    def __post_init__(self):
        w = "vehicle.powertrain.engine_map"
        r, t = np.asarray(self.rpm, float), np.asarray(self.torque, float)
        e = np.asarray(self.efficiency, float)
        if r.ndim != 1 or t.ndim != 1 or len(r) < 2 or len(t) < 2:
            raise VehicleError(f"{w}: rpm and torque need at least 2 points each")
        if np.any(np.diff(r) <= 0) or np.any(np.diff(t) <= 0):
            raise VehicleError(f"{w}: rpm and torque must be strictly increasing")
        if e.shape != (len(r), len(t)):
            raise VehicleError(f"{w}.efficiency: shape {e.shape}, expected "
                               f"({len(r)}, {len(t)}) = (rpm points, torque points)")
        if not np.all((e > 0) & (e <= 1)):
            raise VehicleError(f"{w}.efficiency: every value must be in (0, 1]")

    @classmethod
    def from_bsfc(cls, rpm, torque, bsfc, fuel: Fuel):
        """From a brake-specific fuel consumption table [g/kWh]: eta = 3.6e9 / (bsfc LHV)."""
        b = np.asarray(bsfc, float)
        if not np.all(b > 0):
            raise VehicleError("vehicle.powertrain.engine_map.bsfc: every value must be > 0 "
                               "(g/kWh)")
        eta = 3.6e9 / (b * fuel.lower_heating_value)
        return cls(rpm=tuple(rpm), torque=tuple(torque),
                   efficiency=tuple(tuple(row) for row in eta))

    def brake_efficiency(self, rpm, torque):
        """Bilinear interpolation of the table at (rpm, torque), numpy."""
        from scipy.interpolate import RegularGridInterpolator

        f = RegularGridInterpolator((np.asarray(self.rpm, float), np.asarray(self.torque, float)),
                                    np.asarray(self.efficiency, float), bounds_error=False,
                                    fill_value=None)
        r = np.clip(rpm, self.rpm[0], self.rpm[-1])
        t = np.clip(torque, self.torque[0], self.torque[-1])
        return f(np.stack(np.broadcast_arrays(r, t), axis=-1))

    def fuel_power(self, brake_power, rpm, firing=None):
        """Fuel power [W] for ``brake_power`` >= 0 [W] at ``rpm`` (numpy)."""
        brake_power = np.asarray(brake_power, float)
        rpm = np.asarray(rpm, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            torque = np.where(rpm > 0, brake_power / (rpm * RPM), 0.0)
        return np.where(brake_power > 0, brake_power / self.brake_efficiency(rpm, torque), 0.0)


# ============================================================================ electric
@dataclass(frozen=True)
class ElectricMachine:
    """Electric machines and their inverters as one stage: ``loss = (a, b, c)`` with, per
    machine, P_in = a P_out^2 + b P_out + c [kW] (TUM mintime's fit of measured data; c is a
    standing loss while the machine turns), ``machines`` of them sharing the power equally, and
    optionally ``inverter = (a, b, c)``, the same form from the machine's input to the
    inverter's (mintime's inverter fit); or ``efficiency`` alone (one number for the drive;
    ``regen_efficiency`` for the other way, default the same). As a generator converting
    P_mech [W] it delivers P_mech minus the same loss at that power without the standing part
    (the drive side counts that at every point: once), or P_mech regen_efficiency."""

    loss: tuple | None = None
    efficiency: float | None = None
    machines: int = 1
    regen_efficiency: float | None = None
    inverter: tuple | None = None

    def __post_init__(self):
        w = "vehicle.powertrain.machine"
        if (self.loss is None) == (self.efficiency is None):
            raise VehicleError(f"{w}: give loss = [a, b, c] (P_in = a P^2 + b P + c, kW per "
                               f"machine) or efficiency, one of them")
        for key in ("efficiency", "regen_efficiency"):
            val = getattr(self, key)
            if val is not None:
                _check(is_number(val) and 0 < val <= 1, w, key, val, "in (0, 1]")
        if self.regen_efficiency is not None and self.loss is not None:
            raise VehicleError(f"{w}: regen_efficiency goes with efficiency; a loss = [a, b, c] "
                               f"fit gives the generator's loss itself")
        if self.inverter is not None and self.loss is None:
            raise VehicleError(f"{w}: inverter = [a, b, c] goes with loss = [a, b, c]; an "
                               f"efficiency is the machine's and inverter's together")
        for key in ("loss", "inverter"):
            val = getattr(self, key)
            if val is not None and len(val) != 3:
                raise VehicleError(f"{w}.{key} = {list(val)!r}: must be [a, b, c]")
        if not (isinstance(self.machines, int) and self.machines >= 1):
            raise VehicleError(f"{w}.machines = {self.machines!r}: must be an integer >= 1")

    def _input_kw(self, p):
        """Input [kW] of one machine (and its inverter) delivering ``p`` [kW]."""
        a, b, c = self.loss
        out = a * p * p + b * p + c
        if self.inverter is not None:
            ai, bi, ci = self.inverter
            out = ai * out * out + bi * out + ci
        return out

    def loss_power(self, power):
        """The stage's loss [W] at the mechanical power |power| it converts (>= 0), its
        standing loss included (None for an ``efficiency``)."""
        if self.loss is None:
            return None
        p = power / (self.machines * KW)
        return (self._input_kw(p) - p) * self.machines * KW

    def heat_split(self, power):
        """(machines' loss, inverters' loss) [W] at the mechanical power |power| converted
        (>= 0) as ``loss_power`` counts it, standing losses included: the machines' is their
        fit's a p^2 + b p + c - p per machine [kW], the inverters' the rest (the inverter fit
        on the machine's input); an ``efficiency`` machine's loss is all the machines'."""
        if self.loss is None:
            eta = self.efficiency
            return power / eta - power, 0.0 * power
        p = power / (self.machines * KW)
        a, b, c = self.loss
        machine = (a * p * p + b * p + c - p) * self.machines * KW
        return machine, self.loss_power(power) - machine

    @property
    def standing_loss(self) -> float:
        """The loss at no power [W] (the fits' c, through the inverter's too)."""
        return 0.0 if self.loss is None else float(self.loss_power(0.0))

    def power_in(self, power_out):
        """Electric power drawn [W] for mechanical power ``power_out`` >= 0 [W]."""
        if self.loss is None:
            return power_out / self.efficiency
        return power_out + self.loss_power(power_out)

    def power_regen(self, power_mech):
        """Electric power delivered [W] from mechanical power ``power_mech`` >= 0 [W] braked
        (without the standing loss, which ``power_in`` counts at every point)."""
        if self.loss is None:
            eta = self.efficiency if self.regen_efficiency is None else self.regen_efficiency
            return power_mech * eta
        return power_mech - (self.loss_power(power_mech) - self.standing_loss)


@dataclass(frozen=True)
class Battery:
    """A battery as its open-circuit voltage ``voltage`` [V] behind its internal resistance
    ``resistance`` [ohm] (the pack's: cells in series times cell resistance over cells in
    parallel). Terminal power P_t (> 0 discharging) draws I = (V - sqrt(V^2 - 4 R P_t)) / (2 R)
    [A]; the store gives the chemical power V I and loses R I^2. P_t cannot exceed V^2 / (4 R)
    (the matched load)."""

    voltage: float
    resistance: float
    capacity: float | None = None  # J, for the state of charge

    def __post_init__(self):
        w = "vehicle.powertrain.battery"
        _check(math.isfinite(self.voltage) and self.voltage > 0, w, "voltage", self.voltage,
               "> 0 (V, open circuit)")
        _check(math.isfinite(self.resistance) and self.resistance >= 0, w, "resistance",
               self.resistance, ">= 0 (ohm, the pack's)")
        if self.capacity is not None:
            _check(math.isfinite(self.capacity) and self.capacity > 0, w, "capacity",
                   self.capacity, "> 0")

    @property
    def max_power(self) -> float:
        """The largest terminal power [W], V^2 / (4 R)."""
        return math.inf if self.resistance == 0 else self.voltage ** 2 / (4 * self.resistance)

    def current(self, terminal_power):
        """Current [A] at terminal power ``terminal_power`` [W] (> 0 discharging), in the
        stable form 2 P / (V + sqrt(V^2 - 4 R P)) (no cancellation at small P)."""
        m = _ops(terminal_power)
        root = m.sqrt(_fmax(self.voltage ** 2 - 4 * self.resistance * terminal_power, 0.0))
        return 2 * terminal_power / (self.voltage + root)

    def chemical_power(self, terminal_power):
        """Power the store gives [W] (V I; < 0 while charging)."""
        return self.voltage * self.current(terminal_power)

    def loss_power(self, terminal_power):
        """Power lost in the internal resistance [W], R I^2."""
        i = self.current(terminal_power)
        return self.resistance * i * i


# ============================================================================ the chain
STAGES = ("driveline", "engine", "machine", "battery")  # loss_powers' keys, store side last


@dataclass(frozen=True)
class LossChain:
    """The stages between a powertrain's store and its hubs, composed (module docstring).

    ``engine`` (a combustion engine: ConstantEngine, WillansEngine or EngineMap) with ``fuel``;
    or ``machine`` (ElectricMachine) with an optional ``battery`` (None: the machine's
    electric power is the store's); or neither (the store is the driveline's input: a
    power-limited car's "wheel" energy through ``drive_efficiency``). ``regen_power`` [W]: the
    braking power at the wheels an electric car can recover (0: none).

    Every method takes powers per point (numpy arrays, or CasADi expressions for
    ``store_power``): ``p_hub`` >= 0 the drive power the hubs deliver [W] (wheel power plus the
    tyres' slip loss, which is the car's, not the chain's), ``p_brake`` >= 0 the braking power
    at the wheels [W], ``rpm`` the engine or motor speed and ``gear`` (1-based) of the
    operating point (``powertrain.operating_point(v)``). Energies are these times the segment
    times. The balance, per point and to round-off:

        store_power = p_hub - recovered + sum(loss_powers.values())

    with ``recovered`` the braking power that reaches the hubs' side of the chain
    (``regen_power(p_brake)``, min(p_brake, regen_power)) and every stage's loss counted on the
    drive and on the regeneration path."""

    driveline: Driveline = Driveline(1.0)
    engine: object | None = None
    fuel: Fuel | None = None
    machine: ElectricMachine | None = None
    battery: Battery | None = None
    regen_power: float = 0.0

    @property
    def store(self) -> str:
        """The store's kind: "fuel", "battery" or "wheel"."""
        return "fuel" if self.engine is not None else \
            "battery" if self.machine is not None else "wheel"

    def recovered(self, p_brake):
        """Braking power [W] the chain takes back at the wheels: min(p_brake, regen_power) for
        an electric car, else 0."""
        if self.machine is None or not is_symbolic(self.regen_power) and self.regen_power == 0:
            return 0.0 * p_brake
        m = _ops(p_brake, self.regen_power)
        return m.fmin(p_brake, self.regen_power) if m is not np else \
            np.minimum(p_brake, self.regen_power)

    def motoring_cap(self, rpm=None, gear=None):
        """The braking power [W] at the wheels a fuel-cut Willans engine absorbs when the car
        motors it in gear on overrun: its friction through the driveline, P_f(rpm) / eta_d
        (no fuel is burnt while the car brakes at least that hard; below it the engine fires
        just enough: fuel = (P_hub / eta_d + P_f - P_taken eta_d) / eta_i, the Willans line's
        negative branch down to zero fuel). None for any other chain (an engine that idles on
        overrun, a constant engine, a map, an electric car)."""
        e = self.engine
        if getattr(e, "model", None) != "willans" or e.overrun != "cut":
            return None
        return e.friction_power(rpm) / self.driveline.eta(gear)

    def _drive_side(self, p_hub, rpm, gear, firing):
        """(input of the driveline, input of the converter = the store's power when drawing)."""
        p_in = self.driveline.power_in(p_hub, gear)
        if self.engine is not None:
            return p_in, self.engine.fuel_power(p_in, rpm, firing)
        if self.machine is not None:
            return p_in, self.machine.power_in(p_in)
        return p_in, p_in

    def _regen_side(self, p_brake, gear):
        """(braking power taken, machine's mechanical input, its electric output) [W]. A loss
        fit's standing loss c is counted once per point, on the drive side (``power_in``): the
        generator's output (``ElectricMachine.power_regen``) leaves it out, else a point would
        lose it twice."""
        taken = self.recovered(p_brake)
        if self.machine is None:
            return taken, 0.0 * taken, 0.0 * taken
        mech = taken * self.driveline.eta(gear)
        return taken, mech, self.machine.power_regen(mech)

    def electric_flows(self, p_hub, p_brake=0.0, gear=None) -> dict:
        """An electric chain's powers [W] for the thermal and battery states: ``terminal`` (at
        the battery's terminals, > 0 discharging: the machines' electric input on the drive
        side minus what regeneration delivers), ``machine`` and ``inverter`` (the heat of all
        machines and of all inverters, drive and regeneration, standing losses counted once as
        in ``loss_powers``: ``ElectricMachine.heat_split``), ``deploy`` (the machines'
        electric input driving) and ``harvest`` (their electric output regenerating: a
        hybrid's rules count these per lap). CasADi or numpy."""
        p_in, conv = self._drive_side(p_hub, None, gear, None)
        _, mech, back = self._regen_side(p_brake, gear)
        m_drive, i_drive = self.machine.heat_split(p_in)
        m_regen, i_regen = self.machine.heat_split(mech)
        m_zero, i_zero = self.machine.heat_split(0.0 * mech)
        if self.machine.loss is None:  # a generator of efficiency eta_r loses (1 - eta_r) P
            m_regen, m_zero = mech - back, 0.0 * mech
        return {"terminal": conv - back, "machine": m_drive + m_regen - m_zero,
                "inverter": i_drive + i_regen - i_zero, "deploy": conv, "harvest": back}

    def regenerated(self, p_brake, gear=None):
        """The electric power [W] regeneration delivers to the battery's terminals (the braking
        power taken, through the driveline and the machine as a generator; 0 without a
        machine)."""
        return self._regen_side(p_brake, gear)[2]

    def store_power(self, p_hub, p_brake=0.0, rpm=None, gear=None, firing=None):
        """The power [W] the store gives (fuel power on the lower heating value, or the
        battery's chemical power; < 0 while it is charged) for drive power ``p_hub`` and braking
        power ``p_brake``. ``firing``: the combustion engine's firing factor (see
        ``WillansEngine.fuel_power``; the OCP passes a smooth one)."""
        _, conv = self._drive_side(p_hub, rpm, gear, firing)
        if self.machine is None:
            return conv
        _, _, elec_back = self._regen_side(p_brake, gear)
        terminal = conv - elec_back
        if self.battery is None:
            return terminal
        return self.battery.chemical_power(terminal)

    def loss_powers(self, p_hub, p_brake=0.0, rpm=None, gear=None, firing=None) -> dict:
        """{stage: loss power [W]} of ``STAGES`` (numpy; zeros for a stage the chain has not).
        The battery's is at the net terminal power (drive minus regeneration at the same
        point). ``firing``: as for ``store_power``."""
        p_hub = np.asarray(p_hub, float)
        zero = np.zeros(np.broadcast(p_hub, np.asarray(p_brake, float)).shape)
        p_in, conv = self._drive_side(p_hub, rpm, gear, firing)
        out = {k: zero.copy() for k in STAGES}
        out["driveline"] = out["driveline"] + (p_in - p_hub)
        if self.engine is not None:
            out["engine"] = out["engine"] + (conv - p_in)
            return out
        if self.machine is None:
            return out
        out["machine"] = out["machine"] + (conv - p_in)
        taken, mech, elec_back = self._regen_side(np.asarray(p_brake, float), gear)
        out["driveline"] = out["driveline"] + (taken - mech)
        out["machine"] = out["machine"] + (mech - elec_back)
        if self.battery is not None:
            terminal = conv - elec_back
            out["battery"] = out["battery"] + (self.battery.chemical_power(terminal) - terminal)
        return out


# ============================================================================ tyres
def slip_from_force(ratio, shape=None, stiffness=None):
    """The longitudinal slip kappa of a tyre using ``ratio`` = F_x / (mu_x F_z) of its grip
    (0 <= ratio < 1): inverse of the Magic Formula F_x = D sin(C atan(B k - E (B k - atan(B k))))
    (Pacejka, Tyre and Vehicle Dynamics, 2012, eq. 4.49) with ``shape`` = (B, C, E); or, with
    ``stiffness`` = C_k / (mu_x F_z) (the initial slope per unit grip), the linear tyre
    kappa = ratio / stiffness. The inverse: phi = tan(asin(ratio) / C), then B k from
    phi = x - E (x - atan x) by Newton's method (monotone in x for E <= 1; 8 steps from
    x = phi reach round-off below the peak)."""
    m = _ops(ratio)
    if shape is None:
        return ratio / stiffness
    b, c, e = shape
    r = m.fmin(ratio, 1.0 - 1e-9) if m is not np else np.minimum(ratio, 1.0 - 1e-9)
    phi = m.tan(m.arcsin(r) / c) if m is np else m.tan(m.asin(r) / c)
    if e == 0:
        return phi / b
    atan = np.arctan if m is np else m.atan
    x = phi
    for _ in range(8):
        f = x - e * (x - atan(x)) - phi
        df = 1.0 - e * (1.0 - 1.0 / (1.0 + x * x))
        x = x - f / df
    return x / b


def slip_loss(force, speed, kappa):
    """Slip power [W] of a driven tyre: F_x v kappa (the contact patch slides at v kappa)."""
    return force * speed * kappa


__all__ = ["LossChain", "STAGES", "Fuel", "Driveline", "ConstantEngine", "WillansEngine", "EngineMap",
           "ElectricMachine", "Battery", "slip_from_force", "slip_loss", "GASOLINE_LHV",
           "GASOLINE_DENSITY"]
