"""What the failures of a scheme are owed to: the delay, lost warnings, uninformed followers.

:func:`failure_by_cause` runs the platoon in three stages on the same runs
(:func:`cause_stages`), each adding one cause to the previous; the first is what the
latency budget (:mod:`v2xsafety.analysis.budget`) predicts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.analysis.exceedance import _delay_alone, clopper_pearson
from v2xsafety.analysis.probe import check_budget_parts, is_unsafe
from v2xsafety.comm.models import delivery_model
from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = ["DEFAULT_CAUSE_RUNS", "cause_stages", "failure_by_cause"]


#: Default Monte Carlo runs behind :func:`failure_by_cause`.
DEFAULT_CAUSE_RUNS = 2000


def cause_stages(scenario: Scenario) -> list[tuple[str, Scenario]]:
    """The scenarios of :func:`failure_by_cause`: each adds one cause to the previous.

    ``delay`` (the delay alone: no loss, full penetration, a base station in range, a
    perfect handover), ``lost`` (plus the scenario's ``comm.loss_model`` and handover) and
    ``uninformed`` (plus its ``comm.penetration`` and ``comm.base_station_in_range``: the
    scenario as given).
    """
    c = scenario.comm
    alone = _delay_alone(scenario)
    lost = alone.replace(
        comm=alone.comm.replace(loss_model=c.loss_model, perfect_handover=c.perfect_handover)
    )
    return [("delay", alone), ("lost", lost), ("uninformed", scenario)]


def _stage_failures(sc: Scenario, n_runs: int, criteria) -> dict[str, list[np.ndarray]]:
    """Per criterion, the failed (run, follower) mask of each stage of :func:`cause_stages`
    (a stage equal to the previous one is not run again)."""
    from v2xsafety.experiments.platoon import simulate_platoon

    rates: dict[str, list[np.ndarray]] = {suffix: [] for suffix, _ in criteria}
    last = None
    for _, stage in cause_stages(sc):
        if last is not None and stage == last[0]:
            for suffix, _ in criteria:
                rates[suffix].append(rates[suffix][-1])
            continue
        res = simulate_platoon(stage, n_runs=n_runs, n_trace=0, warn=False)
        m = res.metrics
        coll = m["collision"][:, 1:] > 0.5
        slip = np.fmax(m["max_slip_front"][:, 1:], m["max_slip_rear"][:, 1:])
        for suffix, limit in criteria:
            rates[suffix].append(is_unsafe(coll, slip, limit))
        last = (stage,)
    return rates


def failure_by_cause(
    scenario: Scenario,
    scheme: str,
    *,
    n_runs: int = DEFAULT_CAUSE_RUNS,
    max_slip: float | None = None,
    seed: int | None = None,
) -> dict[str, Any]:
    """The probability that each follower fails under a scheme, split by cause (issue 24).

    Three Monte Carlo batches of the platoon on the same runs (common random numbers:
    every draw is keyed by seed, run and vehicle, so a run's delays are the same in all
    three), each adding one cause to the previous (:func:`cause_stages`):

    ``p_fail_delay``
        the failure rate with the delay alone, what the budget predicts
        (``p_exceed`` of :func:`exceed_probability` for a broadcast with a fixed reaction
        time; the scenario's own reaction-time law and danger are kept in every stage, so
        that the last one is the scenario as given);
    ``p_fail_lost``
        what the scenario's loss model and handover misses add (lost warnings);
    ``p_fail_uninformed``
        what its penetration and base-station coverage add (uninformed followers).

    They sum to ``p_fail``, the failure rate of the scenario as given.  An increment is a
    difference of two rates on the same runs and may be negative where a missing warning
    upstream spares a follower downstream.  A follower fails when it collides (with
    ``max_slip``, also when its peak slip exceeds K: the ``_slip`` keys).  When the
    scenario drops no warning (no loss, full penetration, in range, a perfect handover)
    only the first batch runs and the increments are 0.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario as the user gave it.
    scheme : str
        A registered scheme, any letter case.
    n_runs : int, optional
        Monte Carlo runs per batch, >= 1 (default 2000).
    max_slip : float, optional
        The slip limit K in (0, 1).
    seed : int, optional
        Seed of the runs (default ``sim.seed``).

    Returns
    -------
    dict
        ``p_fail``, ``p_fail_delay``, ``p_fail_lost``, ``p_fail_uninformed`` and
        ``ci95_fail`` (the Clopper-Pearson 95 % interval of ``p_fail``), per follower;
        with ``max_slip`` the same with ``_slip`` appended; ``n_runs``.
    """
    if isinstance(n_runs, bool) or not isinstance(n_runs, int | np.integer) or n_runs < 1:
        raise InputError(f"n_runs = {n_runs!r} is out of range: allowed an integer >= 1")
    check_budget_parts(scenario)
    name = delivery_model(scheme).name
    sc = scenario.replace(comm=scenario.comm.replace(scheme=name))
    if seed is not None:
        sc = sc.replace(sim=sc.sim.replace(seed=int(seed)))
    criteria = [("", None)] + ([("_slip", max_slip)] if max_slip is not None else [])
    rates = _stage_failures(sc, int(n_runs), criteria)
    out: dict[str, Any] = {"n_runs": int(n_runs)}
    n = int(n_runs)
    for suffix, _ in criteria:
        f0, f1, f2 = (np.count_nonzero(x, axis=0) / n for x in rates[suffix])
        out[f"p_fail{suffix}"] = [float(x) for x in f2]
        out[f"p_fail_delay{suffix}"] = [float(x) for x in f0]
        out[f"p_fail_lost{suffix}"] = [float(x) for x in f1 - f0]
        out[f"p_fail_uninformed{suffix}"] = [float(x) for x in f2 - f1]
        out[f"ci95_fail{suffix}"] = [
            list(clopper_pearson(int(k), n)) for k in np.count_nonzero(rates[suffix][2], axis=0)
        ]
    return out
