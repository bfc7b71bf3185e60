"""Rare collisions: plain Monte Carlo or importance sampling of the V2I warning delay.

A collision of a V2I platoon at normal load needs the warning to wait long in the
base station's queue, an event far rarer than 1e-4 at lambda = 80/s, mu = 100/s:
plain Monte Carlo then sees 0 of n and can only bound p by ``1 - 0.025^(1/n)``.
:func:`estimate_collision_probability` with ``estimator="importance"`` draws the
queue sojourn tau_q from an exponentially tilted proposal instead and weights every
run by the likelihood ratio (docs/model.md, "Rare events: importance sampling of the
warning delay"):

* model: stationary M/M/1, tau_q ~ f = Exp(r), r = mu - lambda [1/s];
* proposal: tau_q ~ g = Exp(theta), theta < r (longer delays more often), drawn by
  inversion of counter 0 of key(seed, run, SENDER, STREAM_IMPORTANCE);
* weight: ``w = f(tau_q) / g(tau_q) = (r / theta) exp(-(r - theta) tau_q)``;
* estimate: ``p = mean(w 1[collision])``, standard error ``s(w 1[collision]) / sqrt(n)``,
  95 % interval ``p +- 1.96 se`` (normal, clipped to [0, 1]) and the effective sample
  size ``ESS = (sum w)^2 / sum w^2``;
* proposal rate: the critical delay c (the least tau_q at which a follower collides)
  is found by a two-stage grid scan of pilot runs with given delays, and theta is the
  rate that minimises the variance of the estimator of ``P(tau_q > c)`` among the
  exponentials, ``theta* = ((r c + 1) - sqrt(r^2 c^2 + 1)) / c`` (``theta* = r``, plain
  Monte Carlo, at c = 0).

The engine runs with the drawn delays through the internal delivery model
:mod:`v2xsafety.comm.models.given`; the radio legs, the reaction times, the handover
and the range are those of V2I.  Everything is a pure function of the seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from v2xsafety.errors import InputError
from v2xsafety.experiments.platoon import PlatoonResult, simulate_platoon
from v2xsafety.experiments.summary import clopper_pearson
from v2xsafety.rng import STREAM_IMPORTANCE, uniforms
from v2xsafety.scenario.schema import Scenario

__all__ = [
    "CollisionEstimate",
    "estimate_collision_probability",
    "critical_delay",
    "tilted_rate",
    "proposal_delays",
    "likelihood_ratio",
    "weighted_estimate",
    "ESTIMATORS",
    "IS_NOTE",
    "format_estimate",
    "PILOT_FIRST_RUN",
    "N_PILOT",
]

ESTIMATORS = ("mc", "importance")
#: Run indices of the pilot scan start here: apart from any run of the estimate itself.
PILOT_FIRST_RUN = 1 << 60
#: Grid points per stage of the critical-delay scan (two stages: 2 * N_PILOT pilot runs).
N_PILOT = 64
Z95 = 1.959963984540054  # standard normal 97.5 % quantile
#: Why an importance-sampling summary has no distributions of the other metrics.
IS_NOTE = (
    "runs drawn from the proposal, not the model: their gaps, slips and impact speeds are "
    "not a sample of the scheme, so only P(collision) is summarised; each run's weight is "
    "its likelihood ratio"
)


def tilted_rate(rate_hz: float, critical_s: float) -> float:
    """Rate of the exponential proposal that minimises the variance for ``P(tau > c)``.

    For tau ~ Exp(r) and the proposal Exp(theta), the second moment of the weighted
    indicator is ``E_g[w^2 1[tau > c]] = r^2 exp(-(2r - theta) c) / (theta (2r - theta))``;
    its minimum over theta in (0, 2r) is at the root of
    ``c theta^2 - 2 (r c + 1) theta + 2 r = 0`` below r.

    Parameters
    ----------
    rate_hz : float
        r, the model's rate [1/s], > 0.
    critical_s : float
        c, the critical delay [s], >= 0.

    Returns
    -------
    float
        ``theta* = ((r c + 1) - sqrt(r^2 c^2 + 1)) / c`` [1/s] (about 1/c for r c >> 1);
        r at c = 0.
    """
    r, c = float(rate_hz), float(critical_s)
    if not r > 0.0:
        raise InputError(f"rate_hz = {r!r} is out of range: allowed (0, inf) 1/s")
    if not c >= 0.0:
        raise InputError(f"critical_s = {c!r} is out of range: allowed [0, inf) s")
    rc = r * c
    if rc < 1e-8:
        return r
    # (rc + 1) - sqrt(rc^2 + 1) = 2 rc / ((rc + 1) + sqrt(rc^2 + 1)): no cancellation
    return float(2.0 * r / ((rc + 1.0) + np.sqrt(rc * rc + 1.0)))


def proposal_delays(seed: int, runs: np.ndarray, theta_hz: float) -> np.ndarray:
    """tau_q ~ Exp(theta) per run [s]: ``-log(U) / theta``, U the counter-0 uniform of
    key(seed, run, SENDER = 0, STREAM_IMPORTANCE)."""
    from v2xsafety.comm.queueing import SENDER

    u = uniforms(seed, np.asarray(runs, dtype=np.int64), SENDER, STREAM_IMPORTANCE)
    return -np.log(u) / float(theta_hz)


def likelihood_ratio(tau_s: np.ndarray, rate_hz: float, theta_hz: float) -> np.ndarray:
    """``w = f(tau)/g(tau) = (r/theta) exp(-(r - theta) tau)`` of Exp(r) against Exp(theta)."""
    r, th = float(rate_hz), float(theta_hz)
    return (r / th) * np.exp(-(r - th) * np.asarray(tau_s, dtype=float))


def weighted_estimate(
    weights: np.ndarray, hits: np.ndarray
) -> tuple[float, float, tuple[float, float], float]:
    """The importance-sampling estimate of P(hit) and its spread.

    Returns
    -------
    (p, se, (low, high), ess)
        ``p = mean(w h)``; ``se = std(w h, ddof=1) / sqrt(n)``; the normal 95 % interval
        ``p +- 1.96 se`` clipped to [0, 1]; ``ess = (sum w)^2 / sum w^2``.
    """
    w = np.asarray(weights, dtype=float)
    y = w * np.asarray(hits, dtype=bool)
    n = y.size
    if n < 2:
        raise InputError(f"n_runs = {n} is out of range: allowed [2, inf) for importance")
    p = float(np.mean(y))
    se = float(np.std(y, ddof=1) / np.sqrt(n))
    ess = float(np.sum(w) ** 2 / np.sum(w * w))
    return p, se, (max(0.0, p - Z95 * se), min(1.0, p + Z95 * se)), ess


@dataclass(frozen=True)
class CollisionEstimate:
    """P(collision) per follower from :func:`estimate_collision_probability`.

    Attributes
    ----------
    estimator : {"mc", "importance"}
        Plain Monte Carlo or importance sampling of tau_q.
    scheme : str
        The delivery scheme.
    n_runs : int
        Runs of the estimate (the pilot scan's runs not counted: ``n_pilot_runs``).
    vehicles : tuple of int
        Followers 1..N-1.
    n_collisions : tuple of int
        Runs with a collision, per follower (under importance: drawn from the proposal).
    p_collision, p_collision_se : tuple of float
        Estimate and its standard error, per follower.
    p_collision_ci95 : tuple of (float, float)
        95 % interval per follower: Clopper-Pearson (mc) or normal on the weighted mean
        (importance).
    ess : float
        Effective sample size ``(sum w)^2 / sum w^2`` (= n_runs under mc).
    proposal : dict
        Under importance: ``model_rate_hz`` (r = mu - lambda), ``proposal_rate_hz``
        (theta), ``critical_delay_s`` (c, from the scan or None when theta was given),
        ``n_pilot_runs``.  Empty under mc.
    result : PlatoonResult
        The simulated runs (under importance with the proposal's delays).
    weights : numpy.ndarray, shape (n_runs,)
        Likelihood ratio of every run (ones under mc).
    """

    estimator: str
    scheme: str
    n_runs: int
    vehicles: tuple[int, ...]
    n_collisions: tuple[int, ...]
    p_collision: tuple[float, ...]
    p_collision_se: tuple[float, ...]
    p_collision_ci95: tuple[tuple[float, float], ...]
    ess: float
    proposal: dict[str, Any] = field(default_factory=dict)
    result: PlatoonResult | None = field(default=None, repr=False)
    weights: np.ndarray | None = field(default=None, repr=False)

    @property
    def interval(self) -> str:
        """How ``p_collision_ci95`` is computed."""
        if self.estimator == "mc":
            return "Clopper-Pearson exact 95 %"
        return "normal 95 % on the weighted mean (importance sampling)"

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready), one entry per follower under ``vehicles``."""
        return {
            "estimator": self.estimator,
            "scheme": self.scheme,
            "n_runs": self.n_runs,
            "p_collision_interval": self.interval,
            "ess": self.ess,
            "proposal": dict(self.proposal),
            "vehicles": [
                {
                    "vehicle": v,
                    "n_runs": self.n_runs,
                    "n_collisions": self.n_collisions[j],
                    "p_collision": self.p_collision[j],
                    "p_collision_se": self.p_collision_se[j],
                    "p_collision_ci95": list(self.p_collision_ci95[j]),
                }
                for j, v in enumerate(self.vehicles)
            ],
        }


def _check_importance(sc: Scenario) -> float:
    """r = mu - lambda of a scenario importance sampling supports [1/s]."""
    from v2xsafety.comm.models import delivery_model
    from v2xsafety.comm.models.v2i import QueueDelivery

    c = sc.comm
    if not isinstance(delivery_model(c.scheme), QueueDelivery):
        raise InputError(
            f"comm.scheme = {c.scheme!r} is not allowed with estimator = 'importance': "
            "V2I only (its M/M/1 queue sojourn is the tilted delay)"
        )
    if c.queue_model != "stationary":
        raise InputError(
            f"comm.queue_model = {c.queue_model!r} is not allowed with estimator = "
            "'importance': 'stationary' only (tau_q ~ Exp(mu - lambda))"
        )
    if sc.traffic.source != "constant":
        raise InputError(
            f"traffic.source = {sc.traffic.source!r} is not allowed with estimator = "
            "'importance': 'constant' only (one arrival rate, comm.arrival_rate_hz)"
        )
    return c.service_rate_hz - c.arrival_rate_hz


def _run_given(sc: Scenario, runs: np.ndarray, tau_q: np.ndarray, n_trace: int) -> PlatoonResult:
    """Simulate ``runs`` with the warning received at tau_ul + tau_q + tau_dl."""
    from v2xsafety.comm.models.given import given_delivery

    legs = sc.comm.tau_ul_s + sc.comm.tau_dl_s
    n_f = sc.platoon.n_vehicles - 1
    warned = np.repeat((legs + tau_q)[:, None], n_f, axis=1)  # one broadcast for all
    with given_delivery(runs, warned) as name:
        res = simulate_platoon(
            sc, scheme=name, n_runs=runs.size, first_run=int(runs[0]), n_trace=n_trace,
            warn=False,
        )
    return dataclasses.replace(res, scenario=sc)


def critical_delay(scenario: Scenario, *, n_grid: int = N_PILOT) -> float:
    """The least queue sojourn tau_q at which a follower collides [s], by a grid scan.

    Stage 1 runs ``n_grid`` pilot runs (run indices from :data:`PILOT_FIRST_RUN`) with
    tau_q on an even grid over [0, sim.horizon_s]; stage 2 refines the cell before the
    first colliding point with ``n_grid`` more.  Assumes the collision is monotone in
    tau_q (a later warning never helps); with random reaction times or noise the answer
    is that of the pilot runs' draws, and it only steers the proposal (the estimate
    stays unbiased whatever c is).

    Returns
    -------
    float
        c [s]; 0 when a collision happens even at tau_q = 0, ``sim.horizon_s`` when
        none happens on the grid.
    """
    sc = scenario
    lo, hi = 0.0, float(sc.sim.horizon_s)
    runs = PILOT_FIRST_RUN + np.arange(n_grid, dtype=np.int64)
    grid = np.linspace(lo, hi, n_grid)
    for stage in range(2):
        res = _run_given(sc, runs + stage * n_grid, grid, 0)
        hit = np.any(res.metrics["collision"][:, 1:] > 0, axis=1)
        if not hit.any():
            return hi if stage == 0 else float(grid[-1])
        j = int(np.argmax(hit))
        if j == 0:
            return float(grid[0])
        grid = np.linspace(grid[j - 1], grid[j], n_grid)
    return float(grid[int(np.argmax(hit))])


def estimate_collision_probability(
    scenario: Scenario,
    scheme: str | None = None,
    n_runs: int = 1000,
    estimator: str = "mc",
    *,
    first_run: int = 0,
    proposal_rate_hz: float | None = None,
    n_trace: int = 0,
) -> CollisionEstimate:
    """P(collision) of every follower, by plain Monte Carlo or importance sampling.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario; ``sim.seed`` seeds every draw.
    scheme : str, optional
        Overrides ``comm.scheme``.  ``estimator = "importance"`` needs V2I with
        ``comm.queue_model = "stationary"`` and ``traffic.source = "constant"``.
    n_runs : int
        Runs of the estimate, >= 2 under importance (the pilot scan adds
        ``2 * N_PILOT`` runs when ``proposal_rate_hz`` is not given).
    estimator : {"mc", "importance"}
        ``"mc"``: share of colliding runs, Clopper-Pearson 95 % interval.
        ``"importance"``: tau_q from the tilted proposal Exp(theta), weighted mean with
        a normal 95 % interval (see the module doc).
    first_run : int
        Index of the first run.
    proposal_rate_hz : float, optional
        theta [1/s], in (0, 2 (mu - lambda)) (finite variance); default
        :func:`tilted_rate` at the scanned :func:`critical_delay`.
    n_trace : int
        Traces kept of the first runs.

    Returns
    -------
    CollisionEstimate
    """
    if estimator not in ESTIMATORS:
        raise InputError(
            f"estimator = {estimator!r} is not allowed: choose one of {', '.join(ESTIMATORS)}"
        )
    if scheme is not None:
        from v2xsafety.comm.models import delivery_model

        name = delivery_model(str(scheme)).name
        scenario = scenario.replace(comm=scenario.comm.replace(scheme=name))
    sc = scenario
    if isinstance(n_runs, bool) or not isinstance(n_runs, int | np.integer) or n_runs < 1:
        raise InputError(f"n_runs = {n_runs!r} is out of range: allowed [1, inf)")
    n_runs = int(n_runs)
    if estimator == "mc":
        res = simulate_platoon(sc, n_runs=n_runs, first_run=first_run, n_trace=n_trace)
        hits = res.metrics["collision"][:, 1:] > 0
        k = [int(v) for v in np.count_nonzero(hits, axis=0)]
        p = [kk / n_runs for kk in k]
        return CollisionEstimate(
            estimator="mc", scheme=sc.comm.scheme, n_runs=n_runs,
            vehicles=tuple(range(1, hits.shape[1] + 1)), n_collisions=tuple(k),
            p_collision=tuple(p),
            p_collision_se=tuple(float(np.sqrt(q * (1.0 - q) / n_runs)) for q in p),
            p_collision_ci95=tuple(clopper_pearson(kk, n_runs) for kk in k),
            ess=float(n_runs), proposal={}, result=res, weights=np.ones(n_runs),
        )  # fmt: skip
    r = _check_importance(sc)
    if n_runs < 2:
        raise InputError(f"n_runs = {n_runs} is out of range: allowed [2, inf) for importance")
    if first_run < 0 or first_run + n_runs > PILOT_FIRST_RUN:
        raise InputError(
            f"first_run = {first_run} is out of range: allowed [0, 2^60 - n_runs] (the pilot "
            "scan's runs start at 2^60)"
        )
    crit: float | None = None
    n_pilot = 0
    if proposal_rate_hz is None:
        crit = critical_delay(sc)
        n_pilot = 2 * N_PILOT
        theta = float(tilted_rate(r, crit))
    else:
        theta = float(proposal_rate_hz)
        if not 0.0 < theta < 2.0 * r:
            raise InputError(
                f"proposal_rate_hz = {proposal_rate_hz!r} is out of range: allowed "
                f"(0, 2 (comm.service_rate_hz - comm.arrival_rate_hz) = {2 * r:g}) 1/s "
                "(finite variance)"
            )
    runs = first_run + np.arange(n_runs, dtype=np.int64)
    tau = proposal_delays(sc.sim.seed, runs, theta)
    w = likelihood_ratio(tau, r, theta)
    res = _run_given(sc, runs, tau, n_trace)
    hits = res.metrics["collision"][:, 1:] > 0
    est = [weighted_estimate(w, hits[:, j]) for j in range(hits.shape[1])]
    return CollisionEstimate(
        estimator="importance", scheme=sc.comm.scheme, n_runs=n_runs,
        vehicles=tuple(range(1, hits.shape[1] + 1)),
        n_collisions=tuple(int(v) for v in np.count_nonzero(hits, axis=0)),
        p_collision=tuple(e[0] for e in est), p_collision_se=tuple(e[1] for e in est),
        p_collision_ci95=tuple(e[2] for e in est), ess=est[0][3],
        proposal={
            "model_rate_hz": r, "proposal_rate_hz": theta, "critical_delay_s": crit,
            "n_pilot_runs": n_pilot,
        },
        result=res, weights=w,
    )  # fmt: skip


def _fmt(p: float) -> str:
    return f"{p:.4f}" if p == 0 or p >= 1e-3 else f"{p:.3e}"


def format_estimate(est: CollisionEstimate, name: str = "") -> str:
    """The estimate as text: a header line, one line per follower, the interval's kind."""
    head = f"{name} [{est.scheme}], {est.n_runs} runs, estimator {est.estimator}"
    lines = [head]
    pr = est.proposal
    if est.estimator == "importance":
        crit = pr.get("critical_delay_s")
        lines.append(
            f"tau_q ~ Exp({pr['proposal_rate_hz']:.4g} /s) instead of the model's "
            f"Exp(mu - lambda = {pr['model_rate_hz']:.4g} /s)"
            + (f", centred on the critical delay {crit:.3f} s (scan of "
               f"{pr['n_pilot_runs']} pilot runs)" if crit is not None else "")
            + f"; effective sample size {est.ess:.0f}"
        )  # fmt: skip
    lines.append(f"{'veh':>3} {'hits':>7} {'P(coll)':>10} {'se':>10} {'95 % CI':>25}")
    for j, v in enumerate(est.vehicles):
        lo, hi = est.p_collision_ci95[j]
        lines.append(
            f"{v:>3} {est.n_collisions[j]:>7} {_fmt(est.p_collision[j]):>10} "
            f"{_fmt(est.p_collision_se[j]):>10} {'[' + _fmt(lo) + ', ' + _fmt(hi) + ']':>25}"
        )
    lines.append(
        f"P(coll): {est.interval}"
        + ("; hits: runs with a collision under the proposal" if est.estimator != "mc" else "")
    )
    return "\n".join(lines)
