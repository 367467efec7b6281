"""2D against 3D (issue 32's study): the same car's optimal lap on a 3D road and on the same
centre line flattened (``Track.from_xml(..., flatten=True)``: elevation and banking ignored,
the same s), and where the time goes.

``compare_3d(road, flat, car)`` solves both laps (``olap.solve_ocp``, on one line) and returns a
``Comparison``: the lap times [s], the store energy of each [kWh] (``olap.lap.energy``: on the
3D road with its grade work, which a closed lap's elevation returns), the time difference along
the lap and the stretches of ``window`` metres where the 3D lap gains or loses most
(``where_time_goes``). ``study_3d(paths, car)`` does it for fastest-lap files (``bench/
study_3d.py`` prints its table, notebooks/08_3d_roads.ipynb draws it).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

WINDOW = 250.0  # m: the stretches over which the 3D lap's gain or loss is summed
WINDOWS = 2  # the stretches kept per circuit (the largest |3D - 2D| first)


@dataclass(frozen=True)
class Stretch:
    """A stretch of the lap from s0 [m], ``window`` long: the 3D lap's time minus the 2D
    lap's over it, dt [s] (< 0: the 3D road is faster), and what the road does there: mean
    |banking| [deg], mean normal curvature [1/km, < 0 crests, > 0 dips], mean slope [deg]."""

    s0: float
    dt: float
    banking_deg: float
    kappa_n_per_km: float
    slope_deg: float


@dataclass(frozen=True, eq=False)
class Comparison:
    """The 3D road's lap against its flat twin's: both laps (``olap.lap.Lap``), their store
    energies e3, e2 [kWh], dt_s = 3D time - 2D time at each node s of the road [s] (the
    cumulative difference), and the stretches of largest |dt| (``where_time_goes``)."""

    name: str
    lap3: object
    lap2: object
    e3: float
    e2: float
    s: np.ndarray
    dt_s: np.ndarray
    stretches: tuple

    @property
    def time3(self) -> float:
        return float(self.lap3.time)

    @property
    def time2(self) -> float:
        return float(self.lap2.time)

    @property
    def dt(self) -> float:
        """3D lap time - 2D lap time [s]."""
        return self.time3 - self.time2

    def speed_difference(self) -> np.ndarray:
        """v3 - v2 [m/s] at the road's nodes (the 2D lap's speeds interpolated onto them)."""
        return np.interp(self.s, self.lap3.s, self.lap3.v) - \
            np.interp(self.s, self.lap2.s, self.lap2.v)

    def row(self) -> dict:
        """The study table's row: lap times [s], their difference [s, %], energies [kWh] and
        the stretches as text ("s0: dt (|bank| deg, kappa_n 1/km, slope deg)")."""
        where = "; ".join(f"{r.s0:.0f}: {r.dt:+.3f} ({r.banking_deg:.1f}, "
                          f"{r.kappa_n_per_km:+.2f}, {r.slope_deg:+.1f})" for r in self.stretches)
        return {"circuit": self.name, "3D [s]": round(self.time3, 3),
                "2D [s]": round(self.time2, 3), "3D - 2D [s]": round(self.dt, 3),
                "[%]": round(100.0 * self.dt / self.time2, 2), "E 3D [kWh]": round(self.e3, 3),
                "E 2D [kWh]": round(self.e2, 3), "where": where}


def where_time_goes(road, lap3, lap2, window: float = WINDOW, count: int = WINDOWS) -> tuple:
    """The ``count`` stretches (``Stretch``) of ``window`` metres, back to back from s = 0,
    with the largest |3D - 2D| lap time over them, largest first; the road's mean |banking|,
    normal curvature and slope over each."""
    s = road.s
    dt = np.interp(s, lap3.s, lap3.t) - np.interp(s, lap2.s, lap2.t)
    rows = []
    for a in np.arange(0.0, s[-1], window):
        b = min(a + window, s[-1])
        on = (s >= a) & (s <= b)
        rows.append(Stretch(float(a), float(np.interp(b, s, dt) - np.interp(a, s, dt)),
                            float(np.degrees(np.abs(road.banking[on])).mean()),
                            float(1e3 * road.kappa_n[on].mean()),
                            float(np.degrees(road.grade[on]).mean())))
    rows.sort(key=lambda r: -abs(r.dt))
    return tuple(rows[:count])


def compare_3d(road, flat, car, *, line: str = "free", name: str | None = None,
               window: float = WINDOW, count: int = WINDOWS, **ocp_options) -> Comparison:
    """The optimal laps of ``car`` on the 3D ``road`` and on its ``flat`` twin (the same
    centre line and s, flat), on ``line`` ("free" or "fixed"; ``ocp_options``: the rest of
    ``olap.solve_ocp``'s), compared (``Comparison``). An OlapError if either does not
    converge, naming which."""
    from .errors import OlapError
    from .lap.energy import energy
    from .ocp import solve_ocp

    lap3 = solve_ocp(road, car, line=line, **ocp_options)
    lap2 = solve_ocp(flat, car, line=line, **ocp_options)
    label = name or road.name
    if not (lap3.success and lap2.success):
        raise OlapError(f"{label}: the 2D/3D laps did not converge: 3D {lap3.status}, 2D "
                        f"{lap2.status}")
    s = road.s
    dt_s = np.interp(s, lap3.s, lap3.t) - np.interp(s, lap2.s, lap2.t)
    return Comparison(label, lap3, lap2, energy(lap3, car).store / 3.6e6,
                      energy(lap2, car).store / 3.6e6, s, dt_s,
                      where_time_goes(road, lap3, lap2, window, count))


def study_3d(paths, car, *, ds: float = 4.0, line: str = "free", **ocp_options) -> list:
    """``compare_3d`` on each fastest-lap file of ``paths`` (a 3D road and its
    ``flatten=True`` twin at step ``ds`` [m]): a list of ``Comparison``, in order."""
    from .track import Track

    out = []
    for path in paths:
        path = Path(path)
        road = Track.from_xml(path, ds=ds)
        flat = Track.from_xml(path, ds=ds, flatten=True)
        out.append(compare_3d(road, flat, car, line=line, name=path.stem, **ocp_options))
    return out
