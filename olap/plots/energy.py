"""The energy split of laps at the wheels (inertia, aero, rolling, grade; traction and net),
eq. 1-2."""
from __future__ import annotations

import numpy as np

from .style import as_list, finish, lap_colors, legend, new_figure


# ---------------------------------------------------------------------- energy
TERM_NAMES = ("inertia", "aero", "rolling", "grade")


def _kwh_text(v):
    return f"{v:.2f}" if abs(v) >= 0.095 else f"{v:.3f}"


def energy_split(energies, labels=None, colors=None):
    """Bar chart of the wheel energy per lap [kWh], split into inertia, aero, rolling and grade
    work: traction (segments with F > 0, the paper's split, with its percentages) and net (all
    segments; on a closed lap the inertia term is ~0). Each bar has its value over it (under
    it when negative); a term ~0 (under 0.5 % of the largest) is marked '≈0' just above the
    zero line, whatever its sign, so the mark stays inside the axes, clear of the term names.
    ``colors``: one per energy, default each label's method colour (``method_color``)."""
    energies = as_list(energies)
    if labels is None:
        labels = [f"lap {k + 1}" for k in range(len(energies))]
    labels = [str(x) for x in labels]
    if len(labels) != len(energies):
        raise ValueError(f"{len(labels)} labels for {len(energies)} energies")
    if colors is None:
        colors = lap_colors([None] * len(energies), labels)
    colors = list(colors)
    if len(colors) != len(energies):
        raise ValueError(f"{len(colors)} colors for {len(energies)} energies")
    fig = new_figure((12, 5.2))
    axs = fig.subplots(1, 2, sharey=True)
    names = tuple(TERM_NAMES) + tuple(t for t in ("tyre", "brakes")
                                      if any(t in e.traction_split for e in energies))
    x = np.arange(len(names))
    width = 0.8 / len(energies)
    values = {which: [np.array([(e.traction_split if which == "traction" else e.net_split)
                                .get(t, 0.0) for t in names]) / 3.6e6 for e in energies]
              for which in ("traction", "net")}
    biggest = max(float(np.max(np.abs(v))) for vals in values.values() for v in vals)
    tiny = max(5e-3 * biggest, 1e-9)
    lowest = min(0.0, min(float(np.min(v)) for vals in values.values() for v in vals))
    for k, (e, label, c) in enumerate(zip(energies, labels, colors)):
        for ax, which in ((axs[0], "traction"), (axs[1], "net")):
            vals = values[which][k]
            total = vals.sum()
            store = {"fuel": "fuel", "battery": "battery"}.get(e.store_kind, "store")
            lab = (f"{label}: {total:.2f} kWh" + (f" ({store} {e.store_kwh:.1f} kWh)"
                                                  if which == "traction" else ""))
            xs = x + (k - (len(energies) - 1) / 2) * width
            ax.bar(xs, vals, width * 0.95, color=c, label=lab)
            for xc, v in zip(xs, vals):
                if abs(v) < tiny:
                    text, y, up = "≈0", 0.0, True
                elif which == "traction" and total:
                    text, y, up = f"{_kwh_text(v)}\n{100 * v / total:.1f}%", v, v >= 0
                else:
                    text, y, up = _kwh_text(v), v, v >= 0
                ax.annotate(text, (xc, y), xytext=(0, 2 if up else -2),
                            textcoords="offset points", ha="center",
                            va="bottom" if up else "top", fontsize=8, annotation_clip=False)
    for ax, title in ((axs[0], "Traction energy at the wheels (F > 0)"),
                      (axs[1], "Net energy at the wheels (all segments)")):
        ax.set_xticks(x, [t.capitalize() for t in names])
        ax.axhline(0, color="0.4", lw=0.6)
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
        legend(ax, loc="upper right", fontsize=8, framealpha=0.9)
    axs[0].set_ylabel("Energy per lap [kWh]")
    # room above the tallest bar for its label and the legend; below 0 for a '≈0' mark's
    # baseline and the labels under negative bars
    top = max(biggest, tiny)
    lo = lowest - (0.16 * top if lowest < -tiny else 0.02 * top)
    axs[0].set_ylim(lo, max(float(np.max([np.max(v) for vals in values.values()
                                          for v in vals])), 0.0) + 0.3 * top)
    return finish(fig)


# ---------------------------------------------------------------------- the balance
BALANCE_COLORS = {"wheel work": "#4C72B0", "cornering drag": "#DD8452", "tyre slip": "#C44E52",
                  "driveline": "#8172B3", "engine": "#937860", "machine": "#55A868",
                  "battery": "#DA8BC3", "regenerated": "#8C8C8C",
                  "engine braking": "#8C8C8C"}


def energy_balance(energies, labels=None):
    """Stacked bars of each lap's energy balance [kWh] (``Energy.balance``): the wheel work
    and every loss from the wheels to the store, stacked to the store energy (its value over
    the bar); regenerated braking energy below zero. Each part's share of the store is written
    in it where it is tall enough to hold the text."""
    energies = as_list(energies)
    labels = [str(x) for x in (labels or [f"lap {k + 1}" for k in range(len(energies))])]
    if len(labels) != len(energies):
        raise ValueError(f"{len(labels)} labels for {len(energies)} energies")
    fig = new_figure((max(5.0, 2.2 + 1.8 * len(energies)), 5.2))
    ax = fig.subplots()
    balances = [e.balance() for e in energies]
    top = max(max(b.store for b in balances), 1e-9) / 3.6e6
    drawn = set()
    for k, b in enumerate(balances):
        up = 0.0
        for name, joules in b.rows:
            val = joules / 3.6e6
            if abs(val) < 1e-12:
                continue
            bottom = up if val > 0 else 0.0
            lab = name if name not in drawn else None
            drawn.add(name)
            ax.bar(k, val, 0.6, bottom=bottom, color=BALANCE_COLORS.get(name, "0.5"),
                   label=lab, edgecolor="white", lw=0.5)
            if abs(val) > 0.04 * top:
                ax.text(k, bottom + val / 2, f"{name}\n{_kwh_text(val)} ({100 * joules / b.store:.0f}%)"
                        if b.store else name, ha="center", va="center", fontsize=7, color="white")
            if val > 0:
                up += val
        store = {"fuel": "fuel", "battery": "battery"}.get(energies[k].store_kind, "store")
        ax.annotate(f"{store} {b.store / 3.6e6:.2f} kWh" + (
            f"\n{energies[k].fuel_litres:.2f} L" if energies[k].fuel_litres is not None else ""),
            (k, up), xytext=(0, 3), textcoords="offset points", ha="center", va="bottom",
            fontsize=8)
    ax.set_xticks(range(len(energies)), labels, fontsize=8)
    ax.axhline(0, color="0.4", lw=0.6)
    ax.set_ylabel("Energy per lap [kWh]")
    ax.set_title("Energy balance: store = wheel work + every loss - recovered braking")
    ax.set_ylim(top=1.45 * top)  # the legend above the bars and their store labels
    ax.grid(axis="y", alpha=0.3)
    legend(ax, loc="upper center", fontsize=7, framealpha=0.9, ncol=4)
    return finish(fig)
