"""The names of a car's parameters in gradients, sweeps and fits: the OCP's NLP parameters
(``resolve_parameters``: dotted names, their unique last part, or "power") and any numeric
vehicle parameter (``check_parameter_names``)."""
from __future__ import annotations

from ..errors import ProblemError, VehicleError, did_you_mean
from ..vehicle.powertrain import POWER_PARAMETER
from ..vehicle.state_figures import INTEGER, figure_names, is_state_figure, parameter_value

POWER_PARAM = POWER_PARAMETER  # "power" in gradients and sweeps: the car's power parameter


# the states' objects by their attribute paths (``Vehicle.get`` reaches them): their figures
# go by the file's keys (``olap.vehicle.state_figures``), which keep them consistent
OBJECT_PATHS = ("powertrain.states.", "powertrain.rules.")


def check_parameter_names(vehicle, names) -> None:
    """A ``ProblemError`` for the first name that is not a vehicle parameter (``Vehicle.get``),
    listing the OCP parameters as the valid ones (with did-you-mean)."""
    for name in names:
        key = str(name).strip().removeprefix("vehicle.")
        if vehicle.powertrain_states() is not None and key.startswith(OBJECT_PATHS):
            raise ProblemError(f"parameter '{name}': give the vehicle file's key of a "
                               f"powertrain state figure; allowed: "
                               f"{', '.join(figure_names(vehicle))}")
        try:
            value = parameter_value(vehicle, key)
        except VehicleError as exc:
            if is_state_figure(vehicle, key):
                raise ProblemError(str(exc)) from None
            value = None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            valid = tuple(vehicle.parameter_names()) + figure_names(vehicle)
            raise ProblemError(f"parameter '{name}' is not a numeric vehicle parameter"
                               f"{did_you_mean(key, valid)}; allowed: dotted names of the "
                               f"vehicle's numbers, e.g. {', '.join(valid)}")


def resolve_parameters(vehicle, names, figures: bool = False) -> tuple:
    """The OCP parameter names of ``names``: dotted names with or without ``vehicle.``
    (``"vehicle.aero.cda"``, ``"aero.cda"``), the last part of one when it is unique
    (``"cda"``), or ``"power"`` for the car's power or torque factor; with ``figures`` also
    a powertrain state's figure (``olap.vehicle.state_figures``: the gradients take it). An unknown or ambiguous
    name is a ``ProblemError`` listing the valid ones."""
    valid = tuple(vehicle.parameter_names())
    out = []
    for name in names:
        key = str(name).strip().removeprefix("vehicle.")
        if key == "power":
            key = POWER_PARAM[vehicle.powertrain.kind]
        if is_state_figure(vehicle, key):
            if not figures:
                raise ProblemError(f"parameter '{name}' is a powertrain state figure: "
                                   f"structure of the OCP, not an NLP parameter (olap "
                                   f"gradients and olap sweep take it)")
            check_figure(vehicle, key, name)
        elif key not in valid:
            tails = [v for v in valid if v.rsplit(".", 1)[-1] == key]
            if len(tails) == 1:
                key = tails[0]
            elif len(tails) > 1:
                raise ProblemError(f"parameter '{name}' is ambiguous: {', '.join(tails)}; "
                                   f"give the dotted name")
            else:
                hint = did_you_mean(key, list(valid) + [v.rsplit(".", 1)[-1] for v in valid])
                raise ProblemError(f"parameter '{name}' is not an OCP parameter of this "
                                   f"car{hint}; allowed: "
                                   f"{', '.join(valid)}, power")
        if key not in out:
            out.append(key)
    return tuple(out)


def check_figure(vehicle, key, name) -> None:
    """A ``ProblemError`` unless ``key`` is a powertrain state figure of the car that has a
    derivative (``olap.ocp.gradients.figure_gradients``): a cell count is an integer, whose
    lap times the sweep gives."""
    if key not in figure_names(vehicle):
        raise ProblemError(f"parameter '{name}' is not a powertrain state figure of this car"
                           f"{did_you_mean(key, figure_names(vehicle))}; allowed: "
                           f"{', '.join(figure_names(vehicle))}")
    import math

    if not math.isfinite(parameter_value(vehicle, key)):
        raise ProblemError(f"parameter '{name}': this car has no such limit (it is infinite), "
                           f"so no derivative: sweep it instead (olap sweep PROBLEM --param "
                           f"{key}=v1,v2,...)")
    if key.endswith(INTEGER):
        raise ProblemError(f"parameter '{name}' is an integer (cells), with no derivative: "
                           f"sweep it instead (olap sweep PROBLEM --param {key}=N1,N2,...)")


__all__ = ["OBJECT_PATHS", "POWER_PARAM", "check_figure", "check_parameter_names", "resolve_parameters"]
