"""Control laws as parts: the built-ins against hand computations and their equilibria,
a law defined here (outside the package) end to end, actuator limits and the warning of
a platoon that starts far from its spacing policy's equilibrium."""

from __future__ import annotations

import json
import textwrap
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from tests.helpers import assert_input_error, run_cli
from v2xsafety.control.laws import get_law, law_names, register_law
from v2xsafety.control.laws.acc import acc_law
from v2xsafety.control.laws.base import N_OBS, O_A, O_GAP, O_P, O_U, O_V, O_VE
from v2xsafety.control.laws.cacc import cacc_law
from v2xsafety.control.laws.consensus import consensus_law
from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario, reproduce
from v2xsafety.experiments.platoon import EquilibriumWarning
from v2xsafety.experiments.sweep import parse_axis, run_sweep
from v2xsafety.scenario import load_scenario


def _obs(n=3):
    obs = np.zeros((n, N_OBS))
    obs[:, O_V] = [20.0, 22.0, 21.5]
    obs[:, O_A] = [-1.0, 0.5, -0.2]
    obs[:, O_U] = [-1.2, 0.4, -0.3]
    obs[:, O_P] = [0.0, 3.0, 1.5]
    obs[:, O_VE] = [0.0, 2.0, 1.5]
    obs[:, O_GAP] = [np.inf, 30.0, 25.0]
    return obs


def test_consensus_step_by_hand():
    """Eq. (4) for follower 2 with predecessor topology: by hand."""
    obs = _obs()
    W = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    row = np.array([0.0, 1.0, 2.0, 0.5, 0.25, 0.4, 0.8])
    # theta = 1: (cp + dcp) (p2 - p1) + (cv + dcv) (v2 - v1), plus absolute terms
    u = -0.5 * 1.5 - 0.25 * 1.5 - (1.4 * (1.5 - 3.0) + 2.8 * (1.5 - 2.0))
    assert consensus_law(2, obs, W, 1.0, row) == pytest.approx(u, rel=1e-15)
    u0 = -0.5 * 1.5 - 0.25 * 1.5 - (1.0 * (1.5 - 3.0) + 2.0 * (1.5 - 2.0))
    assert consensus_law(2, obs, W, 0.0, row) == pytest.approx(u0, rel=1e-15)


def test_acc_step_by_hand():
    """Rajamani's CTG law (A.1): ((v1 - v2) + lambda (g - s0 - h v2)) / h; warned with
    response "gap": the spacing policy's time gap h + 0.7, the gain still 1/h, capped at 0."""
    obs = _obs()
    row = np.array([1.0, 1.5, 2.0, 0.4, 2.0, 0.7])
    expected = ((22.0 - 21.5) + 0.4 * (25.0 - 2.0 - 1.5 * 21.5)) / 1.5
    assert acc_law(2, obs, np.zeros((3, 3)), 0.0, row) == pytest.approx(expected, rel=1e-15)
    warned = ((22.0 - 21.5) + 0.4 * (25.0 - 2.0 - 2.2 * 21.5)) / 1.5
    assert acc_law(2, obs, np.zeros((3, 3)), 1.0, row) == pytest.approx(warned, rel=1e-15)
    row[4] = 0.0  # response none: the warning changes nothing
    assert acc_law(2, obs, np.zeros((3, 3)), 1.0, row) == pytest.approx(expected, rel=1e-15)
    obs[2, O_GAP] = 80.0  # a long gap: the law asks to accelerate, brake-only caps it
    assert acc_law(2, obs, np.zeros((3, 3)), 0.0, row) > 0.0
    row[4] = 1.0
    assert acc_law(2, obs, np.zeros((3, 3)), 1.0, row) == 0.0


