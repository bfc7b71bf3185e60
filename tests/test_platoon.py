"""The scenario engine: trigger semantics, metrics, reproducibility, gain units."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from v2xsafety.comm.timing import reception_step
from v2xsafety.experiments import METRICS, simulate_platoon
from v2xsafety.experiments.metrics import follower_metrics
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.scenario import load_scenario


@pytest.fixture(scope="module")
def case2():
    return case_scenario("case2")


@pytest.mark.parametrize("t_danger", [0.0, 0.005])
@pytest.mark.parametrize("scheme", ["NC", "V2I", "SV2I"])
def test_trigger_semantics(case2, scheme, t_danger):
    """theta = 0 until the warning step k_danger + r, then 1 (V2I/SV2I) or 0 (NC) until
    standstill; k_danger is the first controller step at or after the danger (off the
    T_s grid too)."""
    sc = case2.replace(
        sim=case2.sim.replace(trace_every=1), danger=case2.danger.replace(time_s=t_danger)
    )
    res = simulate_platoon(sc, scheme=scheme)
    ts = sc.controller.sample_time_s
    delay = res.metrics["warning_delay_s"][0, 1]
    k_danger = reception_step(t_danger, ts)
    r = reception_step(delay, ts)
    start = res.metrics["braking_start_s"][0, 1]
    assert start == pytest.approx((k_danger + r) * ts, abs=1e-9), "acts at step k + r"
    assert res.metrics["braking_start_s"][0, 0] == pytest.approx(k_danger * ts, abs=1e-9)
    tr = res.vehicle_trace(1)
    t = res.time_s
    before = (t > k_danger * ts + 1e-9) & (t < start - 1e-9)
    assert before.sum() >= 1
    assert np.all(tr["requested_accel_mps2"][before] == 0.0), "holds its speed until informed"
    assert np.all(tr["theta"][t < start - 1e-9] == 0.0)
    active = (t > start + 1e-9) & (t < res.metrics["stop_time_s"][0, 1] - 1e-9)
    assert active.sum() > 100
    expected = 0.0 if scheme == "NC" else 1.0
    assert np.all(tr["theta"][active] == expected)
    stopped = t > res.metrics["stop_time_s"][0, 1] + 1e-9
    assert np.all(tr["theta"][stopped] == 0.0), "theta returns to 0 at standstill"
    assert np.all(tr["speed_mps"][stopped] == 0.0), "holds the stop"
    if scheme == "NC":
        assert delay == pytest.approx(sc.comm.reaction_time_s)


def test_platoon_under_consensus_before_a_late_danger(case2):
    """Before the danger the follower is under eq. (1) with theta = 0: it closes in on the
    cruising lead without colliding; a run without any danger has no warning delay."""
    late = case2.replace(danger=case2.danger.replace(time_s=6.0))
    res = simulate_platoon(late, scheme="NC")
    assert res.metrics["collision"][0, 1] == 0.0
    tr = res.vehicle_trace(1)
    pre = res.time_s < 6.0
    assert np.min(tr["requested_accel_mps2"][pre]) < -1.0, "the consensus law acts"
    never = case2.replace(
        danger=case2.danger.replace(mode="bernoulli", rate_per_s=1e-6),
        sim=case2.sim.replace(horizon_s=10.0),
    )
    res = simulate_platoon(never, scheme="SV2I", n_runs=3)
    assert np.all(np.isnan(res.metrics["warning_delay_s"][:, 1]))
    assert not res.metrics["collision"][:, 1].any()


def test_lead_brakes_at_danger_and_follower_tracks_request(case2):
    res = simulate_platoon(case2, scheme="SV2I")
    lead = res.vehicle_trace(0)
    t = res.time_s
    assert np.all(lead["requested_accel_mps2"][(t > 0.05) & (lead["speed_mps"] > 1)] == -5.0)
    fol = res.vehicle_trace(1)
    # below the tyre limit, the measured acceleration follows the request within the brake lag
    w = (t > 1.0) & (t < 3.0)
    err = np.abs(fol["accel_mps2"][w] - fol["requested_accel_mps2"][w])
    assert np.median(err) < 0.5


def test_metrics_match_independent_trace_computation(case2):
    """The kernel's online metrics against follower_metrics on the full-rate trace."""
    # pass-through bodies (contact off): the trace-based reference reads gaps and crossing
    base = case2.replace(sim=case2.sim.replace(trace_every=1),
                         contact=case2.contact.replace(enabled=False))  # fmt: skip
    # a hard-braking lead makes the NC follower's position trajectory cross the lead's
    hard = base.replace(danger=base.danger.replace(lead_decel_mps2=8.0))
    for scheme, sc in (("NC", base), ("SV2I", base), ("NC", hard)):
        res = simulate_platoon(sc, scheme=scheme)
        lead, fol = res.vehicle_trace(0), res.vehicle_trace(1)
        ref = follower_metrics(
            res.time_s[1:],
            lead["position_m"][1:],
            lead["speed_mps"][1:],
            fol["position_m"][1:],
            fol["speed_mps"][1:],
            fol["accel_mps2"][1:],
            length_m=sc.vehicle.length_m,
            requested_accel_mps2=fol["requested_accel_mps2"][1:],
            slip_front=fol["slip_front"][1:],
            slip_rear=fol["slip_rear"][1:],
            abs_active=(fol["abs_front"][1:] != 0) | (fol["abs_rear"][1:] != 0),
            braking_start_s=res.metrics["braking_start_s"][0, 1],
        )
        for k, v in ref.items():
            got = res.metrics[k][0, 1]
            if np.isnan(v):
                assert np.isnan(got), k
            else:
                assert got == pytest.approx(v, rel=1e-9, abs=2e-3), k
    assert np.isfinite(res.metrics["crossing_time_s"][0, 1])  # the last one crossed


