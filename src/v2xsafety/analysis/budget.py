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

The probe (:func:`budget_scenario`, :class:`FixedDelays`, :func:`simulate_delays`) lives
in :mod:`v2xsafety.analysis.probe`, the causes in :mod:`v2xsafety.analysis.causes`; both
are importable from here as well.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.analysis.causes import (  # re-exported: the failures split by cause
    DEFAULT_CAUSE_RUNS,
    cause_stages,
    failure_by_cause,
)
from v2xsafety.analysis.exceedance import (  # re-exported: the budget's requirement
    DEFAULT_SAMPLES,
    clopper_pearson,
    closed_form_exceedance,
    exceed_probability,
    warning_schemes,
)
from v2xsafety.analysis.probe import (  # re-exported: the probe the search runs
    BUDGET_SCHEME,
    FixedDelays,
    budget_scenario,
    check_budget_parts,
    is_safe,
    simulate_delays,
)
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

#: Candidate delays per batch (the first grid; refinements share one batch per iteration).
DEFAULT_GRID = 64
#: Default tolerance of the critical delay [s].
DEFAULT_TOL_S = 1e-3
_MAX_ITER = 60  # bisection iterations: each divides the bracket by about the grid size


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
        ok = is_safe(coll, slip, limit)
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


def _bisect(outcomes: _Outcomes, criteria, n_f: int, ts: float, tol_s: float,
            n_grid: int) -> bool:  # fmt: skip
    """Refine every open bracket, one batch per iteration, until each is within
    ``tol_s``; False when :data:`_MAX_ITER` iterations did not suffice."""
    for _ in range(_MAX_ITER):
        steps, coll, _, slip = outcomes.table()
        open_ = _open_brackets(steps, coll, slip, criteria, n_f, ts, tol_s)
        if not open_:
            return True
        per = max(4, n_grid // len(open_))
        outcomes.evaluate(
            np.concatenate([np.rint(np.linspace(lo, hi, per + 2))[1:-1] for lo, hi in open_])
        )
    return False  # pragma: no cover - each iteration shrinks every open bracket


def _look_around(outcomes: _Outcomes, criteria, n_f: int, r_max: int, n_grid: int) -> None:
    """A uniform grid up to twice the largest first unsafe step: the figure's curve and
    the monotonicity check."""
    steps, coll, _, slip = outcomes.table()
    his = [
        _bracket(steps, is_safe(coll, slip, limit)[:, j])[1]
        for _, limit in criteria
        for j in range(n_f)
    ]
    his = [h for h in his if h is not None]
    reach = min(r_max, 2 * max(his)) if his else r_max
    outcomes.evaluate(np.rint(np.linspace(0, max(reach, 1), n_grid)))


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
    if not _bisect(outcomes, criteria, n_f, ts, tol_s, n_grid):  # pragma: no cover
        notes.append(f"the bisection stopped after {_MAX_ITER} iterations")
    _look_around(outcomes, criteria, n_f, r_max, n_grid)
    steps, coll, gap, slip = outcomes.table()
    rows = {
        name: [
            _follower_budget(j + 1, name, steps, is_safe(coll, slip, limit)[:, j], ts)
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
