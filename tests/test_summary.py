"""Statistics of a batch: per-follower summaries with intervals, and rare-event estimates."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.comm.models import scheme_names
from v2xsafety.comm.models.given import given_delivery
from v2xsafety.errors import InputError
from v2xsafety.experiments.engine import METRICS
from v2xsafety.experiments.paper import case_scenario, reproduce
from v2xsafety.experiments.platoon import simulate_platoon
from v2xsafety.experiments.rare import (
    estimate_collision_probability,
    likelihood_ratio,
    proposal_delays,
    tilted_rate,
    weighted_estimate,
)
from v2xsafety.experiments.summary import clopper_pearson, summarize_metrics
from v2xsafety.experiments.sweep import parse_axis, run_sweep


# ----------------------------------------------------------------------- intervals
@pytest.mark.parametrize("k,n", [(0, 1), (0, 20), (0, 20000), (20, 20), (1, 1), (3, 50),
                                 (1151, 20000), (7, 8), (1, 1000)])  # fmt: skip
def test_clopper_pearson_matches_scipy_exact(k, n):
    ref = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    lo, hi = clopper_pearson(k, n)
    assert lo == pytest.approx(ref.low, rel=1e-9, abs=1e-15)
    assert hi == pytest.approx(ref.high, rel=1e-9, abs=1e-15)


def test_clopper_pearson_ends_in_closed_form():
    for n in (1, 10, 20000):
        assert clopper_pearson(0, n) == (0.0, pytest.approx(1 - 0.025 ** (1 / n), rel=1e-12))
        assert clopper_pearson(n, n) == (pytest.approx(0.025 ** (1 / n), rel=1e-12), 1.0)
    for bad in ((-1, 5), (6, 5), (0, 0)):
        with pytest.raises(InputError, match="out of range"):
            clopper_pearson(*bad)


def _rows(n: int, collided: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Constructed metrics (n runs, 2 vehicles): column 1 is the follower."""
    m = {k: np.zeros((n, 2)) for k in METRICS}
    m["collision"][:, 1] = collided
    m["impact_speed_mps"][:, 1] = np.where(collided, rng.uniform(1, 5, n), 0.0)
    m["min_gap_m"][:, 1] = rng.normal(3.0, 1.0, n)
    m["max_slip_front"][:, 1] = rng.uniform(0.05, 0.25, n)
    m["max_slip_rear"][:, 1] = rng.uniform(0.05, 0.25, n)
    m["lateral_reserve_front"][:, 1] = rng.uniform(0.4, 0.95, n)
    m["lateral_reserve_rear"][:, 1] = rng.uniform(0.4, 0.95, n)
    return m


def _t_ref(x):
    return stats.t.interval(0.95, x.size - 1, loc=np.mean(x), scale=stats.sem(x))


@pytest.mark.parametrize("k", [0, 7, 50])
def test_summary_of_constructed_rows(k):
    n = 50
    rng = np.random.default_rng(k)
    collided = np.zeros(n, dtype=bool)
    collided[rng.choice(n, k, replace=False)] = True
    m = _rows(n, collided, rng)
    s = summarize_metrics(m, 1)
    ref = stats.binomtest(k, n).proportion_ci(method="exact")
    assert (s.n_runs, s.n_collisions, s.p_collision) == (n, k, k / n)
    assert s.p_collision_ci95 == (pytest.approx(ref.low, abs=1e-12),
                                  pytest.approx(ref.high, abs=1e-12))  # fmt: skip
    gap = m["min_gap_m"][:, 1]
    assert s.min_gap_m.mean == pytest.approx(np.mean(gap))
    assert s.min_gap_m.ci95 == pytest.approx(_t_ref(gap))
    assert (s.min_gap_m.p05, s.min_gap_m.p50, s.min_gap_m.p95) == pytest.approx(
        tuple(np.percentile(gap, [5, 50, 95]))
    )
    slip = np.maximum(m["max_slip_front"][:, 1], m["max_slip_rear"][:, 1])
    assert s.peak_slip.mean == pytest.approx(np.mean(slip))
    assert s.peak_slip.p95 == pytest.approx(np.percentile(slip, 95))
    lat = np.minimum(m["lateral_reserve_front"][:, 1], m["lateral_reserve_rear"][:, 1])
    assert s.lateral_reserve.ci95 == pytest.approx(_t_ref(lat))
    # impact speed over the collided runs only
    assert s.impact_speed_mps.n == k
    if k >= 2:
        imp = m["impact_speed_mps"][collided, 1]
        assert s.impact_speed_mps.mean == pytest.approx(np.mean(imp))
        assert s.impact_speed_mps.ci95 == pytest.approx(_t_ref(imp))
    else:
        assert np.isnan(s.impact_speed_mps.mean)
    d = s.to_dict()
    json.dumps(d)  # plain types only
    assert isinstance(d["p_collision_ci95"], list) and len(d["p_collision_ci95"]) == 2


