"""Networks as they are measured: the TRACE model, what each delay contains, lost and
repeated warnings (Bernoulli, Gilbert-Elliott, DENM repetition), partial penetration and
one-line errors for bad trace files."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy import stats

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.cli import main
from v2xsafety.comm import CommParams, sample_delivery, sample_first_delays
from v2xsafety.comm.loss import simulate_losses
from v2xsafety.comm.models import (
    delivery_model,
    register_delivery_model,
    scheme_names,
    unregister_delivery_model,
)
from v2xsafety.comm.models.trace import TraceDelivery, load_trace, trace_quantile
from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.scenario import dump_scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
PLATOON5 = ROOT / "scenarios" / "platoon5.toml"
EXAMPLE = ROOT / "scenarios" / "platoon5_5g_trace.toml"


def _csv(path: Path, values, column: str = "delay_s", comment: str = "") -> Path:
    lines = ([f"# {comment}"] if comment else []) + [column] + [repr(float(v)) for v in values]
    path.write_text("\n".join(lines) + "\n")
    return path


def _json(capsys, *argv: str) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


# --------------------------------------------------------------------------- (a) TRACE = SV2I
def test_constant_trace_mean_and_run_equal_sv2i_at_the_same_delay(tmp_path, capsys):
    f = _csv(tmp_path / "const.csv", [0.2] * 50, comment="every delay 0.2 s")
    r = _json(capsys, "latency", "--scheme", "TRACE", "--set", f"comm.trace_file={f}",
              "--samples", "2000", "--json")  # fmt: skip
    assert r["mean_s"] == pytest.approx(0.2, abs=1e-15) and r["min_s"] == r["max_s"] == 0.2
    assert r["components"] == {"trace_delay_s": pytest.approx(r["components"]["trace_delay_s"])}
    assert r["components"]["trace_delay_s"]["mean"] == pytest.approx(0.2, abs=1e-15)
    assert r["trace"]["values"] == 50 and r["trace"]["file"] == str(f)

    sc = load_scenario(PLATOON5, ["comm.reaction_time_model=lognormal"])
    trace = sc.replace(comm=sc.comm.replace(scheme="TRACE", trace_file=str(f)))
    # tau_ul + tau_dl + tau_f = 0.0075 + 0.0075 + 0.185 = 0.2 exactly, min = max
    sv = sc.replace(comm=sc.comm.replace(
        scheme="SV2I", slice_latency_min_s=0.185, slice_latency_max_s=0.185))  # fmt: skip
    assert sample_first_delays(sv.comm, 0, 10)[0] == 0.2
    a = simulate_platoon(trace, n_runs=6, n_trace=0)
    b = simulate_platoon(sv, n_runs=6, n_trace=0)
    assert set(a.metrics) == set(b.metrics)
    for m in a.metrics:
        np.testing.assert_array_equal(a.metrics[m], b.metrics[m], err_msg=m)
    ta, tb = a.follower_table(), b.follower_table()
    np.testing.assert_array_equal(ta["warning_attempts"], tb["warning_attempts"])
    assert (ta["warning_attempts"] == 1).all()


# --------------------------------------------------------------------------- (b) quantiles
def test_trace_quantiles_match_the_files_empirical_quantiles(tmp_path):
    """p50, p95, p99 of 20,000 draws against np.percentile of 5,000 lognormal values.

    The draws come from the type-7 interpolated empirical CDF F, whose value at
    q_p = np.percentile(data, 100 p) is exactly p, so the count of draws <= q_p is
    Binomial(N, p): its share lies within 4 binomial standard errors sqrt(p(1-p)/N) of p
    (N = 20,000: 0.014 at p50, 0.0062 at p95, 0.0028 at p99), and the draws' p-quantile
    lies between the data's quantiles at p -/+ those 4 standard errors.
    """
    data = np.random.default_rng(5).lognormal(np.log(0.03), 0.6, 5000)
    f = _csv(tmp_path / "logn.csv", data)
    np.testing.assert_allclose(
        trace_quantile(np.sort(data), [0.0, 0.5, 0.95, 0.99, 1.0]),
        np.percentile(data, [0, 50, 95, 99, 100]), rtol=1e-12,
    )  # fmt: skip
    n = 20_000
    d = sample_first_delays(CommParams(scheme="TRACE", trace_file=str(f)), 3, n)
    assert data.min() <= d.min() and d.max() <= data.max()
    for p in (0.50, 0.95, 0.99):
        se = math.sqrt(p * (1 - p) / n)
        q = np.percentile(data, 100 * p)
        assert abs(np.mean(d <= q) - p) < 4 * se, p
        lo, hi = np.percentile(data, [100 * (p - 4 * se), 100 * min(p + 4 * se, 1.0)])
        assert lo <= np.percentile(d, 100 * p) <= hi, p


def test_parquet_array_and_csv_traces_draw_the_same(tmp_path):
    data = np.random.default_rng(2).exponential(0.01, 300)
    f = _csv(tmp_path / "t.csv", data)
    g = tmp_path / "t.parquet"
    pq.write_table(pa.table({"other": np.arange(300), "rtt": data}), g)
    a = sample_delivery(CommParams(scheme="TRACE", trace_file=str(f)), 1, np.arange(500), 3)
    b = sample_delivery(
        CommParams(scheme="TRACE", trace_file=str(g), trace_column="rtt"), 1, np.arange(500), 3
    )
    np.testing.assert_array_equal(a.warned_s, b.warned_s)
    assert (a.warned_s == a.warned_s[:, :1]).all()  # one broadcast: every follower alike
    register_delivery_model(TraceDelivery.from_array(data, "MYTRACE"))
    try:
        assert "MYTRACE" in scheme_names() and delivery_model("mytrace").configured(CommParams())
        c = sample_delivery(CommParams(scheme="MYTRACE"), 1, np.arange(500), 3)
        np.testing.assert_array_equal(a.warned_s, c.warned_s)
    finally:
        unregister_delivery_model("MYTRACE")
    with pytest.raises(InputError, match="negative"):
        TraceDelivery.from_array([0.1, -0.2], "BAD")


def test_relative_trace_file_resolves_against_the_scenario_file(tmp_path, monkeypatch):
    sub = tmp_path / "sub"
    sub.mkdir()
    _csv(sub / "d.csv", [0.01, 0.02])
    (sub / "s.toml").write_text('[comm]\nscheme = "TRACE"\ntrace_file = "d.csv"\n')
    monkeypatch.chdir(ROOT)
    sc = load_scenario(sub / "s.toml")
    assert sc.comm.trace_file == str(sub / "d.csv") and os.path.isabs(sc.comm.trace_file)
    assert f'trace_file = "{sub / "d.csv"}"' in dump_scenario(sc)
    # an override is relative to the current directory
    monkeypatch.chdir(sub)
    sc2 = load_scenario(None, ["comm.scheme=TRACE", "comm.trace_file=d.csv"])
    assert sc2.comm.trace_file == str(sub / "d.csv")
    # the shipped example scenario and its illustrative trace
    ex = load_scenario(EXAMPLE)
    x = load_trace(ex.comm.trace_file)
    assert x.size == 10_000 and 0.001 <= x[0] and x[-1] <= 0.011


# --------------------------------------------------------------------------- components
def test_latency_reports_each_component_apart(capsys):
    r = _json(capsys, "latency", "--scheme", "SV2I", "--samples", "3000", "--json",
              "--set", "comm.slice_latency_min_s=0.02", "--set", "comm.slice_latency_max_s=0.02")
    assert r["mean_s"] == pytest.approx(0.035)  # 20 ms slice + 15 ms legs: they add
    c = r["components"]
    assert list(c) == ["tau_ul_s", "tau_f_s", "tau_dl_s"]
    assert c["tau_ul_s"] == c["tau_dl_s"] == 0.0075
    assert c["tau_f_s"]["mean"] == pytest.approx(0.02)
    assert c["tau_f_s"]["p50"] == pytest.approx(0.02)
    v = _json(capsys, "latency", "--scheme", "V2I", "--samples", "20000", "--json")
    assert list(v["components"]) == ["tau_ul_s", "tau_q_s", "tau_dl_s"]
    assert v["components"]["tau_q_s"]["mean"] == pytest.approx(0.05, rel=0.03)
    assert v["mean_s"] == pytest.approx(v["components"]["tau_q_s"]["mean"] + 0.015)
    nc = _json(capsys, "latency", "--scheme", "NC", "--samples", "100", "--json")
    assert nc["components"]["reaction_time_s"]["mean"] == pytest.approx(0.7)
    with pytest.raises(SystemExit):
        main(["latency", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for needle in ("SV2I = tau_ul_s + tau_f_s + tau_dl_s", "V2I = tau_ul_s + tau_q_s + tau_dl_s",
                   "TRACE = trace_delay_s", "gives 35 ms"):  # fmt: skip
        assert needle in text, needle


def test_describe_says_which_parts_add(capsys):
    rows = _json(capsys, "scenario", "--describe", "--json")
    assert "tau_ul + tau_f + tau_dl" in rows["comm.slice_latency_min_s"]["doc"]
    assert "not to TRACE" in rows["comm.tau_ul_s"]["doc"]
    for k in ("trace_file", "trace_column", "loss_model", "loss_prob", "ge_p_good_to_bad",
              "ge_p_bad_to_good", "ge_loss_good", "ge_loss_bad", "repetition_interval_s",
              "repetition_duration_s", "penetration"):  # fmt: skip
        assert f"comm.{k}" in rows, k


# --------------------------------------------------------------------------- (c) loss
@pytest.mark.parametrize("scheme", ["V2I", "SV2I", "TRACE"])
def test_certain_loss_without_repetition_falls_back_to_nc(scheme, tmp_path):
    kw = dict(reaction_time_model="lognormal")
    if scheme == "TRACE":
        kw["trace_file"] = str(_csv(tmp_path / "t.csv", [0.01, 0.05]))
    runs = np.arange(400)
    nc = sample_delivery(CommParams(scheme="NC", **kw), 4, runs, 4)
    lost = sample_delivery(
        CommParams(scheme=scheme, loss_model="bernoulli", loss_prob=1.0, **kw), 4, runs, 4
    )
    np.testing.assert_array_equal(lost.informed_s, nc.informed_s)
    assert not lost.warned.any() and (lost.attempts == 0).all()
    ge = CommParams(scheme=scheme, loss_model="gilbert_elliott", ge_loss_good=1.0, **kw)
    np.testing.assert_array_equal(sample_delivery(ge, 4, runs, 4).informed_s, nc.informed_s)


def test_attempts_needed_are_geometric_with_repetitions():
    """Bernoulli loss q on the uplink and the downlink: an attempt gets through with
    s = (1 - q)^2, so the first follower needs K ~ Geometric(s) attempts (truncated at the
    J = 1 + D/T attempts; none received with (1 - s)^J); chi-square, p > 0.001."""
    q, t, dur, n = 0.3, 0.05, 1.0, 40_000
    comm = CommParams(scheme="SV2I", loss_model="bernoulli", loss_prob=q,
                      repetition_interval_s=t, repetition_duration_s=dur)  # fmt: skip
    assert comm.repetition_attempts == 21
    d = sample_delivery(comm, 9, np.arange(n), 2)
    k = d.attempts[:, 0]
    s = (1 - q) ** 2
    base = sample_delivery(CommParams(scheme="SV2I"), 9, np.arange(n), 2).warned_s
    got = k > 0
    np.testing.assert_allclose(d.warned_s[got, 0], base[got, 0] + (k[got] - 1) * t, rtol=1e-12)
    kmax = 6  # categories 1..6 and ">= 7 or never" (expected counts >= 5)
    obs = [np.sum(k == j) for j in range(1, kmax + 1)] + [np.sum((k > kmax) | (k == 0))]
    pmf = [s * (1 - s) ** (j - 1) for j in range(1, kmax + 1)]
    exp = np.array(pmf + [1 - sum(pmf)]) * n
    assert stats.chisquare(obs, exp).pvalue > 0.001


def test_gilbert_elliott_stationary_loss_rate_and_mean_burst():
    """l_G = 0, l_B = 1: losses are the bad state.  Over n = 10^6 attempts the loss share
    is pi_B = p/(p+r) within 5 standard errors of a two-state chain's mean,
    sqrt(pi_B pi_G (1 + lam)/(1 - lam)/n), lam = 1 - p - r; the mean burst (run of losses)
    is 1/r within 5 standard errors sqrt((1 - r)/r^2 / bursts) of iid Geometric(r) runs."""
    p, r, n = 0.05, 0.25, 1_000_000
    comm = CommParams(loss_model="gilbert_elliott", ge_p_good_to_bad=p, ge_p_bad_to_good=r,
                      ge_loss_good=0.0, ge_loss_bad=1.0)  # fmt: skip
    lost, bad = simulate_losses(comm, 1, 0, 1, n)
    np.testing.assert_array_equal(lost, bad.astype(bool))
    pi_b = p / (p + r)
    lam = 1 - p - r
    se = math.sqrt(pi_b * (1 - pi_b) * (1 + lam) / (1 - lam) / n)
    assert comm.attempt_loss_rate == pytest.approx(pi_b)
    assert abs(lost.mean() - pi_b) < 5 * se
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    se_b = math.sqrt((1 - r) / r**2 / runs.size)
    assert abs(runs.mean() - 1 / r) < 5 * se_b


def test_gilbert_elliott_general_loss_rate_in_the_engine():
    """l_G = 0.02, l_B = 0.7: the stationary rate pi_B l_B + pi_G l_G, over a long sequence
    (batch means over 200 batches, 5 standard errors) and as the attempt-0 loss of the
    engine (uplink or downlink lost: 1 - (1 - rate)^2, 4 binomial standard errors)."""
    comm = CommParams(scheme="SV2I", loss_model="gilbert_elliott", ge_p_good_to_bad=0.1,
                      ge_p_bad_to_good=0.4, ge_loss_good=0.02, ge_loss_bad=0.7)  # fmt: skip
    rate = 0.2 * 0.7 + 0.8 * 0.02
    assert comm.attempt_loss_rate == pytest.approx(rate)
    lost, _ = simulate_losses(comm, 2, 0, 0, 1_000_000)
    batches = lost.reshape(200, -1).mean(axis=1)
    assert abs(lost.mean() - rate) < 5 * batches.std(ddof=1) / math.sqrt(200)
    n = 50_000
    d = sample_delivery(comm, 5, np.arange(n), 1)
    p0 = 1 - (1 - rate) ** 2
    assert abs(np.mean(d.attempts[:, 0] == 0) - p0) < 4 * math.sqrt(p0 * (1 - p0) / n)


def test_repetition_attempt_count_and_checks():
    assert CommParams().repetition_attempts == 1
    assert CommParams(repetition_interval_s=0.1, repetition_duration_s=0.3).repetition_attempts == 4
    assert CommParams(repetition_interval_s=0.1).repetition_attempts == 1
    with pytest.raises(InputError, match="repetition_duration_s"):
        CommParams(repetition_interval_s=0.0001, repetition_duration_s=600.0)
    with pytest.raises(InputError, match="validity_duration_s"):
        CommParams(repetition_duration_s=10.0, validity_duration_s=5.0)


def test_defaults_are_bit_identical_and_loss_none_ignores_repetition():
    runs = np.arange(300)
    for s in ("V2I", "SV2I"):
        a = sample_delivery(CommParams(scheme=s, perfect_handover=False), 3, runs, 3)
        b = sample_delivery(CommParams(scheme=s, perfect_handover=False, penetration=1.0,
                                       repetition_interval_s=0.1, repetition_duration_s=1.0),
                            3, runs, 3)  # fmt: skip
        np.testing.assert_array_equal(a.informed_s, b.informed_s)
        np.testing.assert_array_equal(a.warned_s, b.warned_s)
        np.testing.assert_array_equal(a.attempts, np.where(a.warned, 1, 0))


# --------------------------------------------------------------------------- (d) penetration
def test_penetration_zero_is_nc_one_is_the_scheme_between_the_share():
    kw = dict(reaction_time_model="lognormal")
    runs = np.arange(2000)
    nc = sample_delivery(CommParams(scheme="NC", **kw), 6, runs, 5)
    zero = sample_delivery(CommParams(scheme="V2I", penetration=0.0, **kw), 6, runs, 5)
    np.testing.assert_array_equal(zero.informed_s, nc.informed_s)
    assert not zero.warned.any()
    full = sample_delivery(CommParams(scheme="V2I", penetration=1.0, **kw), 6, runs, 5)
    ref = sample_delivery(CommParams(scheme="V2I", **kw), 6, runs, 5)
    np.testing.assert_array_equal(full.informed_s, ref.informed_s)
    for share in (0.3, 0.75):
        d = sample_delivery(CommParams(scheme="SV2I", penetration=share, **kw), 6, runs, 5)
        n = d.warned.size
        assert abs(d.warned.mean() - share) < 4 * math.sqrt(share * (1 - share) / n)
        # an unequipped follower acts on its predecessor's brake lights: t_{m-1} + RT_m
        equipped = sample_delivery(CommParams(scheme="SV2I", **kw), 6, runs, 5)
        np.testing.assert_array_equal(d.warned_s[d.warned], equipped.warned_s[d.warned])


def test_penetration_is_a_sweep_axis(tmp_path):
    out = tmp_path / "sw"
    p = run_cli(
        "sweep", str(PLATOON5), "--scheme", "SV2I", "--param", "comm.penetration=0:1:5",
        "--runs", "4", "--out", str(out), "--json", cwd=ROOT,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    pts = json.loads(p.stdout)["points"]
    assert [x["comm.penetration"] for x in pts] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert pts[0]["warning_delay_s_mean"] == pytest.approx(0.7)


# --------------------------------------------------------------------------- (e) bad files
def _bad_files(tmp: Path) -> list[tuple[str, Path, tuple[str, ...]]]:
    cases = []
    f = tmp / "cols.csv"
    f.write_text("time_s,latency_ms\n0,1\n")
    cases.append(("missing column", f, ("no column 'delay_s'", "'time_s', 'latency_ms'")))
    f = tmp / "text.csv"
    f.write_text("delay_s\n0.1\nfast\n")
    cases.append(("non-numeric", f, ("row 2", "'fast'", "not a number")))
    f = tmp / "neg.csv"
    f.write_text("delay_s\n0.1\n-0.02\n")
    cases.append(("negative", f, ("negative delay -0.02", "row 2")))
    f = tmp / "inf.csv"
    f.write_text("delay_s\n0.1\ninf\n")
    cases.append(("infinite", f, ("non-finite delay inf",)))
    f = tmp / "nan.csv"
    f.write_text("delay_s\nnan\n")
    cases.append(("nan", f, ("non-finite delay nan",)))
    f = tmp / "header_only.csv"
    f.write_text("# no data\ndelay_s\n")
    cases.append(("no values", f, ("has no delays",)))
    f = tmp / "empty.csv"
    f.write_text("")
    cases.append(("empty file", f, ("is empty",)))
    cases.append(("missing file", tmp / "nowhere.csv", ("does not exist",)))
    cases.append(("directory", tmp, ("is a directory",)))
    f = tmp / "delays.txt"
    f.write_text("delay_s\n0.1\n")
    cases.append(("extension", f, ("wrong extension '.txt'",)))
    f = tmp / "broken.parquet"
    f.write_bytes(b"not parquet at all")
    cases.append(("corrupt parquet", f, ("cannot be read as Parquet",)))
    f = tmp / "strings.parquet"
    pq.write_table(pa.table({"delay_s": ["a", "b"]}), f)
    cases.append(("non-numeric parquet", f, ("not numeric",)))
    f = tmp / "latin1.csv"
    f.write_bytes("delay_s\n0.1 \xe9\n".encode("latin-1"))
    cases.append(("not UTF-8", f, ("not UTF-8",)))
    f = tmp / "huge.csv"
    with open(f, "wb") as fh:  # sparse: 201 MB on paper, nothing on disk
        fh.truncate(201_000_000)
    cases.append(("too large", f, ("too large", "201 MB", "200 MB")))
    return cases


def test_bad_trace_files_raise_input_errors_naming_the_field(tmp_path):
    for what, path, needles in _bad_files(tmp_path):
        with pytest.raises(InputError) as exc:
            load_scenario(None, ["comm.scheme=TRACE", f"comm.trace_file={path}"])
        msg = str(exc.value)
        assert msg.startswith(f"comm.trace_file = {str(path)!r}"), (what, msg)
        assert "\n" not in msg
        for n in needles:
            assert n in msg, (what, n, msg)


@pytest.mark.parametrize("what", ["missing column", "non-numeric", "negative", "infinite",
                                  "no values", "empty file", "missing file", "corrupt parquet",
                                  "too large"])  # fmt: skip
def test_bad_trace_file_exits_2_with_one_line(tmp_path, what):
    _, path, needles = next(c for c in _bad_files(tmp_path) if c[0] == what)
    p = run_main("latency", "--scheme", "TRACE", "--set", f"comm.trace_file={path}", cwd=ROOT)
    assert_input_error(p, "comm.trace_file", str(path), *needles)


def test_trace_scheme_without_a_file_is_an_error_naming_the_field():
    p = run_main("run", str(PLATOON5), "--scheme", "TRACE", cwd=ROOT)
    assert_input_error(p, "comm.trace_file is empty", "comm.scheme = 'TRACE'")
