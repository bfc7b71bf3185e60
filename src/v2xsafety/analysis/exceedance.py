"""What the latency budget asks of a scheme: the probability of exceeding it
(docs/model.md section 9).

:func:`exceed_probability` turns the budget (:mod:`v2xsafety.analysis.budget`) into a
requirement on a scheme: the probability that its warning delay exceeds the budget, in
closed form where the law is known (V2I's stationary M/M/1 sojourn, SV2I's uniform slice
latency, NC's fixed or truncated lognormal reaction time), else from draws of
:func:`~v2xsafety.comm.delivery.sample_delivery` with a Clopper-Pearson interval.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.comm.models import DeliveryModel, delivery_model, scheme_names
from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = [
    "DEFAULT_SAMPLES",
    "clopper_pearson",
    "closed_form_exceedance",
    "exceed_probability",
    "warning_schemes",
]

#: Default number of delay draws behind an empirical exceedance probability.
DEFAULT_SAMPLES = 100_000


def warning_schemes(comm=None) -> tuple[str, ...]:
    """Every registered scheme that delivers a warning (``has_warning``), in order; with
    ``comm`` (a CommParams), only those it configures (TRACE needs ``comm.trace_file``)."""
    return tuple(
        s
        for s in scheme_names()
        if delivery_model(s).has_warning and (comm is None or delivery_model(s).configured(comm))
    )


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Clopper-Pearson (exact binomial) interval of a probability from k of n.

    Parameters
    ----------
    k, n : int
        Successes and trials, 0 <= k <= n, n >= 1.
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper end, in [0, 1].
    """
    from scipy.special import betaincinv  # = scipy.stats.beta.ppf, bit for bit; lighter import

    if not (0 <= k <= n and n >= 1):
        raise InputError(f"k = {k!r}, n = {n!r} out of range: allowed 0 <= k <= n, n >= 1")
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, a / 2))
    hi = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1 - a / 2))
    return lo, hi


def _std_normal_cdf(z: float) -> float:
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


def _lognormal_tail(comm, b: float) -> float:
    """P(RT > b) of the lognormal RT truncated to [min, max] (redrawn, not clipped)."""
    lo, hi = comm.reaction_time_min_s, comm.reaction_time_max_s
    if b < lo:
        return 1.0
    if b >= hi:
        return 0.0
    med, s = comm.reaction_time_s, comm.reaction_time_log_sigma
    if med <= 0.0:
        return 0.0

    def cdf(t: float) -> float:
        return 0.0 if t <= 0.0 else _std_normal_cdf(math.log(t / med) / s)

    return max(cdf(hi) - cdf(b), 0.0) / (cdf(hi) - cdf(lo))


def _builtin(model: DeliveryModel, name: str) -> bool:
    """``model`` is the built-in ``name`` (not a plugin's replacement)."""
    return model.name == name and type(model).__module__ == f"v2xsafety.comm.models.{name.lower()}"


def closed_form_exceedance(
    scenario: Scenario, scheme: str, budgets_s: Sequence[float | None]
) -> list[float] | None:
    """P(the scheme's warning delay > budget) per follower, where the law is known.

    The laws (docs/model.md section 9): V2I with the stationary M/M/1 queue and a
    constant load, ``P(tau_ul + tau_q + tau_dl > b) = exp(-(mu - lambda)(b - tau_ul -
    tau_dl))`` for b at or above the legs, 1 below; SV2I, ``tau_ul + tau_dl + U[min,
    max]``: 1 below ``legs + min``, 0 from ``legs + max`` on, linear between; NC, the
    cumulative reaction time of follower m: m RT > b (0 or 1) when fixed, and for the
    first follower the lognormal RT truncated to [min, max]. Only with a base station in
    range and a perfect handover (otherwise a missed warning enters the law).

    Parameters
    ----------
    scenario : Scenario
        The validated scenario.
    scheme : str
        A registered scheme.
    budgets_s : sequence of float or None
        The delay b of each follower [s]; None: no delay is safe (probability 1).

    Returns
    -------
    list of float or None
        One probability per follower; None when the law is not known in closed form
        (a user's model, a traffic load, the slotted queue, a missed warning, the sum of
        lognormal reaction times).
    """
    model = delivery_model(scheme)
    c = scenario.comm
    legs = c.tau_ul_s + c.tau_dl_s
    if model.has_warning and not (c.base_station_in_range and c.perfect_handover):
        return None

    def each(tail) -> list[float]:
        return [1.0 if b is None else float(min(max(tail(m, b), 0.0), 1.0)) for m, b in budgets]

    budgets = list(enumerate(budgets_s, start=1))
    if _builtin(model, "V2I"):
        if c.queue_model != "stationary" or scenario.traffic.source != "constant":
            return None
        rate = c.service_rate_hz - c.arrival_rate_hz
        return each(lambda m, b: 1.0 if b < legs else math.exp(-rate * (b - legs)))
    if _builtin(model, "SV2I"):
        lo, hi = legs + c.slice_latency_min_s, legs + c.slice_latency_max_s

        def uniform_tail(m, b):
            if b < lo:
                return 1.0
            if b >= hi:
                return 0.0
            return (hi - b) / (hi - lo)

        return each(uniform_tail)
    if _builtin(model, "NC"):
        if c.reaction_time_model == "fixed":
            return each(lambda m, b: float(m * c.reaction_time_s > b))
        if len(budgets) == 1:
            return each(lambda m, b: _lognormal_tail(c, b))
    return None