# ------------------------------------------------------------- PlatoonResult methods
@pytest.fixture(scope="module")
def nc_result():
    return simulate_platoon(case_scenario("case2"), scheme="NC", n_runs=6)


def test_result_summary_repr_and_pandas(nc_result):
    res = nc_result
    (s,) = res.summary()
    assert s.vehicle == 1 and s.n_runs == 6 and s.n_collisions == 6  # NC in Case 2 collides
    assert s.p_collision_ci95 == pytest.approx(clopper_pearson(6, 6))
    text = repr(res)
    assert len(text.splitlines()) == 2
    for needle in ("'case2'", "'NC'", "runs=6", "vehicles=2", "P(coll) = 1", "Clopper-Pearson"):
        assert needle in text, (needle, text)
    df = res.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == 6
    assert list(df.columns) == list(res.follower_table())
    assert {"run", "vehicle", "scheme", "collision", "min_gap_m", "lateral_reserve_rear"} <= set(
        df.columns
    )


def test_summary_takes_plain_arrays(nc_result):
    """The summary knows no result type: the metrics dict gives what the result gives."""
    from v2xsafety.experiments.summary import summarize

    plain = {k: np.array(v) for k, v in nc_result.metrics.items()}
    assert repr(summarize(plain)) == repr(nc_result.summary()) == repr(summarize(nc_result))


def test_reproduce_takes_the_figure_drawer(tmp_path):
    """The experiments never import the plots: the caller hands the drawer in."""
    with pytest.raises(InputError, match="paper_figures"):
        reproduce(tmp_path / "a", n_mc=1, figures=True)
    seen = []

    def draw(results, fig_dir):
        seen.append((sorted(results), fig_dir))
        return []

    reproduce(tmp_path / "b", n_mc=2, figures=draw)
    ((keys, fig_dir),) = seen
    assert keys == sorted((c, s) for c in ("case1", "case2") for s in ("NC", "V2I", "SV2I"))
    assert fig_dir == tmp_path / "b" / "figures"


def test_summary_per_follower_of_a_platoon():
    res = simulate_platoon(case_scenario("case2"), scheme="SV2I", n_runs=4, n_trace=0)
    res5 = simulate_platoon(
        case_scenario("case2", ["platoon.initial_speeds_kph=[85,85,85]",
                                "platoon.initial_gaps_m=[20,20]"]),
        scheme="SV2I", n_runs=4, n_trace=0,
    )  # fmt: skip
    assert [s.vehicle for s in res.summary()] == [1]
    assert [s.vehicle for s in res5.summary()] == [1, 2]


# ------------------------------------------------------------------------------ CLI
def test_run_json_has_summary_and_rows():
    p = run_cli("run", "scenarios/case2.toml", "--scheme", "V2I", "--runs", "30", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    summ = out["summary"]
    assert summ["estimator"] == "mc" and "Clopper-Pearson" in summ["p_collision_interval"]
    (v,) = summ["vehicles"]
    for k in ("vehicle", "n_runs", "n_collisions", "p_collision", "p_collision_ci95",
              "impact_speed_mps", "min_gap_m", "peak_slip", "lateral_reserve"):  # fmt: skip
        assert k in v, k
    assert v["n_runs"] == 30 and len(v["p_collision_ci95"]) == 2
    assert v["p_collision_ci95"] == pytest.approx(list(clopper_pearson(v["n_collisions"], 30)))
    for k in ("mean", "ci95", "p05", "p50", "p95"):
        assert k in v["min_gap_m"]
    assert len(out["followers"]) == 30


def test_run_summary_only():
    p = run_cli("run", "scenarios/case2.toml", "--runs", "25", "--json", "--summary-only")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert "followers" not in out and out["summary"]["vehicles"][0]["n_runs"] == 25
    t = run_main("run", "scenarios/case2.toml", "--runs", "25", "--summary-only")
    assert t.returncode == 0, t.stderr
    assert "P(coll)" in t.stdout and "run 0 vehicle" not in t.stdout


def test_run_text_leads_with_summary():
    p = run_cli("run", "scenarios/case2.toml", "--scheme", "NC", "--runs", "25")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0].startswith("case2 [NC], 25 runs")
    assert "P(coll)" in lines[1]
    assert lines.index(next(x for x in lines if x.startswith("run 0 vehicle 1"))) > 2
    assert sum(x.startswith("run ") for x in lines) == 20
    assert "5 more rows" in lines[-1]


