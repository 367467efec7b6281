"""A stint's plan (``olap.planning.stint``): its per-lap energy and lap times against the
baselines, and its files (``write_stint``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ProblemError
from .style import finish, new_figure


def stint_figure(result):
    """Per-lap energy (the plan's budget and use, the baselines' use) with the plan's marginal
    value, and the lap times of the plan and the baselines; capped laps shaded (a carried
    stint's: ``states_figure``). A matplotlib Figure."""
    if result.limits:
        return states_figure(result)
    from ..lap.energy import KWH as kwh
    from ..planning.stint import strategy_label

    fig = new_figure((10, 7.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    n = np.array([x.number for x in result.laps])
    styles = {"plan": ("tab:blue", "o", 1.6), "equal": ("tab:orange", "^", 0.9),
              "flat_out": ("tab:red", "v", 0.9)}
    strategies = [("plan", result.plan), *result.baselines.items()]
    for ax in (ax1, ax2):
        for x in result.laps:
            if x.kind != "free":
                ax.axvspan(x.number - 0.5, x.number + 0.5, color="0.85", lw=0, zorder=0)
    for name, st in strategies:
        if not st.laps:
            continue
        c, m, lw = styles.get(name, ("k", ".", 0.8))
        laps_n = [x.number for x in st.laps]
        ax1.plot(laps_n, [x.energy / kwh for x in st.laps], m + "-", color=c, ms=4, lw=lw,
                 label=f"{strategy_label(name)}: used")
        total = f"{st.total_time:.2f} s" if st.success else st.status
        ax2.plot(laps_n, [x.time for x in st.laps], m + "-", color=c, ms=4, lw=lw,
                 label=f"{strategy_label(name)} ({total})")
    budget = [np.nan if x.budget is None else x.budget / kwh for x in result.laps]
    ax1.plot(n, budget, "_", color="k", ms=12, mew=1.5, label="plan: budget")
    ax1.set_ylabel(f"{result.store} energy per lap [kWh]")
    ax1.set_ylim(bottom=0)
    if result.binding:
        axm = ax1.twinx()
        g = [np.nan if x.marginal is None else (x.marginal + x.credit) * kwh
             for x in result.laps]
        axm.plot(n, g, "s:", color="tab:green", ms=3, lw=0.8,
                 label="plan: marginal value" + (" + mass credit" if result.fuel_burn else ""))
        axm.axhline(result.nu * kwh, color="tab:green", lw=0.6, alpha=0.6)
        axm.set_ylabel("marginal value [s/kWh]", color="tab:green")
        top = np.nanmax(g) if np.any(np.isfinite(g)) else 1.0
        axm.set_ylim(0, 2.0 * max(top, result.nu * kwh, 1e-9))
        axm.legend(loc="lower right", fontsize=8)
    ax1.legend(loc="lower left", fontsize=8)
    shaded = " (grey: capped laps)" if any(x.kind != "free" for x in result.laps) else ""
    ax1.set_title(f"Stint plan: {len(n)} laps on {result.spec.allowance / kwh:.2f} kWh "
                  f"({result.vehicle_name}, {result.track_name}){shaded}")
    ax1.grid(True, alpha=0.3)
    ax2.set_xlabel("lap")
    ax2.set_ylabel("lap time [s]")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    ax2.set_xticks(n if len(n) <= 25 else n[::max(1, len(n) // 20)])
    return finish(fig)


def states_figure(result):
    """A carried stint (a car with powertrain states): the lap times, then the SOC and the
    temperatures along the whole stint (x: laps, lap k from k - 1 to k by distance) with the
    SOC window and each temperature's limit (dashed, its colour), the laps' boundaries
    dotted. A matplotlib Figure."""
    from ..lap.states import node_channel

    C = 273.15
    names = [n for n, _, _ in result.limits]
    temps = [(n, hi) for n, _, hi in result.limits if n.startswith("T_")]
    rows = 1 + ("soc" in names) + bool(temps)
    fig = new_figure((10, 2.6 + 2.4 * rows))
    axes = list(np.atleast_1d(fig.subplots(rows, 1, sharex=True)))
    ax_t = axes.pop(0)
    n = np.array([x.number for x in result.laps])
    ax_t.plot(n - 0.5, [x.time for x in result.laps], "o-", color="tab:blue", ms=4)
    before = None
    for x in result.laps:  # what binds, where it changes
        if x.binding and x.binding != before:
            ax_t.annotate(", ".join(b.replace("T_", "").replace(" (reserve)", " end")
                                    for b in x.binding) + " binds",
                          (x.number - 0.5, x.time), textcoords="offset points",
                          xytext=(4, -12), ha="left", fontsize=7, color="0.3")
        before = x.binding
    ax_t.margins(y=0.2)
    ax_t.ticklabel_format(axis="y", useOffset=False)
    times = [x.time for x in result.laps]
    if times and np.ptp(times) < 0.05:  # laps alike: a second's span, not the round-off's
        ax_t.set_ylim(np.mean(times) - 0.5, np.mean(times) + 0.5)
    ax_t.set_ylabel("lap time [s]")
    start = ", ".join(f"{k} {v:g}" if k == "soc" else f"{k[2:]} {v - C:g} °C"
                      for k, v in result.spec.start) or "the car's own"
    ax_t.set_title(f"Carried stint: {len(n)} laps, {result.vehicle_name}, {result.track_name}"
                   f"\nstart: {start}", fontsize=9)
    along = []
    for x in result.laps:
        s = np.asarray(x.lap.s, float)
        along.append(x.number - 1 + (s - s[0]) / max(s[-1] - s[0], 1e-9))
    if "soc" in names:
        ax = axes.pop(0)
        lo, hi = next((lo, hi) for k, lo, hi in result.limits if k == "soc")
        for i, x in enumerate(result.laps):
            ax.plot(along[i], x.lap.channels["soc"], color="tab:green", lw=1.2,
                    label="SOC" if i == 0 else None)
        for b in (lo, hi):
            ax.axhline(b, color="tab:green", ls="--", lw=0.8)
        ax.set_ylabel("state of charge [-]\n(window dashed)")
        ax.legend(loc="upper right", fontsize=8)
    if temps:
        ax = axes.pop(0)
        for j, (name, hi) in enumerate(temps):
            c = f"C{j}"
            for i, x in enumerate(result.laps):
                ax.plot(along[i], x.lap.channels[node_channel(name)], color=c, lw=1.0,
                        label=name[2:] if i == 0 else None)
            ax.axhline(hi - C, color=c, ls="--", lw=0.8)
        ax.set_ylabel("temperature [°C]\n(limits dashed)")
        ax.legend(loc="center right", fontsize=7, ncol=min(2, len(temps)))
    for ax in fig.axes:
        for k in n[:-1]:
            ax.axvline(k, color="0.8", lw=0.6, ls=":")
        ax.grid(True, alpha=0.3)
    fig.axes[-1].set_xlabel("lap (lap k from k - 1 to k along its distance)")
    fig.axes[-1].set_xlim(0, len(n))
    fig.axes[-1].set_xticks(np.arange(0, len(n) + 1, max(1, len(n) // 20)))
    return finish(fig)


def write_stint(result, out) -> list:
    """Write a stint's plan (``olap.planning.stint.Stint``): ``out``/lap_NN.csv (each lap of
    the plan), stint.png (``stint_figure``) and stint.csv. All of them are
    made in a staging folder inside ``out`` first and then renamed into place, stint.csv last:
    an error or a Ctrl-C before that leaves ``out`` as it was (a folder this call created is
    removed again); a Ctrl-C during the renames (milliseconds) lets them finish, then stops.
    Returns the paths."""
    import os
    import shutil
    import signal
    import tempfile
    import threading

    out = Path(out)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".stint.", dir=out))
    except OSError as exc:
        raise ProblemError(f"{out}: cannot write ({exc.strerror or exc})") from None
    try:
        width = max(2, len(str(len(result.laps))))
        names = []
        for x in result.laps:
            names.append(f"lap_{x.number:0{width}d}.csv")
            x.lap.to_csv(stage / names[-1])
        stint_figure(result).savefig(stage / "stint.png", dpi=110, format="png")
        (stage / "stint.csv").write_text(result.csv_text(), encoding="utf-8")
        names += ["stint.png", "stint.csv"]
        hits = []
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, lambda *a: hits.append(1)) if main else None
        try:
            for name in names:
                os.replace(stage / name, out / name)
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    if hits:  # the files are whole; the user's stop still stops the run
        raise KeyboardInterrupt
    return [out / n for n in names]
