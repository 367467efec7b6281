"""A QSS lap's deployment of a hybrid's machine under its rules (``[vehicle.powertrain.hybrid]``,
``olap.vehicle.hybrid``): the strategy a rule-based simulation drives, and the OCP's warm start
and baseline (the OCP chooses the split at every segment instead).

The strategy has two numbers, each the largest the rules allow:

* a flat deploy power P [W] (at the machine's shaft): the machine boosts wherever the engine's
  envelope is not enough, up to its force at P (``Hybrid.qss_split``); the passes drive the
  envelope F_ice(v) + min(F_e, P eta / v) (``Hybrid.with_deploy_power``);
* a harvest fraction h of the harvest power cap: braking gives the machine at most h P_harvest
  (the lap's ``regen_N``; the friction brakes the rest).

P is the largest power whose lap deploys at most ``deploy_energy_per_lap_mj``, keeps the SOC
at or above its window's floor at every point and, with ``soc_net_per_lap``, ends no lower
than its target; then h is the largest fraction whose lap harvests at most
``harvest_energy_per_lap_mj``, keeps the SOC within its ceiling and ends at the target (a
charge-sustaining lap that harvests more than it deploys harvests less). Each is a root of a
monotone margin (Brent's method, ``scipy.optimize.brentq``), taken on its feasible side, so the
lap meets every rule; the rules' counters and the SOC come from the lap's states
(``olap.lap.states``: the same chain and battery the OCP's rows hold), and the lap carries
them as its channels. Where no deployment can
meet them (the lap without any ends below its SOC target) the lap is unsuccessful, with
status "rules" and a message naming the rule. The strategy is not optimal: the OCP's split
beats it (``bench/bench_hybrid.py``).

A powertrain without a deployment to choose (``qss_deploys`` False) gets the passes' lap as
it is.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import brentq

from ..lap.energy import energy
from ..lap.states import channels_of, integrate_lap

POWER_XTOL = 1.0  # W: the deploy power's resolution (of 10-100 kW)
HARVEST_XTOL = 1e-6  # the harvest fraction's
W = "vehicle.powertrain.hybrid"


def rule_based_lap(track, vehicle, passes):
    """The QSS lap of ``vehicle`` whose deployment meets its rules (module docstring);
    ``passes(powertrain)``: the QSS lap of ``vehicle`` with the drive envelope of
    ``powertrain`` (a variant of its own)."""
    pt = vehicle.powertrain
    if not pt.qss_deploys:
        return passes(pt)
    rules, battery = pt.rules, pt.states.battery
    target = None if rules.soc_net_per_lap is None else battery.soc_start + rules.soc_net_per_lap

    def attempt(power, harvest):
        lap = with_split(passes(pt.with_deploy_power(power)), vehicle, power, harvest)
        nodes, segs = integrate_lap(lap, vehicle)
        return lap, nodes, segs

    def deploy_margin(power, harvest):  # >= 0: the deploy-side rules hold
        _, x, _ = attempt(power, harvest)
        out = [x["soc"].min() - battery.soc_min]
        if math.isfinite(rules.deploy_energy_per_lap):
            out.append(1.0 - x["E_deploy"][-1] / max(rules.deploy_energy_per_lap, 1.0))
        if target is not None:
            out.append(x["soc"][-1] - target)
        return min(out)

    def harvest_margin(power, harvest):  # >= 0: the harvest-side rules hold
        _, x, _ = attempt(power, harvest)
        out = [battery.soc_max - x["soc"].max()]
        if math.isfinite(rules.harvest_energy_per_lap):
            out.append(1.0 - x["E_harvest"][-1] / max(rules.harvest_energy_per_lap, 1.0))
        if target is not None:
            out.append(target - x["soc"][-1])
        return min(out)

    p_max = pt.deploy_power
    h = largest(lambda f: harvest_margin(p_max, f), 1.0, HARVEST_XTOL)
    if h is None:  # harvesting nothing still overcharges: no harvest, the deploy decides
        h = 0.0
    power = largest(lambda p: deploy_margin(p, h), p_max, POWER_XTOL)
    if power is None:
        lap, x, _ = attempt(0.0, h)
        return refused(lap, x, target, battery)
    h2 = largest(lambda f: harvest_margin(power, f), h, HARVEST_XTOL)
    h = h if h2 is None else h2
    lap, x, segs = attempt(power, h)
    lap = replace(lap, channels={**lap.channels, **channels_of(x, segs, lap.closed)})
    msg = (f"{lap.message}; rule-based deployment: flat {power / 1e3:.1f} kW (of "
           f"{p_max / 1e3:.1f}), harvest up to {h * pt.regen_power / 1e3:.1f} kW (of "
           f"{pt.regen_power / 1e3:.1f}); deployed {x['E_deploy'][-1] / 1e6:.3f} MJ, SOC "
           f"{x['soc'][0]:.4f} -> {x['soc'][-1]:.4f}")
    info = dict(lap.info, deployment={"deploy_power_W": power, "harvest_fraction": h})
    return replace(lap, message=msg, info=info)


def largest(margin, high, xtol):
    """The largest x in [0, high] with ``margin(x)`` >= 0 for a margin decreasing in x: high
    if it holds there, else the root of the margin (Brent's method) on its feasible side;
    None if it fails at 0."""
    m_high = margin(high)
    if m_high >= 0:
        return high
    m_low = margin(0.0)
    if m_low < 0:
        return None
    x = brentq(margin, 0.0, high, xtol=xtol)
    while x > 0 and margin(x) < 0:  # the feasible side of the root
        x = max(x - xtol, 0.0)
    return x


def with_split(lap, vehicle, power, harvest):
    """``lap`` with its split as channels: ``deploy_N`` the machine's boost at deploy power
    ``power`` [W] (``Hybrid.qss_split``), ``ice_N`` the engine's share, ``regen_N`` the
    braking force harvested, at most ``harvest`` x the harvest power cap (per segment, at its
    mean speed; the last point the closing segment's or the last)."""
    pt = vehicle.powertrain.with_deploy_power(power)
    v = np.asarray(lap.v, float)
    nseg = len(v) - 1
    vm = np.maximum(0.5 * (v[:-1] + v[1:]), 1e-3)
    drive = np.asarray(lap.drive, float)[:nseg]
    fe = pt.qss_split(vm, drive)
    brake_power = np.asarray(energy(lap, vehicle).powers["brake"], float)
    regen = np.minimum(brake_power, harvest * pt.regen_power) / vm

    def nodes(seg):
        return np.concatenate([seg, seg[:1] if lap.closed else seg[-1:]])

    channels = dict(lap.channels, deploy_N=nodes(fe), ice_N=nodes(drive - fe),
                    regen_N=nodes(regen))
    return replace(lap, channels=channels)


def refused(lap, x, target, battery):
    """The lap without deployment, unsuccessful: no deployment meets the rules."""
    if target is not None and x["soc"][-1] < target:
        why = (f"without any deployment the lap ends at SOC {x['soc'][-1]:.4f}, below its "
               f"target {target:.4f} ({W}.soc_net_per_lap)")
    else:
        why = (f"without any deployment the SOC falls to {x['soc'].min():.4f}, below its "
               f"floor {battery.soc_min:g} (vehicle.powertrain.battery.soc_min)")
    return replace(lap, success=False, status="rules",
                   message=f"the hybrid's rules admit no QSS deployment: {why}")


__all__ = ["rule_based_lap", "with_split"]
