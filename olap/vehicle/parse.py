"""The parsing and checking helpers every vehicle model's ``[vehicle]`` table reader shares: a
number of a table, a sub-table as a dataclass, the powertrain table, the range check of a
dataclass's numeric fields. Errors are ``VehicleError``s naming the dotted key and what is
allowed."""
from __future__ import annotations

import math
from dataclasses import fields

from ..errors import VehicleError, check_keys
from ..util.numeric import is_number
from .hybrid import Hybrid
from .powertrain import POWERTRAINS as BASIC_POWERTRAINS

POWERTRAINS = {**BASIC_POWERTRAINS, "hybrid": Hybrid}  # olap.vehicle.hybrid: ICE + machine
from .stages import with_stages

STAGES = ("engine_map", "fuel", "machine", "battery", "thermal", "hybrid")  # sub-tables: olap.vehicle.stages


def check_numbers(obj, where: str, rules) -> None:
    """Raise VehicleError for the first numeric field of ``obj`` that is not finite or breaks
    its rule; rules: (key, what is allowed, predicate). Symbolic (CasADi) values are skipped."""
    for key, rule, ok in rules:
        val = getattr(obj, key)
        if is_number(val) and not (math.isfinite(val) and ok(val)):
            raise VehicleError(f"{where}.{key} = {val!r}: must be {rule}")


def number(val, where: str) -> float:
    """``val`` of the key ``where`` (dotted, 'vehicle.mass') as a float: a VehicleError unless
    it is a finite int or float (a bool is no number)."""
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise VehicleError(f"{where} = {val!r}: must be a number")
    val = float(val)
    if not math.isfinite(val):
        raise VehicleError(f"{where} = {val!r}: must be finite")
    return val


def sub_table(d: dict, key: str, cls):
    """The dataclass ``cls`` of the sub-table ``[vehicle.<key>]`` of the [vehicle] table ``d``
    (its defaults where the table is absent): every key a field of ``cls``, every value a
    number (``number``)."""
    sub = d.get(key, {})
    if not isinstance(sub, dict):
        raise VehicleError(f"vehicle.{key} must be a table")
    check_keys(sub, [f.name for f in fields(cls)], f"[vehicle.{key}]", VehicleError)
    return cls(**{k: number(v, f"vehicle.{key}.{k}") for k, v in sub.items()})


def parse_powertrain(pt, extra_keys=()):
    """The powertrain of a [vehicle.powertrain] table: ``type`` picks the class, every other key
    is one of its fields (arrays for rpm, torque, gear_ratios) or a stage of its loss chain
    (``olap.vehicle.stages``: engine_map, fuel, machine, battery); ``extra_keys`` are allowed and
    left to the caller (a two-track car's ``driven``)."""
    if not isinstance(pt, dict):
        raise VehicleError(f"vehicle.powertrain = {pt!r}: must be a table "
                           f"([vehicle.powertrain] with type = 'power', 'ice' or 'electric')")
    pt = {k: v for k, v in pt.items() if k not in extra_keys}
    stages = {k: pt.pop(k) for k in STAGES if k in pt}
    kind = pt.pop("type", "power")
    if not isinstance(kind, str) or kind not in POWERTRAINS:
        raise VehicleError(f"vehicle.powertrain.type = {kind!r}: allowed: "
                           f"{', '.join(repr(k) for k in POWERTRAINS)}")
    pt_cls = POWERTRAINS[kind]
    allowed = [f.name for f in fields(pt_cls)] + ["type", *extra_keys]
    check_keys(pt, allowed, f"[vehicle.powertrain] (type = '{kind}')", VehicleError)
    vals = {}
    for k, val in pt.items():
        if k in ("rpm", "torque", "gear_ratios"):
            if not isinstance(val, list):
                raise VehicleError(f"vehicle.powertrain.{k}: must be an array of numbers")
            vals[k] = tuple(number(x, f"vehicle.powertrain.{k}[{i}]") for i, x in enumerate(val))
        else:
            vals[k] = number(val, f"vehicle.powertrain.{k}")
    if kind in ("ice", "hybrid"):
        for k in ("rpm", "torque", "gear_ratios"):
            if k not in vals:
                raise VehicleError(f"[vehicle.powertrain] (type = '{kind}'): missing key '{k}'")
    return with_stages(pt_cls(**vals), stages, set(vals))


def axle_tables(t: dict, keys, make, where: str) -> tuple:
    """(front, rear) of ``make(**values)`` from a [vehicle.tyre]-like table ``t``: its shared
    ``keys`` overridden per axle in its front / rear tables, every key checked (``where``
    names the table in errors), a bad shared value named as vehicle.tyre.<key>, a bad
    override as vehicle.tyre.<axle>.<key>."""
    base = {k: number(v, f"vehicle.tyre.{k}") for k, v in t.items() if k in keys}
    make(**base)  # a bad shared value is named as vehicle.tyre.<key>
    out = []
    for axle in ("front", "rear"):
        over = t.get(axle, {})
        if not isinstance(over, dict):
            raise VehicleError(f"vehicle.tyre.{axle} must be a table")
        check_keys(over, list(keys), f"[vehicle.tyre.{axle}]{where}", VehicleError)
        vals = dict(base, **{k: number(v, f"vehicle.tyre.{axle}.{k}") for k, v in over.items()})
        try:
            out.append(make(**vals))
        except VehicleError as exc:  # then an override is bad: name it so
            raise VehicleError(str(exc).replace("vehicle.tyre.", f"vehicle.tyre.{axle}.", 1)
                               ) from None
    return tuple(out)
