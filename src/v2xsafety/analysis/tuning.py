"""Tuning of the add-on gains Delta c^p, Delta c^v under a slip limit (paper Sec. 4.1-4.2).

Two answers:

* :func:`analytic_tune` -- from the corrected constant-deceleration model: the
  largest Delta c^p whose consistent deceleration a* reaches the slip-limited
  deceleration (both axles, brake split and load transfer), Delta c^v for a
  critically damped spacing error;
* :func:`simulate_tune` -- simulation in the loop: a grid over
  (Delta c^p, Delta c^v) evaluated in ONE batched kernel call (``gain_rows``),
  each point on ``draws`` draws of the warning delay, then a zoomed grid around
  the best point; the winner maximises the worst min bumper gap subject to
  peak slip <= kappa_bar (max over both axles and all draws), no collision,
  the final gap >= p_f (if given) and a stable closed loop; it is verified on
  ``verify_runs`` fresh runs.

The vehicle model of the analytic answer (mass, tyre, brake split, load transfer)
is the first follower's, vehicle 1 (``scenario.vehicle_sections(1)``), as in
:mod:`v2xsafety.analysis.bounds`; the simulation runs every vehicle with its own
parameters.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.analysis import formulas as F
from v2xsafety.analysis.bounds import (
    _kinematics,
    position_gain,
    reception_steps_for,
    slip_limited_decel,
)
from v2xsafety.control.consensus import G, Gains, StabilityWarning, adjacency, check_stability
from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = ["TuneResult", "analytic_tune", "simulate_tune", "gain_scale", "is_stable"]


def gain_scale(scenario: Scenario) -> float:
    """SI value of one unit of the scenario's gains (9.81 for ``gain_unit = "g"``)."""
    return G if scenario.section_params("consensus").gain_unit == "g" else 1.0


def is_stable(scenario: Scenario, dcp_si: float, dcv_si: float) -> bool:
    """control.check_stability with the add-on active (theta = 1), quietly.

    The loop has the scenario's spacing policy (``controller.time_headway_s``).
    """
    g = Gains.from_params(scenario.section_params("consensus"))
    g2 = Gains(g.cp, g.cv, g.cp0, g.cv0, dcp_si, dcv_si)
    W = adjacency(scenario.platoon.n_vehicles, scenario.controller.topology)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        ts = scenario.controller.sample_time_s
        h = scenario.controller.time_headway_s
        return bool(check_stability(g2, W, ts, 1.0, warn=False, time_headway_s=h)["stable"])


def analytic_tune(
    scenario: Scenario,
    scheme: str,
    max_slip: float,
    final_gap_m: float | None = None,
    max_gain: float = 1.5,
) -> dict[str, Any]:
    """Analytic Delta c^p, Delta c^v (SI and scenario units) and whether they are feasible.

    K* = a_cap^2 / (E_0 a_cap + v_i^2/2) (``formulas.tuned_position_gain``) makes the
    consistent deceleration a* equal a_cap = the largest deceleration with both
    axles' slip <= kappa_bar; the final gap grows with K up to there, so this K
    maximises the predicted final gap.  Delta c^p = K* - c^p - c_0^p, clipped at 0
    (infeasible when even Delta c^p = 0 needs more than a_cap) and at ``max_gain``
    (scenario units; when a* never reaches a_cap the predicted gap grows with K
    without end and the answer is the search domain's upper end).  Delta c^v makes
    K_v = c^v + Delta c^v + c_0^v = 2 sqrt(K*) (critical damping).  The slip-limited
    deceleration a_cap is the first follower's (vehicle 1).
    """
    from v2xsafety.comm.models import delivery_model

    model = delivery_model(scheme)
    scheme = model.name
    k = _kinematics(scenario)
    g = Gains.from_params(scenario.section_params("consensus"))
    r = reception_steps_for(scenario, scheme)
    t_start = r * k["ts"] + k["tau_p"]
    a_cap = slip_limited_decel(scenario, max_slip, "axle")
    args = (k["gap0"], k["spacing"], k["v_lead"], k["a_lead"], k["v_follow"], t_start, k["tau_p"])
    k_star = F.tuned_position_gain(a_cap, *args)
    base = g.cp + g.cp0
    reason = ""
    feasible = True
    if not model.has_warning:
        dcp, kp = 0.0, position_gain(scenario, scheme)  # c^p + c_0^p, checked > 0
        feasible = float(F.consistent_decel(kp, *args)) <= a_cap
        reason = (
            "" if feasible else f"{scheme} has no add-on and its base gains exceed the slip limit"
        )
    elif not np.isfinite(k_star) or k_star - base > max_gain * gain_scale(scenario):
        dcp = max_gain * gain_scale(scenario)
        kp = base + dcp
    elif k_star < base:
        dcp, kp, feasible = 0.0, base, False
        reason = "the base gains alone exceed the slip-limited deceleration"
    else:
        dcp, kp = k_star - base, k_star
    dcv = max(F.critical_velocity_gain(kp) - g.cv - g.cv0, 0.0)
    a_star = float(F.consistent_decel(kp, *args))
    gap = float(F.final_gap(k["gap0"], k["v_lead"], k["a_lead"], k["v_follow"],
                            min(a_star, a_cap), t_start, k["tau_p"])) - k["length"]  # fmt: skip
    if feasible and gap <= 0.0:
        feasible, reason = False, "the predicted standstill gap is <= 0 (collision)"
    if feasible and final_gap_m is not None and gap < final_gap_m:
        feasible, reason = False, f"the predicted standstill gap {gap:.2f} m is below p_f"
    s = gain_scale(scenario)
    return {
        "delta_cp": dcp / s,
        "delta_cv": dcv / s,
        "delta_cp_si": dcp,
        "delta_cv_si": dcv,
        "decel_limit_mps2": a_cap,
        "predicted_decel_mps2": a_star,
        "predicted_final_gap_m": gap,
        "r_steps": r,
        "feasible": bool(feasible),
        "reason": reason,
        "stable": is_stable(scenario, dcp, dcv),
    }


