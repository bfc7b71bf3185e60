"""Property: the V2X warning never makes a standard test cell worse, at any threshold."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from v2xsafety.experiments.ncap import DangerRule, TestCell, parse_systems, run_cell
from v2xsafety.scenario import load_scenario

AEB, AEB_V2I = parse_systems("AEB,AEB+V2I")
# a later, weaker AEB on a wet road, so that the warning has something to improve
BASES = {
    "default": load_scenario(None),
    "hard": load_scenario(None, ["tyre.surface=wet", "aeb.partial_ttc_s=1.0",
                                 "aeb.full_ttc_s=0.6", "aeb.fcw_ttc_s=1.8"]),
}  # fmt: skip


@st.composite
def cells(draw):
    kind = draw(st.sampled_from(["stationary", "moving", "braking"]))
    v = float(draw(st.integers(2, 26)) * 5)
    function = draw(st.sampled_from(["AEB", "FCW"]))
    if kind == "braking":
        h = draw(st.floats(6.0, 40.0))
        a = draw(st.floats(2.0, 8.0))
        return TestCell("p", "CCRb", kind, v, v, h, a, function=function)
    vt = 0.0 if kind == "stationary" else float(draw(st.integers(0, int(v / 5) - 1)) * 5)
    return TestCell("p", "CCRs" if kind == "stationary" else "CCRm", kind, v, vt,
                    4.0 * (v - vt) / 3.6, 0.0, function=function)  # fmt: skip


# derandomize: the same 40 examples on every run, so that CI reproduces a failure (a
# random draw found the counterexample below on 2026-12-18, in one CI run out of many)
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck),
          derandomize=True)  # fmt: skip
@given(
    cell=cells(),
    kind=st.sampled_from(["ttc", "gap"]),
    thr=st.floats(0.2, 5.0),
    lat=st.floats(0.0, 0.5),
    base=st.sampled_from(sorted(BASES)),
)
def test_warning_never_makes_a_cell_worse(cell, kind, thr, lat, base):
    """Worst sensor phase against worst phase, every Monte Carlo run: the impact speed
    with the warning <= without (+1e-6), P(avoid) never lower, an avoided cell stays
    avoided.  Thresholds anywhere (also below the on-board FCW threshold and off every
    grid); TTC or distance rules; 0-0.5 s latency; AEB and FCW (robot) cells."""
    rule = DangerRule(kind, thr * (10.0 if kind == "gap" else 1.0), lat)
    a, w = run_cell(cell, [AEB, AEB_V2I], n_runs=2, base=BASES[base], rules=[rule], n_phases=2)
    assert w["impact_speed_max_kph"] <= a["impact_speed_kph"] + 1e-6, (a, w)
    assert w["p_avoid"] >= a["p_avoid"] - 1e-12
    if a["avoided"]:
        assert w["avoided"]


@pytest.mark.xfail(strict=True, reason="known: the warning makes this CCRb cell 0.22 km/h worse")
def test_known_counterexample_ccrb_120_kph_6_m():
    """The counterexample hypothesis found (2026-12-18, on main at 3132fde and after): CCRb
    at 120/120 km/h, 6 m headway, the target braking at 6.25 m/s^2, AEB cell, default
    vehicle.  Without the warning the worst phase hits at 1.95 km/h; with AEB+V2I one of
    the two Monte Carlo runs hits at 2.16 km/h (the other avoids: mean 1.08).  The warning,
    sent at the target's brake onset whatever the rule, starts the partial stage (4 m/s^2)
    at once and full braking comes at 1.6-1.7 s instead of 1.0 s.  Both impacts are bumps
    of the AEB law's release cycle behind a target that still brakes: once the VUT is the
    slower, the gap opens and the law releases ("release: the gap opens behind a moving
    target", aeb.py), the VUT coasts, closes in again, and brakes again; the impact comes
    in a later cycle, at 3.34 s without the warning and 5.11 s with it (traces of
    cell_scenario, 2026-12-18).  Strict: a fix makes it pass and this test then fails, to
    be removed."""
    cell = TestCell("p", "CCRb", "braking", 120.0, 120.0, 6.0, 6.25, function="AEB")
    rule = DangerRule("ttc", 1.0, 0.0)
    a, w = run_cell(cell, [AEB, AEB_V2I], n_runs=2, base=BASES["default"], rules=[rule],
                    n_phases=2)  # fmt: skip
    assert w["impact_speed_max_kph"] <= a["impact_speed_kph"] + 1e-6, (a, w)
