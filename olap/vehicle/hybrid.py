"""A hybrid powertrain: a combustion engine (``ICE``: torque curve, gears, its engine map or
Willans line and fuel) and an electric machine on the driven axle with its battery (SOC a
state, ``olap.vehicle.powertrain_states``), under the rules of ``[vehicle.powertrain.hybrid]``.

The OCP chooses at every segment the split of the drive force fd [N] at the wheels:

    fd = f_ice + fe,   f_ice >= 0,   fe >= 0                       (the split)
    f_ice <= F_ice(v)                     (the ICE's envelope, eq. 5: ``ICE.drive_constraints``)
    fe <= T_e G_e / r_w,  fe v / eta_e <= min(P_deploy, P_e)   (the machine's torque and power)
    fr v <= min(P_harvest, P_e)           (the harvest from braking, ``regen_power``)
    fd v <= P_system                      (the engine's and the machine's power together)
    mdot_fuel = P_fuel(f_ice v) / LHV <= fuel_flow_max       (the fuel-flow limit, kg/h in the file)

at the segment's mean speed v = (v0 + v1) / 2 (the speed the states' inputs are taken at), with
fe the OCP's control "fe" (``controls``) and fr its regenerative braking share. The battery sees
the machine's electric power at fe v (``electric_chain``: the machine's loss model, its
reduction's efficiency, the battery); the rules per lap are states of the powertrain group:
the energy deployed E_deploy = int P_elec,in dt and harvested E_harvest = int P_elec,out dt
(at the machine's electric side, as the FIA counts the ES <-> MGU-K flows), each within
[0, cap], and the net SOC change SOC_end - SOC_start = ``soc_net_per_lap`` (0:
charge-sustaining) as the bound of the last node.

A rule no lap can meet is a VehicleError naming it before any solve (``check_feasible``): a
net SOC gain Q V_min soc_net above the harvest energy (the chemical energy the cells gain,
int V I dt >= Q V_min dSOC, cannot exceed the electric energy harvested), a target outside
the SOC window, a charge-sustaining lap with no harvest while the machine has a standing loss.

SI inside: N, W, J, kg/s; the file's units are in the keys' names (kW, MJ, kg/h).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import VehicleError, check_keys
from .chain import Driveline, LossChain
from .powertrain import ICE

W = "vehicle.powertrain.hybrid"
RULE_KEYS = ("deploy_power_max_kw", "harvest_power_max_kw", "system_power_max_kw",
             "deploy_energy_per_lap_mj", "deploy_energy_per_stint_mj",
             "harvest_energy_per_lap_mj", "fuel_flow_max_kg_h", "soc_net_per_lap")
COUNTERS = (("E_deploy", "deploy", "deploy_energy_per_lap_mj"),
            ("E_harvest", "harvest", "harvest_energy_per_lap_mj"))  # (state, input, rule)


@dataclass(frozen=True)
class HybridRules:
    """The rules in SI: deploy and harvest power caps [W] (at the machine's shaft), the
    system's power cap [W] (the drive at the wheels), energies per lap [J] (inf: none),
    the fuel-flow limit [kg/s] (inf: none) and the net SOC change per lap (None: free)."""

    deploy_power_max: float = math.inf
    harvest_power_max: float = math.inf
    system_power_max: float = math.inf  # the engine's and the machine's together, at the wheels
    deploy_energy_per_lap: float = math.inf
    # J a stint may deploy in all (``olap.planning.stint.allowance`` splits it over the laps);
    # one lap alone deploys at most min(deploy_energy_per_lap, this) (``energy_cap``)
    deploy_energy_per_stint: float = math.inf
    harvest_energy_per_lap: float = math.inf
    fuel_flow_max: float = math.inf
    soc_net_per_lap: float | None = 0.0

    def energy_cap(self, rule: str) -> float:
        """The cap [J] a lap of ``rule`` (a COUNTERS rule key): the deploy energy's is
        min(deploy_energy_per_lap, deploy_energy_per_stint) (a lap of a stint cannot deploy
        more than the whole stint may: ``olap solve``'s one lap with only the stint's rule)."""
        return min(self.deploy_energy_per_lap, self.deploy_energy_per_stint) \
            if rule.startswith("deploy") else self.harvest_energy_per_lap


# file key -> (HybridRules field, SI per file unit, must be > 0)
RULE_UNITS = {"deploy_power_max_kw": ("deploy_power_max", 1e3, True),
              "harvest_power_max_kw": ("harvest_power_max", 1e3, False),
              "system_power_max_kw": ("system_power_max", 1e3, True),
              "deploy_energy_per_lap_mj": ("deploy_energy_per_lap", 1e6, False),
              "deploy_energy_per_stint_mj": ("deploy_energy_per_stint", 1e6, False),
              "harvest_energy_per_lap_mj": ("harvest_energy_per_lap", 1e6, False),
              "fuel_flow_max_kg_h": ("fuel_flow_max", 1.0 / 3600.0, True)}


def parse_rules(val) -> HybridRules:
    """``[vehicle.powertrain.hybrid]``: every key optional (no key: no such rule), each a
    finite number >= 0 (the deploy power and the fuel flow > 0), ``soc_net_per_lap`` in
    [-1, 1] (default 0.0: charge-sustaining) or "free" (no rule)."""
    if not isinstance(val, dict):
        raise VehicleError(f"{W} = {val!r}: must be a table ([{W}])")
    check_keys(val, RULE_KEYS, f"[{W}]", VehicleError)
    out = {}
    for key, (name, unit, positive) in RULE_UNITS.items():
        if key not in val:
            continue
        x = val[key]
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) \
                or x < 0 or (positive and x == 0):
            raise VehicleError(f"{W}.{key} = {x!r}: must be a finite number "
                               f"{'> 0' if positive else '>= 0'} (omit it for no limit)")
        out[name] = float(x) * unit
    net = val.get("soc_net_per_lap", 0.0)
    if net == "free":
        out["soc_net_per_lap"] = None
    elif isinstance(net, bool) or not isinstance(net, (int, float)) or not -1 <= net <= 1:
        raise VehicleError(f"{W}.soc_net_per_lap = {net!r}: must be a number in [-1, 1] "
                           f"(0: charge-sustaining) or \"free\" (no rule)")
    else:
        out["soc_net_per_lap"] = float(net)
    return HybridRules(**out)


@dataclass(frozen=True)
class Hybrid(ICE):
    """An ICE (every field of ``ICE``) and an electric machine on the driven axle (module
    docstring): ``electric_max_power`` [W] and ``electric_max_torque`` [N m] of the machine,
    ``electric_gear_ratio`` (machine turns per wheel turn), ``electric_driveline_efficiency``
    (its reduction); ``machine`` (``ElectricMachine``: its loss model), ``battery``
    (``chain.Battery``), ``states`` (the SOC and the rules' counters), ``rules``."""

    electric_max_power: float = 50000.0
    electric_max_torque: float = 200.0
    electric_gear_ratio: float = 10.0
    electric_driveline_efficiency: float = 1.0
    machine: object | None = None
    battery: object | None = None
    states: object | None = None
    rules: HybridRules = HybridRules()
    kind = "hybrid"
    controls = ("fe",)  # the OCP's electric drive force [N] (``split_rows``)
    qss_deploys = True  # a QSS lap chooses its deployment under the rules (``olap.qss.deployment``)

    def __post_init__(self):
        super().__post_init__()
        for key in ("electric_max_power", "electric_max_torque", "electric_gear_ratio"):
            val = getattr(self, key)
            if isinstance(val, (int, float)) and not (math.isfinite(val) and val > 0):
                raise VehicleError(f"vehicle.powertrain.{key} = {val!r}: must be a finite "
                                   f"number > 0")
        e = self.electric_driveline_efficiency
        if isinstance(e, (int, float)) and not 0 < e <= 1:
            raise VehicleError(f"vehicle.powertrain.electric_driveline_efficiency = {e!r}: "
                               f"must be an efficiency in (0, 1]")

    # ------------------------------------------------------------------ the machine
    @property
    def electric_max_force(self):
        """T_e G_e eta_e / r_w [N] at the wheels."""
        return self.electric_max_torque * self.electric_gear_ratio * \
            self.electric_driveline_efficiency / self.wheel_radius

    @property
    def deploy_power(self):
        """The machine's shaft power cap [W] driving: min(deploy_power_max, its own)."""
        return min(self.rules.deploy_power_max, self.electric_max_power)

    @property
    def regen_power(self):
        """The braking power [W] at the wheels the machine harvests: min(harvest_power_max,
        its own power) (the OCP's row fr v <= regen_power)."""
        return min(self.rules.harvest_power_max, self.electric_max_power)

    @property
    def electric_chain(self) -> LossChain:
        """The machine's reduction, the machine and the battery (the states' inputs)."""
        return LossChain(driveline=Driveline(self.electric_driveline_efficiency),
                         machine=self.machine, battery=self.battery,
                         regen_power=self.regen_power)

    def electric_force(self, v):
        """The machine's largest force at the wheels [N] at speed v [m/s] (numpy)."""
        v = np.maximum(np.asarray(v, float), 1e-3)
        return np.minimum(self.electric_max_force,
                          self.deploy_power * self.electric_driveline_efficiency / v)

    def electric_hub_power(self, p_hub, v):
        """The machine's share [W] of the hub power ``p_hub`` at speed ``v`` of a lap without
        a split (a QSS lap, a warm start): deploy first, up to its force (``electric_force``)."""
        return np.minimum(np.asarray(p_hub, float), self.electric_force(v) * np.asarray(v))

    def electric_drive(self, st):
        """The machine's drive force [N] of an OCP segment ``st``: its control "fe"."""
        return st.own["fe"]

    # ------------------------------------------------------------------ a QSS lap's strategy
    def with_deploy_power(self, power: float) -> "Hybrid":
        """This powertrain with its deploy power cap [W] at ``power`` (>= 0): a QSS lap's flat
        deployment (``olap.qss.deployment``); its envelope then adds the machine's force up
        to that power."""
        return replace(self, rules=replace(self.rules, deploy_power_max=max(float(power), 0.0)))

    def qss_split(self, v, drive):
        """The machine's share [N] of the drive force ``drive`` [N] at the wheels at speeds
        ``v`` [m/s] (numpy) on a QSS lap: it boosts, taking what the engine's envelope cannot
        deliver (drive - F_ice(v)), up to its own force at its deploy cap (``electric_force``);
        0 where the engine alone delivers the drive."""
        v = np.asarray(v, float)
        boost = np.asarray(drive, float) - ICE.drive_force(self, v)
        return np.clip(boost, 0.0, self.electric_force(v))

    # ------------------------------------------------------------------ the envelope
    def drive_force(self, v):
        """The ICE's envelope plus the machine's (a QSS lap deploys wherever it drives),
        within the system's power cap."""
        v = np.asarray(v, float)
        total = super().drive_force(v) + self.electric_force(v)
        return np.minimum(total, self.rules.system_power_max / np.maximum(v, 1e-3))

    def drive_constraints(self, v, f):
        """None: the split's rows (``split_rows``) bound the drive force's two shares."""
        return []

    def split_rows(self, st, vm) -> tuple:
        """(rows, channels) of a segment (module docstring): ``st`` the OCP's segment state
        (its fd, the control "fe" in ``st.own``, mg), ``vm`` its mean speed [m/s]."""
        fe, mg = st.own["fe"], st.mg
        f_ice = st.fd - fe
        rows = [(f_ice / mg, 0.0, math.inf),
                (fe / self.electric_max_force, 0.0, 1.0),
                (fe * vm / (self.electric_driveline_efficiency * self.deploy_power),
                 -math.inf, 1.0)]
        rows += [(r, -math.inf, 0.0) for r in ICE.drive_constraints(self, st.vbar, f_ice)]
        if math.isfinite(self.rules.system_power_max):
            rows.append((st.fd * vm / self.rules.system_power_max, -math.inf, 1.0))
        channels = {"deploy_N": fe, "ice_N": f_ice}
        if math.isfinite(self.rules.fuel_flow_max):
            flow = self.fuel_flow(f_ice, st.node0.v, st.node1.v)
            rows.append((flow / self.rules.fuel_flow_max, -math.inf, 1.0))
            channels["fuel_flow_kg_h"] = flow * 3600.0
        return rows, channels

    def failure_hint(self):
        """The rules of ``[vehicle.powertrain.hybrid]`` that are set, for a failed OCP's
        message: they may admit no lap (or only a very slow one) beyond what
        ``check_feasible`` can tell before the solve."""
        r = self.rules
        said = [f"{key} = {getattr(r, name) / unit:g}" for key, (name, unit, _) in
                RULE_UNITS.items() if math.isfinite(getattr(r, name))]
        if r.soc_net_per_lap is not None:
            said.append(f"soc_net_per_lap = {r.soc_net_per_lap:g}")
        return (f"the hybrid's rules may admit no lap here: {', '.join(said)} "
                f"([{W}]); relax one (e.g. soc_net_per_lap = \"free\")") if said else None

    def fuel_flow(self, f_ice, v0, v1):
        """The engine's fuel mass flow [kg/s] driving ``f_ice`` [N] at the segment's mean
        speed: its chain's fuel power at the smooth operating point (``chain_at``, the energy
        row's) over the fuel's lower heating value. CasADi or numpy."""
        from .operating_point import chain_at, has_friction

        vm = 0.5 * (v0 + v1)
        chain, rpm = chain_at(self, vm)
        firing = 1.0 if has_friction(chain.engine) else None
        return chain.store_power(f_ice * vm, 0.0, rpm, None, firing) / \
            chain.fuel.lower_heating_value


def check_feasible(pt: Hybrid) -> None:
    """A VehicleError naming the rule no lap can meet (module docstring)."""
    states, rules = pt.states, pt.rules
    b = None if states is None else states.battery
    if b is None:
        raise VehicleError(f"[{W}]: a hybrid needs its battery's state of charge: give "
                           f"[vehicle.powertrain.battery] its soc_start")
    net = rules.soc_net_per_lap
    if net is None:
        return
    end = b.soc_start + net
    if not b.soc_min <= end <= b.soc_max:
        raise VehicleError(f"{W}.soc_net_per_lap = {net:g}: the lap would end at SOC {end:g}, "
                           f"outside the window [{b.soc_min:g}, {b.soc_max:g}] from soc_start "
                           f"= {b.soc_start:g}; allowed: within [{b.soc_min - b.soc_start:g}, "
                           f"{b.soc_max - b.soc_start:g}]")
    v_min = float(np.min(b.voltage_table[1])) if b.voltage_table else b.voltage
    gain = net * b.capacity * v_min  # J: the least chemical energy a gain of net needs
    harvest = min(rules.harvest_energy_per_lap, math.inf if pt.regen_power > 0 else 0.0)
    if net > 0 and gain > harvest:
        raise VehicleError(f"{W}: soc_net_per_lap = {net:g} needs at least {gain / 1e6:.3g} MJ "
                           f"into the cells a lap (Q V_min dSOC), but harvest_energy_per_lap_mj"
                           f" / harvest_power_max_kw allow {harvest / 1e6:.3g} MJ: no lap can "
                           f"meet it (allowed: soc_net_per_lap <= {harvest / (b.capacity * v_min):.4g})")
    standing = pt.machine.standing_loss if pt.machine is not None else 0.0
    if net >= 0 and standing > 0 and harvest == 0:
        raise VehicleError(f"{W}: soc_net_per_lap = {net:g} with no harvest "
                           f"(harvest_energy_per_lap_mj or harvest_power_max_kw = 0) while the "
                           f"machine loses {standing:g} W standing: no lap can meet it "
                           f"(allowed: a harvest > 0 or soc_net_per_lap < 0)")


__all__ = ["COUNTERS", "Hybrid", "HybridRules", "RULE_KEYS", "check_feasible", "parse_rules"]