@dataclass
class TuneResult:
    """Outcome of :func:`simulate_tune` (gains in the scenario's unit and SI)."""

    scheme: str
    max_slip_limit: float
    feasible: bool
    delta_cp: float
    delta_cv: float
    delta_cp_si: float
    delta_cv_si: float
    max_slip: float
    collision: bool
    min_gap_m: float
    final_gap_m: float
    verify_worst: dict[str, float]
    analytic: dict[str, Any]
    grid: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    n_simulated: int = 0
    elapsed_s: float = 0.0
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        an = self.analytic
        return {
            "scheme": self.scheme,
            "max_slip_limit": self.max_slip_limit,
            "feasible": self.feasible,
            "delta_cp": self.delta_cp,
            "delta_cv": self.delta_cv,
            "delta_cp_si": self.delta_cp_si,
            "delta_cv_si": self.delta_cv_si,
            "max_slip": self.max_slip,
            "collision": self.collision,
            "min_gap_m": self.min_gap_m,
            "final_gap_m": self.final_gap_m,
            "verify_worst": self.verify_worst,
            "analytic": an,
            "difference": {
                "delta_cp": self.delta_cp - an["delta_cp"],
                "delta_cv": self.delta_cv - an["delta_cv"],
            },
            "n_simulated": self.n_simulated,
            "elapsed_s": self.elapsed_s,
            "message": self.message,
        }


def _evaluate(sc, scheme, dcp, dcv, draws, first_run=0):
    """Simulate every (dcp[k], dcv[k]) [SI] on ``draws`` runs; worst case per point."""
    from v2xsafety.experiments.platoon import simulate_platoon

    g = Gains.from_params(sc.section_params("consensus"))
    npt = dcp.size
    rows = np.empty((npt * draws, 6))
    rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3] = g.cp, g.cv, g.cp0, g.cv0
    rows[:, 4] = np.repeat(dcp, draws)
    rows[:, 5] = np.repeat(dcv, draws)
    res = simulate_platoon(
        sc, scheme=scheme, n_runs=npt * draws, first_run=first_run, n_trace=0, gain_rows=rows,
        warn=False,
    )
    m = res.metrics

    def per(name, red):
        return red(m[name][:, 1:].reshape(npt, draws, -1), axis=(1, 2))

    slip = np.maximum(per("max_slip_front", np.max), per("max_slip_rear", np.max))
    return {
        "delta_cp_si": dcp,
        "delta_cv_si": dcv,
        "max_slip": slip,
        "collision": per("collision", np.max) > 0,
        "min_gap_m": per("min_gap_m", np.min),
        "final_gap_m": per("final_gap_m", np.min),
        "run0": {k: m[k][::draws, 1] for k in ("max_slip_front", "max_slip_rear", "collision",
                                               "min_gap_m", "final_gap_m")},
    }  # fmt: skip


