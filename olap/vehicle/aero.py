"""The aerodynamics every model shares: constant drag and downforce areas (seed paper eq. 6)."""
from __future__ import annotations

from dataclasses import dataclass

from .parse import check_numbers


@dataclass(frozen=True)
class Aero:
    """Constant aerodynamic coefficients (eq. 6): F_D = 1/2 rho cda v^2, F_L = 1/2 rho cla v^2.

    cda: drag area SCx [m^2]; cla: downforce area SCz [m^2], positive = downforce; rho [kg/m^3].
    """

    cda: float = 0.8
    cla: float = 2.4
    rho: float = 1.2

    def __post_init__(self):
        check_numbers(self, "vehicle.aero", (("cda", ">= 0", lambda x: x >= 0),
                                             ("cla", "finite", lambda x: True),
                                             ("rho", "> 0", lambda x: x > 0)))
