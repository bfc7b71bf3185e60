"""Start where the law is at rest (issue 24, item 2): ``platoon.start = "equilibrium"``
places each follower at its law's desired gap at its initial speed, the law exposes its
spacing policy, and ``--set`` takes a scalar for a list as ``--param`` does."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from v2xsafety.constants import KPH
from v2xsafety.control.laws import get_law
from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.platoon import initial_requests
from v2xsafety.scenario import dump_scenario, load_scenario
from v2xsafety.scenario.loader import scenario_from_dict
from v2xsafety.scenario.parts import law_spacing_policy

SPEEDS = [90.0, 90.0, 72.0, 108.0]
MIXED = ['vehicle.preset=["car","van","car","car"]', f"platoon.initial_speeds_kph={SPEEDS}"]


def test_consensus_equilibrium_gaps_cg_to_cg():
    """Consensus: d + h v_i centre to centre, per follower at its own speed (h = 0.5 s)."""
    sc = load_scenario(None, [*MIXED, "platoon.start=equilibrium",
                              "controller.time_headway_s=0.5"])  # fmt: skip
    want = [10.0 + 0.5 * v * KPH for v in SPEEDS[1:]]
    np.testing.assert_allclose(sc.platoon.initial_gaps_m, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sc.cg_gaps_m(), want, rtol=0, atol=1e-12)
    # written as bumper gaps: minus half of both lengths (the van has its own length)
    bump = load_scenario(None, [*MIXED, "platoon.start=equilibrium",
                                "controller.time_headway_s=0.5",
                                "platoon.initial_gap_reference=bumper"])  # fmt: skip
    np.testing.assert_allclose(bump.cg_gaps_m(), want, rtol=0, atol=1e-12)
    lengths = [bump._length(i) for i in range(4)]
    assert lengths[1] != lengths[0]
    half = [0.5 * (lengths[k] + lengths[k + 1]) for k in range(3)]
    np.testing.assert_allclose(bump.platoon.initial_gaps_m, np.subtract(want, half), atol=1e-12)


@pytest.mark.parametrize("law", ["acc", "cacc"])
def test_acc_cacc_equilibrium_gaps_bumper_to_bumper(law):
    """ACC and CACC: s_0 + h v_i bumper to bumper; times platoon.gap_factor."""
    sc = load_scenario(None, [*MIXED, f"controller.law={law}", "platoon.start=equilibrium",
                              "platoon.initial_gap_reference=bumper"])  # fmt: skip
    p = sc.section_params(law)
    want = [p.standstill_gap_m + p.time_gap_s * v * KPH for v in SPEEDS[1:]]
    np.testing.assert_allclose(sc.platoon.initial_gaps_m, want, atol=1e-12)
    pol = law_spacing_policy(sc)
    assert (pol.standstill_m, pol.headway_s, pol.reference) == (
        p.standstill_gap_m, p.time_gap_s, "bumper")
    far = load_scenario(None, [*MIXED, f"controller.law={law}", "platoon.start=equilibrium",
                               "platoon.initial_gap_reference=bumper", "platoon.gap_factor=1.5"])
    np.testing.assert_allclose(far.platoon.initial_gaps_m, 1.5 * np.array(want), atol=1e-12)


@pytest.mark.parametrize("law", ["consensus", "acc"])
def test_at_equilibrium_the_law_asks_nothing(law):
    """Equal speeds at the equilibrium gaps: every follower's request right after a warning
    is 0 for the consensus law (its add-on multiplies zero errors) and, for ACC, only its
    warning response, lambda (h_w - h) v / h of braking; 0 without the response (the
    paper's 20 m start asks +5.6 m/s^2 in Case 1)."""
    sc = load_scenario(None, [f"controller.law={law}", "platoon.initial_speeds_kph=[80,80,80]",
                              "platoon.start=equilibrium"])  # fmt: skip
    want = -0.4 * 0.7 * 80 * KPH / 1.5 if law == "acc" else 0.0
    np.testing.assert_allclose(initial_requests(sc), want, atol=1e-12)
    if law == "acc":
        quiet = sc.replace(acc=sc.section_params("acc").replace(warning_response="none"))
        np.testing.assert_allclose(initial_requests(quiet), 0.0, atol=1e-12)
    paper = load_scenario("scenarios/case1.toml")
    assert initial_requests(paper)[0] > 5.0


def test_equilibrium_start_holds_while_the_lead_cruises():
    """A consensus platoon with a 0.8 s headway started at equilibrium keeps its gaps
    (within 0.3 m, the powertrain's lag against the road load) for 10 s of cruising."""
    sc = load_scenario(None, ["platoon.initial_speeds_kph=[90,90,90]", "platoon.start=equilibrium",
                              "controller.time_headway_s=0.8", "lead.behaviour=phases",
                              "lead.phase_durations_s=[100]", "lead.phase_accels_mps2=[0]",
                              "sim.horizon_s=10", "comm.scheme=NC"])  # fmt: skip
    res = simulate_platoon(sc, warn=False)  # cruising: they move at the horizon by design
    for i in (1, 2):
        g = res.vehicle_trace(i - 1)["position_m"] - res.vehicle_trace(i)["position_m"]
        assert np.max(np.abs(g - sc.cg_gaps_m()[i - 1])) < 0.3


def test_equilibrium_start_is_stated_and_reloads():
    """The resolved scenario states the gaps used; loading it back gives the same scenario.
    A gap list of another length is ignored under start = equilibrium."""
    sc = load_scenario(None, [*MIXED, "platoon.start=equilibrium", "platoon.initial_gaps_m=[5]"])
    text = dump_scenario(sc)
    assert 'start = "equilibrium"' in text and "initial_gaps_m = [10.0, 10.0, 10.0]" in text
    import tomllib

    assert scenario_from_dict(tomllib.loads(text)) == sc


def test_equilibrium_start_errors_are_one_line():
    with pytest.raises(InputError, match=r"platoon\.gap_factor = 2\.0 is not allowed with start"):
        load_scenario(None, ["platoon.gap_factor=2"])
    with pytest.raises(InputError, match=r"controller\.law = 'aeb': the law declares no spacing"):
        load_scenario(None, ["controller.law=aeb", "platoon.start=equilibrium"])
    assert get_law("aeb").spacing is None
    with pytest.raises(InputError, match=r"platoon\.start = 'nope' is not allowed"):
        load_scenario(None, ["platoon.start=nope"])


def test_set_takes_a_scalar_for_a_list_as_param_does():
    """``--set platoon.initial_gaps_m=12`` sets every gap (one per follower), also when the
    speeds come later on the line; other list fields keep their length."""
    sc = load_scenario(None, ["platoon.initial_gaps_m=12",
                              "platoon.initial_speeds_kph=[80,80,80,80,80,80]"])  # fmt: skip
    assert sc.platoon.initial_gaps_m == (12.0,) * 5
    sc = load_scenario("scenarios/case2.toml", ["platoon.initial_gaps_m=30"])
    assert sc.platoon.initial_gaps_m == (30.0,)
    sc = load_scenario(None, ["platoon.initial_speeds_kph=[80,80,80]",
                              "platoon.initial_speeds_kph=70", "platoon.initial_gaps_m=15"])
    assert sc.platoon.initial_speeds_kph == (70.0,) * 3
    assert sc.platoon.initial_gaps_m == (15.0,) * 2
    with pytest.raises(InputError, match=r"initial_gaps_m"):
        load_scenario(None, ["platoon.initial_gaps_m=-1"])
    with pytest.raises(InputError, match="expected a list"):
        load_scenario(None, ['platoon.initial_gaps_m="12"'])


def test_the_issue_case_starts_at_rest_and_stops_colliding():
    """The issue's trap: 20 m bumper gaps under the consensus law (10 m CG slot) make most
    followers collide under V2I and SV2I (the law asks +78 m/s^2 right after the warning);
    started at equilibrium, V2I and SV2I avoid every collision and no warning is given."""
    base = ['vehicle.preset=["car","car","car","van","car","car"]',
            "platoon.initial_speeds_kph=[80,80,80,80,80,80]", "sim.horizon_s=15"]  # fmt: skip
    trap = load_scenario("scenarios/case2.toml", [*base, "platoon.initial_gaps_m=20",
                                                  "platoon.initial_gap_reference=bumper"])
    rest = load_scenario("scenarios/case2.toml", [*base, "platoon.start=equilibrium"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for s in ("V2I", "SV2I"):
            assert simulate_platoon(trap, scheme=s).metrics["collision"][0, 1:].sum() >= 3
    assert initial_requests(trap).max() == pytest.approx(77.8, abs=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for s in ("V2I", "SV2I"):
            assert not simulate_platoon(rest, scheme=s, n_runs=4).metrics["collision"][:, 1:].any()