def _score(ev, max_slip, final_gap_m, stable):
    ok = (ev["max_slip"] <= max_slip) & ~ev["collision"] & stable
    if final_gap_m is not None:
        ok &= ev["final_gap_m"] >= final_gap_m
    return ok


def _check_tune_inputs(scenario: Scenario, max_slip, final_gap_m, n_grid) -> None:
    """One-line ``InputError`` for a tuning input out of range (and the paper's parts)."""
    from v2xsafety.analysis.bounds import require_paper_parts

    require_paper_parts(scenario, "tune")
    if not 0.0 < max_slip < 1.0:
        raise InputError(f"analysis.max_slip = {max_slip!r} is out of range: allowed (0, 1)")
    if final_gap_m is not None and not 0.0 <= final_gap_m <= 1000.0:
        raise InputError(
            f"analysis.final_gap_m = {final_gap_m!r} is out of range: allowed [0, 1000] m"
        )
    if n_grid < 2:
        raise InputError(f"n_grid = {n_grid} is out of range: allowed [2, inf)")


def _stable_points(scenario: Scenario, P: np.ndarray, V: np.ndarray) -> np.ndarray:
    """:func:`is_stable` of every grid point (P[k], V[k]) [SI]."""
    return np.array([is_stable(scenario, p, v) for p, v in zip(P, V, strict=True)])


def _search_grid(scenario, scheme, addon, limits, n_grid, max_gain, draws, refine, bar):
    """The coarse grid and, if ``refine``, the zoom around its best point.

    ``limits`` is (max_slip, final_gap_m).  Returns the points (P, V) [SI], their
    worst-case evaluation ``ev`` (without ``run0``), the mask ``ok`` of the points that
    meet every constraint, and the number of simulated runs.
    """
    s = gain_scale(scenario)
    if not addon:
        g = Gains.from_params(scenario.section_params("consensus"))
        P = np.array([g.delta_cp])
        V = np.array([g.delta_cv])
    else:
        ax = np.linspace(0.0, max_gain * s, n_grid)
        P, V = (a.ravel() for a in np.meshgrid(ax, ax, indexing="ij"))
    stable = _stable_points(scenario, P, V)
    ev = _evaluate(scenario, scheme, P, V, draws)
    n_sim = P.size * draws
    next(bar, None)
    ok = _score(ev, *limits, stable)
    if refine and addon and ok.any():
        best = int(np.argmax(np.where(ok, ev["min_gap_m"], -np.inf)))
        h = max_gain * s / (n_grid - 1)
        pa = np.linspace(max(P[best] - h, 0.0), P[best] + h, n_grid)
        va = np.linspace(max(V[best] - h, 0.0), V[best] + h, n_grid)
        P2, V2 = (a.ravel() for a in np.meshgrid(pa, va, indexing="ij"))
        st2 = _stable_points(scenario, P2, V2)
        ev2 = _evaluate(scenario, scheme, P2, V2, draws, first_run=P.size * draws)
        n_sim += P2.size * draws
        ok2 = _score(ev2, *limits, st2)
        P, V = np.concatenate([P, P2]), np.concatenate([V, V2])
        stable, ok = np.concatenate([stable, st2]), np.concatenate([ok, ok2])
        ev = {k: np.concatenate([ev[k], ev2[k]]) for k in ev if k != "run0"}
    ev["stable"] = stable
    next(bar, None)
    return P, V, ev, ok, n_sim


def _candidates(ev, ok, scheme, max_slip, max_gain, n_grid):
    """Indices of the points to verify (the best five, or one best effort) and a message."""
    if ok.any():
        order = np.argsort(-np.where(ok, ev["min_gap_m"], -np.inf))
        return order[: min(5, int(ok.sum()))], ""
    # best effort: the collision-free point with the lowest peak slip, else the lowest slip
    free = ~ev["collision"] & ev["stable"]
    key = np.where(free, ev["max_slip"], ev["max_slip"] + 10.0)
    message = (
        f"infeasible: no Delta c^p, Delta c^v in [0, {max_gain:g}] (x{n_grid} grid) keeps "
        f"the simulated peak slip <= {max_slip:g} without collision under {scheme}; "
        f"lowest peak slip reached is {float(np.min(ev['max_slip'])):.3f}"
    )
    return np.argsort(key)[:1], message


