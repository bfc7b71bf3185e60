"""The Sec. 4 bound against simulation: given scenarios and random valid ones around them.

For every simulated run (first follower) two analytic values are compared with
the simulated standstill gap ``final_gap_m`` (bumper to bumper):

* ``envelope_m`` -- the largest standstill gap any deceleration within the
  tyre's force at the run's own simulated peak slip can reach
  (``final_distance_envelope_m`` with kappa_bar = simulated max slip over both
  axles): a true upper bound up to the lag and drag approximations;
* ``bound_m`` -- the corrected eq. (final_relative_distance) with the scenario's
  gains and kappa_bar = ``analysis.max_slip`` (``final_distance_bound_m``), the
  idealised constant-deceleration prediction of the paper.

r is taken from each run's sampled warning delay.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.analysis.bounds import scheme_bounds
from v2xsafety.comm.models import delivery_model
from v2xsafety.comm.params import PAPER_SCHEMES
from v2xsafety.comm.timing import reception_step

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = ["compare_runs", "random_scenarios", "bound_vs_simulation"]


def compare_runs(scenario: Scenario, scheme: str, n_runs: int = 1) -> dict[str, np.ndarray]:
    """Simulate ``n_runs`` runs and evaluate both analytic values for each.

    Runs without a danger inside the horizon (a Bernoulli danger that did not occur)
    have nothing to compare and are left out.
    """
    from v2xsafety.experiments.platoon import simulate_platoon

    res = simulate_platoon(scenario, scheme=scheme, n_runs=n_runs, n_trace=0, warn=False)
    m = res.metrics
    ts = scenario.controller.sample_time_s
    names = (
        "final_gap_m",
        "min_gap_m",
        "max_slip",
        "collision",
        "bound_m",
        "envelope_m",
        "r_steps",
    )
    out: dict[str, list[Any]] = {k: [] for k in names}
    for b in range(n_runs):
        slip = float(max(m["max_slip_front"][b, 1], m["max_slip_rear"][b, 1]))
        # Sec. 4's r: the steps from the danger until the follower acts (its warning, or
        # the brake lights when those come first)
        t_d = float(res.extras["danger_time_s"][b])
        if not np.isfinite(t_d):
            continue
        delay = float(m["braking_start_s"][b, 1]) - reception_step(t_d, ts) * ts
        lim = scheme_bounds(scenario, scheme, delay_s=delay)
        env = scheme_bounds(scenario, scheme, delay_s=delay, max_slip=min(max(slip, 1e-6), 0.999))
        out["final_gap_m"].append(float(m["final_gap_m"][b, 1]))
        out["min_gap_m"].append(float(m["min_gap_m"][b, 1]))
        out["max_slip"].append(slip)
        out["collision"].append(bool(m["collision"][b, 1]))
        out["bound_m"].append(lim["final_distance_bound_m"])
        out["envelope_m"].append(env["final_distance_envelope_m"])
        out["r_steps"].append(lim["r_steps"])
    return {k: np.asarray(v) for k, v in out.items()}


def random_scenarios(base: Scenario, n: int, seed: int = 0) -> list[tuple[Scenario, str]]:
    """``n`` random valid two-vehicle scenarios around ``base`` and a scheme for each.

    Lead speed U[40, 120] km/h, follower faster by U[0, 40] km/h, CG gap U[15, 60] m,
    lead deceleration U[3, 8] m/s^2, RT U[0.5, 1.2] s, tau_ul = tau_dl U[2, 20] ms,
    scheme uniform over NC, V2I, SV2I.
    """
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        vl = rng.uniform(40.0, 120.0)
        vf = vl + rng.uniform(0.0, 40.0)
        leg = rng.uniform(0.002, 0.020)
        sc = base.replace(
            platoon=base.platoon.replace(
                initial_speeds_kph=(vl, vf), initial_gaps_m=(rng.uniform(15.0, 60.0),)
            ),
            danger=base.danger.replace(lead_decel_mps2=rng.uniform(3.0, 8.0)),
            comm=base.comm.replace(
                reaction_time_s=rng.uniform(0.5, 1.2), tau_ul_s=leg, tau_dl_s=leg
            ),
            sim=base.sim.replace(horizon_s=15.0),
        )
        out.append((sc, str(rng.choice(PAPER_SCHEMES))))
    return out


def bound_vs_simulation(
    cases: dict[str, Scenario],
    n_random: int = 60,
    seed: int = 0,
    n_runs_case: int = 16,
    show_progress: bool | None = None,
    schemes: Sequence[str] = PAPER_SCHEMES,
) -> dict[str, Any]:
    """Rows of (source, scheme, simulated and analytic gaps) and summary statistics.

    Parameters
    ----------
    cases : dict of str -> Scenario
        Named scenarios, each simulated under every scheme of ``schemes``: once under
        a model without a warning (NC), with ``n_runs_case`` delay draws under the
        others; their rows carry the name as ``source`` and ``random`` False.
    n_random : int
        Random scenarios around the first of ``cases`` (:func:`random_scenarios`),
        source ``"random"`` and ``random`` True.
    seed : int
        Seed of the random scenarios.
    schemes : sequence of str, optional
        Registered delivery models the named scenarios run under (default the paper's
        NC, V2I, SV2I).  The random scenarios always draw among the paper's three.

    Returns
    -------
    dict
        ``rows`` (column -> array) and ``summary`` with the groups ``"scenario"``
        (every named scenario) and ``"random"``: envelope holds where the simulated
        final gap <= envelope + 0.05 m (collision-free runs); slack = envelope -
        simulated final gap [m]; bound error = (5.2) - simulated final gap [m].
    """
    from v2xsafety.progress import progress

    rows: dict[str, list[Any]] = {"source": [], "random": [], "scheme": []}
    models = [delivery_model(s) for s in dict.fromkeys(schemes)]
    jobs: list[tuple[str, bool, Scenario, str, int]] = [
        (name, False, sc, m.name, n_runs_case if m.has_warning else 1)
        for name, sc in cases.items()
        for m in models
    ]
    base = next(iter(cases.values()))
    jobs += [("random", True, sc, s, 1) for sc, s in random_scenarios(base, n_random, seed)]
    for name, rnd, sc, s, nr in progress(jobs, label="bound vs simulation", enabled=show_progress):
        c = compare_runs(sc, s, nr)
        for k, v in c.items():
            rows.setdefault(k, []).extend(v.tolist())
        got = len(c["final_gap_m"])
        rows["source"].extend([name] * got)
        rows["random"].extend([rnd] * got)
        rows["scheme"].extend([s] * got)
    arr = {k: np.asarray(v) for k, v in rows.items()}
    free = ~arr["collision"].astype(bool)
    slack = arr["envelope_m"] - arr["final_gap_m"]
    err = arr["bound_m"] - arr["final_gap_m"]
    summary = {}
    is_random = arr["random"].astype(bool)
    for group, member in (("scenario", ~is_random), ("random", is_random)):
        sel = free & member
        if not sel.any():
            continue
        summary[group] = {
            "runs": int(sel.sum()),
            "collisions_excluded": int((~free & member).sum()),
            "envelope_holds_fraction": float(np.mean(slack[sel] >= -0.05)),
            "envelope_slack_median_m": float(np.median(slack[sel])),
            "envelope_slack_p90_m": float(np.percentile(slack[sel], 90)),
            "bound_holds_fraction": float(np.mean(err[sel] >= -0.05)),
            "bound_error_median_m": float(np.median(err[sel])),
            "bound_abs_error_median_m": float(np.median(np.abs(err[sel]))),
        }
    return {"rows": arr, "summary": summary}