def test_follower_metrics_on_constructed_traces():
    """Hand-made traces with closed forms: constant speeds, then a constant-deceleration stop."""
    t = np.arange(0.0, 10.0, 0.001)
    # predecessor standing at 50 m; follower at 20 m/s braking at 4 m/s^2 from t = 1 s
    v = np.where(t < 1.0, 20.0, np.maximum(20.0 - 4.0 * (t - 1.0), 0.0))
    s_ = np.minimum(t - 1.0, 5.0)  # time since braking began, until the stop at 5 s
    x = np.where(t < 1.0, 20.0 * t, 20.0 + 20.0 * s_ - 2.0 * s_**2)
    a = np.where((t >= 1.0) & (t < 6.0), -4.0, 0.0)
    lead_x = np.full_like(t, 100.0)
    m = follower_metrics(t, lead_x, np.zeros_like(t), x, v, a, length_m=5.0, braking_start_s=1.0)
    assert m["collision"] == 0.0
    assert m["stopping_distance_m"] == pytest.approx(20.0**2 / (2 * 4.0), abs=0.05)  # v^2/2a
    assert m["min_gap_m"] == pytest.approx(100.0 - 70.0 - 5.0, abs=1e-6)
    assert m["max_decel_mps2"] == 4.0
    # the same stop behind a predecessor at 80 m collides when the bumper gap reaches 0 at x = 75 m
    m2 = follower_metrics(t, np.full_like(t, 72.0), np.zeros_like(t), x, v, a, length_m=5.0)
    # 20 + 20 s - 2 s^2 = 67  ->  s = 5 - sqrt(25 - 23.5) ... solve exactly:
    s = (20.0 - np.sqrt(20.0**2 - 4 * 2.0 * 47.0)) / (2 * 2.0)
    assert m2["collision"] == 1.0
    assert m2["collision_time_s"] == pytest.approx(1.0 + s, abs=2e-3)
    assert m2["impact_speed_mps"] == pytest.approx(20.0 - 4.0 * s, abs=0.01)
    assert np.isnan(m2["crossing_time_s"])  # the CG stops at 70 m, short of 72 m
    # behind a predecessor at 65 m the centres of gravity meet at x = 65 m
    m3 = follower_metrics(t, np.full_like(t, 65.0), np.zeros_like(t), x, v, a, length_m=5.0)
    s3 = (20.0 - np.sqrt(20.0**2 - 4 * 2.0 * 45.0)) / (2 * 2.0)
    assert m3["crossing_time_s"] == pytest.approx(1.0 + s3, abs=2e-3)
    assert m3["crossing_time_s"] > m3["collision_time_s"]