def simulate_tune(
    scenario: Scenario,
    scheme: str,
    max_slip: float,
    final_gap_m: float | None = None,
    *,
    n_grid: int = 15,
    max_gain: float = 1.5,
    draws: int | None = None,
    refine: bool = True,
    verify_runs: int = 16,
    show_progress: bool | None = None,
) -> TuneResult:
    """Grid (plus zoom) search of the add-on gains by simulation; see the module docstring.

    Parameters
    ----------
    scenario : Scenario
    scheme : str
        A registered delivery model, any letter case (NC, or any model without a warning,
        has no add-on: the base gains are evaluated).
    max_slip : float
        kappa_bar_max in (0, 1).
    final_gap_m : float, optional
        Required bumper-to-bumper standstill gap p_f [m].
    n_grid : int
        Points per axis of each grid.
    max_gain : float
        Upper end of both axes, in the scenario's gain unit.
    draws : int, optional
        Delay draws per grid point (default 4; 1 under NC, whose delay is fixed
        unless the RT is lognormal).
    """
    import time

    from v2xsafety.comm.models import delivery_model
    from v2xsafety.progress import progress

    _check_tune_inputs(scenario, max_slip, final_gap_m, n_grid)
    model = delivery_model(scheme)
    scheme, addon = model.name, model.has_warning
    t0 = time.monotonic()
    if draws is None:
        fixed = not addon and scenario.comm.reaction_time_model == "fixed"
        draws = 1 if fixed else 4
    analytic = analytic_tune(scenario, scheme, max_slip, final_gap_m, max_gain)
    steps = ["coarse grid", "zoomed grid", "verification"] if refine else ["grid", "verification"]
    bar = iter(progress(steps, label=f"tune {scheme}", enabled=show_progress))
    limits = (max_slip, final_gap_m)
    P, V, ev, ok, n_sim = _search_grid(
        scenario, scheme, addon, limits, n_grid, max_gain, draws, refine, bar
    )
    feasible = bool(ok.any())
    cand, message = _candidates(ev, ok, scheme, max_slip, max_gain, n_grid)
    # verification of the candidates on fresh runs, run 0 first (the scenario's own run)
    pc, vc = P[cand], V[cand]
    n_ver = verify_runs if draws > 1 else 1
    ver = _evaluate(scenario, scheme, pc, vc, n_ver, first_run=0)
    n_sim += pc.size * n_ver
    next(bar, None)
    for _ in bar:
        pass
    vok = _score(ver, *limits, np.ones(pc.size, bool))
    pick = int(np.argmax(vok)) if vok.any() else 0
    if feasible and not vok.any():
        feasible = False
        message = (
            f"infeasible: the best grid gains violate the slip limit {max_slip:g} or collide "
            f"on the {verify_runs} verification runs"
        )
    grid = {"delta_cp_si": P, "delta_cv_si": V}
    grid.update({k: ev[k] for k in ("max_slip", "collision", "min_gap_m")}, ok=ok)
    return _tune_result(
        scheme, max_slip, feasible, (pc[pick], vc[pick]), gain_scale(scenario), ver, pick,
        n_ver, analytic, grid, n_sim, time.monotonic() - t0, message,
    )  # fmt: skip


def _tune_result(scheme, max_slip, feasible, gains, s, ver, pick, n_ver, analytic, grid,
                 n_sim, elapsed, message) -> TuneResult:  # fmt: skip
    """The :class:`TuneResult` of the picked verified point (run 0 is the scenario's own)."""
    run0 = {k: v[pick] for k, v in ver["run0"].items()}
    dcp, dcv = gains
    return TuneResult(
        scheme=scheme,
        max_slip_limit=max_slip,
        feasible=feasible,
        delta_cp=float(dcp / s),
        delta_cv=float(dcv / s),
        delta_cp_si=float(dcp),
        delta_cv_si=float(dcv),
        max_slip=float(max(run0["max_slip_front"], run0["max_slip_rear"])),
        collision=bool(run0["collision"]),
        min_gap_m=float(run0["min_gap_m"]),
        final_gap_m=float(run0["final_gap_m"]),
        verify_worst={
            "runs": n_ver,
            "max_slip": float(ver["max_slip"][pick]),
            "collision": bool(ver["collision"][pick]),
            "min_gap_m": float(ver["min_gap_m"][pick]),
        },
        analytic=analytic,
        grid=grid,
        n_simulated=n_sim,
        elapsed_s=elapsed,
        message=message,
    )
