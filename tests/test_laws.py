"""Control laws as parts: the built-ins against hand computations and their equilibria,
a law defined here (outside the package) end to end, actuator limits and the warning of
a platoon that starts far from its spacing policy's equilibrium."""

from __future__ import annotations

import json
import textwrap
import warnings
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numba import njit

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.context import EngineContext
from v2xsafety.control.laws import (
    get_law,
    law_names,
    pack_law_row,
    register_law,
    spacing_policy_of,
    unregister_law,
    warning_response_of,
)
from v2xsafety.control.laws.acc import acc_law
from v2xsafety.control.laws.aeb import aeb_law
from v2xsafety.control.laws.base import N_OBS, O_A, O_GAP, O_P, O_T, O_U, O_V, O_VE, SpacingPolicy
from v2xsafety.control.laws.cacc import cacc_law
from v2xsafety.control.laws.consensus import consensus_law
from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario, reproduce
from v2xsafety.experiments.platoon import EquilibriumWarning
from v2xsafety.experiments.sweep import parse_axis, run_sweep
from v2xsafety.params import Params, param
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
    # the interface before issue 22, pack(scenario): still runs, with a DeprecationWarning
    with pytest.warns(DeprecationWarning, match=r"pack\(scenario\) is deprecated"):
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

    register_law("plugin_law", gap_law, pack=lambda params, ctx: [0.5, 1.2], replace=True)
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
    sw = run_main("sweep", "scenarios/case2.toml", "--set", f"controller.law={law}",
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
    the tyres, not the powertrain.  A follower starting below 0.2 km/h is left to the
    known-bug test below (its drive-off chatters; a random draw found 0.0078 km/h in CI,
    2026-12-18, where this read ``> 0``)."""
    v_f = min(max(v_lead + dv, 0.0), 250.0)
    assume(v_f >= 0.2)
    sc = case_scenario("case2", [f"controller.law={law}", f"controller.max_accel_mps2={amax}",
                                 f"platoon.initial_speeds_kph=[{v_lead}, {v_f}]",
                                 f"platoon.initial_gaps_m=[{gap}]", "sim.horizon_s=6",
                                 "sim.trace_every=1", "contact.enabled=false"])  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate_platoon(sc, scheme="SV2I")
    a = res.vehicle_trace(1)["accel_mps2"]
    assert np.nanmax(a) <= amax + 1e-9


@pytest.mark.xfail(strict=True, reason="known bug: drive-off from exactly 0 km/h chatters")
@pytest.mark.parametrize("v_f", [0.0, 30.0 - 29.9921875])  # km/h: at rest, and just above
def test_drive_off_from_exactly_standstill_stays_below_the_ceiling(v_f):
    """Known bug, kept visible (strict xfail: it fails today, and passes once fixed, which
    then turns this test red until the mark is removed).  A follower at exactly 0 km/h
    (wheels at rest) asked to drive off: below the slip's standstill threshold (1.5) the
    tyres carry no force, the driven wheel spins up freely, then the slip jumps to 1 and
    full friction throws the car forward; measured accelerations of +-5..9 m/s^2 for a few
    ms against the 1 m/s^2 cap (hypothesis found it: consensus, gap 8 m, lead 30 km/h).
    From 0.2 km/h on the cap holds (max 0.99987 m/s^2).  A fix is a stick mode at
    standstill (wheels and body together until the slip is defined)."""
    sc = case_scenario("case2", ["controller.law=consensus", "controller.max_accel_mps2=1",
                                 f"platoon.initial_speeds_kph=[30, {v_f}]",
                                 "platoon.initial_gaps_m=[8]", "sim.horizon_s=6",
                                 "sim.trace_every=1", "contact.enabled=false"])  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate_platoon(sc, scheme="SV2I")
    assert np.nanmax(res.vehicle_trace(1)["accel_mps2"]) <= 1.0 + 1e-9


@dataclass(frozen=True)
class _GapParams(Params):
    """The section of a user's law (a plugin's, defined outside the package)."""

    section: ClassVar[str] = "gaplaw"

    gap_m: float = param(5.0, "m", "bumper gap held", gt=0.0, le=100.0)
    gain_per_s2: float = param(0.5, "1/s^2", "gain on the gap error", gt=0.0, le=10.0)


def test_a_law_sees_only_its_own_section_and_the_engine_context():
    """Issue 22, item 2: pack(params, ctx), spacing(params), warning_response(params)."""
    seen = []

    def pack(params, ctx):
        seen.append((params, ctx))
        return [params.gap_m, params.gain_per_s2, ctx.sample_time_s, ctx.n_vehicles]

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the current interface: no deprecation
        law = register_law(
            "gaplaw", _proportional_gap, pack=pack, params=_GapParams, replace=True,
            spacing=lambda p: SpacingPolicy(p.gap_m, 0.0, "bumper"),
            warning_response=lambda p: f"holds {p.gap_m:g} m",
        )  # fmt: skip
    try:
        _check_gaplaw(law, seen)
    finally:
        unregister_law("gaplaw")  # its [gaplaw] section must not reach other tests
    assert "gaplaw" not in load_scenario(None).to_dict()
    with pytest.raises(InputError, match="built-in"):
        unregister_law("acc")


def _check_gaplaw(law, seen):
    assert not law.legacy
    sc = load_scenario(None, ["controller.law=gaplaw", "gaplaw.gap_m=7",
                              "controller.sample_time_s=0.02"])  # fmt: skip
    assert pack_law_row(sc).tolist() == [7.0, 0.5, 0.02, 2.0]
    params, ctx = seen[-1]
    assert params == sc.section_params("gaplaw") and isinstance(params, _GapParams)
    assert ctx == EngineContext(0.02, sc.sim.dt_s, 2, sc.sim.seed, sc.sim.horizon_s)
    assert spacing_policy_of(sc) == SpacingPolicy(7.0, 0.0, "bumper")
    assert warning_response_of(sc) == "holds 7 m"
    # without any scenario: the section and a context of one's own
    assert law.row_of(_GapParams(gap_m=3.0), EngineContext()).tolist() == [3.0, 0.5, 0.01, 2.0]
    assert "gaplaw" in load_scenario(None).to_dict()  # the law owns its section


def test_a_law_of_the_old_interface_still_runs_with_a_deprecation_warning():
    """pack(scenario) (one argument): its callables get the scenario, as before."""
    with pytest.warns(DeprecationWarning, match=r"pack\(scenario\) is deprecated"):
        old = register_law(
            "old_law", _proportional_gap, replace=True,
            pack=lambda sc: [sc.controller.sample_time_s, 0.5, 1.2],
            spacing=lambda sc: SpacingPolicy(sc.controller.standstill_spacing_m, 0.0),
        )  # fmt: skip
    try:
        sc = load_scenario(None, ["controller.law=old_law"])
        assert old.legacy and pack_law_row(sc).tolist() == [0.01, 0.5, 1.2]
        assert spacing_policy_of(sc).standstill_m == sc.controller.standstill_spacing_m
        with pytest.raises(InputError, match=r"pack\(scenario\)"):
            old.row_of(None, EngineContext())
    finally:
        unregister_law("old_law")


def test_the_builtin_laws_pack_from_their_section_alone():
    """The built-ins' rows from their own sections and a context equal those the
    scenario gives (and so the engine's): no law reads another section."""
    sc = load_scenario(None, ["sim.seed=12345", "controller.sample_time_s=0.02"])
    for name in ("consensus", "acc", "cacc", "aeb"):
        law = get_law(name)
        own = sc.section_params(name)
        np.testing.assert_array_equal(
            law.row_of(own, sc.engine_context()),
            pack_law_row(sc.replace(controller=sc.controller.replace(law=name))),
        )
    cacc = get_law("cacc").row_of(sc.section_params("cacc"), sc.engine_context())
    assert cacc[5] == 0.02 and cacc[12] == 12345.0  # T_s and the seed: from the context


def test_parts_need_nothing_from_the_scenario_package():
    """A plugin that registers a law and a delivery model imports no ``v2xsafety.scenario``
    (issue 22, item 2), checked in a fresh interpreter."""
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from numba import njit
        from v2xsafety.comm.models import DeliveryModel, register_delivery_model
        from v2xsafety.context import EngineContext
        from v2xsafety.control.laws import register_law

        @njit
        def law(i, obs, W, theta_i, row):
            return row[0]

        class Fixed(DeliveryModel):
            def draw_warned(self, comm, seed, runs, n_followers, **load):
                return np.full((runs.size, n_followers), 0.05)

        lw = register_law("nosc_law", law, pack=lambda params, ctx: [ctx.sample_time_s])
        register_delivery_model(Fixed("NOSC"))
        assert lw.row_of(None, EngineContext()).tolist() == [0.01]
        print(sorted(m for m in sys.modules if m.startswith("v2xsafety.scenario")))
        """
    )
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_aeb_publishes_its_events_by_name():
    """The FCW and first-braking times are the law's named outputs (EVENTS, event_times):
    a VUT closing at 10 m/s from 20 m (TTC 2 s < aeb.fcw_ttc_s = 2.6 s) issues its FCW
    when the sensor's first sample (t = 0) is delivered, sensor_latency_s = 0.05 s later;
    the human driver brakes driver_reaction_s = 1.2 s after it."""
    law = get_law("aeb")
    assert law.events == ("fcw", "brake") and law.event_index("brake") == 1
    with pytest.raises(InputError, match="no event 'impact'"):
        law.event_index("impact")
    row = law.row(load_scenario(None, ["controller.law=aeb"]))
    obs, W, out = np.zeros((2, N_OBS)), np.zeros((2, 2)), np.empty(2)
    law.event_times(obs, 1, out)
    assert np.isnan(out).all()  # nothing happened yet
    obs[:, O_V] = [10.0, 20.0]
    obs[:, O_GAP] = [np.inf, 20.0]
    for k in range(130):  # 1.3 s at T_s = 0.01 s; the state is held (no dynamics)
        obs[:, O_T] = k * 0.01
        aeb_law(1, obs, W, 0.0, row)
    law.event_times(obs, 1, out)
    assert out[0] == pytest.approx(0.05)
    assert out[1] == pytest.approx(0.05 + 1.2)


def test_a_run_records_the_laws_published_events():
    """Issue 22, item 3: a law's events are named outputs of every run
    (``PlatoonResult.events``), recorded by the engine from the memory each run ended
    with.  Checked against the trace: the aeb follower's "brake" event is the first
    controller step whose requested acceleration is negative (the trace's sample at t
    holds the request of the step at t - T_s), its FCW comes no later;
    the lead (not driven by the law) has none; the times do not depend on the batch (a
    run alone equals the same run in a batch crossing a block boundary); a law that
    publishes no events has none."""
    sc = case_scenario("case2", ["controller.law=aeb", "sim.trace_every=10"])
    res = simulate_platoon(sc, scheme="NC", n_runs=1, n_trace=1, warn=False)
    assert set(res.events) == {"fcw", "brake"}
    assert all(v.shape == (1, 2) for v in res.events.values())
    assert np.isnan(res.events["fcw"][0, 0]) and np.isnan(res.events["brake"][0, 0])
    req = res.vehicle_trace(1)["requested_accel_mps2"]
    first = res.time_s[np.nonzero(req < 0.0)[0][0]]
    ts = sc.controller.sample_time_s
    assert res.events["brake"][0, 1] == pytest.approx(first - ts, abs=1e-9)
    assert res.events["fcw"][0, 1] <= res.events["brake"][0, 1]
    batch = simulate_platoon(sc, scheme="SV2I", n_runs=35, n_trace=0, warn=False)
    alone = simulate_platoon(sc, scheme="SV2I", n_runs=1, first_run=34, n_trace=0, warn=False)
    for name in ("fcw", "brake"):
        np.testing.assert_array_equal(batch.events[name][34], alone.events[name][0])
    assert simulate_platoon(case_scenario("case2", []), n_runs=1, warn=False).events == {}


def test_nothing_outside_the_aeb_module_reads_its_memory_layout():
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "src" / "v2xsafety"
    readers = [
        str(p.relative_to(src))
        for p in src.rglob("*.py")
        if p.name != "aeb.py" and any(k in p.read_text() for k in ("K_TFCW", "K_TBRAKE"))
    ]
    assert not readers, readers


def test_pack_law_row_takes_a_law_object_or_a_name():
    """For callers handed a part rather than a name (``law=law_or_name``)."""
    sc = load_scenario(None, ["controller.law=acc"])
    np.testing.assert_array_equal(pack_law_row(sc, get_law("cacc")),
                                  get_law("cacc").row(sc))  # fmt: skip
    np.testing.assert_array_equal(pack_law_row(sc, "CACC"), get_law("cacc").row(sc))
    np.testing.assert_array_equal(pack_law_row(sc), get_law("acc").row(sc))


def test_a_one_argument_pack_is_legacy_only_when_it_takes_the_scenario():
    """Issue 22 review, item 4: ``pack(scenario)`` (or ``sc``) is the old interface, with a
    DeprecatedInterfaceWarning (a DeprecationWarning shown by default); a one-argument
    ``pack`` of any other name is an InputError, not silently handed a scenario."""
    from v2xsafety.control.params import DeprecatedInterfaceWarning

    with pytest.raises(InputError, match=r"^control law 'onearg_law': pack takes \(params, ctx\)$"):
        register_law("onearg_law", _proportional_gap, pack=lambda params: [5.0, 0.5, 1.2])
    assert "onearg_law" not in law_names()
    for old in (lambda scenario: [5.0, 0.5, 1.2], lambda sc: [5.0, 0.5, 1.2]):
        with pytest.warns(DeprecatedInterfaceWarning, match="'The house as parts'"):
            law = register_law("legacy_law", _proportional_gap, pack=old, replace=True)
        assert law.legacy
    unregister_law("legacy_law")
    assert issubclass(DeprecatedInterfaceWarning, DeprecationWarning)  # shown: the CLI test


OLD_PLUGIN = textwrap.dedent(
    """
    from numba import njit
    from v2xsafety.control.laws import register_law

    @njit
    def old_gap_law(i, obs, W, theta_i, row):
        return row[0]

    register_law("old_plugin_law", old_gap_law, pack=lambda scenario: [0.0])
    """
)


def test_the_cli_prints_a_plugin_interface_deprecation_as_one_line(tmp_path):
    """Item 5: a --plugin of the old form gets one ``warning:`` line on stderr; one whose
    one-argument pack does not take the scenario gets one ``error:`` line, exit 2."""
    plugin = tmp_path / "old_laws.py"
    plugin.write_text(OLD_PLUGIN)
    out = run_cli("--plugin", str(plugin), "scenario", "scenarios/case2.toml")
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("warning: "), out.stderr
    assert "pack(scenario) is deprecated" in lines[0] and "The house as parts" in lines[0]
    plugin.write_text(OLD_PLUGIN.replace("lambda scenario:", "lambda params:"))
    bad = run_cli("--plugin", str(plugin), "scenario", "scenarios/case2.toml")
    assert_input_error(bad, "old_plugin_law", "pack takes (params, ctx)")
