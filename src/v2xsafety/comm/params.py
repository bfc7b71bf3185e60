"""Parameters of warning delivery (paper Sec. 3): NC, V2I (LTE) and SV2I (5G slicing).

Defaults reproduce the paper's Sec. 5 setting: driver reaction time RT = 0.7 s,
tau_ul + tau_dl = 15 ms, a FIFO queue whose stationary sojourn time tau_q is
exponential with mean 1 / (mu - lambda) = 0.05 s, and a 5G slice latency
tau_f ~ U[5, 15] ms.  See docs/model.md, section 2, and the "Warning delivery"
table of docs/assumptions.md for every choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from v2xsafety.errors import InputError
from v2xsafety.params import Params, param

__all__ = ["PAPER_SCHEMES", "SCHEMES", "CommParams", "MAX_ATTEMPTS", "trace_unit_of"]

#: Most transmission attempts of one warning (repetition_duration_s / repetition_interval_s).
MAX_ATTEMPTS = 100_000

#: The paper's three schemes, in its order: what the reproduction runs by definition.
#: ``comm.scheme`` accepts any registered model (:func:`v2xsafety.comm.models.scheme_names`):
#: the registry checks the name when a scenario is built (this section does not import it).
PAPER_SCHEMES = ("NC", "V2I", "SV2I")
SCHEMES = PAPER_SCHEMES  # the name used before the registry


@dataclass(frozen=True)
class CommParams(Params):
    """How the warning reaches the followers.

    ``scheme`` names a delivery model of the registry :mod:`v2xsafety.comm.models`; the
    section itself takes any name: the scenario asks the registry, which refuses an
    unknown one and stores the canonical spelling (:class:`v2xsafety.scenario.Scenario`).
    """

    section: ClassVar[str] = "comm"

    scheme: str = param(
        "SV2I",
        "",
        "warning delivery model: NC, V2I, SV2I, TRACE or a registered one "
        "(v2xsafety.comm.models; any letter case)",
    )
    # --- NC: driver reaction time (paper Sec. 3.1, Definition 1) ---------------------
    reaction_time_model: str = param(
        "fixed", "", "NC reaction time: fixed or lognormal", choices=("fixed", "lognormal")
    )
    reaction_time_s: float = param(
        0.7,
        "s",
        "driver reaction time RT (NC; paper Sec. 3.1); the median when lognormal",
        ge=0.0,
        le=5.0,
    )
    reaction_time_log_sigma: float = param(
        0.43,
        "",
        "log-standard deviation of a lognormal RT (Johansson & Rumar 1971: Q3/median = 1.2/0.9)",
        gt=0.0,
        le=2.0,
    )
    reaction_time_min_s: float = param(
        0.0,
        "s",
        "lognormal RT truncated below at this value (redrawn, not clipped); 0: no floor",
        ge=0.0,
        le=5.0,
    )
    reaction_time_max_s: float = param(
        60.0,
        "s",
        "lognormal RT truncated above at this value (redrawn, not clipped)",
        gt=0.0,
        le=3600.0,
    )
    # --- V2I and SV2I: radio legs (paper Sec. 3.2-3.3, Sec. 5) ----------------------
    tau_ul_s: float = param(
        0.0075,
        "s",
        "uplink latency tau_ul (constant); added to tau_q (V2I) and tau_f (SV2I), not to TRACE",
        ge=0.0,
        le=1.0,
    )
    tau_dl_s: float = param(
        0.0075,
        "s",
        "downlink (broadcast) latency tau_dl (constant); added like tau_ul_s (V2I, SV2I)",
        ge=0.0,
        le=1.0,
    )
    # --- V2I: FIFO queue at the LTE base station (eq. (queueing), M/M/1) ------------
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
        100.0, "1/s", "exponential service rate mu of the base station", gt=0.0, le=1e9
    )
    slot_s: float = param(
        0.001, "s", "slot length of the time-slotted queue (at most one service per slot)",
        gt=0.0, le=0.1,
    )  # fmt: skip
    slot_warmup: int = param(
        0,
        "",
        "slotted queue: 0 starts from its stationary law; n > 0 runs n slots from l_0 = 0",
        ge=0,
        le=10**7,
    )
    # --- SV2I: the emergency slice (paper Sec. 3.3) ---------------------------------
    slice_latency_min_s: float = param(
        0.005,
        "s",
        "lower end of the 5G slice latency tau_f ~ U[min, max]; SV2I delay = tau_ul + tau_f + "
        "tau_dl (the legs add)",
        ge=0.0,
        le=1.0,
    )
    slice_latency_max_s: float = param(
        0.015,
        "s",
        "upper end of the 5G slice latency tau_f ~ U[min, max] (tau_ul + tau_dl add on top)",
        ge=0.0,
        le=1.0,
    )
    # --- TRACE: measured end-to-end delays (docs/model.md, "Networks as measured") ---
    trace_file: str = param(
        "",
        "",
        "TRACE: CSV or Parquet of measured end-to-end warning delays (the whole delay: "
        "tau_ul, tau_dl not added); relative to the scenario file",
    )
    trace_column: str = param(
        "delay_s", "", "TRACE: the column of comm.trace_file holding the delays"
    )
    trace_unit: str = param(
        "auto",
        "",
        "TRACE: unit of comm.trace_column, s or ms; auto (default) takes it from the column "
        "name's suffix (_ms: ms, _s or none: s) and the resolved scenario states it",
        choices=("auto", "s", "ms"),
    )
    # --- Lost and repeated warnings (per transmission attempt; every model warning) --
    loss_model: str = param(
        "none",
        "",
        "packet loss of each attempt on the uplink and each follower's downlink",
        choices=("none", "bernoulli", "gilbert_elliott"),
    )
    loss_prob: float = param(
        0.01, "", "bernoulli: probability each uplink or downlink attempt is lost", ge=0.0, le=1.0
    )
    ge_p_good_to_bad: float = param(
        0.01,
        "",
        "gilbert_elliott: P(good -> bad) per attempt, p; stationary pi_B = p / (p + r)",
        ge=0.0,
        le=1.0,
    )
    ge_p_bad_to_good: float = param(
        0.3,
        "",
        "gilbert_elliott: P(bad -> good) per attempt, r; mean bad run 1/r attempts",
        gt=0.0,
        le=1.0,
    )
    ge_loss_good: float = param(
        0.0, "", "gilbert_elliott: loss probability l_G in the good state", ge=0.0, le=1.0
    )
    ge_loss_bad: float = param(
        1.0, "", "gilbert_elliott: loss probability l_B in the bad state", ge=0.0, le=1.0
    )
    repetition_interval_s: float = param(
        0.0,
        "s",
        "DENM repetitionInterval: attempt j sent at j * interval (0: sent once)",
        ge=0.0,
        le=10.0,
    )
    repetition_duration_s: float = param(
        0.0,
        "s",
        "DENM repetitionDuration: attempts while j * interval <= duration (0: sent once)",
        ge=0.0,
        le=600.0,
    )
    # --- Partial penetration -------------------------------------------------------
    penetration: float = param(
        1.0,
        "",
        "share of followers equipped to receive the warning (Bernoulli per run and follower)",
        ge=0.0,
        le=1.0,
    )
    # --- Assumptions of Sec. 3 as settings ------------------------------------------
    base_station_in_range: bool = param(
        True,
        "",
        "assumption of Sec. 3: a base station is in range (false: every follower falls back to NC)",
    )
    perfect_handover: bool = param(
        True, "", "assumption of Sec. 3: handover is perfect (false: see handover_miss_prob)"
    )
    handover_miss_prob: float = param(
        0.05,
        "",
        "with perfect_handover = false: probability a follower misses the broadcast (-> NC)",
        ge=0.0,
        le=1.0,
    )
    # --- The DENM-shaped warning (ETSI EN 302 637-3) --------------------------------
    relevance_distance_m: float = param(
        500.0, "m", "DENM relevanceDistance: followers within it act on the warning", gt=0.0
    )
    validity_duration_s: float = param(
        600.0, "s", "DENM validityDuration (ETSI default 600 s)", gt=0.0, le=86400.0
    )

    def _check(self) -> None:
        if self.trace_unit == "auto":  # resolved once: the scenario then states the unit
            object.__setattr__(self, "trace_unit", trace_unit_of(self.trace_column))
            object.__setattr__(self, "_trace_unit_auto", True)
        if not self.reaction_time_min_s < self.reaction_time_max_s:
            raise InputError(
                f"reaction_time_min_s = {self.reaction_time_min_s!r} is out of range: "
                f"allowed [0, reaction_time_max_s = {self.reaction_time_max_s!r}) s"
            )
        if self.reaction_time_model == "lognormal":
            p = self.reaction_time_window_prob
            if p < 0.01:
                raise InputError(
                    f"reaction_time_min_s, reaction_time_max_s = [{self.reaction_time_min_s!r}, "
                    f"{self.reaction_time_max_s!r}] s hold only {p:.2g} of the lognormal RT: "
                    "allowed a window holding at least 0.01 of it around reaction_time_s"
                )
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
        if str(self.scheme).upper() == "TRACE" and not self.trace_file:
            raise InputError(
                "trace_file is empty: comm.scheme = 'TRACE' needs a CSV or Parquet file of "
                "measured delays"
            )
        if self.repetition_attempts > MAX_ATTEMPTS:
            raise InputError(
                f"repetition_duration_s = {self.repetition_duration_s!r} is out of range: "
                f"allowed at most {MAX_ATTEMPTS - 1} * repetition_interval_s = "
                f"{(MAX_ATTEMPTS - 1) * self.repetition_interval_s!r} s ({MAX_ATTEMPTS} attempts)"
            )
        if self.repetition_duration_s > self.validity_duration_s:
            raise InputError(
                f"repetition_duration_s = {self.repetition_duration_s!r} is out of range: "
                f"allowed [0, validity_duration_s = {self.validity_duration_s!r}] s "
                "(ETSI EN 302 637-3: repetition ends within the validity)"
            )
        if self.queue_model == "slotted" and self.service_rate_hz * self.slot_s > 1.0:
            raise InputError(
                f"slot_s = {self.slot_s!r} is out of range: allowed (0, 1/service_rate_hz = "
                f"{1.0 / self.service_rate_hz!r}] s (at most one service per slot)"
            )

    def replace(self, **changes):
        """A validated copy with some fields changed; a unit taken from the column's name
        follows a new ``trace_column`` (unless ``trace_unit`` is given too)."""
        if "trace_unit" not in changes and getattr(self, "_trace_unit_auto", False):
            changes["trace_unit"] = "auto"  # still derived, from the (new) column
        return super().replace(**changes)

    @property
    def reaction_time_window_prob(self) -> float:
        """P(min <= RT <= max) of the untruncated lognormal RT (the truncation's mass)."""
        return _std_normal_cdf(self._rt_z(self.reaction_time_max_s)) - _std_normal_cdf(
            self._rt_z(self.reaction_time_min_s)
        )

    def _rt_z(self, t: float) -> float:
        if t <= 0.0:
            return -math.inf
        if self.reaction_time_s <= 0.0:
            return math.inf
        return math.log(t / self.reaction_time_s) / self.reaction_time_log_sigma

    @property
    def repetition_attempts(self) -> int:
        """Attempts of the warning: 1 + floor(duration / interval), 1 when either is 0.

        Attempt j = 0, 1, ... is sent at j * interval while j * interval <= duration (a
        quotient within a relative 1e-9 of a whole number counts as that number, so 0.3 s
        every 0.1 s gives 4 attempts).
        """
        t, d = self.repetition_interval_s, self.repetition_duration_s
        if t <= 0.0 or d <= 0.0:
            return 1
        q = d / t
        if q >= MAX_ATTEMPTS:
            return MAX_ATTEMPTS + 1
        return 1 + int(math.floor(q * (1.0 + 1e-9)))

    @property
    def ge_stationary_bad(self) -> float:
        """Stationary probability pi_B = p / (p + r) of the Gilbert-Elliott bad state."""
        p, r = self.ge_p_good_to_bad, self.ge_p_bad_to_good
        return p / (p + r)

    @property
    def attempt_loss_rate(self) -> float:
        """Stationary loss probability of one uplink or downlink attempt.

        none 0; bernoulli ``loss_prob``; gilbert_elliott pi_B l_B + (1 - pi_B) l_G.
        """
        if self.loss_model == "none":
            return 0.0
        if self.loss_model == "bernoulli":
            return self.loss_prob
        pb = self.ge_stationary_bad
        return pb * self.ge_loss_bad + (1.0 - pb) * self.ge_loss_good

    @property
    def load(self) -> float:
        """Utilisation rho = lambda / mu of the LTE base station (dimensionless)."""
        return self.arrival_rate_hz / self.service_rate_hz

    @property
    def mean_queue_delay_s(self) -> float:
        """Mean stationary M/M/1 sojourn time E[tau_q] = 1 / (mu - lambda) [s]."""
        return 1.0 / (self.service_rate_hz - self.arrival_rate_hz)


def trace_unit_of(column: str) -> str:
    """The unit of a trace column from its name: ``"ms"`` for a ``_ms`` suffix (any letter
    case), else ``"s"`` (a ``_s`` suffix, or none: seconds, the SI unit)."""
    return "ms" if str(column).lower().endswith("_ms") else "s"


def _std_normal_cdf(z: float) -> float:
    """Standard normal CDF Phi(z)."""
    return 0.5 * math.erfc(-z / math.sqrt(2.0))