def _delay_alone(scenario: Scenario) -> Scenario:
    """``scenario`` with the delay alone: every warning sent is received, by everyone."""
    c = scenario.comm
    return scenario.replace(
        comm=c.replace(
            loss_model="none", penetration=1.0, base_station_in_range=True, perfect_handover=True
        )
    )


def exceed_probability(
    scenario: Scenario,
    scheme: str,
    budgets_s: Sequence[float | None],
    *,
    n_samples: int = DEFAULT_SAMPLES,
    seed: int | None = None,
) -> dict[str, Any]:
    """P(the scheme's warning delay exceeds each follower's budget).

    ``p_exceed`` is about the delay alone, as the budget is: the delay of follower m is
    what the engine reports as its ``warning_delay_s`` with ``comm.loss_model = "none"``,
    ``comm.penetration = 1``, a base station in range and a perfect handover (the
    warning's reception; the driver's reaction for a scheme without a warning, NC).
    Closed form where :func:`closed_form_exceedance` knows the law; always also estimated
    from ``n_samples`` draws of :func:`~v2xsafety.comm.delivery.sample_delivery` (runs
    0..n-1; under a traffic load the load's), with a Clopper-Pearson 95 % interval, the
    check of a closed form.  With ``failure_budgets_s``, the probability of failure from
    each cause under the scenario as given (:func:`failure_causes`) from the same runs.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario (as the user gave it: its own loss, penetration, handover,
        range, RT law).
    scheme : str
        A registered scheme, any letter case.
    budgets_s : sequence of float or None
        The delay b of each follower [s] (None: no delay is safe).
    n_samples : int, optional
        Draws of the empirical estimate, >= 1 (default 100000).
    seed : int, optional
        Seed of the draws (default ``sim.seed``).

    Returns
    -------
    dict
        ``p_exceed`` (per follower), ``method`` (``"closed form"`` or ``"empirical"``),
        ``empirical`` (per follower), ``ci95`` (per follower, [lo, hi] of the empirical
        estimate), ``n_samples``, ``closed_form_agrees`` (per follower: the closed form
        lies in the 99.9 % Clopper-Pearson interval of the draws; None when empirical)
        and ``budget_s`` (the b used).
    """
    from v2xsafety.experiments.warning import warning_delivery

    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) or n_samples < 1:
        raise InputError(f"n_samples = {n_samples!r} is out of range: allowed an integer >= 1")
    model = delivery_model(scheme)
    given = scenario.replace(comm=scenario.comm.replace(scheme=model.name))
    if seed is not None:
        given = given.replace(sim=given.sim.replace(seed=int(seed)))
    sc = _delay_alone(given)
    n_f = sc.platoon.n_vehicles - 1
    budgets = list(budgets_s)
    if len(budgets) != n_f:
        raise InputError(f"budgets_s has {len(budgets)} entries: one per follower ({n_f}) needed")
    runs = np.arange(int(n_samples), dtype=np.int64)
    x = warning_delivery(sc, runs, n_f, model)[0].warning_delay_s
    emp, ci = _empirical_exceedance(x, budgets, int(n_samples))
    closed = closed_form_exceedance(sc, model.name, budgets)
    agree = None if closed is None else _closed_form_agrees(closed, emp, int(n_samples), model)
    out = {
        "p_exceed": closed if closed is not None else emp,
        "method": "closed form" if closed is not None else "empirical",
        "empirical": emp,
        "ci95": ci,
        "n_samples": int(n_samples),
        "closed_form_agrees": agree,
        "budget_s": budgets,
    }
    return out


def _empirical_exceedance(x: np.ndarray, budgets: list, n: int) -> tuple[list, list]:
    """Share of the ``n`` sampled delays ``x[:, m]`` above follower m's budget (all of
    them for None), with its Clopper-Pearson 95 % interval."""
    emp, ci = [], []
    for m, b in enumerate(budgets):
        k = n if b is None else int(np.count_nonzero(x[:, m] > b))
        emp.append(k / n)
        ci.append(list(clopper_pearson(k, n)))
    return emp, ci


def _closed_form_agrees(closed: list, emp: list, n: int, model) -> list[bool]:
    """Per follower: the closed form lies in the 99.9 % Clopper-Pearson interval of the
    ``n`` draws (a wide interval, so that a correct law rarely trips it); warns when not."""
    wide = [clopper_pearson(round(e * n), n, 0.999) for e in emp]
    agree = [lo - 1e-12 <= p <= hi + 1e-12 for p, (lo, hi) in zip(closed, wide, strict=True)]
    if not all(agree):
        warnings.warn(
            f"comm.scheme = {model.name!r}: the closed-form exceedance probability "
            f"{closed} lies outside the 99.9 % interval of {n} draws ({emp}): "
            "the model's law may have changed",
            stacklevel=3,
        )
    return agree