def test_reproducible_across_batch_size_order_and_threads(case2):
    sc = case2.replace(controller=case2.controller.replace(noise_variance_m2ps4=0.2))
    full = simulate_platoon(sc, scheme="V2I", n_runs=6, n_trace=0)
    part = simulate_platoon(sc, scheme="V2I", n_runs=2, first_run=3, n_trace=0)
    for m in METRICS:
        np.testing.assert_array_equal(full.metrics[m][3:5], part.metrics[m], err_msg=m)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = simulate_platoon(sc, scheme="V2I", n_runs=6, n_trace=0)
    finally:
        numba.set_num_threads(old)
    for m in METRICS:
        np.testing.assert_array_equal(full.metrics[m], one.metrics[m], err_msg=m)
    # and the noise does change the result, so the check above is not vacuous
    quiet = simulate_platoon(case2, scheme="V2I", n_runs=6, n_trace=0)
    assert not np.array_equal(quiet.metrics["max_decel_mps2"], full.metrics["max_decel_mps2"])


def test_si_gains_cannot_stop(case2):
    """docs/assumptions.md: read literally in SI, the paper's gains collide under every scheme."""
    sc = case2.replace(consensus=case2.section_params("consensus").replace(gain_unit="si"))
    for scheme in ("NC", "V2I", "SV2I"):
        assert simulate_platoon(sc, scheme=scheme).metrics["collision"][0, 1] == 1.0, scheme


@pytest.mark.parametrize("topology", ["predecessor", "bidirectional", "leader_predecessor"])
def test_platoon_of_five_delays_add_up_under_nc(topology):
    """A platoon in equilibrium (common speed, gaps at the 10 m spacing): under NC the
    reaction times add up along the string; one SV2I broadcast informs everyone at once
    and every follower keeps a larger gap."""
    sc = load_scenario(
        None,
        [
            "platoon.initial_speeds_kph=[80, 80, 80, 80, 80]",
            "platoon.initial_gaps_m=[10, 10, 10, 10]",
            "comm.scheme=NC",
            f"controller.topology={topology}",
        ],
    )
    res = simulate_platoon(sc)
    np.testing.assert_allclose(res.metrics["warning_delay_s"][0, 1:], [0.7, 1.4, 2.1, 2.8])
    start = res.metrics["braking_start_s"][0, 1:]
    assert np.all(np.diff(start) > 0)
    table = res.follower_table()
    assert list(table["vehicle"]) == [1, 2, 3, 4]
    sv = simulate_platoon(sc.replace(comm=sc.comm.replace(scheme="SV2I")))
    d = sv.metrics["warning_delay_s"][0, 1:]
    assert np.all(d == d[0]) and 0.02 <= d[0] <= 0.03, "one broadcast reaches every follower"
    assert np.all(sv.metrics["min_gap_m"][0, 1:] > res.metrics["min_gap_m"][0, 1:])
    assert res.metrics["collision"][0, 1:].any() and not sv.metrics["collision"][0, 1:].any()


def test_bernoulli_danger_times_follow_geometric_law():
    from scipy import stats

    from v2xsafety.experiments import danger_times

    sc = load_scenario(
        None, ["danger.mode=bernoulli", "danger.rate_per_s=0.5", "sim.horizon_s=36000"]
    )
    t = danger_times(sc, np.arange(20000))
    p = 0.5 * sc.controller.sample_time_s
    k = np.round(t / sc.controller.sample_time_s).astype(int) + 1
    # mean of a geometric on {1, 2, ...} is 1/p; KS against the exponential limit
    assert np.mean(k) == pytest.approx(1 / p, rel=0.03)
    assert stats.kstest(t, "expon", args=(0, 1 / 0.5)).pvalue > 1e-3


