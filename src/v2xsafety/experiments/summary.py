"""Statistics of a batch of platoon runs, per follower, with 95 % intervals.

For every follower (vehicles 1..N-1) of a batch's per-run metrics (arrays of shape
(runs, vehicles), as in :attr:`~v2xsafety.experiments.result.PlatoonResult.metrics`; the
functions here take plain arrays and know no result type):

* ``p_collision`` = k / n, the share of the n runs in which the follower hit its
  predecessor, with the **Clopper-Pearson** (exact) 95 % interval
  ``[B(0.025; k, n-k+1), B(0.975; k+1, n-k)]`` (B the Beta quantile,
  :func:`scipy.stats.beta.ppf`), exact at the ends: ``[0, 1 - 0.025^(1/n)]`` at
  k = 0 and ``[0.025^(1/n), 1]`` at k = n.  Its coverage is at least 95 % for every p.
* ``impact_speed_mps`` (collided runs only) [m/s], ``min_gap_m`` [m], ``peak_slip``
  (the larger of the front and rear axle's peak braking slip) [-] and
  ``lateral_reserve`` (the smaller of the two axles' lateral reserve, eq. (1.13)) [-]:
  mean with a **Student-t** 95 % interval ``mean +- t(0.975; m-1) s / sqrt(m)`` over
  the m finite values (NaN for m < 2), and the 5th, 50th and 95th percentiles
  (:func:`numpy.percentile`, linear interpolation).  The t-interval is the
  large-sample interval of a mean; it is not exact for the skewed slip of few runs.

>>> from v2xsafety.experiments import case_scenario, simulate_platoon
>>> res = simulate_platoon(case_scenario("case2"), scheme="V2I", n_runs=200)  # doctest: +SKIP
>>> res.summary()[0].p_collision_ci95  # doctest: +SKIP
(0.0, 0.018...)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from v2xsafety.errors import InputError

__all__ = [
    "Distribution",
    "FollowerSummary",
    "clopper_pearson",
    "t_interval",
    "distribution",
    "summarize",
    "summarize_metrics",
    "SummaryAccumulator",
    "SUMMARY_METRICS",
    "format_summary",
    "fmt_p",
    "P_COLLISION_INTERVAL",
    "MEAN_INTERVAL",
]

#: How ``p_collision_ci95`` is computed (stated in every JSON summary).
P_COLLISION_INTERVAL = "Clopper-Pearson exact 95 %"
#: How the ``ci95`` of a mean is computed.
MEAN_INTERVAL = "Student-t 95 % on the mean"


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson (exact) interval of a binomial proportion k / n.

    Parameters
    ----------
    k : int
        Successes (here: runs with a collision), 0 <= k <= n.
    n : int
        Trials (runs), n >= 1.
    level : float
        Confidence level in (0, 1), default 0.95.

    Returns
    -------
    (float, float)
        Lower and upper end; ``(0, 1 - (a/2)^(1/n))`` at k = 0 and
        ``((a/2)^(1/n), 1)`` at k = n, a = 1 - level.
    """
    from scipy.special import betaincinv  # = scipy.stats.beta.ppf, bit for bit; lighter import

    k, n = int(k), int(n)
    if n < 1:
        raise InputError(f"n_runs = {n} is out of range: allowed [1, inf)")
    if not 0 <= k <= n:
        raise InputError(f"collisions = {k} is out of range: allowed [0, n_runs = {n}]")
    if not 0.0 < level < 1.0:
        raise InputError(f"level = {level!r} is out of range: allowed (0, 1)")
    a = 0.5 * (1.0 - level)
    lo = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, a))
    hi = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1.0 - a))
    if k == 0:
        hi = 1.0 - a ** (1.0 / n)
    if k == n:
        lo = a ** (1.0 / n)
    return lo, hi


