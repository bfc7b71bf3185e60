"""Parameters of warning delivery (paper Sec. 3): NC, V2I (LTE) and SV2I (5G slicing)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from v2xsafety.errors import InputError
from v2xsafety.params import Params, param

SCHEMES = ("NC", "V2I", "SV2I")


@dataclass(frozen=True)
class CommParams(Params):
    """How the warning reaches the followers."""

    section: ClassVar[str] = "comm"

    scheme: str = param("SV2I", "", "warning delivery scheme", choices=SCHEMES)
    reaction_time_s: float = param(
        0.7, "s", "driver reaction time RT (NC; paper Sec. 3.1)", ge=0.0, le=5.0
    )
    reaction_time_model: str = param(
        "fixed", "", "NC reaction time: fixed or lognormal", choices=("fixed", "lognormal")
    )
    reaction_time_log_sigma: float = param(
        0.3, "", "log-standard deviation of a lognormal reaction time", gt=0.0, le=2.0
    )
    tau_ul_s: float = param(0.0075, "s", "uplink latency tau_ul", ge=0.0, le=1.0)
    tau_dl_s: float = param(0.0075, "s", "downlink latency tau_dl", ge=0.0, le=1.0)
    queue_model: str = param(
        "stationary",
        "",
        "LTE queue: stationary M/M/1 sojourn or time-slotted eq. (queueing)",
        choices=("stationary", "slotted"),
    )
    arrival_rate_hz: float = param(
        80.0, "1/s", "Poisson rate lambda of regular traffic at the base station", ge=0.0
    )
    service_rate_hz: float = param(
        100.0, "1/s", "exponential service rate mu of the base station", gt=0.0
    )
    slot_s: float = param(0.001, "s", "slot length of the time-slotted queue", gt=0.0, le=0.1)
    slice_latency_min_s: float = param(
        0.005, "s", "lower end of the 5G slice latency tau_f ~ U[min, max]", ge=0.0, le=1.0
    )
    slice_latency_max_s: float = param(
        0.015, "s", "upper end of the 5G slice latency tau_f ~ U[min, max]", ge=0.0, le=1.0
    )
    base_station_in_range: bool = param(
        True, "", "assumption 1 of Sec. 3: a base station is always in range"
    )
    perfect_handover: bool = param(
        True, "", "assumption 2 of Sec. 3: handover is perfect and instantaneous"
    )

    def _check(self) -> None:
        if not self.arrival_rate_hz < self.service_rate_hz:
            raise InputError(
                f"arrival_rate_hz = {self.arrival_rate_hz!r} makes the queue unstable: "
                f"allowed [0, service_rate_hz = {self.service_rate_hz!r}) 1/s (rate stability)"
            )
        if not self.slice_latency_min_s <= self.slice_latency_max_s:
            raise InputError(
                f"slice_latency_min_s = {self.slice_latency_min_s!r} is out of range: "
                f"allowed [0, slice_latency_max_s = {self.slice_latency_max_s!r}] s"
            )
