"""The latency budget: the critical warning delay of each follower (docs/model.md section 9).

:func:`latency_budget` finds, per follower, the largest warning delay d (counted from
the lead's detection of the danger) for which it still stops without collision, and
with a slip limit K the largest for which its peak slip (front and rear axles) also
stays at or below K.  It sets the delay directly: a delivery model of its own
(:class:`FixedDelays`, named :data:`BUDGET_SCHEME`, handed to
:func:`~v2xsafety.experiments.simulate_platoon` as the part itself and never registered,
so never a user-visible scheme) warns every follower of run b at exactly
``delays_s[b]``, so one batch evaluates many candidate delays at once.  The search is
a batched bisection: a grid of ``n_grid`` delays over [0, ``max_delay_s``], then grids
inside each follower's bracket (last safe, first unsafe), repeated until the bracket is
within ``tol_s``.

The controller acts on a warning at the step r = ceil(d / T_s) (Sec. 4), so the
outcome is a step function of d, constant on ((r - 1) T_s, r T_s]: the budget is
reported as r T_s, the largest delay of the last safe controller step, and every
candidate delay is such a step end.

:func:`~v2xsafety.analysis.exceedance.exceed_probability` then turns the budget into a
requirement on a scheme (:mod:`v2xsafety.analysis.exceedance`, importable from here as
well), and :func:`failure_by_cause` splits the failures by their cause.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.analysis.exceedance import (  # re-exported: the budget's requirement
    DEFAULT_SAMPLES,
    _delay_alone,
    clopper_pearson,
    closed_form_exceedance,
    exceed_probability,
    warning_schemes,
)
from v2xsafety.comm.models import DeliveryModel, delivery_model
from v2xsafety.comm.timing import reception_step
from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = [
    "BUDGET_SCHEME",
    "DEFAULT_GRID",
    "DEFAULT_SAMPLES",
    "DEFAULT_TOL_S",
    "FixedDelays",
    "FollowerBudget",
    "LatencyBudget",
    "budget_scenario",
    "check_budget_parts",
    "clopper_pearson",
    "closed_form_exceedance",
    "exceed_probability",
    "cause_stages",
    "failure_by_cause",
    "DEFAULT_CAUSE_RUNS",
    "latency_budget",
    "simulate_delays",
    "warning_schemes",
]

#: Name of the budget's own delivery model (handed to ``simulate_platoon`` as the model
#: itself; never registered, so no ``comm.scheme`` takes it).
BUDGET_SCHEME = "_budget-fixed-delay"
#: Candidate delays per batch (the first grid; refinements share one batch per iteration).
DEFAULT_GRID = 64
#: Default tolerance of the critical delay [s].
DEFAULT_TOL_S = 1e-3
_MAX_ITER = 60  # bisection iterations: each divides the bracket by about the grid size


@dataclass(frozen=True)
class FixedDelays(DeliveryModel):
    """Warns every follower of run b at exactly ``delays_s[b]`` [s] (the budget's probe).

    Attributes
    ----------
    delays_s : tuple of float
        Warning delay of run index 0, 1, ... [s], >= 0; the batch's runs must index it.
    """

    delays_s: tuple[float, ...] = ()

    def draw_warned(self, comm, seed, runs, n_followers, *, arrival_rate_hz, in_system):
        """``delays_s[run]`` for every follower, shape (n_runs, n_followers) [s]."""
        d = np.asarray(self.delays_s, dtype=float)[np.asarray(runs, dtype=np.int64)]
        return np.repeat(d[:, None], int(n_followers), axis=1)


def _probe(delays_s: np.ndarray) -> FixedDelays:
    """The probe of one batch: :class:`FixedDelays` named :data:`BUDGET_SCHEME`."""
    return FixedDelays(
        BUDGET_SCHEME,
        colour="tab:purple",
        description="latency budget probe: every follower warned at a set delay",
        delays_s=tuple(float(x) for x in delays_s),
    )


def check_budget_parts(scenario: Scenario) -> None:
    """Refuse a part of ``scenario`` the budget cannot analyse (issue 23).

    The budget simulates the scenario's own law, vehicles and lead program, and compares
    the delay of the scenario's delivery models with it, so every registered law, vehicle
    and delivery model is analysed as named.  It needs the warning to matter:

    * a law that responds to the road-side warning: one that runs only once informed
      (``acts_before_informed = False``), or declares the trigger (``uses_trigger``).  A
      sensor-based law without a response (ACC, CACC without a declared warning
      response) gives the same outcome at every delay: no budget to find.

    Raises
    ------
    InputError
        Naming the part and the analysis.
    """
    from v2xsafety.control.laws import get_law, warning_response_of

    law = get_law(scenario.controller.law)
    # deaf: runs on its sensors before it is informed and the warning changes nothing
    # (no trigger, or a declared response of "none", e.g. acc.warning_response = "none")
    if law.acts_before_informed and (not law.uses_trigger or warning_response_of(scenario) is None):
        raise InputError(
            f"controller.law = {law.name!r} cannot be analysed by budget: it does not respond "
            "to the road-side warning (a sensor-based law without a warning response), so "
            "its outcome is the same at every warning delay"
        )


def budget_scenario(scenario: Scenario) -> tuple[Scenario, list[str]]:
    """The scenario as the budget simulates it, and what was changed for it.

    The budget asks how late a received warning may be: the delay alone.  So the parts
    that decide *whether* it is received are set aside: ``comm.base_station_in_range =
    true``, ``comm.perfect_handover = true``, ``comm.loss_model = "none"`` and
    ``comm.penetration = 1`` (what they cost is reported apart, per cause, by
    :func:`exceed_probability`).  A lognormal reaction time (the drivers'
    fallback along the string, which still applies) is fixed at its median
    ``comm.reaction_time_s`` so that every candidate delay meets the same drivers; a
    ``danger.mode = "bernoulli"`` danger is scripted at ``danger.time_s``, since the
    delay is counted from the detection anyway.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario.

    Returns
    -------
    (Scenario, list of str)
        The scenario to simulate and one note per change (empty when none).
    """
    c, notes = scenario.comm, []
    comm = {}
    if not c.base_station_in_range:
        comm["base_station_in_range"] = True
        notes.append("comm.base_station_in_range set to true: the budget assumes a warning")
    if not c.perfect_handover:
        comm["perfect_handover"] = True
        notes.append("comm.perfect_handover set to true: the budget assumes a received warning")
    if c.loss_model != "none":
        comm["loss_model"] = "none"
        notes.append(
            f"comm.loss_model = {c.loss_model!r} set to 'none': the budget isolates the delay "
            "(the lost warnings' share of failures is reported per scheme)"
        )
    if c.penetration < 1.0:
        comm["penetration"] = 1.0
        notes.append(
            f"comm.penetration = {c.penetration:g} set to 1: the budget isolates the delay "
            "(the uninformed followers' share of failures is reported per scheme)"
        )
    if c.reaction_time_model == "lognormal":
        comm["reaction_time_model"] = "fixed"
        notes.append(
            f"comm.reaction_time_model = 'lognormal' fixed at its median "
            f"comm.reaction_time_s = {c.reaction_time_s:g} s for the drivers' fallback"
        )
    sc = scenario.replace(comm=c.replace(**comm)) if comm else scenario
    if sc.danger.mode != "scripted":
        sc = sc.replace(danger=sc.danger.replace(mode="scripted"))
        notes.append(
            f"danger.mode = {scenario.danger.mode!r} scripted at danger.time_s = "
            f"{sc.danger.time_s:g} s (the delay is counted from the detection)"
        )
    if sc.controller.noise_variance_m2ps4 > 0.0:
        notes.append(
            "controller.noise_variance_m2ps4 > 0: each candidate delay is one noisy run, so "
            "the outcome need not be monotone in the delay"
        )
    return sc, notes


def simulate_delays(scenario: Scenario, delays_s) -> dict[str, np.ndarray]:
    """Simulate ``scenario`` once per delay, every follower warned at that delay.

    Parameters
    ----------
    scenario : Scenario
        The scenario to simulate as given (see :func:`budget_scenario` for the one the
        budget uses); the probe delivers its warnings instead of ``comm.scheme``.
    delays_s : array_like of float, shape (K,)
        Warning delays from the lead's detection [s], finite, >= 0.

    Returns
    -------
    dict of str -> numpy.ndarray, shape (K, n_followers)
        ``collision`` (bool), ``min_gap_m`` (least bumper-to-bumper gap to the
        predecessor [m]) and ``peak_slip`` (max of front and rear peak slip, 0..1) of
        followers 1..n_followers, one row per delay.
    """
    from v2xsafety.experiments.platoon import simulate_platoon

    d = np.ascontiguousarray(delays_s, dtype=float).reshape(-1)
    if d.size == 0 or not (np.all(np.isfinite(d)) and np.all(d >= 0.0)):
        raise InputError("delays_s is out of range: allowed one or more finite delays >= 0 s")
    # the probe is handed in as the part itself: no registry, no lock, any thread
    res = simulate_platoon(scenario, scheme=_probe(d), n_runs=d.size, n_trace=0, warn=False)
    m = res.metrics
    slip = np.fmax(m["max_slip_front"][:, 1:], m["max_slip_rear"][:, 1:])
    return {
        "collision": m["collision"][:, 1:] > 0.5,
        "min_gap_m": np.array(m["min_gap_m"][:, 1:]),
        "peak_slip": slip,
    }


@dataclass
class FollowerBudget:
    """The latency budget of one follower under one criterion.

    Attributes
    ----------
    vehicle : int
        Follower index (1 = the first behind the lead).
    criterion : str
        ``"collision"`` (no collision) or ``"slip"`` (no collision and peak slip <= K).
    critical_delay_s : float or None
        Largest safe delay below the first unsafe scanned one [s]: r T_s of the last safe
        controller step r.  None when even a warning at the detection (delay 0) is unsafe,
        or when no scanned delay is unsafe (then see ``safe_up_to_s``).
    critical_step : int or None
        That controller step r.
    unsafe_from_s : float or None
        Every delay above this one, up to the first unsafe scanned step's end, is unsafe
        [s]; equals ``critical_delay_s`` once the bracket is one step wide.
    first_unsafe_s : float or None
        The first unsafe scanned delay [s] (a step end).
    bracket_s : float or None
        ``unsafe_from_s - critical_delay_s`` [s]: 0 at controller-step resolution, at most
        the tolerance otherwise.
    safe_up_to_s : float
        The largest scanned delay [s] when none was unsafe (else the critical delay).
    monotone : bool
        False when some scanned delay above an unsafe one is safe again.
    first_violation_s : tuple of float or None
        The first violating pair (unsafe d1, safe d2 > d1) [s].
    """

    vehicle: int
    criterion: str
    critical_delay_s: float | None
    critical_step: int | None
    unsafe_from_s: float | None
    first_unsafe_s: float | None
    bracket_s: float | None
    safe_up_to_s: float
    monotone: bool
    first_violation_s: tuple[float, float] | None


@dataclass
class LatencyBudget:
    """Result of :func:`latency_budget`.

    Attributes
    ----------
    scenario : Scenario
        The scenario as simulated (:func:`budget_scenario`).
    followers : list of FollowerBudget
        The no-collision budget of followers 1..n.
    slip : list of FollowerBudget or None
        The slip-limited budget of followers 1..n (with ``max_slip``).
    max_slip : float or None
        The slip limit K (0..1).
    tolerance_s, sample_time_s, max_delay_s : float
        Requested tolerance, controller step T_s and upper end of the scan [s].
    delays_s : numpy.ndarray, shape (K,)
        Every scanned delay, ascending [s].
    steps : numpy.ndarray of int64, shape (K,)
        Their controller steps r.
    collision, min_gap_m, peak_slip : numpy.ndarray, shape (K, n_followers)
        Outcome at each scanned delay (see :func:`simulate_delays`).
    batches : int
        Simulation batches used.
    notes : list of str
        What :func:`budget_scenario` changed, and anything else to know.
    """

    scenario: Any
    followers: list[FollowerBudget]
    slip: list[FollowerBudget] | None
    max_slip: float | None
    tolerance_s: float
    sample_time_s: float
    max_delay_s: float
    delays_s: np.ndarray
    steps: np.ndarray
    collision: np.ndarray
    min_gap_m: np.ndarray
    peak_slip: np.ndarray
    batches: int
    notes: list[str] = field(default_factory=list)

    def budgets_s(self, criterion: str = "collision") -> list[float | None]:
        """Critical delay of each follower [s] under ``criterion`` (None: see the rows)."""
        rows = self.followers if criterion == "collision" else self.slip
        if rows is None:
            raise InputError("no slip budget: pass max_slip to latency_budget")
        return [b.critical_delay_s for b in rows]

    def exceed_budgets_s(self, criterion: str = "collision") -> list[float | None]:
        """The delay each follower's exceedance is measured against [s].

        The critical delay; the largest scanned delay where none was unsafe (a safe
        delay, so the probability stays an upper bound); None where delay 0 is unsafe
        already (every delay exceeds it).
        """
        rows = self.followers if criterion == "collision" else self.slip
        if rows is None:
            raise InputError("no slip budget: pass max_slip to latency_budget")
        return [
            b.critical_delay_s if b.first_unsafe_s is not None else b.safe_up_to_s for b in rows
        ]


def _check_args(max_slip, tol_s, max_delay_s, n_grid, ts) -> None:
    if max_slip is not None and not (isinstance(max_slip, float | int) and 0.0 < max_slip < 1.0):
        raise InputError(
            f"max_slip = {max_slip!r} is out of range: allowed (0, 1) (the peak slip limit, "
            "front and rear axles)"
        )
    if not (isinstance(tol_s, float | int) and math.isfinite(tol_s) and tol_s > 0.0):
        raise InputError(
            f"tol_s = {tol_s!r} is out of range: allowed (0, inf) s (tolerance of the "
            "critical delay)"
        )
    if not (isinstance(max_delay_s, float | int) and math.isfinite(max_delay_s)):
        raise InputError(f"max_delay_s = {max_delay_s!r} is not a finite delay [s]")
    if not max_delay_s >= ts:
        raise InputError(
            f"max_delay_s = {max_delay_s!r} is out of range: allowed [controller.sample_time_s "
            f"= {ts!r}, inf) s (upper end of the scanned delays)"
        )
    if isinstance(n_grid, bool) or not isinstance(n_grid, int | np.integer) or n_grid < 4:
        raise InputError(f"n_grid = {n_grid!r} is out of range: allowed an integer >= 4")


def _unsafe(coll: np.ndarray, slip: np.ndarray, max_slip: float | None) -> np.ndarray:
    return ~_safe(coll, slip, max_slip)


def _safe(coll: np.ndarray, slip: np.ndarray, max_slip: float | None) -> np.ndarray:
    ok = ~coll
    if max_slip is not None:
        ok &= ~(slip > max_slip)  # a NaN slip (never above SLIP_MIN_SPEED) is no excess
    return ok


def _bracket(steps: np.ndarray, safe: np.ndarray) -> tuple[int | None, int | None]:
    """(last safe step before the first unsafe one, first unsafe step) on sorted steps."""
    bad = np.flatnonzero(~safe)
    if bad.size == 0:
        return int(steps[-1]), None
    i = int(bad[0])
    return (int(steps[i - 1]) if i > 0 else None), int(steps[i])


def _follower_budget(vehicle, criterion, steps, safe, ts) -> FollowerBudget:
    lo, hi = _bracket(steps, safe)
    bad = np.flatnonzero(~safe)
    monotone, violation = True, None
    if bad.size:
        later = np.flatnonzero(safe[bad[0] + 1 :])
        if later.size:
            monotone = False
            j = int(bad[0] + 1 + later[0])
            violation = (float(steps[bad[0]] * ts), float(steps[j] * ts))
    if hi is None:
        return FollowerBudget(
            vehicle, criterion, None, None, None, None, None, float(lo * ts), monotone, violation
        )
    crit = None if lo is None else float(lo * ts)
    unsafe_from = float((hi - 1) * ts)
    return FollowerBudget(
        vehicle,
        criterion,
        crit,
        lo,
        unsafe_from,
        float(hi * ts),
        None if lo is None else unsafe_from - crit,
        crit if crit is not None else 0.0,
        monotone,
        violation,
    )


class _Outcomes:
    """The outcomes of the delays simulated so far, by controller step (each step once)."""

    def __init__(self, sc: Scenario, ts: float, on_batch: Callable[[int], Any] | None):
        self.sc, self.ts, self.on_batch = sc, ts, on_batch
        self.done: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.batches = 0

    def evaluate(self, steps) -> None:
        """Simulate the steps not run yet, in one batch, warned at ``step * T_s``."""
        new = np.array(sorted({int(s) for s in steps} - self.done.keys()), dtype=np.int64)
        if new.size == 0:
            return
        out = simulate_delays(self.sc, new * self.ts)
        self.batches += 1
        if self.on_batch is not None:
            self.on_batch(int(new.size))
        for k, r in enumerate(new):
            self.done[int(r)] = (out["collision"][k], out["min_gap_m"][k], out["peak_slip"][k])

    def table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Steps (ascending) and their collision, min-gap and peak-slip rows."""
        steps = np.array(sorted(self.done), dtype=np.int64)
        coll = np.array([self.done[int(r)][0] for r in steps])
        gap = np.array([self.done[int(r)][1] for r in steps])
        slip = np.array([self.done[int(r)][2] for r in steps])
        return steps, coll, gap, slip


def _open_brackets(steps, coll, slip, criteria, n_f: int, ts: float, tol_s: float) -> list:
    """Each (criterion, follower) bracket (last safe, first unsafe) still wider than the
    tolerance, as (lo, hi) steps."""
    open_ = []
    for _, limit in criteria:
        ok = _safe(coll, slip, limit)
        for j in range(n_f):
            lo, hi = _bracket(steps, ok[:, j])
            if lo is not None and hi is not None and (hi - lo - 1) * ts > tol_s:
                open_.append((lo, hi))
    return open_


def _monotonicity_notes(rows: dict[str, list[FollowerBudget]]) -> list[str]:
    """One note per follower whose outcome is not monotone in the delay."""
    return [
        f"follower {b.vehicle}: the {name} outcome is not monotone in the delay "
        f"(unsafe at {b.first_violation_s[0]:.4g} s, safe again at "
        f"{b.first_violation_s[1]:.4g} s): the budget is the largest safe delay "
        "below the first unsafe one"
        for name, rr in rows.items()
        for b in rr
        if not b.monotone
    ]


def latency_budget(
    scenario: Scenario,
    *,
    max_slip: float | None = None,
    tol_s: float = DEFAULT_TOL_S,
    max_delay_s: float | None = None,
    n_grid: int = DEFAULT_GRID,
    on_batch: Callable[[int], Any] | None = None,
) -> LatencyBudget:
    """The critical warning delay of every follower, by batched bisection on the simulator.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario; simulated as :func:`budget_scenario` gives it, with
        every follower warned at the same candidate delay (the broadcast of V2I and
        SV2I).  The drivers' own reaction along the string (``comm.reaction_time_s``)
        still applies: a follower acts at min(delay, t_{m-1} + RT).
    max_slip : float, optional
        Peak slip limit K in (0, 1) (front and rear axles); adds the slip-limited
        budget.
    tol_s : float, optional
        Tolerance of the critical delay [s], > 0 (default 1 ms).  Below the controller
        step T_s the result is exact at step resolution.
    max_delay_s : float, optional
        Upper end of the scanned delays [s], >= T_s (default ``sim.horizon_s``).
    n_grid : int, optional
        Candidate delays of the first grid and of each iteration's refinement, >= 4
        (default 64); each iteration is one simulation batch.
    on_batch : callable, optional
        Called after each simulation batch with the number of delays it ran (a
        progress bar's ``update``).

    Returns
    -------
    LatencyBudget
        The budgets per follower, the scanned delays and their outcomes.

    Raises
    ------
    InputError
        An argument is out of range (the message names it and its range).
    """
    check_budget_parts(scenario)
    sc, notes = budget_scenario(scenario)
    ts = sc.controller.sample_time_s
    if max_delay_s is None:
        max_delay_s = sc.sim.horizon_s
    _check_args(max_slip, tol_s, max_delay_s, n_grid, ts)
    n_f = sc.platoon.n_vehicles - 1
    r_max = reception_step(float(max_delay_s), ts)
    outcomes = _Outcomes(sc, ts, on_batch)
    criteria = [("collision", None)] + ([("slip", max_slip)] if max_slip is not None else [])
    outcomes.evaluate(np.rint(np.linspace(0, r_max, n_grid)))
    for _ in range(_MAX_ITER):
        steps, coll, _, slip = outcomes.table()
        open_ = _open_brackets(steps, coll, slip, criteria, n_f, ts, tol_s)
        if not open_:
            break
        per = max(4, n_grid // len(open_))
        outcomes.evaluate(
            np.concatenate([np.rint(np.linspace(lo, hi, per + 2))[1:-1] for lo, hi in open_])
        )
    else:  # pragma: no cover - each iteration shrinks every open bracket
        notes.append(f"the bisection stopped after {_MAX_ITER} iterations")
    # a uniform look around the budgets: the figure's curve and the monotonicity check
    steps, coll, _, slip = outcomes.table()
    his = [
        _bracket(steps, _safe(coll, slip, limit)[:, j])[1]
        for _, limit in criteria
        for j in range(n_f)
    ]
    his = [h for h in his if h is not None]
    reach = min(r_max, 2 * max(his)) if his else r_max
    outcomes.evaluate(np.rint(np.linspace(0, max(reach, 1), n_grid)))
    steps, coll, gap, slip = outcomes.table()
    rows = {
        name: [
            _follower_budget(j + 1, name, steps, _safe(coll, slip, limit)[:, j], ts)
            for j in range(n_f)
        ]
        for name, limit in criteria
    }
    notes += _monotonicity_notes(rows)
    return LatencyBudget(
        scenario=sc,
        followers=rows["collision"],
        slip=rows.get("slip"),
        max_slip=None if max_slip is None else float(max_slip),
        tolerance_s=float(tol_s),
        sample_time_s=float(ts),
        max_delay_s=float(r_max * ts),
        delays_s=steps * ts,
        steps=steps,
        collision=coll,
        min_gap_m=gap,
        peak_slip=slip,
        batches=outcomes.batches,
        notes=notes,
    )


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
        comm=alone.comm.replace(
            loss_model=c.loss_model, perfect_handover=c.perfect_handover
        )
    )
    return [("delay", alone), ("lost", lost), ("uninformed", scenario)]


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
    from v2xsafety.experiments.platoon import simulate_platoon

    if isinstance(n_runs, bool) or not isinstance(n_runs, int | np.integer) or n_runs < 1:
        raise InputError(f"n_runs = {n_runs!r} is out of range: allowed an integer >= 1")
    check_budget_parts(scenario)
    name = delivery_model(scheme).name
    sc = scenario.replace(comm=scenario.comm.replace(scheme=name))
    if seed is not None:
        sc = sc.replace(sim=sc.sim.replace(seed=int(seed)))
    criteria = [("", None)] + ([("_slip", max_slip)] if max_slip is not None else [])
    rates: dict[str, list[np.ndarray]] = {suffix: [] for suffix, _ in criteria}
    last = None
    for _, stage in cause_stages(sc):
        if last is not None and stage == last[0]:
            for suffix, _ in criteria:
                rates[suffix].append(rates[suffix][-1])
            continue
        res = simulate_platoon(stage, n_runs=int(n_runs), n_trace=0, warn=False)
        m = res.metrics
        coll = m["collision"][:, 1:] > 0.5
        slip = np.fmax(m["max_slip_front"][:, 1:], m["max_slip_rear"][:, 1:])
        for suffix, limit in criteria:
            rates[suffix].append(_unsafe(coll, slip, limit))
        last = (stage,)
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