def t_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Student-t interval of the mean of ``x`` (finite values); (nan, nan) below 2 values."""
    from scipy.special import stdtrit  # = scipy.stats.t.ppf, bit for bit; lighter import

    x = np.asarray(x, dtype=float)
    m = x.size
    if m < 2:
        return float("nan"), float("nan")
    mean = float(np.mean(x))
    half = float(stdtrit(m - 1, 0.5 + 0.5 * level)) * float(np.std(x, ddof=1)) / np.sqrt(m)
    return float(mean - half), float(mean + half)


@dataclass(frozen=True)
class Distribution:
    """Mean, its 95 % t-interval and percentiles of one metric over the runs that have it.

    Attributes
    ----------
    n : int
        Runs with a finite value.
    mean : float
        Mean (NaN when n = 0), in the metric's unit.
    ci95 : (float, float)
        Student-t 95 % interval of the mean (NaN when n < 2).
    p05, p50, p95 : float
        5th, 50th and 95th percentiles (NaN when n = 0).
    """

    n: int
    mean: float
    ci95: tuple[float, float]
    p05: float
    p50: float
    p95: float

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ci95"] = list(self.ci95)
        return d


def distribution(x: np.ndarray) -> Distribution:
    """:class:`Distribution` of the finite values of ``x``."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        nan = float("nan")
        return Distribution(0, nan, (nan, nan), nan, nan, nan)
    p05, p50, p95 = (float(v) for v in np.percentile(x, [5, 50, 95]))
    return Distribution(int(x.size), float(np.mean(x)), t_interval(x), p05, p50, p95)


@dataclass(frozen=True)
class FollowerSummary:
    """Statistics of one follower over the runs of a batch (see the module doc).

    Attributes
    ----------
    vehicle : int
        Follower index (1 = the first behind the lead).
    n_runs : int
        Runs n.
    n_collisions : int
        Runs k in which it hit its predecessor.
    p_collision : float
        k / n.
    p_collision_ci95 : (float, float)
        Clopper-Pearson 95 % interval of the collision probability.
    impact_speed_mps : Distribution
        Relative speed at contact [m/s], over the collided runs only.
    min_gap_m : Distribution
        Least bumper-to-bumper gap to the predecessor [m].
    peak_slip : Distribution
        Peak braking slip, the larger of front and rear [-].
    lateral_reserve : Distribution
        Share of the cornering force left, the smaller of front and rear [-].
    """

    vehicle: int
    n_runs: int
    n_collisions: int
    p_collision: float
    p_collision_ci95: tuple[float, float]
    impact_speed_mps: Distribution
    min_gap_m: Distribution
    peak_slip: Distribution
    lateral_reserve: Distribution

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready: tuples as lists, statistics as nested dicts)."""
        return {
            "vehicle": self.vehicle,
            "n_runs": self.n_runs,
            "n_collisions": self.n_collisions,
            "p_collision": self.p_collision,
            "p_collision_ci95": list(self.p_collision_ci95),
            "impact_speed_mps": self.impact_speed_mps.to_dict(),
            "min_gap_m": self.min_gap_m.to_dict(),
            "peak_slip": self.peak_slip.to_dict(),
            "lateral_reserve": self.lateral_reserve.to_dict(),
        }


def summarize_metrics(metrics: dict[str, np.ndarray], vehicle: int) -> FollowerSummary:
    """:class:`FollowerSummary` of column ``vehicle`` of ``metrics`` (arrays (B, N))."""
    m = {k: np.asarray(v)[:, vehicle] for k, v in metrics.items()}
    coll = m["collision"] > 0
    n, k = int(coll.size), int(np.count_nonzero(coll))
    return FollowerSummary(
        vehicle=int(vehicle),
        n_runs=n,
        n_collisions=k,
        p_collision=k / n,
        p_collision_ci95=clopper_pearson(k, n),
        impact_speed_mps=distribution(m["impact_speed_mps"][coll]),
        min_gap_m=distribution(m["min_gap_m"]),
        peak_slip=distribution(np.maximum(m["max_slip_front"], m["max_slip_rear"])),
        lateral_reserve=distribution(
            np.minimum(m["lateral_reserve_front"], m["lateral_reserve_rear"])
        ),
    )


def summarize(metrics: Mapping[str, np.ndarray] | Any) -> tuple[FollowerSummary, ...]:
    """One :class:`FollowerSummary` per follower (vehicles 1..N-1), in order.

    ``metrics``: name -> (B, N) array (:data:`SUMMARY_METRICS` at least), or any object
    with such a ``metrics`` attribute (a ``PlatoonResult``).
    """
    m = metrics if isinstance(metrics, Mapping) else metrics.metrics
    n = np.asarray(m["collision"]).shape[1]
    return tuple(summarize_metrics(m, v) for v in range(1, n))


#: The per-run metrics a :class:`FollowerSummary` is computed from.
SUMMARY_METRICS = (
    "collision",
    "impact_speed_mps",
    "min_gap_m",
    "max_slip_front",
    "max_slip_rear",
    "lateral_reserve_front",
    "lateral_reserve_rear",
)


class SummaryAccumulator:
    """The per-follower summary of runs that arrive chunk by chunk.

    Keeps only the compact (B, N) arrays of :data:`SUMMARY_METRICS` of each chunk (56 B
    per run and vehicle), not the per-run rows; :meth:`summaries` gives the same values
    as :func:`summarize` of the concatenated result (the percentiles need every value).
    """

    def __init__(self) -> None:
        self._parts: list[dict[str, np.ndarray]] = []

    def add(self, metrics: dict[str, np.ndarray]) -> None:
        """Add one chunk's ``metrics`` (name -> (B, N) array)."""
        # copies: a view would keep the chunk's whole kernel output alive (every statistic
        # is taken on a fresh array, so the copy's layout changes no value)
        self._parts.append({m: np.ascontiguousarray(metrics[m]) for m in SUMMARY_METRICS})

    def metrics(self) -> dict[str, np.ndarray]:
        """The kept metrics of every chunk, in run order."""
        if len(self._parts) == 1:
            return dict(self._parts[0])
        return {m: np.concatenate([p[m] for p in self._parts]) for m in SUMMARY_METRICS}

    def summaries(self) -> tuple[FollowerSummary, ...]:
        """One :class:`FollowerSummary` per follower (vehicles 1..N-1), in order."""
        m = self.metrics()
        n = m["collision"].shape[1]
        return tuple(summarize_metrics(m, v) for v in range(1, n))