def test_cacc_step_by_hand():
    """Ploeg et al. (C.1), one forward-Euler step of T_s from the previous request."""
    obs = _obs()
    h, r, kp, kd, ts = 0.7, 2.0, 0.2, 0.7, 0.01
    # response gap (+0.8 s), ideal link, then the periodic link's four fields, seed, run
    row = np.array([2.0, h, r, kp, kd, ts, 2.0, 0.8, 0.0, 0.1, 0.02, 0.0, 0.0, 0.0])
    e = 25.0 - r - h * 21.5
    de = 22.0 - 21.5 - h * (-0.2)
    u_prev = -0.3
    du = (-u_prev + kp * e + kd * de + 0.4) / h
    assert cacc_law(2, obs, np.zeros((3, 3)), 0.0, row) == pytest.approx(-0.3 + ts * du)
    # warned: the spacing error with h + 0.8; its rate and the filter still with h
    hw = h + 0.8
    e_w = 25.0 - r - hw * 21.5
    du_w = (-u_prev + kp * e_w + kd * de + 0.4) / h
    assert cacc_law(2, obs, np.zeros((3, 3)), 1.0, row) == pytest.approx(-0.3 + ts * du_w)


@pytest.mark.parametrize("law", ["acc", "cacc"])
def test_laws_zero_at_their_equilibrium(law):
    """At the documented equilibrium (equal speeds, gap s0 + h v, no requests) u = 0."""
    v = 25.0
    sc = load_scenario(None, [f"controller.law={law}"])
    p = sc.section_params(law)
    obs = np.zeros((2, N_OBS))
    obs[:, O_V] = v
    obs[:, O_GAP] = [np.inf, p.standstill_gap_m + p.time_gap_s * v]
    row = get_law(law).row(sc)
    assert get_law(law).kernel(1, obs, np.zeros((2, 2)), 0.0, row) == pytest.approx(0.0, abs=1e-12)


def _cruise(law: str, gap_m: float, v_kph: float = 90.0, n: int = 2):
    """A platoon at the law's equilibrium behind a lead that cruises for the horizon."""
    return [
        f"controller.law={law}",
        "lead.behaviour=phases",
        "lead.phase_durations_s=[100]",
        "lead.phase_accels_mps2=[0]",
        f"platoon.initial_speeds_kph=[{', '.join([str(v_kph)] * n)}]",
        f"platoon.initial_gaps_m=[{', '.join([str(gap_m)] * (n - 1))}]",
        "sim.horizon_s=10",
        "comm.scheme=NC",
    ]


@pytest.mark.parametrize("law", ["consensus", "acc", "cacc"])
def test_engine_holds_each_law_at_equilibrium(law):
    """Simulated for 10 s at the equilibrium gap, the follower keeps its gap and speed
    (within what the powertrain's lag against the road load costs both vehicles alike:
    stated tolerance 0.3 m on the gap, 0.05 m/s on the speed difference)."""
    v = 25.0
    sc0 = load_scenario(None, [f"controller.law={law}"])
    length = sc0.vehicle.length_m
    if law == "consensus":
        gap = sc0.controller.standstill_spacing_m  # CG to CG, h = 0
    else:
        p = sc0.section_params(law)
        gap = p.standstill_gap_m + p.time_gap_s * v + length  # bumper gap -> CG to CG
    sc = load_scenario(None, _cruise(law, gap, v_kph=v * 3.6, n=3))
    res = simulate_platoon(sc, n_runs=1)
    tr = [res.vehicle_trace(i) for i in range(3)]
    for i in (1, 2):
        g = tr[i - 1]["position_m"] - tr[i]["position_m"]
        assert np.max(np.abs(g - gap)) < 0.3, (law, i, np.max(np.abs(g - gap)))
        dv = tr[i - 1]["speed_mps"] - tr[i]["speed_mps"]
        assert np.max(np.abs(dv)) < 0.05
    assert not res.metrics["collision"][0, 1:].any()


def test_default_law_is_consensus_and_registry_lists_builtins():
    assert load_scenario(None).controller.law == "consensus"
    assert law_names()[:3] == ("consensus", "acc", "cacc")
    with pytest.raises(InputError, match=r"controller\.law = 'nope' is not allowed"):
        load_scenario(None, ["controller.law=nope"])


@njit
def _proportional_gap(i, obs, W, theta_i, row):
    # a law defined outside the package: brake to keep row[0] metres of bumper gap
    return row[1] * (obs[i, O_GAP] - row[0]) + row[2] * (obs[i - 1, O_V] - obs[i, O_V])