def test_time_headway_spacing_policy_equilibrium():
    """With controller.time_headway_s = h the desired gap is d + h v_i: a platoon cruising at
    a common speed with exactly those gaps is in equilibrium (no request before the danger);
    the same gaps under constant spacing (h = 0) are not."""
    v = 80.0 / 3.6
    gap = 10.0 + 1.0 * v
    ov = [
        "platoon.initial_speeds_kph=[80, 80, 80]",
        f"platoon.initial_gaps_m=[{gap}, {gap}]",
        "danger.time_s=2.0",
        "sim.trace_every=1",
    ]
    cth = simulate_platoon(load_scenario(None, [*ov, "controller.time_headway_s=1.0"]))
    const = simulate_platoon(load_scenario(None, ov))
    t = cth.time_s
    first = (t > 0.0) & (t < 0.02)
    for i in (1, 2):
        assert np.allclose(cth.vehicle_trace(i)["requested_accel_mps2"][first], 0.0, atol=1e-2)
        assert np.all(const.vehicle_trace(i)["requested_accel_mps2"][first] > 1.0)


# --- issue 22: a part is taken as itself as well as by its name ---------------------------
def _same_metrics(a, b):
    for m in a.metrics:
        np.testing.assert_array_equal(a.metrics[m], b.metrics[m], err_msg=m)


def test_scheme_and_law_as_the_part_itself(case2):
    """``scheme=model`` and ``law=law`` run exactly what their names run; a part that is
    not registered needs no registration (the registry is left as it was)."""
    import dataclasses

    from v2xsafety.comm.models import delivery_model, scheme_names
    from v2xsafety.control.laws import get_law, law_names

    sc = case2.replace(danger=case2.danger.replace(mode="bernoulli", rate_per_s=2.0))
    kw = {"n_runs": 6, "n_trace": 1, "warn": False}
    by_name = simulate_platoon(sc, scheme="V2I", **kw)
    by_model = simulate_platoon(sc, scheme=delivery_model("V2I"), **kw)
    _same_metrics(by_name, by_model)
    assert by_model.scenario == by_name.scenario and by_model.scheme == "V2I"
    names, laws = scheme_names(), law_names()
    mine = dataclasses.replace(delivery_model("V2I"), name="MY-V2I")  # never registered
    private = simulate_platoon(sc, scheme=mine, **kw)
    _same_metrics(by_name, private)  # the draws are keyed by (seed, run), not by name
    assert private.scheme == "MY-V2I" and private.scenario.comm.scheme == sc.comm.scheme
    assert set(private.follower_table()["scheme"]) == {"MY-V2I"}
    acc = simulate_platoon(sc, scheme="SV2I", law="acc", **kw)
    assert acc.scenario.controller.law == "acc"
    _same_metrics(acc, simulate_platoon(sc, scheme="SV2I", law=get_law("acc"), **kw))
    my_acc = dataclasses.replace(get_law("acc"), name="my-acc")  # packs the [acc] section
    _same_metrics(acc, simulate_platoon(sc, scheme="SV2I", law=my_acc, **kw))
    assert scheme_names() == names and law_names() == laws
    with pytest.raises(Exception, match="scheme"):
        simulate_platoon(sc, scheme=3.5, **kw)


def test_the_warning_way_asks_the_model_once_and_skips_traffic_without_it(case2, monkeypatch):
    """One ``draw_warned`` per batch, and without traffic ``traffic/`` is not entered."""
    import dataclasses

    import v2xsafety.traffic.coupling as coupling
    from v2xsafety.comm.models import delivery_model

    def refuse(*a, **k):
        raise AssertionError("traffic/ entered without traffic")

    monkeypatch.setattr(coupling, "queue_draws", refuse)
    monkeypatch.setattr(coupling, "arrival_rates", refuse)
    v2i = delivery_model("V2I")
    calls = []

    @dataclasses.dataclass(frozen=True)
    class Counting(type(v2i)):
        def draw_warned(self, comm, seed, runs, n_followers, **load):
            calls.append(len(runs))
            return super().draw_warned(comm, seed, runs, n_followers, **load)

    counting = Counting("COUNT-V2I", meets_traffic_load=True)
    sc = case2.replace(danger=case2.danger.replace(mode="bernoulli", rate_per_s=2.0))
    res = simulate_platoon(sc, scheme=counting, n_runs=7, n_trace=0, warn=False)
    assert calls == [7]
    ref = simulate_platoon(sc, scheme="V2I", n_runs=7, n_trace=0, warn=False)
    _same_metrics(ref, res)
    lam = res.extras["arrival_rate_hz"]
    np.testing.assert_array_equal(lam, np.full(7, sc.comm.arrival_rate_hz))
    assert res.extras["in_system"] is None
