"""The warning reaches every law (issue 24, item 3): each law declares what a received
road-side warning does to it, NC, V2I and SV2I then differ for ACC and CACC, a law without
a response says so in ``run``'s summary, and CACC's V2V link has a delivery model.

Before issue 24 ACC and CACC ignored theta, so NC, V2I and SV2I gave identical numbers for
them ("what V2X adds to CACC" was 0 by construction)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.control.laws import get_law
from v2xsafety.control.laws.base import N_OBS, O_T, O_U
from v2xsafety.control.laws.cacc import R_DELAY, R_LINK, R_LOSS, R_PERIOD, R_RUN, v2v_received
from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.scenario import load_scenario
from v2xsafety.scenario.parts import law_warning_response

#: six vehicles at 80 km/h, a van in the middle, each at its law's equilibrium gap
PLATOON = [
    'vehicle.preset=["car","car","car","van","car","car"]',
    "platoon.initial_speeds_kph=[80,80,80,80,80,80]",
    "platoon.start=equilibrium",
    "sim.horizon_s=12",
]
METRICS = ("min_gap_m", "max_requested_decel_mps2", "max_decel_mps2", "stop_time_s")


def _runs(law: str, extra=(), schemes=("NC", "V2I", "SV2I"), n_runs=8):
    sc = load_scenario("scenarios/case2.toml", [f"controller.law={law}", *PLATOON, *extra])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {s: simulate_platoon(sc, scheme=s, n_runs=n_runs, n_trace=1) for s in schemes}


def test_every_builtin_law_declares_its_response_through_one_interface():
    """consensus: the add-on; acc and cacc: their own callables; aeb: read from its
    ``[aeb] warning_response`` field (aeb.py declares nothing else); none -> None."""
    sc = load_scenario(None)
    assert "add-on" in law_warning_response(sc)
    off = load_scenario(None, ["consensus.delta_cp=0", "consensus.delta_cv=0"])
    assert law_warning_response(off) is None
    for law in ("acc", "cacc"):
        text = law_warning_response(load_scenario(None, [f"controller.law={law}"]))
        assert "brake-only" in text and "time gap" in text, text
        assert law_warning_response(load_scenario(
            None, [f"controller.law={law}", f"{law}.warning_response=none"])) is None
        assert get_law(law).uses_trigger
    aeb = law_warning_response(load_scenario(None, ["controller.law=aeb"]))
    assert aeb.startswith("aeb.warning_response = 'brake'"), aeb
    assert law_warning_response(
        load_scenario(None, ["controller.law=aeb", "aeb.warning_response=ignore"])) is None


@pytest.mark.parametrize("law", ["acc", "cacc"])
def test_nc_v2i_sv2i_differ_for_acc_and_cacc(law):
    """With the default response ("gap") the warned followers brake earlier and harder:
    V2I and SV2I differ from NC; the followers behind the first keep a larger least gap."""
    res = _runs(law)
    nc = res["NC"].metrics
    for s in ("V2I", "SV2I"):
        m = res[s].metrics
        assert not np.array_equal(m["min_gap_m"], nc["min_gap_m"]), s
        # followers 2..5 see their predecessor brake late: the warning keeps them farther
        assert np.all(np.mean(m["min_gap_m"][:, 2:], axis=0)
                      > np.mean(nc["min_gap_m"][:, 2:], axis=0)), s  # fmt: skip
        assert not m["collision"][:, 1:].any()


@pytest.mark.parametrize("law", ["acc", "cacc"])
def test_without_a_response_the_scheme_changes_nothing_for_a_sensor_law(law):
    """warning_response = none: a sensor-based law runs at every step whatever the scheme,
    so the dynamics, and every metric decided by them, are the same under all three."""
    res = _runs(law, [f"{law}.warning_response=none"])
    for s in ("V2I", "SV2I"):
        for m in METRICS:
            np.testing.assert_array_equal(res[s].metrics[m], res["NC"].metrics[m], err_msg=m)


def test_a_warned_acc_brakes_at_the_warning():
    """ACC under SV2I: at the warning's reception (about 25 ms after the danger) the first
    follower's request drops to about -lambda (h_w - h) v / h = -0.4 * 0.7 * 22.2 / 1.5
    = -4.1 m/s^2 at once (the equilibrium gap asks 0 before; the lead's own braking has
    not yet opened the speed difference); under NC it asks nothing at that instant."""
    res = _runs("acc", schemes=("NC", "SV2I"), n_runs=1)
    t = res["SV2I"].time_s
    v = 80 / 3.6
    theta = res["SV2I"].vehicle_trace(1)["theta"]
    k = int(np.argmax(theta > 0.5))
    req = res["SV2I"].vehicle_trace(1)["requested_accel_mps2"]
    assert 0.0 < t[k] < 0.1
    assert req[k] == pytest.approx(-0.4 * 0.7 * v / 1.5, abs=0.3)
    assert abs(res["NC"].vehicle_trace(1)["requested_accel_mps2"][k]) < 0.3


def test_run_summary_states_the_response_or_its_absence():
    has = run_cli("run", "scenarios/case2.toml", "--set", "controller.law=acc", "--runs", "2",
                  "--summary-only")  # fmt: skip
    assert has.returncode == 0, has.stderr
    assert "warning response of controller.law = 'acc': brake-only" in has.stdout
    none = run_main("run", "scenarios/case2.toml", "--set", "controller.law=cacc", "--set",
                   "cacc.warning_response=none", "--runs", "2", "--summary-only")  # fmt: skip
    assert "ignores the road-side warning" in none.stdout, none.stdout
    js = run_main("run", "scenarios/case2.toml", "--runs", "2", "--summary-only", "--json")
    assert "add-on" in json.loads(js.stdout)["warning_response"]


# ---------------------------------------------------------------- CACC's V2V link
def _link_row(period, delay, loss, run=0.0):
    sc = load_scenario(None, ["controller.law=cacc", "cacc.v2v_link=periodic",
                              f"cacc.v2v_period_s={period}", f"cacc.v2v_delay_s={delay}",
                              f"cacc.v2v_loss_prob={loss}"])  # fmt: skip
    row = get_law("cacc").row(sc)
    row[R_RUN] = run
    return row


def _received(row, n_steps, ts=0.01):
    """What follower 1 holds at each step when the predecessor's request is k at step k."""
    obs = np.zeros((2, N_OBS))
    out = []
    for k in range(n_steps):
        obs[:, O_T] = k * ts
        obs[0, O_U] = float(k)
        out.append(v2v_received(1, obs, row))
    return np.array(out)