def fmt_p(p: float) -> str:
    """A probability for a table: 4 decimals, or 3 significant digits below 1e-3."""
    return f"{p:.4f}" if p == 0 or p >= 1e-3 else f"{p:.2e}"


def format_summary(summaries: tuple[FollowerSummary, ...]) -> str:
    """The summary table printed by ``v2xsafety run``: one line per follower."""
    head = (
        f"{'veh':>3} {'runs':>7} {'coll':>6} {'P(coll) [95 % CI]':>28}  "
        f"{'impact m/s':>10} {'min gap m [95 % CI]':>22} {'p05':>6}  "
        f"{'slip %':>6} {'p95':>6}  {'lat %':>5} {'p05':>5}"
    )
    lines = [head, "-" * len(head)]
    for s in summaries:
        lo, hi = s.p_collision_ci95
        p = f"{fmt_p(s.p_collision)} [{fmt_p(lo)}, {fmt_p(hi)}]"
        g = s.min_gap_m
        gap = f"{g.mean:.2f} [{g.ci95[0]:.2f}, {g.ci95[1]:.2f}]"
        imp = s.impact_speed_mps.mean
        lines.append(
            f"{s.vehicle:>3} {s.n_runs:>7} {s.n_collisions:>6} {p:>28}  "
            f"{'-' if not np.isfinite(imp) else f'{imp:.2f}':>10} {gap:>22} {g.p05:6.2f}  "
            f"{100 * s.peak_slip.mean:6.1f} {100 * s.peak_slip.p95:6.1f}  "
            f"{100 * s.lateral_reserve.mean:5.0f} {100 * s.lateral_reserve.p05:5.0f}"
        )
    lines.append(
        "P(coll): Clopper-Pearson exact 95 % interval; impact: mean relative speed of the "
        "collided runs; min gap: mean with Student-t 95 % interval, p05; slip: peak of "
        "front/rear, mean and p95; lat: lateral grip left on the weaker axle, mean and p05"
    )
    return "\n".join(lines)
