"""Sec. 4 analysis: formulas on hand-computed values, monotonicity, CLI, tuning."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tests.helpers import assert_input_error
from v2xsafety.analysis import formulas as F
from v2xsafety.analysis.bounds import scenario_bounds, scheme_bounds, slip_limited_decel
from v2xsafety.experiments.paper import case_scenario

CLI = [sys.executable, "-m", "v2xsafety.cli"]
KIN = dict(gap0_m=20.0, v_lead=20.0, a_lead=5.0, v_follow=25.0, tau_p_s=0.05)


def cli(*args):
    # timeout: a hang guard only (a cold compile on a busy 2-core machine takes minutes)
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=1200)


def test_slip_relation_and_stiffness_hand_values():
    c = F.longitudinal_stiffness(10.0, 1.9, 1.0, 1580.0)  # B C D M g
    assert c == pytest.approx(10 * 1.9 * 1580 * 9.81, rel=1e-12)
    assert F.slip_to_accel(0.1, c, 1580.0) == pytest.approx(18.639, abs=1e-3)
    assert F.accel_to_slip(-18.639, c, 1580.0) == pytest.approx(0.1, abs=1e-5)
    # MF at kappa = 0.1 on dry: mu = 0.95584 -> 9.377 m/s^2 (uniform load)
    sc = case_scenario("case2")
    assert slip_limited_decel(sc, 0.1, "tyre") == pytest.approx(9.81 * 0.955842, rel=1e-5)
    # axle limits with front share s: rear (1 - s) a <= mu (g lf/L - a h/L),
    # front s a <= mu (g (L - lf)/L + a h/L); the smaller one binds
    mu, lf, L, h = 0.955842, 0.936, 2.34, 0.55
    share = sc.brakes.front_share
    a_r = mu * 9.81 * lf / L / ((1 - share) + mu * h / L)
    a_f = mu * 9.81 * (L - lf) / L / (share - mu * h / L) if share > mu * h / L else np.inf
    assert slip_limited_decel(sc, 0.1, "axle") == pytest.approx(min(a_r, a_f), rel=1e-5)


def test_max_decel_is_the_control_law():
    # u = -(0.1+0.04)(2-0) - (0.2+0.1)(3-1) - 0.08*2 - 0.05*3 = -0.28-0.6-0.16-0.15 = -1.19
    assert F.max_decel(2.0, 0.0, 3.0, 1.0, 0.1, 0.2, 0.08, 0.05, 0.04, 0.1) == pytest.approx(1.19)
    assert F.max_decel(2.0, 0.0, 3.0, 1.0, 0.1, 0.2, 0.08, 0.05, 0.04, 0.1, theta=0.0) == (
        pytest.approx(0.2 + 0.4 + 0.16 + 0.15)
    )


def test_final_pose_literal_and_corrected():
    assert F.final_pose_literal(1.0, 2.0, -0.5, 4.0) == pytest.approx(1 + 8 - 4)
    assert F.final_pose(0.0, 20.0, -5.0, 2.0) == pytest.approx(40.0 - 10.0)
    assert F.final_pose(0.0, 20.0, -5.0, 10.0) == pytest.approx(40.0)  # clipped at standstill


def test_literal_bound_and_required_decel_hand_values():
    # C kb / (M (cp+dcp)) (1 + n^2/2) - cp0 (p + v n)/(cp+dcp), C/M = 100, kb = 0.1
    v = F.final_relative_distance_literal(158000.0, 1580.0, 0.1, 0.3, 0.2, 0.1, 2.0, -1.0, 0.5)
    assert v == pytest.approx(10.0 / 0.5 * 3.0 - 0.1 * 0.0 / 0.5)
    u = F.max_accel_literal(-4.0, 0.3, 0.2, 0.1, 2.0, 1.0, 0.5)
    assert u == pytest.approx((-4.0 * 0.5 + 0.1 * 2.0) / 3.0)


def test_corrected_kinematics_hand_values():
    # lead: 20*0.05 + 400/10 = 41 m; follower: 25*0.1 + 625/16 = 41.5625 m
    g = F.final_gap(20.0, 20.0, 5.0, 25.0, 8.0, 0.1, 0.05)
    assert g == pytest.approx(20 + 41 - 41.5625)
    a = F.required_decel(g, 20.0, 20.0, 5.0, 25.0, 0.1, 0.05)
    assert a == pytest.approx(8.0)
    assert F.required_decel(1e3, 20.0, 20.0, 5.0, 25.0, 0.1, 0.05) == math.inf


def test_consistent_decel_solves_the_standstill_condition():
    for k in (0.5, 2.0, 10.0):
        a = F.consistent_decel(k, 20.0, 10.0, 20.0, 5.0, 25.0, 0.1, 0.05)
        e_f = 10.0 - F.final_gap(20.0, 20.0, 5.0, 25.0, a, 0.1, 0.05)
        assert a == pytest.approx(k * e_f, rel=1e-10)
        assert F.tuned_position_gain(a, 20.0, 10.0, 20.0, 5.0, 25.0, 0.1, 0.05) == (
            pytest.approx(k, rel=1e-8)
        )


@pytest.mark.parametrize("v_follow", [15.0, 25.0, 35.0])
@pytest.mark.parametrize("a_cap", [4.0, 9.0, 18.0])
def test_bound_monotone_in_r_and_dcp(v_follow, a_cap):
    ts, tau = 0.01, 0.05

    def bound(r, k):
        return F.final_distance_bound(k, a_cap, 20.0, 10.0, 20.0, 5.0, v_follow, r * ts + tau, tau)

    rs = np.arange(0, 120, 5)
    ks = np.linspace(0.5, 20.0, 25)
    b_r = np.array([bound(r, 2.0) for r in rs])
    assert np.all(np.diff(b_r) < 0)  # shorter r -> larger bound (strictly)
    b_k = np.array([bound(30, k) for k in ks])
    assert np.all(np.diff(b_k) >= -1e-12)  # larger Delta c^p -> bound not smaller
    req = [F.required_decel(5.0, 20.0, 20.0, 5.0, v_follow, r * ts + tau, tau) for r in rs]
    finite = np.isfinite(req)
    assert np.all(np.diff(np.asarray(req)[finite]) > 0)  # required decel falls as r shrinks


def test_scheme_bounds_case2():
    sc = case_scenario("case2")
    b = {s: scheme_bounds(sc, s) for s in ("NC", "V2I", "SV2I")}
    assert [b[s]["r_steps"] for s in ("NC", "V2I", "SV2I")] == [70, 7, 3]
    assert b["SV2I"]["final_distance_bound_m"] > b["V2I"]["final_distance_bound_m"]
    assert b["V2I"]["final_distance_bound_m"] > b["NC"]["final_distance_bound_m"]
    assert b["SV2I"]["required_decel_mps2"] < b["NC"]["required_decel_mps2"]
    # a larger Delta c^p raises the bound
    hi = scheme_bounds(sc, "SV2I", dcp_si=5.0)["final_distance_bound_m"]
    assert hi > b["SV2I"]["final_distance_bound_m"]


def test_bounds_cli_json_and_bad_input(tmp_path):
    r = cli("bounds", "scenarios/case2.toml", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for s in ("NC", "V2I", "SV2I"):
        for k in ("r_steps", "max_decel_mps2", "max_slip", "final_distance_bound_m",
                  "required_decel_mps2"):  # fmt: skip
            assert k in d[s]
    bad = cli("bounds", "scenarios/case2.toml", "--set", "analysis.max_slip=2")
    assert bad.returncode == 2
    assert bad.stderr.startswith("error:") and "max_slip" in bad.stderr and "(0, 1)" in bad.stderr
    assert "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_bound_figure_simulates_the_given_scenario(tmp_path):
    """``bounds SCENARIO --figure`` simulates SCENARIO itself (here a slower Case 2) and
    random scenarios around it; the envelope is an upper bound on the simulated
    standstill gap of every collision-free run (docs/model.md section 5)."""
    r = cli(
        "bounds", "scenarios/case2.toml", "--set", "platoon.initial_speeds_kph=[70, 90]",
        "--figure", str(tmp_path), "--random", "4", "--json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)["figure"]["summary"]
    assert summary["scenario"]["runs"] + summary["scenario"]["collisions_excluded"] == 33
    assert summary["scenario"]["envelope_holds_fraction"] == 1.0
    import pandas as pd

    rows = pd.read_csv(tmp_path / "bound_vs_simulation.csv")
    named = rows[~rows["random"]]
    assert set(named["source"]) == {"case2"} and len(rows) == 33 + 4
    for ext in ("png", "pdf"):
        assert (tmp_path / f"bound_vs_simulation.{ext}").stat().st_size > 5_000


@pytest.mark.parametrize(
    "args, word",
    [(["--max-slip", "0"], "--max-slip"), (["--max-slip", "0.1", "--final-gap", "-1"],
                                            "--final-gap"), (["--max-slip", "x"], "--max-slip")],
)  # fmt: skip
def test_tune_bad_input(args, word):
    r = cli("tune", "scenarios/case2.toml", *args)
    assert r.returncode == 2
    assert r.stderr.startswith("error:") and word in r.stderr and "Traceback" not in r.stderr


def test_tune_reports_infeasibility_with_status_1():
    r = cli("tune", "scenarios/case2.toml", "--max-slip", "0.01", "--scheme", "SV2I", "--json")
    assert r.returncode == 1
    assert json.loads(r.stdout)["feasible"] is False
    assert r.stderr.startswith("infeasible:")


def test_tune_case2_sv2i_requirement():
    """Issue 6: tune case2 --max-slip 0.10 --scheme SV2I returns gains whose simulated peak
    slip is at most 0.10 and that avoid the collision (checked again by a fresh simulation)."""
    from v2xsafety.analysis.tuning import gain_scale
    from v2xsafety.control.consensus import Gains
    from v2xsafety.experiments.platoon import simulate_platoon

    r = cli("tune", "scenarios/case2.toml", "--max-slip", "0.10", "--scheme", "SV2I", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    sc = case_scenario("case2")
    gains = sc.section_params("consensus").replace(delta_cp=d["delta_cp"], delta_cv=d["delta_cv"])
    sc = sc.replace(consensus=gains)
    assert Gains.from_params(sc.section_params("consensus")).delta_cp == pytest.approx(
        d["delta_cp"] * gain_scale(sc)
    )
    res = simulate_platoon(sc, scheme="SV2I")
    m = res.metrics
    assert max(m["max_slip_front"][0, 1], m["max_slip_rear"][0, 1]) <= 0.10
    assert not m["collision"][0, 1]


def test_tune_by_lateral_reserve():
    """--min-lateral-reserve R is the slip limit at which eq. (1.13) leaves R of the
    cornering force; the tuned gains, simulated afresh, keep at least R on both axles."""
    from v2xsafety.experiments.platoon import simulate_platoon
    from v2xsafety.vehicle.combined_slip import slip_for_reserve

    r = cli("tune", "scenarios/case2.toml", "--min-lateral-reserve", "0.8", "--grid", "9", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    sc = case_scenario("case2")
    assert d["lateral_reserve_limit"] == 0.8
    assert d["max_slip_limit"] == pytest.approx(slip_for_reserve(0.8, sc.tyre), rel=1e-12)
    gains = sc.section_params("consensus").replace(delta_cp=d["delta_cp"], delta_cv=d["delta_cv"])
    sc = sc.replace(consensus=gains)
    m = simulate_platoon(sc, scheme="SV2I").metrics
    assert min(m["lateral_reserve_front"][0, 1], m["lateral_reserve_rear"][0, 1]) >= 0.8
    both = cli("tune", "scenarios/case2.toml", "--min-lateral-reserve", "0.8", "--max-slip", "0.1")
    assert both.returncode == 2 and "not allowed with" in both.stderr
    low = cli("tune", "scenarios/case2.toml", "--min-lateral-reserve", "0.01")
    assert_input_error(low, "--min-lateral-reserve", "allowed (")


def test_tuning_stability_check_has_the_scenario_headway():
    """is_stable checks the loop of the scenario's spacing policy: at T_s = 0.4 s the
    add-on gains are stable with constant spacing, but a 1 s headway (velocity feedback
    K_v + h K_p) makes the held-input loop unstable (spectral radius 1.42)."""
    from v2xsafety.analysis.tuning import is_stable
    from v2xsafety.control.consensus import Gains

    for h, stable in ((0.0, True), (1.0, False)):
        sc = case_scenario(
            "case2", ["controller.sample_time_s=0.4", f"controller.time_headway_s={h}"]
        )
        g = Gains.from_params(sc.section_params("consensus"))
        assert is_stable(sc, g.delta_cp, g.delta_cv) is stable


def test_literal_bounds_use_the_spacing_errors_of_eq_1_with_headway():
    """The literal forms take eq. (1)'s p^1 at k + r + tau_p from control.spacing: a time
    headway h adds h v_1 to it (the desired gap is d + h v_1), which moves the literal
    final distance by -c_0^p h v_1 / (c^p + Delta c^p); the corrected forms (errors at
    standstill, where h v = 0) do not move."""
    from v2xsafety.constants import KPH
    from v2xsafety.control.consensus import Gains

    sc0 = case_scenario("case2")
    sch = case_scenario("case2", ["controller.time_headway_s=0.5"])
    g = Gains.from_params(sc0.section_params("consensus"))
    v1 = sc0.platoon.initial_speeds_kph[1] * KPH
    b0, bh = scheme_bounds(sc0, "SV2I"), scheme_bounds(sch, "SV2I")
    shift = -g.cp0 * 0.5 * v1 / (g.cp + g.delta_cp)
    assert bh["final_distance_literal"] - b0["final_distance_literal"] == pytest.approx(
        shift, rel=1e-9
    )
    assert bh["final_distance_bound_m"] == b0["final_distance_bound_m"]
    assert bh["max_decel_mps2"] == b0["max_decel_mps2"]


@pytest.mark.parametrize("scheme", ["NC", "SV2I"])
def test_zero_gains_error_names_the_controller_fields(scheme):
    """Zero position gains: the bounds (and the analytic tuning) name the scenario's
    controller fields, not the internal K of the Sec. 4 formulas."""
    from v2xsafety.analysis.tuning import analytic_tune
    from v2xsafety.errors import InputError

    zero = ["consensus.cp=0", "consensus.cp0=0", "consensus.delta_cp=0"]
    sc = case_scenario("case2", zero)
    with pytest.raises(InputError) as exc:
        scheme_bounds(sc, scheme)
    msg = str(exc.value)
    assert "consensus.cp + " in msg and "consensus.cp0" in msg and "is out of range" in msg
    assert ("consensus.delta_cp" in msg) == (scheme != "NC")
    assert "position gain K" not in msg
    if scheme == "NC":
        with pytest.raises(InputError, match=r"consensus\.cp \+ consensus\.cp0"):
            analytic_tune(sc, "NC", 0.1)


def test_bounds_cli_zero_gains_names_the_fields(tmp_path):
    r = cli("bounds", "scenarios/case2.toml", "--set", "consensus.cp=0", "--set",
            "consensus.cp0=0", "--set", "consensus.delta_cp=0")  # fmt: skip
    assert_input_error(r, "consensus.cp + consensus.cp0")


def test_bounds_say_when_the_road_cannot_give_the_deceleration():
    """Review finding: on ice Sec. 4's linear tyre asks 9.5 m/s^2 (a 'slip' of 1.2) where
    the tyres give 0.65 m/s^2 at kappa_bar; bounds says so, per scheme, in one line."""
    from v2xsafety.cli.bounds import road_warnings

    ice = scenario_bounds(case_scenario("case2", ["tyre.surface=ice"]), ("NC", "V2I", "SV2I"))
    assert all(b["tyre_limited_decel_mps2"] < 1.0 for b in ice.values())
    assert [w.split(":")[0] for w in road_warnings(ice)] == ["NC", "V2I", "SV2I"]
    dry = scenario_bounds(case_scenario("case2"), ("V2I", "SV2I"))
    assert road_warnings(dry) == []  # the warned schemes ask less than the dry road gives
    r = cli("bounds", "scenarios/case2.toml", "--set", "tyre.surface=ice", "--json")
    assert r.returncode == 0, r.stderr
    assert len(json.loads(r.stdout)["warnings"]) == 3
