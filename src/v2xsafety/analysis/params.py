"""Scenario section ``analysis``: targets of the Sec. 4 bounds and of the gain tuning."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from v2xsafety.params import Params, param

__all__ = ["AnalysisParams"]


@dataclass(frozen=True)
class AnalysisParams(Params):
    """Slip limit kappa_bar_max and desired standstill gap p_f of paper Sec. 4."""

    section: ClassVar[str] = "analysis"

    max_slip: float = param(0.10, "", "slip limit kappa_bar_max of eq. (max_s_r)", gt=0.0, lt=1.0)
    final_gap_m: float = param(
        2.0,
        "m",
        "desired bumper-to-bumper gap p_f at standstill (eq. max_accel, corrected form)",
        ge=0.0,
        le=1000.0,
    )