def test_user_law_end_to_end_through_the_public_api(tmp_path):
    register_law(
        "testfile_law", _proportional_gap, pack=lambda sc: [5.0, 0.5, 1.2], replace=True
    )
    # contact off: an impact would push the lead and so make it depend on the follower
    sc = case_scenario("case2", ["controller.law=testfile_law", "contact.enabled=false"])
    res = simulate_platoon(sc, scheme="SV2I", n_runs=4)
    base = simulate_platoon(case_scenario("case2", ["contact.enabled=false"]), scheme="SV2I",
                            n_runs=4)  # fmt: skip
    assert res.scenario.controller.law == "testfile_law"
    assert np.all(np.isfinite(res.metrics["min_gap_m"][:, 1]))
    assert not np.allclose(res.metrics["min_gap_m"][:, 1], base.metrics["min_gap_m"][:, 1])
    # the lead does not depend on the followers' law
    np.testing.assert_array_equal(res.metrics["max_decel_mps2"][:, 0],
                                  base.metrics["max_decel_mps2"][:, 0])  # fmt: skip
    sw = run_sweep(sc, [parse_axis("danger.lead_decel_mps2=3,6")], schemes=("SV2I",), n_runs=3)
    assert len(sw.columns["scheme"]) == 2
    rep = reproduce(tmp_path / "rep", n_mc=3, overrides=["controller.law=testfile_law"],
                    figures=False)  # fmt: skip
    assert rep.results[("case2", "SV2I")].scenario.controller.law == "testfile_law"


PLUGIN = textwrap.dedent(
    """
    from numba import njit
    from v2xsafety.control.laws import register_law
    from v2xsafety.control.laws.base import O_GAP, O_V

    @njit
    def gap_law(i, obs, W, theta_i, row):
        return row[0] * (obs[i, O_GAP] - 5.0) + row[1] * (obs[i - 1, O_V] - obs[i, O_V])

    register_law("plugin_law", gap_law, pack=lambda sc: [0.5, 1.2], replace=True)
    """
)


def test_user_law_through_the_cli_with_plugin(tmp_path):
    plugin = tmp_path / "my_laws.py"
    plugin.write_text(PLUGIN)
    args = ["--plugin", str(plugin)]
    run = run_cli(*args, "run", "scenarios/case2.toml", "--set", "controller.law=plugin_law",
                  "--json")  # fmt: skip
    assert run.returncode == 0, run.stderr
    row = json.loads(run.stdout)["followers"][0]
    assert row["min_gap_m"] is not None
    sw = run_cli(*args, "sweep", "scenarios/case2.toml", "--set", "controller.law=plugin_law",
                 "--param", "danger.lead_decel_mps2=3,6", "--scheme", "SV2I", "--runs", "2",
                 "--json")  # fmt: skip
    assert sw.returncode == 0, sw.stderr
    rep = run_cli(*args, "reproduce", "--set", "controller.law=plugin_law", "--runs", "2",
                  "--no-figures", "--out", str(tmp_path / "r"), "--json")  # fmt: skip
    assert rep.returncode == 0, rep.stderr
    missing = run_cli("run", "scenarios/case2.toml", "--set", "controller.law=plugin_law")
    assert_input_error(missing, "controller.law", "plugin_law", "consensus")
    bad = run_cli("--plugin", str(tmp_path / "nope.py"), "run", "scenarios/case2.toml")
    assert_input_error(bad, "plugin", "nope.py")


@pytest.mark.parametrize("law", ["acc", "cacc"])
def test_builtin_laws_through_run_sweep_reproduce(law, tmp_path):
    run = run_cli("run", "scenarios/case2.toml", "--set", f"controller.law={law}", "--json")
    assert run.returncode == 0, run.stderr
    sw = run_cli("sweep", "scenarios/case2.toml", "--set", f"controller.law={law}",
                 "--param", f"{law}.time_gap_s=0.8,1.6", "--scheme", "NC", "--runs", "2",
                 "--json")  # fmt: skip
    assert sw.returncode == 0, sw.stderr
    rep = reproduce(tmp_path / "r", n_mc=2, overrides=[f"controller.law={law}"], figures=False)
    assert rep.results[("case1", "NC")].scenario.controller.law == law


