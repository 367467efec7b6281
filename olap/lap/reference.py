"""The real car's lap: measured figures a simulated lap is compared with (a problem file's
``[reference]`` table).

```toml
[reference]
lap_time = "1:38.295"      # s as a number, or "m:ss.sss" text
top_speed_kmh = 257.0      # km/h
# avg_speed_kmh = 153.2    # km/h; default: the track's length over the lap time
fuel_per_lap_l = 2.0       # L of fuel per lap, compared with the lap's fuel_litres
fuel_per_lap_kwh = 19.22   # kWh per lap, compared with the lap's store energy (fuel or battery)
source = "AD03 test lap (seed paper, section 3)"
```

Every figure is optional, but a table has at least one; each is a positive finite number.
The deltas of a lap are (simulated - real), in the figure's unit and in % of the real figure
(``Reference.deltas``). The lap's fuel is read through ``olap.lap.energy.energy`` (its store
energy [kWh] and fuel litres), so a compared lap shows whatever the car's energy chain gives.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..errors import ProblemError, check_keys

FIGURES = ("lap_time", "top_speed_kmh", "avg_speed_kmh", "fuel_per_lap_l", "fuel_per_lap_kwh")
KEYS = FIGURES + ("source",)
UNITS = {"lap_time": "s as a number or \"m:ss.sss\" text", "top_speed_kmh": "km/h",
         "avg_speed_kmh": "km/h", "fuel_per_lap_l": "L per lap", "fuel_per_lap_kwh": "kWh per lap"}


def parse_time(text) -> float:
    """Seconds [s] of a lap time: a number (98.295) or m:ss.sss text ("1:38.295"); a
    ``ValueError`` for anything else, or a time that is not positive and finite."""
    if isinstance(text, bool):
        raise ValueError(f"{text!r} is not a time")
    if isinstance(text, (int, float)):
        t = float(text)
    else:
        mins, _, secs = str(text).strip().rpartition(":")
        t = float(secs) + (60.0 * int(mins) if mins else 0.0)
        if mins and not 0.0 <= float(secs) < 60.0:
            raise ValueError(f"{text!r}: seconds must be in [0, 60)")
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"{text!r} is not a positive time")
    return t


@dataclass(frozen=True)
class Reference:
    """Measured figures of a real lap (SI where a number is physics: ``lap_time`` [s]; speeds
    in km/h and fuel in L and kWh per lap as they are quoted). None: not measured.
    ``avg_from_length``: ``avg_speed_kmh`` was computed as the track's length over the lap time
    (``with_length``), not measured."""

    lap_time: float | None = None
    top_speed_kmh: float | None = None
    avg_speed_kmh: float | None = None
    fuel_per_lap_l: float | None = None
    fuel_per_lap_kwh: float | None = None
    source: str = ""
    avg_from_length: bool = False

    @classmethod
    def from_table(cls, table, where: str) -> "Reference":
        """The [reference] table of a problem file (``where``: the file, for messages): one-line
        ``ProblemError``s naming the key and what is allowed."""
        if not isinstance(table, dict):
            raise ProblemError(f"{where}: reference = {table!r}: must be a table ([reference])")
        check_keys(table, KEYS, f"{where}: [reference]", ProblemError)
        values = {}
        for key in FIGURES:
            if key not in table:
                continue
            val = table[key]
            if key == "lap_time":
                try:
                    values[key] = parse_time(val)
                except ValueError:
                    raise ProblemError(f"{where}: [reference] lap_time = {val!r}: must be a "
                                       f"positive time, s as a number (98.295) or \"m:ss.sss\" "
                                       f"text (\"1:38.295\")") from None
                continue
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not math.isfinite(val) or not val > 0:
                raise ProblemError(f"{where}: [reference] {key} = {val!r}: must be a positive "
                                   f"number ({UNITS[key]})")
            values[key] = float(val)
        source = table.get("source", "")
        if not isinstance(source, str):
            raise ProblemError(f"{where}: [reference] source = {source!r}: must be text (where "
                               f"the figures come from)")
        if not values:
            raise ProblemError(f"{where}: [reference] has no figure; allowed: "
                               f"{', '.join(FIGURES)} (and source)")
        return cls(source=source, **values)

    def with_length(self, length_m: float) -> "Reference":
        """The reference of a lap of ``length_m`` [m]: its average speed, when not measured,
        the length over the lap time."""
        if self.avg_speed_kmh is not None or self.lap_time is None:
            return self
        return replace(self, avg_speed_kmh=3.6 * length_m / self.lap_time, avg_from_length=True)

    def figures(self) -> dict:
        """The measured figures (the summary.json record): those given, and the source."""
        out = {k: getattr(self, k) for k in FIGURES if getattr(self, k) is not None}
        if self.avg_from_length:
            out["avg_speed_from"] = "track length / lap time"
        if self.source:
            out["source"] = self.source
        return out

    def deltas(self, lap, vehicle=None) -> dict:
        """(simulated - real) of ``lap`` for every figure measured: ``lap_time_s``,
        ``top_speed_kmh``, ``avg_speed_kmh``, ``fuel_litres``, ``fuel_kwh``, each with its
        ``*_pct`` (% of the real figure). The lap's fuel from ``olap.lap.energy.energy(lap,
        vehicle)``: its store energy [kWh], its litres (none for a battery car)."""
        sim = {"lap_time": lap.time, "top_speed_kmh": 3.6 * lap.top_speed,
               "avg_speed_kmh": 3.6 * lap.avg_speed}
        if self.fuel_per_lap_l is not None or self.fuel_per_lap_kwh is not None:
            from .energy import energy

            e = energy(lap, vehicle or lap.vehicle)
            sim["fuel_per_lap_kwh"] = e.store_kwh
            sim["fuel_per_lap_l"] = e.fuel_litres
        names = {"lap_time": "lap_time_s", "top_speed_kmh": "top_speed_kmh",
                 "avg_speed_kmh": "avg_speed_kmh", "fuel_per_lap_l": "fuel_litres",
                 "fuel_per_lap_kwh": "fuel_kwh"}
        out = {}
        for key in FIGURES:
            real, got = getattr(self, key), sim.get(key)
            if real is None or got is None or not math.isfinite(got):
                continue
            out[names[key]] = got - real
            out[names[key] + "_pct"] = 100.0 * (got / real - 1.0)
        return out
