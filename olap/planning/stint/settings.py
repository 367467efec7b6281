"""The settings of a stint: its laps, the allowance, the fuel burnt off, the grip decay and the
capped laps (``StintSpec``, checked by ``make_spec``), given in Python, in a problem file's
[stint] table (``table_settings``) or on the command line over it (``settings_from``)."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ...errors import ProblemError, check_keys
from ...lap.energy import KWH

DEFAULT_FUEL_DENSITY = 0.745  # kg/L: petrol (EN 228: 720-775 kg/m3 at 15 C), if not given
STINT_KEYS = ("laps", "energy_kwh", "fuel_litres", "fuel_density", "grip_decay", "capped",
              "anchors", "start", "loop_reserve_k")  # the keys of a problem file's [stint] table
GRIP_PARAMETERS = ("lambda_mux", "lambda_muy")  # the grip scale factors grip decay acts on
CELSIUS = 273.15  # K at 0 degC: a start temperature is degC at the edge (file, command line)


@dataclass(frozen=True)
class CappedLap:
    """Laps that are not free: ``time`` [s], a fixed lap time (safety car: the minimum-energy
    lap within it), or ``speed_cap`` [m/s] from ``start`` to ``end`` [m along the lap]
    (default the whole lap; pit lane, slow zone: the minimum-time lap under the cap).
    ``laps``: 1-based lap numbers."""

    laps: tuple
    time: float | None = None
    speed_cap: float | None = None
    start: float = 0.0
    end: float = math.inf

    def __post_init__(self):
        laps = self.laps if isinstance(self.laps, (tuple, list)) else (self.laps,)
        if not laps or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1
                               for n in laps):
            raise ProblemError(f"capped laps = {self.laps!r}: must be lap numbers >= 1")
        object.__setattr__(self, "laps", tuple(laps))
        if (self.time is None) == (self.speed_cap is None):
            raise ProblemError(f"capped laps {list(laps)}: give one of a fixed lap time (time, "
                               f"s) or a speed cap (speed_cap, m/s)")
        value = self.time if self.time is not None else self.speed_cap
        _positive(value, f"capped laps {list(laps)}: "
                  + ("time" if self.time is not None else "speed_cap"), "s or m/s")
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                   for x in (self.start, self.end)) or not 0 <= self.start < self.end:
            raise ProblemError(f"capped laps {list(laps)}: start = {self.start!r}, end = "
                               f"{self.end!r}: need 0 <= start < end (m along the lap)")

    @property
    def kind(self) -> str:
        return "time" if self.time is not None else "speed_cap"

    def describe(self) -> str:
        if self.time is not None:
            return f"fixed time {self.time:g} s"
        where = "" if self.start <= 0 and math.isinf(self.end) else \
            f" from {self.start:g} m to " + ("the end of the lap" if math.isinf(self.end)
                                             else f"{self.end:g} m")
        return f"speed cap {self.speed_cap * 3.6:g} km/h{where}"


@dataclass(frozen=True)
class StintSpec:
    """A stint: ``laps``, the allowance [J of store energy; None: a car with powertrain
    states, whose laps carry them], the fuel density [kg/L] (ICE), the grip decay per lap (a
    fraction of lambda_mu), the capped laps, and a carried stint's start states and loop
    reserve."""

    laps: int
    allowance: float | None
    fuel_density: float = DEFAULT_FUEL_DENSITY
    grip_decay: float = 0.0
    capped: tuple = ()
    # a car with powertrain states (a carried stint, allowance None): ((state, start [SI]),
    # ...) over the car's own start values, and the coolant loops' end reserve [K]
    start: tuple = ()
    loop_reserve: float | None = None

    def capped_by_lap(self) -> dict:
        """{0-based lap index: CappedLap}."""
        return {n - 1: c for c in self.capped for n in c.laps}


def parse_grip_decay(value, where="grip_decay") -> float:
    """A grip decay per lap as a fraction: a number (0.002) or a text "0.2%/lap", "0.2%",
    "0.002"; must be in [0, 1)."""
    if isinstance(value, bool):
        d = math.nan
    elif isinstance(value, (int, float)):
        d = float(value)
    elif isinstance(value, str):
        m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*(%)?\s*(/\s*lap)?\s*", value)
        try:
            d = float(m.group(1)) / (100.0 if m.group(2) else 1.0) if m else math.nan
        except ValueError:
            d = math.nan
    else:
        d = math.nan
    if not (math.isfinite(d) and 0.0 <= d < 1.0):
        raise ProblemError(f"{where} = {value!r}: must be a grip loss per lap in [0, 1) "
                           f"(a fraction like 0.002, or '0.2%/lap')")
    return d


def parse_laps(text, n_laps: int | None, where: str) -> tuple:
    """1-based lap numbers from "8", "8-10", "1,20", [8, 9] or 8; each in 1..n_laps."""
    if isinstance(text, bool):
        raise ProblemError(f"{where} = {text!r}: must be lap numbers (e.g. 8, [8, 9], '8-10')")
    items = text if isinstance(text, (list, tuple)) else [text]
    out = []
    for item in items:
        if isinstance(item, int) and not isinstance(item, bool):
            out.append(item)
            continue
        if isinstance(item, str):
            for part in item.split(","):
                m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+))?\s*", part)
                if not m:
                    raise ProblemError(f"{where} = {text!r}: '{part}' is not a lap number or "
                                       f"a range like 8-10")
                lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
                if hi < lo:
                    raise ProblemError(f"{where} = {text!r}: the range {part} runs backwards")
                out.extend(range(lo, hi + 1))
            continue
        raise ProblemError(f"{where} = {text!r}: must be lap numbers (e.g. 8, [8, 9], '8-10')")
    if not out:
        raise ProblemError(f"{where} = {text!r}: no laps")
    if n_laps is not None:
        for n in out:
            if not 1 <= n <= n_laps:
                raise ProblemError(f"{where}: lap {n} is not a lap of the stint; allowed: 1 to "
                                   f"{n_laps} (laps count from 1)")
    return tuple(out)


def _positive(value, where, what):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not (math.isfinite(value) and value > 0):
        raise ProblemError(f"{where} = {value!r}: must be a positive number ({what})")
    return float(value)


CAPPED_KEYS = ("laps", "lap", "time_s", "speed_cap_kmh", "from_m", "to_m")


def capped_from_table(d: dict, n_laps: int | None, where: str) -> CappedLap:
    """A ``[[stint.capped]]`` table: ``laps`` (or ``lap``), and ``time_s`` or
    ``speed_cap_kmh`` (with ``from_m``, ``to_m``)."""
    if not isinstance(d, dict):
        raise ProblemError(f"{where}: must be a table ([[stint.capped]] with laps and time_s or "
                           f"speed_cap_kmh)")
    check_keys(d, CAPPED_KEYS, where, ProblemError)
    if ("laps" in d) == ("lap" in d):
        raise ProblemError(f"{where}: give 'laps' (or 'lap'), once")
    key = "laps" if "laps" in d else "lap"
    laps = parse_laps(d[key], n_laps, f"{where} {key}")
    if ("time_s" in d) == ("speed_cap_kmh" in d):
        raise ProblemError(f"{where}: give one of 'time_s' (a fixed lap time) or "
                           f"'speed_cap_kmh' (a speed cap)")
    if "time_s" in d:
        for k in ("from_m", "to_m"):
            if k in d:
                raise ProblemError(f"{where}: '{k}' belongs to a speed cap (speed_cap_kmh), "
                                   f"not to a fixed lap time")
        return CappedLap(laps=laps, time=_positive(d["time_s"], f"{where} time_s", "s"))
    cap = _positive(d["speed_cap_kmh"], f"{where} speed_cap_kmh", "km/h") / 3.6
    start, end = d.get("from_m", 0.0), d.get("to_m", math.inf)
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (start, end)) \
            or not 0 <= start < end:
        raise ProblemError(f"{where}: from_m = {d.get('from_m', 0)!r}, to_m = "
                           f"{d.get('to_m', 'end')!r}: need 0 <= from_m < to_m (m along the lap)")
    return CappedLap(laps=laps, speed_cap=cap, start=float(start), end=float(end))


def parse_capped_option(text: str, kind: str, n_laps: int) -> CappedLap:
    """A command-line capped lap: ``--fixed-time LAPS=SECONDS`` (kind "time") or
    ``--speed-cap LAPS=KMH[@FROM-TO]`` (kind "speed", FROM and TO in m)."""
    opt = "--fixed-time" if kind == "time" else "--speed-cap"
    laps_text, eq, value = str(text).partition("=")
    if not eq:
        raise ProblemError(f"{opt} {text!r}: expected LAPS=" +
                           ("SECONDS (e.g. 8-10=140)" if kind == "time" else
                            "KMH[@FROM-TO] (e.g. 1=60@0-300)"))
    laps = parse_laps(laps_text, n_laps, f"{opt} {text!r}")
    try:
        if kind == "time":
            return CappedLap(laps=laps, time=_positive(float(value), f"{opt} {text!r}", "s"))
        speed, at, span = value.partition("@")
        cap = _positive(float(speed), f"{opt} {text!r}", "km/h") / 3.6
        start, end = 0.0, math.inf
        if at:
            lo, dash, hi = span.partition("-")
            if not dash:
                raise ValueError
            start, end = float(lo), float(hi)
    except ValueError:
        raise ProblemError(f"{opt} {text!r}: the values must be numbers") from None
    if not (start >= 0 and end > start):
        raise ProblemError(f"{opt} {text!r}: need 0 <= FROM < TO (m along the lap)")
    return CappedLap(laps=laps, speed_cap=cap, start=start, end=end)


def allowance_of(vehicle, energy_j=None, fuel_litres=None, where="") -> float:
    """The allowance [J of store energy] of ``energy_j`` [J] or ``fuel_litres`` [L] (an ICE
    car's fuel through its ``fuel_energy_density``); exactly one of them."""
    pre = f"{where}: " if where else ""
    if (energy_j is None) == (fuel_litres is None):
        raise ProblemError(f"{pre}give the allowance once: an energy (kWh of store energy) or "
                           f"a fuel volume (litres, ICE)")
    pt = vehicle.powertrain
    if fuel_litres is not None:
        if pt.kind != "ice":
            raise ProblemError(f"{pre}a fuel allowance (litres) needs an ICE car; "
                               f"{vehicle.name}'s powertrain is type = '{pt.kind}': give the "
                               f"allowance as energy (kWh)")
        litres = _positive(fuel_litres, f"{pre}fuel", "litres")
        return litres * pt.fuel_energy_density * KWH
    return _positive(energy_j, f"{pre}energy", "J of store energy")


def make_spec(vehicle, *, laps, energy=None, fuel_litres=None, fuel_density=None,
              grip_decay=0.0, capped=(), start=None, loop_reserve=None) -> StintSpec:
    """A checked ``StintSpec`` (see ``stint`` for the arguments): a car with powertrain
    states gets a carried stint's (``carried_spec``)."""
    if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
        raise ProblemError(f"laps = {laps!r}: must be a whole number of laps >= 1")
    if vehicle.powertrain_states() is not None:
        return carried_spec(vehicle, laps=laps, energy=energy, fuel_litres=fuel_litres,
                            fuel_density=fuel_density, grip_decay=grip_decay, capped=capped,
                            start=start, loop_reserve=loop_reserve)
    for key, value in (("start", start), ("loop_reserve", loop_reserve)):
        if value:
            raise ProblemError(f"{key} = {value!r}: {vehicle.name} has no powertrain states to "
                               f"carry (a battery with soc_start, a [vehicle.powertrain."
                               f"thermal] table); allowed: none")
    allowance = allowance_of(vehicle, energy, fuel_litres)
    if fuel_density is None:
        fuel_density = DEFAULT_FUEL_DENSITY
    elif vehicle.powertrain.kind != "ice":
        raise ProblemError(f"fuel_density = {fuel_density!r}: only an ICE car burns fuel off; "
                           f"{vehicle.name}'s powertrain is type = "
                           f"'{vehicle.powertrain.kind}'")
    if isinstance(fuel_density, bool) or not isinstance(fuel_density, (int, float)) or \
            not (math.isfinite(fuel_density) and 0 <= fuel_density < 2):
        raise ProblemError(f"fuel_density = {fuel_density!r}: must be a number in [0, 2) kg/L "
                           f"(0: no burn-off)")
    decay = parse_grip_decay(grip_decay)
    items = []
    seen = {}
    for c in capped:
        if isinstance(c, dict):
            c = capped_from_table(c, laps, "capped")
        if not isinstance(c, CappedLap):
            raise ProblemError(f"capped: {c!r} is not a CappedLap (or a table with laps and "
                               f"time_s or speed_cap_kmh)")
        for n in c.laps:
            if not 1 <= n <= laps:
                raise ProblemError(f"capped: lap {n} is not a lap of the stint; allowed: 1 to "
                                   f"{laps}")
            if n in seen:
                raise ProblemError(f"capped: lap {n} is capped twice ({seen[n].describe()} and "
                                   f"{c.describe()})")
            seen[n] = c
        items.append(c)
    spec = StintSpec(laps=laps, allowance=allowance, fuel_density=float(fuel_density),
                     grip_decay=decay, capped=tuple(items))
    if vehicle.powertrain.kind == "ice" and fuel_density > 0:
        litres = allowance / KWH / vehicle.powertrain.fuel_energy_density
        if litres * fuel_density >= vehicle.mass:
            raise ProblemError(f"the allowance's fuel ({litres:.1f} L, "
                               f"{litres * fuel_density:.0f} kg) is not less than the car's "
                               f"mass ({vehicle.mass:g} kg)")
    return spec




def carried_spec(vehicle, *, laps, energy=None, fuel_litres=None, fuel_density=None,
                 grip_decay=0.0, capped=(), start=None, loop_reserve=None) -> StintSpec:
    """The ``StintSpec`` of a car with powertrain states: its laps carry them (each lap's
    minimum-time OCP from where the last ended, ``olap.planning.carried``), from ``start``
    {state: SI} over the car's own start values (``check_start``), each lap ending with its
    coolant loops ``loop_reserve`` [K] below their limit (None: ``LOOP_RESERVE``). An
    allowance or a capped lap is refused, with why and what works."""
    names = ", ".join(vehicle.powertrain_states().names)
    if energy is not None or fuel_litres is not None:
        raise ProblemError(
            f"an energy allowance (--energy/--fuel, [stint] energy_kwh/fuel_litres) on "
            f"{vehicle.name}, a car with powertrain states ({names}), is not planned: the "
            f"planner's per-lap budgets come from energy curves of the car's mass and grip, "
            f"and here a lap's curve depends on the states the laps before leave; what works: "
            f"the stint without an allowance (each lap the fastest its limits allow, the "
            f"states carried from lap to lap: the SOC window is the battery's allowance)")
    if capped:
        raise ProblemError(f"capped laps (--fixed-time/--speed-cap, [[stint.capped]]) on "
                           f"{vehicle.name}, a car with powertrain states ({names}), are not "
                           f"built: its laps are minimum-time laps carrying the states; what "
                           f"works: the stint without capped laps")
    if fuel_density is not None:
        raise ProblemError(f"fuel_density = {fuel_density!r}: {vehicle.name}'s carried stint "
                           f"burns no fuel off (a car with powertrain states keeps its mass); "
                           f"allowed: none")
    if loop_reserve is not None and (isinstance(loop_reserve, bool) or not isinstance(
            loop_reserve, (int, float)) or not (math.isfinite(loop_reserve)
                                                and loop_reserve >= 0)):
        raise ProblemError(f"loop_reserve = {loop_reserve!r}: must be a number >= 0 (K below "
                           f"each coolant loop's limit at a lap's end)")
    start = dict(start or {})
    check_start(vehicle, start)
    return StintSpec(laps=laps, allowance=None, fuel_density=0.0,
                     grip_decay=parse_grip_decay(grip_decay), capped=(),
                     start=tuple(sorted((k, float(v)) for k, v in start.items())),
                     loop_reserve=None if loop_reserve is None else float(loop_reserve))


def parse_start(text, where="--start") -> dict:
    """{state: value at the edge} of ``soc=0.9,T_machine=60`` (SOC a fraction, a
    temperature in degC)."""
    out = {}
    for part in str(text).split(","):
        name, eq, value = part.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ProblemError(f"{where} {text!r}: expected STATE=VALUE[,STATE=VALUE...] (e.g. "
                               f"soc=0.9,T_machine=60: SOC a fraction, temperatures in degC)") \
                from None
        if not eq or not name.strip():
            raise ProblemError(f"{where} {text!r}: expected STATE=VALUE (e.g. soc=0.9)")
    return out


def start_from_edge(values, where) -> dict:
    """{state: SI} of start values at the edge {state: SOC [-] or degC}: a temperature
    (T_...) in K inside."""
    if not isinstance(values, dict):
        raise ProblemError(f"{where}: must be a table of states (e.g. [stint.start] soc = 0.9, "
                           f"T_machine = 60: SOC a fraction, temperatures in degC)")
    out = {}
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ProblemError(f"{where} {name} = {value!r}: must be a number (SOC a fraction, "
                               f"a temperature in degC)")
        out[name] = value + CELSIUS if str(name).startswith("T_") else float(value)
    return out


def check_start(vehicle, start: dict, where="start"):
    """Raise ``ProblemError`` unless ``start`` {state: SI} names states of ``vehicle`` (not
    a hybrid's counters, which start every lap at 0), each within its bounds: the SOC window,
    at most a temperature's limit (in degC and K)."""
    states = vehicle.powertrain_states()
    if states is None:
        raise ProblemError(f"{where}: {vehicle.name} has no powertrain states to start from (a "
                           f"battery with soc_start, a [vehicle.powertrain.thermal] table)")
    allowed = [n for n in states.names if not n.startswith("E_")]
    bounds = states.bounds()
    for name, value in start.items():
        if name not in allowed:
            what = "a hybrid rule's counter, from 0 every lap" if name in states.names else \
                "not a state of " + vehicle.name
            raise ProblemError(f"{where}: {name!r} is {what}; allowed: {', '.join(allowed)}")
        lo, hi = bounds[name]
        if name == "soc" and not lo <= value <= hi:
            raise ProblemError(f"{where}: soc = {value:g} is outside its window [{lo:g}, "
                               f"{hi:g}] (soc_min, soc_max)")
        if name != "soc" and not 0 < value <= hi:
            raise ProblemError(f"{where}: {name} = {value - CELSIUS:g} degC ({value:g} K) is "
                               + ("above its limit" if value > hi else "not above 0 K; limit")
                               + f" {hi - CELSIUS:g} degC (its t_max_c); allowed: at most that")


def table_allowance(table, where) -> dict:
    """The allowance of a [stint] table: {"energy": J} or {"fuel_litres": L}, or {} (none)."""
    if "energy_kwh" in table and "fuel_litres" in table:
        raise ProblemError(f"{where}: [stint] has both energy_kwh and fuel_litres; give one")
    if "energy_kwh" in table:
        return {"energy": _positive(table["energy_kwh"], f"{where}: [stint] energy_kwh",
                                    "kWh") * KWH}
    if "fuel_litres" in table:
        return {"fuel_litres": table["fuel_litres"]}
    return {}


def table_capped(table, laps, where) -> tuple:
    """The capped laps of a [stint] table's [[stint.capped]] tables, of a stint of ``laps``."""
    capped = table.get("capped", [])
    if not isinstance(capped, list):
        raise ProblemError(f"{where}: [stint] capped must be an array of tables "
                           f"([[stint.capped]])")
    return tuple(capped_from_table(d, laps, f"{where}: [[stint.capped]] #{i + 1}")
                 for i, d in enumerate(capped))


def table_states(table, where) -> dict:
    """A carried stint's settings of a [stint] table: ``start`` {state: SI} of its
    [stint.start] (SOC a fraction, temperatures in degC) and ``loop_reserve`` of its
    loop_reserve_k."""
    kw = {}
    if "start" in table:
        kw["start"] = start_from_edge(table["start"], f"{where}: [stint.start]")
    if "loop_reserve_k" in table:
        kw["loop_reserve"] = table["loop_reserve_k"]
    return kw


def table_settings(table, where, **given) -> dict:
    """``stint`` keyword arguments of a problem file's [stint] table (``where``: its file, for
    messages) with the ``given`` ones over them: an allowance given (``energy`` or
    ``fuel_litres``) replaces the table's, capped laps given replace the table's."""
    laps = given.get("laps", table.get("laps"))
    if "laps" not in given and laps is not None and (isinstance(laps, bool)
                                                     or not isinstance(laps, int) or laps < 1):
        raise ProblemError(f"{where}: [stint] laps = {laps!r}: must be a whole number >= 1")
    kw = {} if laps is None else {"laps": laps}
    if given.get("energy") is None and given.get("fuel_litres") is None:
        kw.update(table_allowance(table, where))
    for key in ("fuel_density", "anchors"):
        if key in table:
            kw[key] = table[key]
    kw.update(table_states(table, where))
    if "grip_decay" in table and "grip_decay" not in given:
        kw["grip_decay"] = parse_grip_decay(table["grip_decay"], f"{where}: [stint] grip_decay")
    if "capped" not in given:
        kw["capped"] = table_capped(table, laps, where)
    kw.update(given)
    return kw


def settings_from(args, table, vehicle, where) -> dict:
    """``stint`` keyword arguments from the command line (``olap stint``) over the problem's
    [stint] table: laps, the allowance (``--energy`` / ``--fuel`` replace the file's
    energy_kwh / fuel_litres), fuel density, grip decay, the capped laps (the file's and the
    command line's together) and the anchors."""
    laps = args.laps if args.laps is not None else table.get("laps")
    if laps is None:
        raise ProblemError(f"{where}: the number of laps: --laps N or [stint] laps")
    if isinstance(laps, bool) or not isinstance(laps, int) or laps < 1:
        raise ProblemError(f"{'--laps' if args.laps is not None else f'{where}: [stint] laps'}"
                           f" = {laps!r}: must be a whole number >= 1")
    kw = {"laps": laps}
    if args.energy is not None or args.fuel is not None:
        kw["energy"] = None if args.energy is None else \
            _positive(args.energy, "--energy", "kWh") * KWH
        kw["fuel_litres"] = args.fuel
    else:
        kw.update(table_allowance(table, where))
        if not kw.keys() & {"energy", "fuel_litres"} and vehicle.powertrain_states() is None:
            raise ProblemError(f"{where}: the allowance: --energy KWH or --fuel LITRES, or "
                               f"[stint] energy_kwh / fuel_litres")
    if args.fuel_density is not None:
        kw["fuel_density"] = args.fuel_density
    elif "fuel_density" in table:
        kw["fuel_density"] = table["fuel_density"]
    if args.grip_decay is not None:
        kw["grip_decay"] = parse_grip_decay(args.grip_decay, "--grip-decay")
    elif "grip_decay" in table:
        kw["grip_decay"] = parse_grip_decay(table["grip_decay"], f"{where}: [stint] grip_decay")
    items = table_capped(table, laps, where)
    items += tuple(parse_capped_option(t, "time", laps) for t in args.fixed_time)
    items += tuple(parse_capped_option(t, "speed", laps) for t in args.speed_cap)
    kw["capped"] = items
    if "anchors" in table:
        kw["anchors"] = table["anchors"]
    kw.update(table_states(table, where))
    given = {}
    for text in getattr(args, "start", None) or ():
        given.update(parse_start(text))
    if given:  # the command line's over the file's, state by state
        kw["start"] = {**kw.get("start", {}), **start_from_edge(given, "--start")}
    if kw.get("start") and vehicle.powertrain_states() is not None:
        check_start(vehicle, kw["start"], "--start" if given else f"{where}: [stint.start]")
    return kw
