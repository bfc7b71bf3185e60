"""Parameters of the consensus controller and its event-triggered add-on (eqs. (1), (4))."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from v2xsafety.constants import G
from v2xsafety.params import Params, param

__all__ = ["ControllerParams", "TOPOLOGIES"]

TOPOLOGIES = ("predecessor", "bidirectional", "leader_predecessor")


@dataclass(frozen=True)
class ControllerParams(Params):
    """Gains c^p, c^v, c_0^p, c_0^v and add-on Delta_c^p, Delta_c^v (paper Sec. 5).

    ``law`` names a control law of the registry :mod:`v2xsafety.control.laws`; the
    section takes any name and the scenario asks the registry (which refuses an unknown
    one and stores the registered spelling).
    """

    section: ClassVar[str] = "controller"

    law: str = param(
        "consensus",
        "",
        "control law of the followers: consensus (the paper's eq. (4)), acc, cacc, aeb or a "
        "registered one (v2xsafety.control.laws)",
    )

    cp: float = param(0.10, "1/s^2 (si) or g/m", "relative position gain c^p_ij", ge=0.0, le=100.0)
    cv: float = param(0.23, "1/s (si) or g s/m", "relative velocity gain c^v_ij", ge=0.0, le=100.0)
    cp0: float = param(0.08, "1/s^2 (si) or g/m", "absolute position gain c_0^p", ge=0.0, le=100.0)
    cv0: float = param(0.05, "1/s (si) or g s/m", "absolute velocity gain c_0^v", ge=0.0, le=100.0)
    delta_cp: float = param(
        0.04, "1/s^2 (si) or g/m", "add-on position gain Delta_c^p", ge=0.0, le=100.0
    )
    delta_cv: float = param(
        0.11, "1/s (si) or g s/m", "add-on velocity gain Delta_c^v", ge=0.0, le=100.0
    )
    gain_unit: str = param(
        "g",
        "",
        "unit of the gains: 'si' (1/s^2, 1/s) or 'g' (per g: multiplied by 9.81 m/s^2)",
        choices=("si", "g"),
    )
    topology: str = param("predecessor", "", "neighbour graph N_i", choices=TOPOLOGIES)
    sample_time_s: float = param(0.01, "s", "controller sampling time T_s", gt=0.0, le=1.0)
    noise_variance_m2ps4: float = param(
        0.0, "m^2/s^4", "variance of the Gaussian acceleration noise (paper: 0.2)", ge=0.0, le=10.0
    )
    standstill_spacing_m: float = param(
        10.0, "m", "desired CG-to-CG distance at standstill (paper Sec. 5)", gt=0.0, le=200.0
    )
    time_headway_s: float = param(
        0.0,
        "s",
        "time headway h of the spacing policy: desired gap d + h v_i (0: constant spacing)",
        ge=0.0,
        le=5.0,
    )
    max_accel_mps2: float = param(
        2.0,
        "m/s^2",
        "ceiling of the acceleration the powertrain produces for any law's request (ISO "
        "15622 ACC limit above 20 m/s: 2.0 m/s^2); vehicle.max_drive_accel_mps2 caps it too",
        gt=0.0,
        le=15.0,
    )
    brake_only_after_warning: bool = param(
        False,
        "",
        "once informed of the danger a follower never requests a positive acceleration",
    )
    allow_unstable: bool = param(
        False,
        "",
        "simulate gains whose closed loop (eq. (2), sampled at T_s) is unstable instead of "
        "refusing them",
    )

    def si_gains(self) -> tuple[float, float, float, float, float, float]:
        """(c^p, c^v, c_0^p, c_0^v, Delta c^p, Delta c^v) in SI units (1/s^2, 1/s).

        ``gain_unit = "g"``: the paper's numbers are per g, multiplied by
        :data:`v2xsafety.constants.G` = 9.81 m/s^2; ``"si"``: as given.
        """
        s = G if self.gain_unit == "g" else 1.0
        return (
            self.cp * s, self.cv * s, self.cp0 * s, self.cv0 * s,
            self.delta_cp * s, self.delta_cv * s,
        )  # fmt: skip
