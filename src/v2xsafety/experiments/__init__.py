"""Experiments: the batched platoon scenario engine and the paper's reproduction.

Attributes load lazily: importing the package does not load the numba kernels.
"""

from v2xsafety._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "engine": ["METRICS", "TRACE_CHANNELS"],
        "platoon": ["danger_times", "simulate_platoon"],
        "result": ["PlatoonResult"],
        "metrics": ["follower_metrics"],
        "paper": ["CASES", "case_scenario", "reproduce"],
        "summary": ["FollowerSummary"],
        "rare": ["CollisionEstimate", "estimate_collision_probability"],
    },
)