def test_register_law_errors():
    with pytest.raises(InputError, match="numba.njit"):
        register_law("plain", lambda i, obs, W, th, row: 0.0)
    with pytest.raises(InputError, match="already registered"):
        register_law("acc", acc_law)
    with pytest.raises(InputError, match="letters, digits"):
        register_law("bad name", acc_law)


def test_acceleration_ceiling_holds_for_any_request():
    """A 40 m gap makes the paper's law ask about +38 m/s^2 right after the warning: the
    measured acceleration stays at controller.max_accel_mps2 (plus the noise-free
    integrator's last-step rounding), and a lower ceiling gives a lower peak."""
    base = ["platoon.initial_gaps_m=[40]"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EquilibriumWarning)
        for amax in (2.0, 1.0):
            sc = case_scenario("case2", [*base, f"controller.max_accel_mps2={amax}",
                                         "sim.trace_every=1"])  # fmt: skip
            res = simulate_platoon(sc, scheme="SV2I")
            a = res.vehicle_trace(1)["accel_mps2"]
            assert np.nanmax(a) <= amax + 1e-9
            assert np.nanmax(a) > 0.5 * amax  # it does accelerate toward the lead


def test_brake_only_after_warning():
    opts = ["platoon.initial_gaps_m=[40]", "controller.brake_only_after_warning=true"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EquilibriumWarning)
        res = simulate_platoon(case_scenario("case2", opts), scheme="SV2I")
        free = simulate_platoon(case_scenario("case2", opts[:1]), scheme="SV2I")
    req = res.vehicle_trace(1)["requested_accel_mps2"]
    t = res.time_s
    informed = t >= res.metrics["braking_start_s"][0, 1]
    assert np.nanmax(req[informed]) <= 0.0
    assert np.nanmax(free.vehicle_trace(1)["requested_accel_mps2"]) > 10.0
    assert res.metrics["min_gap_m"][0, 1] > free.metrics["min_gap_m"][0, 1]


def test_equilibrium_warning_once_on_stderr():
    far = run_cli("run", "scenarios/case2.toml", "--scheme", "SV2I", "--set",
                  "platoon.initial_gaps_m=[40]")  # fmt: skip
    assert far.returncode == 0
    lines = [s for s in far.stderr.splitlines() if s.startswith("warning:")]
    assert len(lines) == 1 and "equilibrium" in lines[0] and "+38" in lines[0], far.stderr
    near = run_cli("run", "scenarios/case2.toml", "--scheme", "SV2I")
    assert "equilibrium" not in near.stderr


@settings(max_examples=25, deadline=None)
@given(
    law=st.sampled_from(["consensus", "acc", "cacc"]),
    gap=st.floats(8.0, 120.0),
    v_lead=st.floats(30.0, 130.0),
    dv=st.floats(-30.0, 30.0),
    amax=st.floats(0.5, 4.0),
)
def test_no_law_accelerates_a_vehicle_above_the_ceiling(law, gap, v_lead, dv, amax):
    """Invariant: whatever a law asks, the measured acceleration of every follower stays at
    or below controller.max_accel_mps2 (the powertrain's cap, eq. (1.8)); tolerance 1e-9.
    Contact off: right after an impact the striking car's wheels, still spinning at its
    speed before the impact, drive it forward through the tyres for a few ms; that is
    the tyres, not the powertrain."""
    v_f = min(max(v_lead + dv, 0.0), 250.0)
    sc = case_scenario("case2", [f"controller.law={law}", f"controller.max_accel_mps2={amax}",
                                 f"platoon.initial_speeds_kph=[{v_lead}, {v_f}]",
                                 f"platoon.initial_gaps_m=[{gap}]", "sim.horizon_s=6",
                                 "sim.trace_every=1", "contact.enabled=false"])  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate_platoon(sc, scheme="SV2I")
    a = res.vehicle_trace(1)["accel_mps2"]
    assert np.nanmax(a) <= amax + 1e-9
