"""Experiments: the batched platoon scenario engine and the paper's reproduction."""

from v2xsafety.experiments.engine import METRICS, TRACE_CHANNELS
from v2xsafety.experiments.platoon import PlatoonResult, danger_times, simulate_platoon

__all__ = ["METRICS", "TRACE_CHANNELS", "PlatoonResult", "danger_times", "simulate_platoon"]
