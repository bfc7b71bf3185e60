"""One result row per cell, system and rule, from the measures of its phases.

The row gives the worst sensor phase (the largest mean relative impact speed, the first
of equals), P(avoid) over every run of every phase with its Clopper-Pearson interval,
and the R152 checks.  Its columns are :data:`ROW_FIELDS`, in that order.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from v2xsafety.experiments.ncap.catalogue import TestCell
from v2xsafety.experiments.ncap.criterion import DangerRule
from v2xsafety.experiments.ncap.system import System

__all__ = ["ROW_FIELDS", "cell_row"]

ROW_FIELDS = (
    "protocol", "test", "function", "range", "load", "vut_mass_kg", "vut_speed_kph",
    "target_speed_kph", "headway_m", "target_decel_mps2", "system", "protocol_result",
    "v2x_rule", "danger_rule",
    "danger_threshold", "runs", "phases", "avoided", "p_avoid", "p_avoid_ci95",
    "impact_speed_kph", "impact_speed_best_kph", "impact_speed_max_kph",
    "vut_impact_speed_kph", "graded_speed", "graded_impact_kph", "speed_reduction_kph",
    "warning_sent_s", "warning_received_s", "ttc_at_warning_s", "ttc_at_fcw_s", "ttc_at_brake_s",
    "fcw_lead_s",
    "fcw_hmi_ok", "colour", "points", "max_points", "r152_limit_kph", "r152_impact_ok", "r152_pass",
    "r152_lead_ok", "source",
)  # fmt: skip


def _med(x) -> float | None:
    """The median over the runs, or None unless every run has a finite value.

    A median over the few runs where a quantity exists (a TTC at an FCW that most runs
    never gave, the warning arriving late in a few runs) is not the row's value: null
    (docs/outputs.md).
    """
    x = np.asarray(x, dtype=float)
    return float(np.median(x)) if x.size and bool(np.all(np.isfinite(x))) else None


def _r152(cell: TestCell, system: System, phases: list[dict]) -> dict[str, Any]:
    """The R152 checks: impact limit, warning lead, pass (None: not assessed)."""
    lim = cell.r152_limit_kph
    lead_ok = None
    if cell.warning_lead_s is not None and system.aeb and not system.warned:
        leads = [q["t_brake"] - q["t_fcw"] for q in phases]
        lead_ok = bool(all(np.all(np.isfinite(x) & (x >= cell.warning_lead_s - 1e-9))
                           for x in leads))  # fmt: skip
    impact_ok = None if lim is None else bool(
        max(q["v_rel"].max() for q in phases) <= lim + 1e-9)  # fmt: skip
    # R152 passes when the impact limit holds and the warning leads braking by 0.8 s; with
    # the V2X warning (braking starts at its reception) the lead rule is not assessed, so
    # neither is the pass: null (docs/outputs.md); without an AEB function there is no
    # FCW to lead: the impact limit alone
    if impact_ok is None or (lead_ok is None and system.warned):
        r152_pass = None
    else:
        r152_pass = impact_ok and (lead_ok is not False)
    return {
        "r152_limit_kph": lim,
        "r152_impact_ok": impact_ok,
        "r152_pass": r152_pass,
        "r152_lead_ok": lead_ok,
    }


def _rule_fields(cell: TestCell, rule: DangerRule | None) -> dict[str, Any]:
    return {
        "v2x_rule": None if rule is None else rule.label("CCRs"),
        "danger_rule": None if rule is None else rule.label(cell.test),
        "danger_threshold": None if rule is None or cell.test == "CCRb" else rule.threshold,
    }


def _cell_fields(cell: TestCell) -> dict[str, Any]:
    return {
        "protocol": cell.protocol,
        "test": cell.test,
        "function": cell.function,
        "range": cell.test_range,
        "load": cell.load,
        "vut_mass_kg": None,  # filled by run_cell
        "vut_speed_kph": cell.vut_speed_kph,
        "target_speed_kph": cell.target_speed_kph,
        "headway_m": round(cell.headway_m, 3),
        "target_decel_mps2": cell.target_decel_mps2,
    }


def cell_row(cell: TestCell, system: System, rule: DangerRule | None, phases: list[dict],
             t_warn: list[float | None]) -> dict[str, Any]:  # fmt: skip
    """The row of one cell, system and rule (``phases``: measures of each phase).

    ``t_warn`` holds each phase's send time [s] (None: never warned).  ``vut_mass_kg``
    is left None for the caller.
    """
    from v2xsafety.experiments.summary import clopper_pearson

    means = [float(p["v_rel"].mean()) for p in phases]
    w = int(np.argmax(means))  # the worst phase (first of equals)
    p = phases[w]
    n_all = int(sum(q["coll"].size for q in phases))  # a never-warned phase has 1 run
    k = int(sum(int((~q["coll"]).sum()) for q in phases))
    lo, hi = clopper_pearson(k, n_all)
    vut_imp = float(p["v_vut"].mean())
    fcw = _med(p["ttc_f"])
    return {
        **_cell_fields(cell),
        "system": system.name,
        # a human driver brakes: no protocol's AEB test allows it (TP v4.3.1 sec. 8.4.5)
        "protocol_result": not system.driver,
        **_rule_fields(cell, rule),
        "runs": p["coll"].size,
        "phases": len(phases),
        "avoided": bool(k == n_all),
        "p_avoid": k / n_all,
        "p_avoid_ci95": [lo, hi],
        "impact_speed_kph": means[w],
        "impact_speed_best_kph": min(means),
        "impact_speed_max_kph": float(max(q["v_rel"].max() for q in phases)),
        "vut_impact_speed_kph": vut_imp,
        "graded_speed": cell.graded_speed,
        "graded_impact_kph": vut_imp if cell.graded_speed == "vut" else means[w],
        "speed_reduction_kph": float(np.median(p["red"])),
        "warning_sent_s": t_warn[w],
        "warning_received_s": _med(p["recv"]),
        "ttc_at_warning_s": _med([p["ttc_w"]]),
        "ttc_at_fcw_s": fcw,
        "ttc_at_brake_s": _med(p["ttc_b"]),
        "fcw_lead_s": _med(p["t_brake"] - p["t_fcw"]),
        # AP v10.4.1 sec. 3.3.6: the HMI warning TTC applies "to FCW CCRs 55~80km/h" only
        "fcw_hmi_ok": None if cell.fcw_hmi_ttc_s is None or not system.aeb
        or (cell.test, cell.function) != ("CCRs", "FCW")
        else bool(fcw is not None and fcw > cell.fcw_hmi_ttc_s),
        "colour": None,
        "points": None,
        "max_points": None,
        **_r152(cell, system, phases),
        "source": cell.source,
    }  # fmt: skip