def test_run_importance_cli():
    p = run_cli(
        "run", "scenarios/case2.toml", "--scheme", "V2I", "--runs", "200",
        "--set", "comm.arrival_rate_hz=80", "--estimator", "importance", "--json",
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    s = out["summary"]
    assert s["estimator"] == "importance" and s["ess"] > 10
    assert 0 < s["proposal"]["proposal_rate_hz"] < s["proposal"]["model_rate_hz"] == 20.0
    (v,) = s["vehicles"]
    lo, hi = v["p_collision_ci95"]
    assert 0 <= lo < v["p_collision"] < hi < 1e-4  # rare: far below what 200 runs resolve
    assert all("weight" in r for r in out["followers"])
    bad = run_main("run", "scenarios/case2.toml", "--scheme", "SV2I", "--runs", "20",
                  "--estimator", "importance")  # fmt: skip
    assert_input_error(bad, "comm.scheme", "importance")


# ------------------------------------------------------------------ rare events
def test_tilted_rate_minimises_the_variance():
    r, c = 20.0, 0.5
    th = tilted_rate(r, c)
    assert c * th**2 - 2 * (r * c + 1) * th + 2 * r == pytest.approx(0.0, abs=1e-9)
    grid = np.linspace(0.05, 2 * r - 0.05, 4000)
    second = r**2 * np.exp(-(2 * r - grid) * c) / (grid * (2 * r - grid))
    assert th == pytest.approx(grid[np.argmin(second)], abs=0.02)
    assert tilted_rate(r, 0.0) == r
    with pytest.raises(InputError, match="critical_s"):
        tilted_rate(r, -1.0)


def test_importance_coverage_on_a_known_probability():
    """P(tau_q > c) = exp(-(mu - lambda) c) for tau_q ~ Exp(mu - lambda): over 200 seeds
    the 95 % interval of the importance estimate covers the truth 90-99 % of the time."""
    r, c = 20.0, 0.5  # mu = 100, lambda = 80 per s: p = exp(-10) = 4.5e-5
    p = np.exp(-r * c)
    th = tilted_rate(r, c)
    covered = 0
    for seed in range(200):
        tau = proposal_delays(seed, np.arange(1000), th)
        est, se, (lo, hi), ess = weighted_estimate(likelihood_ratio(tau, r, th), tau > c)
        covered += lo <= p <= hi
        assert 0 < ess <= 1000
    assert 0.90 <= covered / 200 <= 0.99, covered


def test_given_delivery_runs_the_engine_with_given_delays():
    sc = case_scenario("case2")
    runs = np.arange(3, dtype=np.int64)
    with given_delivery(runs, np.array([0.05, 0.4, np.inf])) as name:
        assert name in scheme_names()
        res = simulate_platoon(sc, scheme=name, n_runs=3, n_trace=0)
    assert name not in scheme_names()
    d = res.metrics["warning_delay_s"][:, 1]
    assert d[:2] == pytest.approx([0.05, 0.4])
    assert d[2] == pytest.approx(sc.comm.reaction_time_s)  # never warned: brake lights
    with given_delivery(runs, np.zeros(3)) as name, pytest.raises(InputError, match="given"):
        simulate_platoon(sc, scheme=name, n_runs=4, n_trace=0)


def test_estimate_takes_the_model_itself():
    """A model handed in as itself: plain Monte Carlo runs it, importance refuses it."""
    import dataclasses

    from v2xsafety.comm.models import delivery_model

    sc = case_scenario("case2")
    mine = dataclasses.replace(delivery_model("SV2I"), name="MY-SV2I")  # not registered
    e = estimate_collision_probability(sc, mine, 20)
    ref = estimate_collision_probability(sc, "SV2I", 20)
    assert e.scheme == "MY-SV2I" and e.n_collisions == ref.n_collisions
    assert e.p_collision_ci95 == ref.p_collision_ci95
    with pytest.raises(InputError, match="unregistered"):
        estimate_collision_probability(sc, mine, 20, "importance")


def test_untilted_importance_is_plain_counting():
    """theta = mu - lambda: every weight is 1, the estimate is the share of collisions."""
    sc = case_scenario("case2", ["comm.arrival_rate_hz=95"])
    e = estimate_collision_probability(sc, "V2I", 300, "importance", proposal_rate_hz=5.0)
    assert np.all(e.weights == 1.0) and e.ess == pytest.approx(300)
    assert e.p_collision[0] == pytest.approx(e.n_collisions[0] / 300)
    # the same delays through the V2I model's law: tau_q ~ Exp(5), P(coll) ~ 0.057
    assert 0.02 < e.p_collision[0] < 0.11


def test_importance_input_errors():
    sc = case_scenario("case2")
    with pytest.raises(InputError, match="comm.scheme"):
        estimate_collision_probability(sc, "NC", 10, "importance")
    with pytest.raises(InputError, match="comm.queue_model"):
        estimate_collision_probability(
            case_scenario("case2", ["comm.queue_model=slotted"]), "V2I", 10, "importance"
        )
    with pytest.raises(InputError, match="estimator"):
        estimate_collision_probability(sc, "V2I", 10, "bootstrap")
    with pytest.raises(InputError, match="proposal_rate_hz"):
        estimate_collision_probability(sc, "V2I", 10, "importance", proposal_rate_hz=1e6)


@pytest.mark.slow
def test_importance_agrees_with_brute_force_at_95_per_s():
    """V2I at lambda = 95 vs mu = 100 /s: 2,000 importance-sampled runs against 20,000
    plain ones; the IS interval overlaps the brute force's Clopper-Pearson interval."""
    sc = case_scenario("case2", ["comm.arrival_rate_hz=95"])
    mc = estimate_collision_probability(sc, "V2I", 20_000, "mc")
    imp = estimate_collision_probability(sc, "V2I", 2_000, "importance")
    (mlo, mhi), (ilo, ihi) = mc.p_collision_ci95[0], imp.p_collision_ci95[0]
    assert mc.n_collisions[0] > 100, mc
    assert ilo <= mhi and mlo <= ihi, (mc.p_collision_ci95, imp.p_collision_ci95)
    # importance is the more precise of the two per run
    assert imp.p_collision_se[0] * np.sqrt(2_000) < mc.p_collision_se[0] * np.sqrt(20_000)


# ------------------------------------------------------------- reproduce and sweep
def test_reproduce_writes_the_interval_columns(tmp_path):
    res = reproduce(tmp_path, seed=0, n_mc=20, figures=False)
    mc = pd.read_csv(tmp_path / "montecarlo.csv")
    pq = pd.read_parquet(tmp_path / "montecarlo.parquet")
    assert list(mc.columns[-2:]) == ["collision_probability_ci95_low",
                                     "collision_probability_ci95_high"]  # fmt: skip
    for _, row in pq.iterrows():
        k = round(row["collision_probability"] * row["runs"])
        lo, hi = clopper_pearson(k, int(row["runs"]))
        assert row["collision_probability_ci95_low"] == pytest.approx(lo)
        assert row["collision_probability_ci95_high"] == pytest.approx(hi)
    assert res.mc("case2", "NC")["collision_probability_ci95_low"] == pytest.approx(
        0.025 ** (1 / 20)
    )


def test_sweep_rows_have_n_runs_and_interval():
    res = run_sweep(case_scenario("case2"), [parse_axis("danger.lead_decel_mps2=3,5")],
                    schemes=("NC",), n_runs=5)  # fmt: skip
    c = res.columns
    assert c["n_runs"] == [5, 5]
    for p, lo, hi in zip(c["collision_probability"], c["collision_probability_ci95_low"],
                         c["collision_probability_ci95_high"], strict=True):  # fmt: skip
        assert (lo, hi) == pytest.approx(clopper_pearson(round(p * 5), 5))
