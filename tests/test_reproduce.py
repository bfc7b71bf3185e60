"""The paper's findings (Sec. 5), reproduced end to end by ``v2xsafety reproduce``.

Statements about one scheme against another are checked on the Monte Carlo
means (they are statements about the scheme, not one draw of its delay); the
rest on the representative run 0 of the default seed, which the figures show.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pandas as pd
import pytest

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.experiments.paper import reproduce
from v2xsafety.experiments.platoon import simulate_platoon
from v2xsafety.plots.figures import paper_figures
from v2xsafety.scenario import load_scenario
from v2xsafety.vehicle.kernels import ABS_RELEASE


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return reproduce(out, seed=0, n_mc=100, figures=paper_figures), out


def test_case1_no_collision_under_any_scheme(repro):
    res, _ = repro
    for s in ("NC", "V2I", "SV2I"):
        assert not res.row("case1", s)["collision"], s
        assert res.mc("case1", s)["collision_probability"] == 0.0, s


def test_case1_nc_reaches_dry_road_capacity_with_abs_cycling(repro):
    """Paper: NC drives the follower to about 10 m/s^2, ABS active, slip oscillating near
    saturation (about 22 % on dry road)."""
    res, _ = repro
    nc = res.row("case1", "NC")
    assert nc["max_decel_mps2"] >= 9.0
    assert nc["abs_active_s"] >= 0.3
    assert 0.15 <= max(nc["max_slip_front"], nc["max_slip_rear"]) <= 0.30
    # oscillation: the ABS goes through several release phases (full-rate trace of run 0)
    sc = res.results[("case1", "NC")].scenario
    full = simulate_platoon(sc.replace(sim=sc.sim.replace(trace_every=1)), n_runs=1)
    tr = full.vehicle_trace(1)
    releases = sum(
        int(np.sum(np.diff((tr[f"abs_{a}"] == ABS_RELEASE).astype(int)) == 1))
        for a in ("front", "rear")
    )
    assert releases >= 3


def _peak(d, suffix=""):
    return max(d[f"max_slip_front{suffix}"], d[f"max_slip_rear{suffix}"])


def test_case1_peak_slip_ordering(repro):
    """Paper: peak slip NC > V2I > SV2I (Case 1).

    NC > V2I and NC > SV2I hold on run 0 and on the Monte Carlo means. V2I and SV2I differ
    by about 40 ms of mean delay; in Case 1 the request right after an early warning is
    dominated by the position error and barely depends on that difference, so the two peak
    slips agree within 2 % (relative) instead of being ordered (docs/assumptions.md).
    """
    res, _ = repro
    nc, v2i, sv2i = (res.row("case1", s) for s in ("NC", "V2I", "SV2I"))
    assert _peak(nc) > 1.5 * _peak(v2i) and _peak(nc) > 1.5 * _peak(sv2i)
    m = {s: res.mc("case1", s) for s in ("NC", "V2I", "SV2I")}
    assert _peak(m["NC"], "_mean") > 1.5 * max(_peak(m["V2I"], "_mean"), _peak(m["SV2I"], "_mean"))
    assert _peak(m["V2I"], "_mean") == pytest.approx(_peak(m["SV2I"], "_mean"), rel=0.02)


def test_case2_nc_collides_v2i_sv2i_do_not(repro):
    res, _ = repro
    nc = res.row("case2", "NC")
    assert nc["collision"]
    assert 1.0 <= nc["collision_time_s"] <= 4.0
    for s in ("V2I", "SV2I"):
        assert not res.row("case2", s)["collision"], s
    assert res.mc("case2", "SV2I")["collision_probability"] == 0.0
    assert res.mc("case2", "V2I")["collision_probability"] <= 0.05


def test_case2_requested_exceeds_measured_under_nc(repro):
    """Paper Fig. 5: under NC the request is not achievable; the measured deceleration is
    capped by the tyres."""
    res, _ = repro
    nc = res.row("case2", "NC")
    assert nc["max_requested_decel_mps2"] > 1.5 * nc["max_decel_mps2"]
    assert nc["max_requested_decel_mps2"] > res.row("case2", "V2I")["max_requested_decel_mps2"]


def test_case2_sv2i_slip_near_7_percent_and_v2i_below_nc(repro):
    """Paper: SV2I keeps the slip around 7 %; V2I stays below NC. On the Monte Carlo means
    V2I (queueing delay, mean 65 ms) also has a higher peak slip than SV2I (25 ms)."""
    res, _ = repro
    assert 0.05 <= _peak(res.row("case2", "SV2I")) <= 0.09
    assert _peak(res.row("case2", "V2I")) < _peak(res.row("case2", "NC"))
    m = {s: _peak(res.mc("case2", s), "_mean") for s in ("NC", "V2I", "SV2I")}
    assert m["NC"] > m["V2I"] > m["SV2I"]
    assert 0.05 <= m["SV2I"] <= 0.09


def test_add_on_keeps_lateral_grip(repro):
    """The paper's maneuverability argument (Sec. 1, 5), quantified by eq. (1.13): with the
    add-on (SV2I) the follower keeps most of its cornering force in both cases, under NC
    the ABS-level slip leaves about half or less; V2I lies in between on average."""
    res, _ = repro
    for case in ("case1", "case2"):
        lat = {
            s: min(res.mc(case, s)["lateral_reserve_front_mean"],
                   res.mc(case, s)["lateral_reserve_rear_mean"])
            for s in ("NC", "V2I", "SV2I")
        }  # fmt: skip
        assert lat["SV2I"] >= 0.85, (case, lat)
        assert lat["NC"] <= 0.60, (case, lat)
        assert lat["NC"] < lat["V2I"], (case, lat)


@pytest.fixture(scope="module")
def repro_pitch(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_pitch")
    pitch = ["vehicle.load_transfer=pitch"]
    return reproduce(out, seed=0, n_mc=100, figures=False, overrides=pitch)


def test_findings_with_the_pitch_mode(repro_pitch):
    """The case files keep the quasi-static load transfer (eq. 1.3) the setup was chosen
    with. With the default pitch mode (1.3b) every finding above holds within the same
    tolerances except three, pinned here at their measured values (docs/assumptions.md):
    Case 1 V2I and SV2I no longer tie (SV2I's mean peak slip 7 % above V2I's); Case 2 SV2I
    reaches the ABS on the rear axle (peak slip 21.6 %, not 5-9 %); so its lateral reserve
    in Case 2 falls to 0.51 (>= 0.85 before). The rear-load dip overshoots the quasi-static
    transfer (H(s) of eq. 1.3b), and the fixed 80/20 brake split asks the rear axle for
    about 90 % of its quasi-static capacity at 8.5 m/s^2 already."""
    res = repro_pitch
    row, mc = res.row, res.mc
    # Case 1: no collision; NC at the road's capacity with ABS cycling; NC far above both
    for s in ("NC", "V2I", "SV2I"):
        assert not row("case1", s)["collision"] and mc("case1", s)["collision_probability"] == 0
    nc = row("case1", "NC")
    assert nc["max_decel_mps2"] >= 9.0 and nc["abs_active_s"] >= 0.3
    assert 0.15 <= _peak(nc) <= 0.30
    m1 = {s: _peak(mc("case1", s), "_mean") for s in ("NC", "V2I", "SV2I")}
    assert _peak(nc) > 1.5 * max(_peak(row("case1", "V2I")), _peak(row("case1", "SV2I")))
    assert m1["NC"] > 1.5 * max(m1["V2I"], m1["SV2I"])
    # moved 1: V2I and SV2I tied within 2 %; now SV2I is 7 % above V2I
    assert m1["SV2I"] / m1["V2I"] == pytest.approx(1.074, abs=0.01)
    # Case 2: NC collides, V2I and SV2I do not; NC's request far above what it achieves
    nc2 = row("case2", "NC")
    assert nc2["collision"] and 1.0 <= nc2["collision_time_s"] <= 4.0
    assert not row("case2", "V2I")["collision"] and not row("case2", "SV2I")["collision"]
    assert mc("case2", "SV2I")["collision_probability"] == 0.0
    assert mc("case2", "V2I")["collision_probability"] <= 0.05
    assert nc2["max_requested_decel_mps2"] > 1.5 * nc2["max_decel_mps2"]
    assert nc2["max_requested_decel_mps2"] > row("case2", "V2I")["max_requested_decel_mps2"]
    m2 = {s: _peak(mc("case2", s), "_mean") for s in ("NC", "V2I", "SV2I")}
    assert m2["NC"] > m2["V2I"] > m2["SV2I"]
    assert _peak(row("case2", "V2I")) < _peak(nc2)
    # moved 2: SV2I's peak slip (run 0 and mean) 6.2 % -> 21.6 %, the rear axle at the ABS
    sv = row("case2", "SV2I")
    assert _peak(sv) == pytest.approx(0.216, abs=0.005) and sv["abs_active_s"] > 0.05
    assert m2["SV2I"] == pytest.approx(0.216, abs=0.005)
    # lateral reserve: NC below 0.60 and below V2I in both cases; SV2I >= 0.85 in Case 1
    lat = {
        (c, s): min(mc(c, s)["lateral_reserve_front_mean"], mc(c, s)["lateral_reserve_rear_mean"])
        for c in ("case1", "case2") for s in ("NC", "V2I", "SV2I")
    }  # fmt: skip
    for c in ("case1", "case2"):
        assert lat[(c, "NC")] <= 0.60 and lat[(c, "NC")] < lat[(c, "V2I")], c
    assert lat[("case1", "SV2I")] >= 0.85
    # moved 3: Case 2 SV2I keeps only about half of its cornering force on the rear axle
    assert lat[("case2", "SV2I")] == pytest.approx(0.509, abs=0.01)


def test_outputs_load_in_pandas(repro):
    _, out = repro
    df = pd.read_csv(out / "metrics.csv")
    assert list(df["case"]) == ["case1"] * 3 + ["case2"] * 3
    assert list(df["scheme"]) == ["NC", "V2I", "SV2I"] * 2
    for col in ("warning_delay_s", "collision", "collision_time_s", "impact_speed_mps", "min_gap_m",
                "final_gap_m", "max_slip_front", "max_slip_rear", "max_decel_mps2",
                "max_requested_decel_mps2", "abs_active_s", "stopping_distance_m",
                "crossing_time_s"):  # fmt: skip
        assert col in df.columns, col
    pq = pd.read_parquet(out / "metrics.parquet")
    pd.testing.assert_frame_equal(df, pq, check_dtype=False)
    mc = pd.read_parquet(out / "montecarlo.parquet")
    assert (mc["runs"] == 100).all()
    stems = ("case1_speed_accel", "case1_slip", "case2_position_decel", "case2_slip")
    for stem in (*stems, "case1_lateral_reserve", "case2_lateral_reserve"):
        for ext in ("png", "pdf"):
            assert (out / "figures" / f"{stem}.{ext}").stat().st_size > 10_000
    tr = pd.read_parquet(out / "traces" / "case=case2" / "scheme=NC" / "part-0.parquet")
    assert {"time_s", "vehicle", "speed_mps", "slip_front", "slip_rear"} <= set(tr.columns)
    sc = load_scenario(out / "scenarios" / "case2_SV2I.toml")
    assert sc.comm.scheme == "SV2I" and sc.platoon.initial_speeds_kph == (85.0, 110.0)
    assert not list(out.rglob(".*.tmp")), "no temporary files left behind"


def test_rerun_from_resolved_scenario_reproduces_row(repro, tmp_path):
    """Any result can be re-run from the resolved scenario written next to it."""
    res, out = repro
    proc = run_cli(
        "run", str(out / "scenarios" / "case2_NC.toml"), "--json", "--out", str(tmp_path)
    )
    assert proc.returncode == 0, proc.stderr
    row = json.loads(proc.stdout)["followers"][0]
    ref = res.row("case2", "NC")
    for k in ("collision_time_s", "min_gap_m", "max_slip_front", "max_decel_mps2"):
        assert row[k] == pytest.approx(ref[k], rel=1e-12), k
    assert (tmp_path / "scenario.toml").exists() and (tmp_path / "trace.parquet").exists()


def test_reproduce_cli_json_and_errors(tmp_path):
    proc = run_cli(
        "reproduce", "--out", str(tmp_path / "r"), "--runs", "3", "--no-figures", "--json"
    )
    assert proc.returncode == 0, proc.stderr
    obj = json.loads(proc.stdout)
    assert len(obj["metrics"]) == 6 and obj["runs"] == 3
    assert_input_error(run_main("reproduce", "--runs", "0"), "--runs", "[1, 1000000]")
    assert_input_error(run_main("reproduce", "--seed", "-1"), "--seed")
    assert_input_error(run_main("reproduce", "--set", "tyre.surface=lava"), "tyre.surface")
    assert_input_error(run_main("run", "nope.toml"), "does not exist")
    assert_input_error(run_main("run", "scenarios/case1.toml", "--scheme", "4G"), "--scheme")


def test_traces_read_as_one_dataset(repro):
    """traces/case=.../scheme=.../part-0.parquet: one table with case and scheme columns."""
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    res, out = repro
    t = ds.dataset(out / "traces", partitioning="hive").to_table()
    assert {"case", "scheme", "time_s", "vehicle", "position_m", "slip_front"} <= set(
        t.column_names
    )
    pairs = set(zip(t.column("case").to_pylist(), t.column("scheme").to_pylist(), strict=True))
    assert pairs == {(c, s) for c in ("case1", "case2") for s in ("NC", "V2I", "SV2I")}
    one = pq.read_table(out / "traces" / "case=case2" / "scheme=SV2I" / "part-0.parquet")
    sel = t.filter((ds.field("case") == "case2") & (ds.field("scheme") == "SV2I"))
    assert sel.num_rows == one.num_rows
    assert sel.column("slip_front").to_pylist() == one.column("slip_front").to_pylist()
    assert b"[danger]" in one.schema.metadata[b"scenario"]


def test_traces_read_as_one_dataset_in_polars_and_duckdb(repro):
    res, out = repro
    n = sum(r.trace_table(0)["time_s"].size for r in res.results.values())
    pl = pytest.importorskip("polars")
    df = pl.read_parquet(f"{out}/traces/**/*.parquet", hive_partitioning=True)
    assert df.height == n and {"case", "scheme", "time_s", "slip_front"} <= set(df.columns)
    assert set(df["scheme"].unique().to_list()) == {"NC", "V2I", "SV2I"}
    duckdb = pytest.importorskip("duckdb")
    rows = duckdb.sql(
        f"select count(*), count(distinct \"case\"), count(distinct scheme) from "
        f"read_parquet('{out}/traces/**/*.parquet', hive_partitioning = true)"
    ).fetchall()
    assert rows == [(n, 2, 3)]


def test_figures_are_byte_identical_across_runs(repro, tmp_path):
    """No timestamps in PNG or PDF: the same study writes the same files (the module's
    study is the first run, this test's the second)."""
    a, b = repro[1], tmp_path / "b"
    written = max(p.stat().st_mtime for p in (a / "figures").iterdir())
    time.sleep(max(0.0, 1.1 - (time.time() - written)))  # a creation date would differ now
    reproduce(b, seed=0, n_mc=100, figures=paper_figures)
    figs = sorted(p.relative_to(a) for p in (a / "figures").iterdir())
    assert {p.suffix for p in figs} == {".png", ".pdf"} and len(figs) >= 16
    assert "case2_gap.png" in {p.name for p in figs}
    for p in figs:
        assert (a / p).read_bytes() == (b / p).read_bytes(), p
    assert b"CreationDate" not in (a / "figures" / "case2_slip.pdf").read_bytes()
