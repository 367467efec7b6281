"""The OCP's ICE drive-force envelope (olap.vehicle.powertrain._ice_envelope_spline): a smooth upper
bound of the exact max-over-gears force of eq. 5, tight away from the rev-limiter steps.

A car whose best gear runs into the limiter (power flat to the limit, as the LMP3's VK50VE)
has a step down in force at each upshift; a spline through a step rings, and a global lift
large enough to cover the ringing let the OCP drive up to twice the engine's force (the bug
this guards against: the LMP3 reached 270 km/h where the engine allows 217 km/h).
"""
from __future__ import annotations

import numpy as np
import pytest

from olap.vehicle.powertrain import ENVELOPE_RAMP, ICE, RPM, upper_ramped

FLAT_TO_LIMIT = dict(rpm=(1000.0, 3000.0, 4500.0, 6500.0, 6800.0),
                     torque=(330.0, 450.0, 520.0, 460.0, 440.0),
                     gear_ratios=(2.86, 2.13, 1.72, 1.44, 1.24, 1.077), final_drive=3.0,
                     wheel_radius=0.345, rpm_limit=6800.0)
SHIFT_BEFORE_LIMIT = dict(rpm=(1000.0, 3000.0, 5000.0, 6800.0, 7500.0),
                          torque=(300.0, 480.0, 550.0, 440.0, 350.0),
                          gear_ratios=(2.92, 2.18, 1.74, 1.45, 1.24, 1.08), final_drive=3.25,
                          wheel_radius=0.345, rpm_limit=7400.0)


def _limiter_speeds(ice):
    return [ice.rpm_limit * RPM * ice.wheel_radius / (g * ice.final_drive)
            for g in ice.gear_ratios[:-1]]


@pytest.mark.parametrize("spec", [FLAT_TO_LIMIT, SHIFT_BEFORE_LIMIT])
def test_spline_bounds_the_exact_envelope_tightly(spec):
    ice = ICE(**spec)
    spline, scale, lift = ice._envelope_spline()
    v = np.linspace(0.0, ice.max_speed * (1 - 1e-9), 50001)
    exact = ice.drive_force(v)
    bound = (np.asarray(spline(v)).ravel() + lift) * scale
    # an upper bound everywhere (so a QSS lap, on the exact envelope, is OCP-feasible), also
    # between the points it was checked at when it was made (a margin of 1e-5 of the peak)
    assert np.all(bound >= exact)
    # and tight away from the ramps: within 0.2 % of the peak force (the spline's ringing at
    # the kinks of the max over gears; a global lift was 1.7 % and more, see module doc)
    near = np.zeros(len(v), bool)
    for vj in _limiter_speeds(ice):
        near |= (v >= vj - 0.05) & (v <= vj + ENVELOPE_RAMP + 0.05)
    assert np.max(bound[~near] - exact[~near]) < 2e-3 * scale
    # nowhere above the upper ramp by more than that
    assert np.max(bound - upper_ramped(ice, v, ENVELOPE_RAMP)) < 2e-3 * scale


def test_upper_ramp_is_continuous_and_exact_off_the_steps():
    ice = ICE(**FLAT_TO_LIMIT)
    v = np.linspace(0.0, ice.max_speed * (1 - 1e-9), 40001)
    up = upper_ramped(ice, v, ENVELOPE_RAMP)
    ex = ice.drive_force(v)
    assert np.all(up >= ex)
    # continuous: no jump larger than the envelope's own slope times the step (the steps of
    # the exact envelope are 1-3 kN here)
    assert np.max(np.abs(np.diff(up))) < 50.0
    assert np.max(np.abs(np.diff(ex))) > 1000.0
    vj = _limiter_speeds(ice)
    off = np.ones(len(v), bool)
    for x in vj:
        off &= ~((v > x) & (v < x + ENVELOPE_RAMP))
    assert np.array_equal(up[off], ex[off])
