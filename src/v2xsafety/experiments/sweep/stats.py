"""What one sweep point measures: its statistics and each follower's (per-run metrics to
one row), computed where the point runs (in the process, or on a Dask worker)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from v2xsafety.scenario import scenario_from_dict

__all__ = ["SWEEP_STATS", "FOLLOWER_STATS"]

#: The statistics a point and each of its followers share: runs, P(collision) with its
#: Clopper-Pearson 95 % interval, the mean minimum gap [m] with a Student-t 95 % interval
#: and its 5th percentile.
_GAP_STATS = (
    "n_runs",
    "collision_probability",
    "collision_probability_ci95_low",
    "collision_probability_ci95_high",
    "min_gap_m_mean",
    "min_gap_m_ci95_low",
    "min_gap_m_ci95_high",
    "min_gap_m_p05",
)
SWEEP_STATS = (
    *_GAP_STATS,
    "max_slip_mean",
    "max_slip_p95",
    "lateral_reserve_mean",
    "lateral_reserve_p05",
    "max_decel_mps2_mean",
    "abs_active_s_mean",
    "warning_delay_s_mean",
    "stopped_share",
)
#: Statistics of every follower of a point (:attr:`SweepResult.followers`): P(collision of
#: this follower with its predecessor) with its Clopper-Pearson 95 % interval, the mean of its
#: minimum gap [m] with a Student-t 95 % interval and the 5th percentile, and the mean impact
#: speed of its collided runs [m/s] (None without a collision).
FOLLOWER_STATS = (*_GAP_STATS, "impact_speed_mps_mean")


def _point_stats(
    base: dict[str, Any],
    overrides: list[str],
    scheme: str,
    n_runs: int,
    setup: Callable[[], Any] | None = None,
) -> dict[str, float]:
    from v2xsafety.experiments.platoon import simulate_platoon
    from v2xsafety.experiments.summary import clopper_pearson

    if setup is not None:  # on a Dask worker: e.g. load the user's plugins
        setup()
    sc = scenario_from_dict(base, overrides)
    # no per-point warnings (a grid repeats them, a Dask worker prints them in full): the
    # rows carry stopped_share, the share of runs in which every vehicle stood still
    res = simulate_platoon(sc, scheme=scheme, n_runs=n_runs, n_trace=0, warn=False)
    m = res.metrics
    fol = slice(1, None)
    min_gap = np.min(m["min_gap_m"][:, fol], axis=1)
    slip = np.max(np.maximum(m["max_slip_front"][:, fol], m["max_slip_rear"][:, fol]), axis=1)
    lat = m["lateral_reserve_front"][:, fol], m["lateral_reserve_rear"][:, fol]
    lat = np.min(np.minimum(*lat), axis=1)  # weakest axle of any follower, eq. (1.13)
    hit = np.any(m["collision"][:, fol] > 0, axis=1)  # a collision anywhere in the platoon
    lo, hi = clopper_pearson(int(np.count_nonzero(hit)), n_runs)
    g_lo, g_hi = _mean_ci(min_gap)
    return {
        "n_runs": int(n_runs),
        "collision_probability": float(np.mean(hit)),
        "collision_probability_ci95_low": lo,
        "collision_probability_ci95_high": hi,
        "min_gap_m_mean": float(np.mean(min_gap)),
        "min_gap_m_ci95_low": g_lo,
        "min_gap_m_ci95_high": g_hi,
        "min_gap_m_p05": float(np.percentile(min_gap, 5)),
        "max_slip_mean": float(np.mean(slip)),
        "max_slip_p95": float(np.percentile(slip, 95)),
        "lateral_reserve_mean": float(np.mean(lat)),
        "lateral_reserve_p05": float(np.percentile(lat, 5)),
        "max_decel_mps2_mean": float(np.mean(np.max(m["max_decel_mps2"][:, fol], axis=1))),
        "abs_active_s_mean": float(np.mean(np.max(m["abs_active_s"][:, fol], axis=1))),
        "warning_delay_s_mean": float(np.mean(m["warning_delay_s"][:, 1])),
        "stopped_share": float(np.mean(np.all(m["stopped"] > 0.5, axis=1))),
        "followers": [_follower_stats(m, i, n_runs) for i in range(1, m["collision"].shape[1])],
    }


def _mean_ci(x: np.ndarray) -> tuple[float, float]:
    """Student-t 95 % interval of the mean of the finite values of ``x`` (NaN below 2)."""
    from v2xsafety.experiments.summary import t_interval

    x = np.asarray(x, dtype=float)
    return t_interval(x[np.isfinite(x)])


def _follower_stats(m: dict[str, np.ndarray], i: int, n_runs: int) -> dict[str, Any]:
    """:data:`FOLLOWER_STATS` of follower ``i`` (against its predecessor)."""
    from v2xsafety.experiments.summary import clopper_pearson

    hit = m["collision"][:, i] > 0
    k = int(np.count_nonzero(hit))
    lo, hi = clopper_pearson(k, n_runs)
    gap = m["min_gap_m"][:, i]
    g_lo, g_hi = _mean_ci(gap)
    vimp = m["impact_speed_mps"][hit, i]
    return {
        "n_runs": int(n_runs),
        "collision_probability": k / n_runs,
        "collision_probability_ci95_low": lo,
        "collision_probability_ci95_high": hi,
        "min_gap_m_mean": float(np.mean(gap)),
        "min_gap_m_ci95_low": g_lo,
        "min_gap_m_ci95_high": g_hi,
        "min_gap_m_p05": float(np.percentile(gap, 5)),
        "impact_speed_mps_mean": float(np.mean(vimp)) if k else float("nan"),
    }
