"""The powertrain states of laps against distance: the battery's state of charge (with its
window), the temperatures (each with its limit, dashed), the battery's current and the
losses that heat the machines, inverters and cells (``olap.lap.states``). Laps of a car
without states are left out; no lap with states, no figure."""
from __future__ import annotations

import numpy as np

from ..lap.states import node_channel, state_channels
from .style import as_list, finish, lap_colors, legend, legend_labels, new_figure

CELSIUS = 273.15
HEAT = (("machine_heat_W", "machines"), ("inverter_heat_W", "inverters"),
        ("battery_heat_W", "cells"))


def _with_states(laps, labels):
    out = []
    for lap, lab in zip(laps, labels):
        car = getattr(lap, "vehicle", None)
        if car is not None and car.powertrain_states() is not None:
            out.append((lap, lab, car.powertrain_states(), {**lap.channels,
                                                              **state_channels(lap)}))
    return out


def states_figure(laps, labels=None):
    """SOC, temperatures, current and heat against distance [m] of the laps with states
    (module docstring), or None when none has them."""
    laps = as_list(laps)
    rows = _with_states(laps, legend_labels(laps, labels))
    if not rows:
        return None
    colors = lap_colors([r[0] for r in rows], [r[1] for r in rows])
    fig = new_figure((12, 10))
    ax_soc, ax_t, ax_i, ax_q = fig.subplots(4, 1, sharex=True)
    styles = ("-", "--", ":", "-.", (0, (5, 1)), (0, (1, 1)))
    for (lap, lab, states, ch), color in zip(rows, colors):
        s = np.asarray(lap.s, float)
        if "soc" in states.names:
            ax_soc.plot(s, ch["soc"], color=color, label=lab)
        temps = [k for k in states.names if k != "soc"]
        bounds = states.bounds()
        for k, ls in zip(temps, styles):
            ax_t.plot(s, ch[node_channel(k)], color=color, ls=ls,
                      label=f"{k[2:].replace('_', ' ')}, {lab}")
            ax_t.axhline(bounds[k][1] - CELSIUS, color=color, ls=ls, lw=0.6, alpha=0.5)
        if "battery_current_A" in ch:
            ax_i.plot(s, ch["battery_current_A"], color=color, lw=0.8, label=lab)
        for (key, name), ls in zip(HEAT, styles):
            if key in ch and np.any(np.asarray(ch[key]) != 0):
                ax_q.plot(s, np.asarray(ch[key]) / 1e3, color=color, ls=ls, lw=0.8,
                          label=f"{name}, {lab}")
        if "soc" in states.names:
            lo, hi = bounds["soc"]
            ax_soc.axhspan(lo, hi, color=color, alpha=0.06)
    ax_soc.set_ylabel("state of charge (-)")
    ax_soc.set_title("Battery state of charge (shaded: its window)")
    ax_t.set_ylabel("temperature (°C)")
    ax_t.set_title("Temperatures (thin lines: each one's limit)")
    ax_i.set_ylabel("battery current (A)")
    ax_q.set_ylabel("heat (kW)")
    ax_q.set_xlabel("distance (m)")
    for ax in (ax_soc, ax_t, ax_i, ax_q):
        ax.grid(alpha=0.3)
        legend(ax, fontsize=8, loc="best")
    return finish(fig)


__all__ = ["states_figure"]