def test_periodic_link_delivers_each_message_after_its_delay():
    """Period 50 ms, delay 30 ms, T_s 10 ms: the message sent at step 5 m (value 5 m)
    is held from step 5 m + 3 on; 0 before the first arrives."""
    row = _link_row(0.05, 0.03, 0.0)
    assert row[R_LINK] == 1.0 and row[R_PERIOD] == 0.05 and row[R_DELAY] == 0.03
    got = _received(row, 30)
    k = np.arange(30)
    sent = 5 * ((k - 3) // 5)  # the last message that has arrived by step k
    want = np.where(k >= 3, sent, 0.0)
    np.testing.assert_array_equal(got, want)


def test_periodic_link_loses_the_stated_share():
    """Loss 0.3 over 20 000 messages (period = T_s, no delay): the share of steps whose
    value is stale is 0.3 within 4.5 standard errors (binomial, sd = 0.0032)."""
    row = _link_row(0.01, 0.0, 0.3, run=7.0)
    got = _received(row, 20000)
    stale = np.mean(got != np.arange(20000))
    assert abs(stale - 0.3) < 4.5 * np.sqrt(0.3 * 0.7 / 20000)
    assert row[R_LOSS] == 0.3
    other = _received(_link_row(0.01, 0.0, 0.3, run=8.0), 20000)
    assert not np.array_equal(got, other)  # each run draws its own losses


def test_periodic_link_at_the_controller_rate_equals_the_ideal_link():
    """Period T_s, no delay, no loss: each step receives the predecessor's previous
    request, which is what the ideal link reads: the platoon is bit for bit the same."""
    ideal = _runs("cacc", schemes=("V2I",), n_runs=3)["V2I"]
    per = _runs("cacc", ["cacc.v2v_link=periodic", "cacc.v2v_period_s=0.01",
                         "cacc.v2v_delay_s=0"], schemes=("V2I",), n_runs=3)["V2I"]  # fmt: skip
    for m in METRICS:
        np.testing.assert_array_equal(per.metrics[m], ideal.metrics[m], err_msg=m)
    np.testing.assert_array_equal(per.traces, ideal.traces)


def test_a_lost_link_is_a_cacc_without_feed_forward():
    """Loss 1 (every message lost) gives the same platoon as a link whose only message is
    the one at t = 0 (value 0) within the horizon: the feed-forward is 0 throughout, and the
    result differs from the ideal link's."""
    lost = _runs("cacc", ["cacc.v2v_link=periodic", "cacc.v2v_loss_prob=1"], ("V2I",), 2)
    once = _runs("cacc", ["cacc.v2v_link=periodic", "cacc.v2v_period_s=10",
                          "cacc.v2v_delay_s=0"], ("V2I",), 2)  # fmt: skip
    ideal = _runs("cacc", schemes=("V2I",), n_runs=2)
    np.testing.assert_array_equal(lost["V2I"].traces, once["V2I"].traces)
    assert not np.array_equal(lost["V2I"].metrics["min_gap_m"], ideal["V2I"].metrics["min_gap_m"])


def test_link_validation_is_one_line():
    with pytest.raises(InputError, match=r"cacc\.v2v_delay_s = 0\.2 is out of range"):
        load_scenario(None, ["cacc.v2v_delay_s=0.2", "cacc.v2v_period_s=0.1"])
    bad = run_main("run", "scenarios/case2.toml", "--set", "cacc.v2v_link=radio")
    assert_input_error(bad, "cacc.v2v_link", "radio", "ideal", "periodic")
