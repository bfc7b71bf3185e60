"""The latency budget (``v2xsafety budget``, v2xsafety.analysis.budget)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.analysis.budget import (
    BUDGET_SCHEME,
    _follower_budget,
    budget_scenario,
    clopper_pearson,
    closed_form_exceedance,
    exceed_probability,
    latency_budget,
    simulate_delays,
)
from v2xsafety.comm.delivery import sample_delivery
from v2xsafety.comm.models import scheme_names
from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.scenario import load_scenario

CASE2 = "scenarios/case2.toml"


@pytest.fixture(scope="module")
def case2():
    return load_scenario(CASE2)


@pytest.fixture(scope="module")
def budget2(case2):
    return latency_budget(case2, max_slip=0.1)


@pytest.fixture(scope="module")
def cli2():
    proc = run_cli("budget", CASE2, "--max-slip", "0.1", "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _fixed_by_slice(sc, delay_s: float):
    """Case 2 under SV2I with a slice of zero width and no radio legs: delay set exactly."""
    comm = sc.comm.replace(
        scheme="SV2I", tau_ul_s=0.0, tau_dl_s=0.0,
        slice_latency_min_s=delay_s, slice_latency_max_s=delay_s,
    )  # fmt: skip
    return sc.replace(comm=comm)


def test_case2_reports_a_critical_delay_and_the_two_sides_collide_or_not(case2, cli2):
    f = cli2["followers"][0]
    crit, ts = f["critical_delay_s"], cli2["sample_time_s"]
    assert f["vehicle"] == 1 and f["monotone"] is True and f["first_violation_s"] is None
    assert 0.0 < crit < case2.comm.reaction_time_s  # NC collides: the budget is below RT
    assert math.isclose(crit / ts, round(crit / ts), abs_tol=1e-9)  # a controller-step end
    assert f["critical_step"] == round(crit / ts)
    assert cli2["tolerance_s"] == 1e-3
    # just below (the last safe step, and inside it) and just above (the next step)
    for d, collides in ((crit, False), (crit - 0.5 * ts, False), (crit + 1e-4, True),
                        (crit + ts, True)):  # fmt: skip
        res = simulate_platoon(_fixed_by_slice(case2, d), n_runs=1, n_trace=0)
        assert bool(res.metrics["collision"][0, 1]) is collides, d
        assert math.isclose(res.metrics["warning_delay_s"][0, 1], d, abs_tol=1e-12)
    # the probe model agrees with the slice set to the same delays
    probe = simulate_delays(budget_scenario(case2)[0], [crit, crit + ts])
    assert probe["collision"][:, 0].tolist() == [False, True]


def test_bisection_matches_an_exhaustive_scan(case2, budget2):
    crit = budget2.followers[0].critical_step
    steps = np.arange(0, crit + 20)
    out = simulate_delays(budget_scenario(case2)[0], steps * case2.controller.sample_time_s)
    first_unsafe = int(np.flatnonzero(out["collision"][:, 0])[0])
    assert first_unsafe == crit + 1
    slip_ok = ~out["collision"][:, 0] & (out["peak_slip"][:, 0] <= 0.1)
    assert int(np.flatnonzero(~slip_ok)[0]) == budget2.slip[0].critical_step + 1
    assert budget2.batches <= 5  # batched: a handful of simulate_platoon calls


def test_slip_budget_is_at_most_the_collision_budget(cli2, budget2):
    f = cli2["followers"][0]
    assert f["critical_delay_slip_s"] is not None
    assert f["critical_delay_slip_s"] <= f["critical_delay_s"]
    assert cli2["max_slip_limit"] == 0.1
    assert budget2.slip[0].critical_delay_s <= budget2.followers[0].critical_delay_s
    # the slip outcome at the slip budget
    j = np.flatnonzero(budget2.steps == budget2.slip[0].critical_step)[0]
    assert budget2.peak_slip[j, 0] <= 0.1 < budget2.peak_slip[j + 1, 0]


def test_coarse_tolerance_keeps_a_safe_bracket(case2, budget2):
    b = latency_budget(case2, tol_s=0.1, n_grid=8)
    exact = budget2.followers[0].critical_delay_s
    f = b.followers[0]
    assert f.critical_delay_s <= exact <= f.unsafe_from_s
    assert f.bracket_s <= 0.1 + 1e-12


def test_json_reports_schemes_with_warning_by_default(cli2):
    from v2xsafety.comm.models import delivery_model
    from v2xsafety.comm.params import CommParams

    # the schemes with a warning that case2 configures (TRACE needs comm.trace_file)
    comm = CommParams()
    models = [delivery_model(s) for s in scheme_names()]
    expected = [m.name for m in models if m.has_warning and m.configured(comm)]
    assert list(cli2["schemes"]) == expected and "TRACE" not in expected
    v2i = cli2["schemes"]["V2I"]
    assert v2i["method"] == "closed form" and len(v2i["p_exceed"]) == 1
    assert len(v2i["ci95"]) == 1 and v2i["closed_form_agrees"] == [True]
    assert v2i["p_exceed_slip"][0] >= v2i["p_exceed"][0]
    assert "needs the warning within" in cli2["summary"]


def _binomial_ok(p: float, k: int, n: int) -> bool:
    """k of n within 4.5 standard errors of p (or 3 counts when p is tiny)."""
    return abs(k - n * p) <= 4.5 * math.sqrt(n * p * (1 - p)) + 3


@pytest.mark.parametrize("b", [0.02, 0.05, 0.12])
def test_v2i_closed_form_is_the_mm1_sojourn_tail(case2, b):
    sc = case2.replace(comm=case2.comm.replace(scheme="V2I"))
    (p,) = closed_form_exceedance(sc, "V2I", [b])
    c = sc.comm
    assert p == pytest.approx(
        math.exp(-(c.service_rate_hz - c.arrival_rate_hz) * (b - c.tau_ul_s - c.tau_dl_s))
    )
    n = 200_000
    x = sample_delivery(c, 7, np.arange(n), 1).warning_delay_s[:, 0]
    assert _binomial_ok(p, int(np.count_nonzero(x > b)), n)
    # below the radio legs the delay always exceeds
    assert closed_form_exceedance(sc, "V2I", [0.01]) == [1.0]


@pytest.mark.parametrize("b", [0.0201, 0.025, 0.0299])
def test_sv2i_closed_form_is_the_uniform_tail(case2, b):
    c = case2.comm.replace(scheme="SV2I")
    (p,) = closed_form_exceedance(case2, "SV2I", [b])
    lo = c.tau_ul_s + c.tau_dl_s + c.slice_latency_min_s
    hi = c.tau_ul_s + c.tau_dl_s + c.slice_latency_max_s
    assert p == pytest.approx((hi - b) / (hi - lo))
    n = 100_000
    x = sample_delivery(c, 3, np.arange(n), 1).warning_delay_s[:, 0]
    assert _binomial_ok(p, int(np.count_nonzero(x > b)), n)
    assert closed_form_exceedance(case2, "SV2I", [lo - 1e-6, hi]) == [1.0, 0.0]


def test_nc_closed_forms_fixed_and_truncated_lognormal(case2):
    assert closed_form_exceedance(case2, "NC", [0.69]) == [1.0]
    assert closed_form_exceedance(case2, "NC", [0.7]) == [0.0]
    sc = case2.replace(
        comm=case2.comm.replace(
            scheme="NC", reaction_time_model="lognormal", reaction_time_min_s=0.4,
            reaction_time_max_s=1.5,
        )
    )  # fmt: skip
    n = 100_000
    x = sample_delivery(sc.comm, 0, np.arange(n), 1).warning_delay_s[:, 0]
    for b in (0.3, 0.6, 0.9, 1.4, 1.6):
        (p,) = closed_form_exceedance(sc, "NC", [b])
        assert _binomial_ok(p, int(np.count_nonzero(x > b)), n), b
    assert closed_form_exceedance(sc, "NC", [0.3]) == [1.0]
    assert closed_form_exceedance(sc, "NC", [1.5]) == [0.0]


def test_exceed_probability_methods_and_interval(case2):
    r = exceed_probability(case2, "v2i", [0.1], n_samples=20_000)
    assert r["method"] == "closed form" and r["closed_form_agrees"] == [True]
    lo, hi = r["ci95"][0]
    assert lo <= r["empirical"][0] <= hi
    # the delay alone: a missed handover, loss and penetration do not enter p_exceed (they
    # are failure_by_cause's); the closed form still holds, and equals the plain case's
    sc = case2.replace(
        comm=case2.comm.replace(
            perfect_handover=False, loss_model="bernoulli", loss_prob=0.2, penetration=0.5
        )
    )
    e = exceed_probability(sc, "V2I", [0.1], n_samples=20_000)
    assert e["method"] == "closed form" and e["closed_form_agrees"] == [True]
    assert e["p_exceed"] == r["p_exceed"] and e["empirical"] == r["empirical"]
    # no safe delay at all: every delay exceeds it
    assert exceed_probability(case2, "SV2I", [None], n_samples=10)["p_exceed"] == [1.0]


def test_clopper_pearson():
    assert clopper_pearson(0, 100)[0] == 0.0
    assert clopper_pearson(100, 100)[1] == 1.0
    lo, hi = clopper_pearson(0, 100_000)
    assert hi == pytest.approx(3.689e-5, rel=1e-3)  # the "rule of three", exactly
    lo, hi = clopper_pearson(50, 100)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(0.2, abs=0.01)


def test_monotonicity_violation_is_reported():
    steps = np.arange(8)
    safe = np.array([True, True, False, True, False, False, False, False])
    b = _follower_budget(1, "collision", steps, safe, 0.01)
    assert b.monotone is False and b.first_violation_s == (0.02, 0.03)
    assert b.critical_delay_s == 0.01 and b.first_unsafe_s == 0.02  # below the first unsafe
    ok = _follower_budget(1, "collision", steps, np.array([True] * 8), 0.01)
    assert ok.critical_delay_s is None and ok.safe_up_to_s == 0.07 and ok.monotone
    none = _follower_budget(1, "collision", steps, np.array([False] * 8), 0.01)
    assert none.critical_delay_s is None and none.first_unsafe_s == 0.0


def test_probe_model_leaves_the_registry_as_it_was(case2):
    before = scheme_names()
    latency_budget(case2, tol_s=0.05, n_grid=8)
    with pytest.raises(InputError):
        simulate_delays(case2, [-1.0])
    assert scheme_names() == before and BUDGET_SCHEME not in before


def test_budget_scenario_assumes_a_received_warning(case2):
    sc = case2.replace(
        comm=case2.comm.replace(perfect_handover=False, reaction_time_model="lognormal")
    )
    out, notes = budget_scenario(sc)
    assert out.comm.perfect_handover and out.comm.reaction_time_model == "fixed"
    assert len(notes) == 2 and budget_scenario(case2)[1] == []


# --- issue 24: the budget isolates the delay; the failures by cause -----------------------


def _lossy(sc, *, loss=0.05, penetration=0.5, **comm):
    return sc.replace(
        comm=sc.comm.replace(
            loss_model="bernoulli", loss_prob=loss, penetration=penetration, **comm
        )
    )


def test_loss_and_penetration_do_not_move_the_budget(case2):
    """Issue 24: 5 % loss dropped the budget from 430 to 150 ms and flagged it non-monotone;
    penetration 0.5 reported "no warning delay is safe".  The delay alone is probed."""
    plain = latency_budget(case2, tol_s=0.01)
    lossy = latency_budget(_lossy(case2), tol_s=0.01)
    assert lossy.budgets_s() == plain.budgets_s()
    assert all(b.monotone for b in lossy.followers)
    out, notes = budget_scenario(_lossy(case2))
    assert out.comm.loss_model == "none" and out.comm.penetration == 1.0
    assert any("loss_model" in n for n in notes) and any("penetration" in n for n in notes)


def _se(p: float, *ns: int) -> float:
    """Standard error of a difference of independent binomial rates p from ns runs."""
    return math.sqrt(p * (1.0 - p) * sum(1.0 / n for n in ns))


def test_failure_by_cause_against_brute_force_monte_carlo_one_follower(case2):
    """Case 2 over a loaded V2I (P(delay > budget) ~ 0.2), 10 % loss per attempt, 70 %
    penetration.  With one follower the causes have a closed form: the follower is safe
    exactly when it is equipped (pen), both legs get through ((1 - l)^2, no repetition) and
    the delay is within its budget (1 - p_exceed); an unwarned follower is NC, which
    collides (the budget is below RT).  Tolerance: 4 binomial standard errors."""
    from v2xsafety.analysis.budget import failure_by_cause

    sc = _lossy(case2, loss=0.1, penetration=0.7, scheme="V2I", arrival_rate_hz=97.0)
    b = latency_budget(sc, tol_s=0.01)
    (crit,) = b.budgets_s()
    assert crit is not None and crit < sc.comm.reaction_time_s
    (pe,) = exceed_probability(sc, "V2I", [crit], n_samples=20_000)["p_exceed"]
    assert 0.05 < pe < 0.5  # the delay is a cause here
    n = 4000
    f = failure_by_cause(sc, "V2I", n_runs=n)
    pen, keep = 0.7, (1 - 0.1) ** 2
    closed = {
        "delay": pe,
        "lost": (1 - pe) * (1 - keep),
        "uninformed": (1 - pe) * keep * (1 - pen),
    }
    total = 1 - pen * keep * (1 - pe)
    assert math.isclose(sum(closed.values()), total, rel_tol=1e-12)
    assert abs(f["p_fail"][0] - total) <= 4 * _se(total, n)
    for cause, p in closed.items():
        assert abs(f[f"p_fail_{cause}"][0] - p) <= 4 * _se(max(p, 1e-3), n), cause
    parts = f["p_fail_delay"][0] + f["p_fail_lost"][0] + f["p_fail_uninformed"][0]
    assert math.isclose(parts, f["p_fail"][0], abs_tol=1e-12)
    lo, hi = f["ci95_fail"][0]
    assert lo <= f["p_fail"][0] <= hi
    # brute force: the platoon as given, on other runs (another seed)
    mc = simulate_platoon(sc.replace(sim=sc.sim.replace(seed=777)), n_runs=n, n_trace=0,
                          warn=False).metrics["collision"][:, 1]  # fmt: skip
    p_mc = float(np.mean(mc > 0.5))
    assert abs(f["p_fail"][0] - p_mc) <= 4 * _se(total, n, n)


def test_failure_by_cause_against_brute_force_monte_carlo_platoon():
    """Five vehicles, SV2I, 5 % loss, 60 % penetration: the staged total of every follower
    agrees with a brute-force run of the platoon as given on independent runs, within 4
    binomial standard errors of the difference; the delay alone fails nowhere (SV2I's 30 ms
    against budgets above 1 s), so the failures are the lost and uninformed ones."""
    from v2xsafety.analysis.budget import failure_by_cause

    sc = _lossy(load_scenario("scenarios/platoon5.toml"), penetration=0.6)
    n = 1500
    f = failure_by_cause(sc, "SV2I", n_runs=n)
    mc = simulate_platoon(sc.replace(sim=sc.sim.replace(seed=99)), n_runs=n, n_trace=0,
                          warn=False).metrics["collision"][:, 1:] > 0.5  # fmt: skip
    for m in range(4):
        p = f["p_fail"][m]
        assert abs(p - float(mc[:, m].mean())) <= 4 * _se(max(p, 1e-3), n, n) + 1e-12, m
        assert f["p_fail_delay"][m] == 0.0
        assert f["p_fail_uninformed"][m] > 0.0
    assert max(f["p_fail"]) > 0.1


def test_failure_by_cause_runs_once_when_nothing_drops_a_warning(case2):
    from v2xsafety.analysis.budget import failure_by_cause

    f = failure_by_cause(case2, "SV2I", n_runs=50)
    assert f["p_fail_lost"] == [0.0] and f["p_fail_uninformed"] == [0.0]
    assert f["p_fail"] == f["p_fail_delay"]


def test_cli_reports_the_causes():
    proc = run_cli("budget", CASE2, "--scheme", "V2I", "--runs", "400", "--set",
                   "comm.loss_model=bernoulli", "--set", "comm.loss_prob=0.05", "--set",
                   "comm.penetration=0.5", "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    v = out["schemes"]["V2I"]
    assert out["followers"][0]["critical_delay_s"] > 0.2 and out["runs"] == 400
    for key in ("p_fail", "p_fail_delay", "p_fail_lost", "p_fail_uninformed", "ci95_fail"):
        assert len(v[key]) == 1, key
    assert v["p_fail_uninformed"][0] > 0.3 and v["p_fail_lost"][0] > 0.0
    assert "fails with probability" in out["summary"]


def test_a_law_without_a_warning_response_is_refused():
    """Issue 23: budget analyses the scenario's law; one the warning does not reach (a
    sensor-based law with no response) is refused naming the part and the analysis."""
    from v2xsafety.analysis.budget import check_budget_parts
    from v2xsafety.control.laws import get_law, law_names

    sc = load_scenario(CASE2)
    for name in law_names():  # every built-in law responds to the warning by default
        check_budget_parts(sc.replace(controller=sc.controller.replace(law=name)))
    assert get_law("acc").acts_before_informed  # sensor-based: runs before it is informed
    # with its response switched off the warning changes nothing: no budget to find
    proc = run_main("budget", CASE2, "--set", "controller.law=acc",
                   "--set", "acc.warning_response=none")  # fmt: skip
    assert_input_error(proc, "controller.law", "acc", "budget")


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"tol_s": -0.001}, "tol_s"),
        ({"tol_s": 0.0}, "tol_s"),
        ({"max_slip": 1.0}, "max_slip"),
        ({"max_slip": 0.0}, "max_slip"),
        ({"max_delay_s": 0.001}, "max_delay_s"),
    ],
)
def test_library_rejects_bad_arguments(case2, kwargs, needle):
    with pytest.raises(InputError, match=needle):
        latency_budget(case2, **kwargs)


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("--tol-s", "-0.001"), ("--tol-s", "out of range")),
        (("--tol-s", "0"), ("--tol-s",)),
        (("--max-slip", "1.5"), ("--max-slip", "(0, 1)")),
        (("--max-slip", "0"), ("--max-slip",)),
        (("--scheme", "NOPE"), ("--scheme", "NOPE", "V2I")),
        (("--set", "comm.tau_ul_s=-1"), ("comm.tau_ul_s",)),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needles):
    assert_input_error(run_main("budget", CASE2, *args), *needles)


def test_unwritable_figure_fails_fast():
    assert_input_error(
        run_main("budget", CASE2, "--figure", "/proc/v2xsafety-no/such"), "cannot be written"
    )


def test_text_and_figure(tmp_path):
    proc = run_cli("budget", CASE2, "--max-slip", "0.1", "--scheme", "v2i", "--figure",
                   str(tmp_path))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"case2 needs the warning within \d+ ms", proc.stdout)
    assert "V2I exceeds it with probability" in proc.stdout and "SV2I" not in proc.stdout
    assert "step function" in proc.stdout and "tolerance 1 ms" in proc.stdout
    for name in ("latency_budget.png", "latency_budget.pdf", "latency_budget.csv"):
        assert (tmp_path / name).stat().st_size > 0
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_users_model_is_measured_from_draws(case2):
    from dataclasses import dataclass

    from v2xsafety.comm.models import (
        DeliveryModel,
        register_delivery_model,
        unregister_delivery_model,
    )

    @dataclass(frozen=True)
    class Ramp(DeliveryModel):
        """Run r warned at (r mod 100) / 100 s: P(D > 0.595) = 0.4 on whole hundreds."""

        def draw_warned(self, comm, seed, runs, n_followers, *, arrival_rate_hz, in_system):
            return np.repeat(((runs % 100) / 100.0)[:, None], n_followers, axis=1)

    register_delivery_model(Ramp("RAMPTEST", "tab:olive", "test ramp"))
    try:
        r = exceed_probability(case2, "ramptest", [0.595], n_samples=1000)
    finally:
        unregister_delivery_model("RAMPTEST")
    assert r["method"] == "empirical" and r["p_exceed"] == [0.4]
    lo, hi = r["ci95"][0]
    assert lo < 0.4 < hi and hi - lo < 0.07


def test_the_scenarios_own_scheme_is_always_analysed():
    """Issue 23: budget analyses the delivery model the scenario names, NC included."""
    proc = run_cli("budget", CASE2, "--set", "comm.scheme=NC", "--runs", "20", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert "NC" in out["schemes"] and out["schemes"]["NC"]["method"] == "closed form"
    assert out["schemes"]["NC"]["p_exceed"] == [1.0]  # 700 ms against a 590 ms budget
    assert out["schemes"]["NC"]["p_fail"] == [1.0]  # and NC collides in every run


def test_cause_runs_that_do_not_fit_are_refused(monkeypatch):
    from v2xsafety import cost

    monkeypatch.setenv(cost.MEMORY_ENV, str(10**6))
    assert_input_error(run_main("budget", CASE2, "--runs", "100000"), "--runs 100000",
                       "lower --runs")  # fmt: skip
