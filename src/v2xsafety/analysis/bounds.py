"""Sec. 4 bounds of a scenario, per scheme (first follower behind the lead).

:func:`scheme_bounds` evaluates every formula of :mod:`v2xsafety.analysis.formulas`
for one scheme (any registered delivery model); :func:`scenario_bounds` for several.
Every vehicle quantity (mass, tyre, brakes, length) is the first follower's, vehicle 1
(``scenario.vehicle_sections(1)``), in a platoon whose vehicles differ too.  See
docs/model.md, section 5, for the derivation and which value is literal and which
corrected.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.analysis import formulas as F
from v2xsafety.comm.timing import reception_step
from v2xsafety.constants import KPH
from v2xsafety.control.consensus import Gains
from v2xsafety.control.spacing import spacing_errors_array
from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = [
    "KPH",
    "delay_summary",
    "expected_delay",
    "reception_steps_for",
    "stiffness",
    "slip_limited_decel",
    "scheme_bounds",
    "scenario_bounds",
    "require_paper_parts",
]

DECEL_LIMITS = ("linear", "tyre", "axle")
FOLLOWER = 1  # the vehicle whose parameters the Sec. 4 bounds use


def _follower(scenario: Scenario):
    """Vehicle, tyre, brakes and ABS of the first follower (vehicle 1)."""
    return scenario.vehicle_sections(FOLLOWER)


#: First-follower delays drawn for a model without a closed-form delay (runs 0..n-1).
SAMPLED_DELAY_RUNS = 20_000


def require_paper_parts(scenario: Scenario, analysis: str) -> None:
    """Refuse the parts Sec. 4's formulas do not describe (InputError naming part and analysis).

    The formulas are the consensus law's (its position gain K = c^p + theta Delta c^p +
    c_0^p) behind a lead that brakes at the constant ``danger.lead_decel_mps2``: another
    ``controller.law`` (acc, cacc, aeb, a plugin's) or ``lead.behaviour`` would be analysed
    as if it were those, a silent wrong answer.  Delivery models and vehicles are followed
    (any registered model; the first follower's vehicle, tyre and brakes).
    """
    from v2xsafety.control.laws import get_law

    law = get_law(scenario.controller.law)
    if law.name != "consensus" or law.builtin_code < 0:
        raise InputError(
            f"{analysis}: controller.law = {law.name!r} is not allowed: Sec. 4's bounds and "
            "add-on gains are those of the paper's consensus law (eq. (4)); choose "
            "controller.law = consensus, or simulate the law with run or sweep"
        )
    if scenario.lead.behaviour != "constant_decel":
        raise InputError(
            f"{analysis}: lead.behaviour = {scenario.lead.behaviour!r} is not allowed: Sec. 4 "
            "assumes a lead braking at the constant danger.lead_decel_mps2; choose "
            "lead.behaviour = constant_decel, or simulate the profile with run or sweep"
        )


def delay_summary(scenario: Scenario, scheme: str) -> dict[str, Any]:
    """The warning delay of the scheme used for r, and where it comes from [s].

    A model with a closed form (:meth:`DeliveryModel.expected_delay_s`: NC, V2I, SV2I)
    gives it: NC the RT (the median of an untruncated lognormal RT); V2I
    tau_ul + E[tau_q] + tau_dl with E[tau_q] = 1/(mu - lambda), averaged over the steps
    of the SUMO load when ``traffic.source = "sumo"`` (with ``queue_dynamics =
    "transient"``: (E[N(t)] + 1)/mu of the M(t)/M/1 law, averaged over the steps); SV2I
    tau_ul + E[tau_f] + tau_dl with E[tau_f] = (min + max)/2.  Any other model: the
    **median** of :data:`SAMPLED_DELAY_RUNS` sampled first-follower delays (runs
    0..n-1 of ``sim.seed``; the warning's reception, or the follower's own reaction
    when that is earlier or it is not warned), with their 99th percentile alongside.

    Returns
    -------
    dict
        ``delay_s`` (the delay used), ``delay_statistic`` (``"closed form"`` or
        ``"median of N sampled first-follower delays"``) and ``delay_p99_s`` (the
        sampled 99th percentile; None for a closed form).
    """
    from v2xsafety.comm.models import delivery_model
    from v2xsafety.scenario.parts import expected_delay_s

    model = delivery_model(scheme)
    d = expected_delay_s(scenario, model)  # its [comm] section and the traffic load as data
    if d is not None:
        return {"delay_s": float(d), "delay_statistic": "closed form", "delay_p99_s": None}
    from v2xsafety.comm.delivery import first_delays
    from v2xsafety.experiments.warning import warning_delivery

    sc = scenario.replace(comm=scenario.comm.replace(scheme=model.name))
    runs = np.arange(SAMPLED_DELAY_RUNS, dtype=np.int64)
    x = first_delays(warning_delivery(sc, runs, 1, model)[0])
    p50, p99 = np.percentile(x, [50.0, 99.0])
    return {
        "delay_s": float(p50),
        "delay_statistic": f"median of {SAMPLED_DELAY_RUNS} sampled first-follower delays",
        "delay_p99_s": float(p99),
    }


def expected_delay(scenario: Scenario, scheme: str) -> float:
    """Warning delay of the scheme used for r [s] (Sec. 4): see :func:`delay_summary`.

    The closed form of the model (NC: RT; V2I: tau_ul + E[tau_q] + tau_dl; SV2I:
    tau_ul + E[tau_f] + tau_dl), else the median of sampled first-follower delays.
    """
    return delay_summary(scenario, scheme)["delay_s"]


def reception_steps_for(scenario: Scenario, scheme: str, delay_s: float | None = None) -> int:
    """r = ceil(delay / T_s) of eq. (Sec. 4) for the scheme's expected (or a given) delay."""
    d = expected_delay(scenario, scheme) if delay_s is None else float(delay_s)
    return reception_step(d, scenario.controller.sample_time_s)


def stiffness(scenario: Scenario) -> float:
    """Whole-vehicle longitudinal stiffness C = B C D M g [N] of the first follower.

    The tyre's linear region, with vehicle 1's tyre and mass M.
    """
    f = _follower(scenario)
    b, c, d, _ = f.tyre.coefficients
    return F.longitudinal_stiffness(b, c, d, f.vehicle.mass_kg)


def slip_limited_decel(scenario: Scenario, kappa_bar: float, model: str = "linear") -> float:
    """Largest deceleration of the first follower (vehicle 1) with slip <= kappa_bar [m/s^2].

    linear
        eq. (slip_ratio): (C/M) kappa_bar (the paper; ignores tyre saturation).
    tyre
        g mu(min(kappa_bar, kappa*)) of the Magic Formula, uniform load.
    axle
        both axles' slip <= kappa_bar with the brake split ``brakes.front_share``
        and static load transfer: axle l needs mu_l = phi_l a / (g l_l'/L +- a h/L).
    """
    from v2xsafety.vehicle.braking import magic_formula_np, peak_slip

    if not 0.0 < kappa_bar < 1.0:
        raise InputError(f"analysis.max_slip = {kappa_bar!r} is out of range: allowed (0, 1)")
    f = _follower(scenario)
    if model == "linear":
        return float(F.slip_to_accel(kappa_bar, stiffness(scenario), f.vehicle.mass_kg))
    b, c, d, e = f.tyre.coefficients
    k = min(kappa_bar, peak_slip(b, c, d, e))
    mu = float(magic_formula_np(np.array([k]), b, c, d, e)[0][0])
    if model == "tyre":
        return F.G * mu
    if model != "axle":
        raise InputError(
            f"decel model = {model!r} is not allowed: choose one of linear, tyre, axle"
        )
    v = f.vehicle
    L, lf, h = v.wheelbase_m, v.cg_to_front_axle_m, v.cg_height_m
    phi = f.brakes.front_share
    # front: phi a <= mu (g (L - lf)/L + a h/L); rear: (1 - phi) a <= mu (g lf/L - a h/L)
    a_f = mu * F.G * (L - lf) / L / max(phi - mu * h / L, 1e-12)
    a_r = mu * F.G * lf / L / ((1.0 - phi) + mu * h / L)
    if phi - mu * h / L <= 0.0:
        a_f = math.inf
    return float(min(a_f, a_r, F.G * mu))


def _kinematics(scenario: Scenario) -> dict[str, float]:
    f = _follower(scenario)
    sp = scenario.platoon.initial_speeds_kph
    return {
        "v_lead": sp[0] * KPH,
        "v_follow": sp[1] * KPH,
        "gap0": scenario.cg_gaps_m()[0],  # CG to CG (platoon.initial_gap_reference)
        "a_lead": scenario.danger.lead_decel_mps2,
        "tau_p": f.brakes.tau_p_s,
        "spacing": scenario.controller.standstill_spacing_m,
        "headway": scenario.controller.time_headway_s,
        # bumper to bumper: half of each body between the CGs (= the length when alike)
        "length": 0.5 * (scenario.vehicle_sections(0).vehicle.length_m + f.vehicle.length_m),
        "ts": scenario.controller.sample_time_s,
    }


def position_gain(scenario: Scenario, scheme: str, dcp_si: float | None = None) -> float:
    """K = c^p + theta Delta c^p + c_0^p [1/s^2] of the first follower (theta = 0 under NC,
    or any model without a warning).

    Raises
    ------
    InputError
        K <= 0 (no position feedback: Sec. 4's standstill condition has no solution);
        the message names the ``consensus`` fields that make up K.
    """
    g = Gains.from_params(scenario.section_params("consensus"))
    d = g.delta_cp if dcp_si is None else dcp_si
    k = g.cp + g.cp0 + (d if _has_warning(scheme) else 0.0)
    if not (math.isfinite(k) and k > 0.0):
        if not _has_warning(scheme):
            terms = f"consensus.cp + consensus.cp0 ({scheme}: no add-on)"
        elif dcp_si is None:
            terms = "consensus.cp + consensus.delta_cp + consensus.cp0"
        else:
            terms = f"consensus.cp + consensus.cp0 + the add-on Delta c^p = {dcp_si!r} 1/s^2"
        unit = scenario.section_params("consensus").gain_unit
        value = f"{k / F.G:g} g/m" if unit == "g" else f"{k:g} 1/s^2"
        raise InputError(
            f"{terms} = {value} is out of range: allowed > 0 (the first follower's "
            f"position gain in Sec. 4, under {scheme})"
        )
    return k


def _has_warning(scheme: str) -> bool:
    from v2xsafety.comm.models import delivery_model

    return delivery_model(scheme).has_warning


def scheme_bounds(
    scenario: Scenario,
    scheme: str,
    *,
    max_slip: float | None = None,
    final_gap_m: float | None = None,
    delay_s: float | None = None,
    dcp_si: float | None = None,
) -> dict[str, Any]:
    """Every Sec. 4 quantity of the first follower under one scheme.

    Parameters
    ----------
    scenario : Scenario
    scheme : str
        A registered delivery model (NC, V2I, SV2I or a user's), any letter case.
    max_slip : float, optional
        kappa_bar_max (default ``analysis.max_slip``).
    final_gap_m : float, optional
        Desired bumper-to-bumper standstill gap p_f (default ``analysis.final_gap_m``).
    delay_s : float, optional
        Warning delay [s] instead of the scheme's (:func:`delay_summary`: its closed
        form, or the median of sampled delays for a model without one).
    dcp_si : float, optional
        Delta c^p [1/s^2] instead of the scenario's.

    Returns
    -------
    dict
        ``r_steps``, ``delay_s``, ``max_decel_mps2`` (a*, eq. (max_decel) at k_bar
        in the corrected model), ``max_slip`` ((M/C) a*), ``final_distance_bound_m``
        (corrected eq. (final_relative_distance), bumper to bumper),
        ``final_distance_envelope_m`` (largest bumper gap reachable with the tyre's
        deceleration at kappa_bar), ``required_decel_mps2`` (corrected eq.
        (max_accel) for p_f), the literal ``*_literal`` values, and
        ``delay_statistic`` and ``delay_p99_s`` (:func:`delay_summary`; ``"given"``
        and None with ``delay_s``).
    """
    from v2xsafety.comm.models import delivery_model

    require_paper_parts(scenario, "bounds")
    scheme = delivery_model(scheme).name
    if scenario.platoon.n_vehicles < 2:
        raise InputError("platoon.initial_speeds_kph has 1 entry: at least 2 vehicles needed")
    kb = scenario.analysis.max_slip if max_slip is None else float(max_slip)
    pf = scenario.analysis.final_gap_m if final_gap_m is None else float(final_gap_m)
    k = _kinematics(scenario)
    if delay_s is None:
        ds = delay_summary(scenario, scheme)
    else:
        ds = {"delay_s": float(delay_s), "delay_statistic": "given", "delay_p99_s": None}
    r = reception_step(ds["delay_s"], k["ts"])
    k["t_start"] = r * k["ts"] + k["tau_p"]
    kp = position_gain(scenario, scheme, dcp_si)
    out = {
        "r_steps": int(r),
        "delay_s": ds["delay_s"],
        "delay_statistic": ds["delay_statistic"],
        "delay_p99_s": ds["delay_p99_s"],
        "position_gain_si": kp,
    }
    out.update(_corrected_bounds(scenario, k, kp, kb, pf))
    dcp = _addon_gain(scenario, scheme, dcp_si)
    a_used = min(out["max_decel_mps2"], out["slip_limited_decel_mps2"])
    out.update(_literal_bounds(scenario, k, kb, pf, dcp, a_used))
    return out


def _addon_gain(scenario: Scenario, scheme: str, dcp_si: float | None) -> float:
    """Delta c^p [1/s^2] the first follower applies under ``scheme`` (0 without a warning)."""
    g = Gains.from_params(scenario.section_params("consensus"))
    return (g.delta_cp if dcp_si is None else dcp_si) if _has_warning(scheme) else 0.0


def _corrected_bounds(scenario: Scenario, k: dict, kp: float, kb: float, pf: float) -> dict:
    """The corrected Sec. 4 quantities (docs/model.md, section 5) for position gain ``kp``,
    slip limit ``kb`` and desired gap ``pf``; ``k`` is :func:`_kinematics` with the
    braking start ``t_start`` [s]."""
    t_start = k["t_start"]
    c_stiff = stiffness(scenario)
    mass = _follower(scenario).vehicle.mass_kg
    common = (k["gap0"], k["spacing"], k["v_lead"], k["a_lead"], k["v_follow"], t_start, k["tau_p"])
    a_star = float(F.consistent_decel(kp, *common))
    a_lin = slip_limited_decel(scenario, kb, "linear")
    a_tyre = slip_limited_decel(scenario, kb, "tyre")
    a_axle = slip_limited_decel(scenario, kb, "axle")
    bound = float(F.final_distance_bound(kp, a_lin, *common)) - k["length"]
    envelope = (
        float(F.final_gap(k["gap0"], k["v_lead"], k["a_lead"], k["v_follow"], a_tyre, t_start,
                          k["tau_p"])) - k["length"]
    )  # fmt: skip
    req = F.required_decel(
        pf + k["length"], k["gap0"], k["v_lead"], k["a_lead"], k["v_follow"], t_start, k["tau_p"]
    )
    return {
        "max_decel_mps2": a_star,
        "max_slip": float(F.accel_to_slip(a_star, c_stiff, mass)),
        "slip_limited_decel_mps2": a_lin,
        "tyre_limited_decel_mps2": a_tyre,
        "axle_limited_decel_mps2": a_axle,
        "final_distance_bound_m": bound,
        "final_distance_envelope_m": envelope,
        "required_decel_mps2": float(req),
    }


def _literal_bounds(scenario: Scenario, k: dict, kb: float, pf: float, dcp: float,
                    a_used: float) -> dict:  # fmt: skip
    """The paper's literal forms: horizon n = k_bar - k - r - tau_p in steps (at the
    deceleration ``a_used``), the errors at k + r + tau_p, add-on ``dcp`` [1/s^2]."""
    t_start = k["t_start"]
    n_steps = k["v_follow"] / a_used / k["ts"]
    tl = max(t_start - k["tau_p"], 0.0)
    x0 = k["v_lead"] * t_start - 0.5 * k["a_lead"] * tl * tl
    xi = -k["gap0"] + k["v_follow"] * t_start
    p_err, v_err = spacing_errors_array(
        [x0, xi], [k["v_lead"] - k["a_lead"] * tl, k["v_follow"]], k["spacing"], k["headway"]
    )
    p_start, v_start = float(p_err[1]), float(v_err[1])  # eq. (1)'s p^1, v^1 at k + r + tau_p
    g = Gains.from_params(scenario.section_params("consensus"))
    c_stiff = stiffness(scenario)
    mass = _follower(scenario).vehicle.mass_kg
    lit = float(
        F.final_relative_distance_literal(c_stiff, mass, kb, g.cp, dcp, g.cp0, n_steps, p_start,
                                          v_start)
    )  # fmt: skip
    # the paper's p_f is a (negative) spacing error: p_f = -(gap - (d - length))
    pf_err = -(pf + k["length"] - k["spacing"])
    lit_req = float(F.max_accel_literal(pf_err, g.cp, dcp, g.cp0, n_steps, p_start, v_start))
    return {
        "final_distance_literal": lit,
        "required_decel_literal": lit_req,
        "horizon_steps_literal": float(n_steps),
    }


def scenario_bounds(
    scenario: Scenario, schemes: Sequence[str] | None = None, **kw: Any
) -> dict[str, dict[str, Any]]:
    """:func:`scheme_bounds` per scheme: ``schemes``, default every registered model
    (NC, V2I, SV2I, TRACE when ``comm.trace_file`` is set, then any a plugin registered and
    configured), keyed by canonical name."""
    from v2xsafety.comm.models import delivery_model, scheme_names

    require_paper_parts(scenario, "bounds")
    if schemes is None:  # every registered model the scenario configures (TRACE: a file)
        names = [s for s in scheme_names() if delivery_model(s).configured(scenario.comm)]
    else:
        names = [delivery_model(s).name for s in schemes]
    out = {s: scheme_bounds(scenario, s, **kw) for s in dict.fromkeys(names)}
    if scenario.controller.law == "consensus":  # Sec. 4 is about the consensus loop
        from v2xsafety.control.consensus import require_stable

        gains = scenario.section_params("consensus")
        require_stable(gains, scenario.controller, scenario.platoon.n_vehicles)
    return out
