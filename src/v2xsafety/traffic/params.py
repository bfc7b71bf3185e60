"""Parameters of the road traffic that loads the LTE base station (``[traffic]``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from v2xsafety.errors import InputError
from v2xsafety.params import Params, param

__all__ = ["TrafficParams", "TRAFFIC_SOURCES", "QUEUE_DYNAMICS"]

TRAFFIC_SOURCES = ("constant", "sumo")
QUEUE_DYNAMICS = ("quasi_static", "transient")


@dataclass(frozen=True)
class TrafficParams(Params):
    """Regular traffic at the LTE base station: constant, or from a SUMO highway.

    With ``source = "constant"`` the queue's arrival rate is ``comm.arrival_rate_hz``
    (the paper's setting). With ``source = "sumo"`` a SUMO simulation of a straight
    multi-lane highway gives the number n(t) of vehicles within ``bs_range_m`` of the
    base station, and the arrival rate of regular traffic is
    ``lambda(t) = background_rate_hz + packet_rate_hz * n(t)``; each Monte Carlo run
    meets the load of one instant drawn uniformly after the warm-up.
    """

    section: ClassVar[str] = "traffic"

    source: str = param(
        "constant",
        "",
        "where the LTE queue's arrival rate comes from: constant (comm.arrival_rate_hz) "
        "or sumo (a simulated highway)",
        choices=TRAFFIC_SOURCES,
    )
    flow_veh_per_h: float = param(
        3600.0, "1/h", "vehicle demand entering the highway (Poisson departures)", ge=0.0,
        le=20000.0,
    )  # fmt: skip
    lanes: int = param(3, "", "lanes of the highway (one direction)", ge=1, le=6)
    road_length_m: float = param(2000.0, "m", "length of the highway", ge=100.0, le=50000.0)
    speed_limit_mps: float = param(33.0, "m/s", "speed limit", gt=0.0, le=70.0)
    speed_factor_sd: float = param(
        0.1, "", "spread of the drivers' desired speed around the limit (SUMO speedFactor)",
        ge=0.0, le=0.5,
    )  # fmt: skip
    bs_position_m: float = param(
        1000.0, "m", "base station position along the road", ge=0.0, le=50000.0
    )
    bs_offset_m: float = param(
        20.0, "m", "lateral distance of the base station from the road's edge", ge=0.0,
        le=5000.0,
    )  # fmt: skip
    bs_range_m: float = param(500.0, "m", "radius of the base station's cell", gt=0.0, le=50000.0)
    packet_rate_hz: float = param(
        1.5, "1/s", "regular packets per second each vehicle in the cell sends through it",
        ge=0.0, le=10000.0,
    )  # fmt: skip
    background_rate_hz: float = param(
        0.0, "1/s", "arrival rate of the cell's other (non-vehicular) traffic", ge=0.0
    )
    duration_s: float = param(900.0, "s", "simulated traffic time", gt=0.0, le=86400.0)
    warmup_s: float = param(
        180.0, "s", "discarded start while the empty road fills", ge=0.0, le=86400.0
    )
    step_s: float = param(1.0, "s", "SUMO step length", ge=0.01, le=10.0)
    queue_dynamics: str = param(
        "quasi_static",
        "",
        "how the LTE queue follows the SUMO load (source = sumo only): quasi_static "
        "(stationary at each instant's "
        "lambda, which must stay below mu) or transient (the M(t)/M/1 queue driven through "
        "the trace from empty; overloads allowed)",
        choices=QUEUE_DYNAMICS,
    )

    @property
    def n_steps(self) -> int:
        """SUMO steps simulated: floor(duration_s / step_s)."""
        return int(math.floor(self.duration_s / self.step_s + 1e-9))

    @property
    def warmup_steps(self) -> int:
        """Leading steps discarded as warm-up: ceil(warmup_s / step_s)."""
        return int(math.ceil(self.warmup_s / self.step_s - 1e-9))

    def _check(self) -> None:
        if not self.bs_position_m <= self.road_length_m:
            raise InputError(
                f"bs_position_m = {self.bs_position_m!r} is out of range: "
                f"allowed [0, road_length_m = {self.road_length_m!r}] m"
            )
        if not self.bs_range_m > self.bs_offset_m:
            raise InputError(
                f"bs_range_m = {self.bs_range_m!r} is out of range: allowed "
                f"(bs_offset_m = {self.bs_offset_m!r}, 50000] m (the cell must reach the road)"
            )
        if self.n_steps < 1:
            raise InputError(
                f"duration_s = {self.duration_s!r} is out of range: allowed "
                f"[step_s = {self.step_s!r}, 86400] s (at least one SUMO step)"
            )
        if not self.warmup_steps < self.n_steps:
            raise InputError(
                f"warmup_s = {self.warmup_s!r} is out of range: allowed [0, "
                f"{(self.n_steps - 1) * self.step_s:.9g}] s (at least one step of "
                f"duration_s = {self.duration_s!r} s must follow the warm-up)"
            )
