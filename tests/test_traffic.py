"""SUMO traffic as the LTE queue's load (docs/model.md section 8): the generated network,
Little's law, reproducibility, the per-run arrival rate and the delay it gives."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy import stats

from tests.helpers import run_cli, run_main
from v2xsafety.comm import CommParams, sample_delivery
from v2xsafety.errors import InputError
from v2xsafety.experiments import case_scenario, simulate_platoon
from v2xsafety.traffic.coupling import arrival_rates
from v2xsafety.traffic.params import TrafficParams
from v2xsafety.traffic.sumo import _LOCK, LANE_WIDTH_M, _libsumo, cell_load, highway_net_xml

pytest.importorskip("libsumo")

ALPHA = 1e-3


def test_generated_network_loads_in_sumo(tmp_path):
    """SUMO reads the generated network: one edge, the lanes, the length, the speed."""
    ls = _libsumo()
    net = tmp_path / "n.net.xml"
    net.write_text(highway_net_xml(4, 1234.5, 27.0))
    with _LOCK:
        ls.start(["sumo", "-n", str(net), "--no-step-log", "--no-warnings"])
        try:
            assert ls.edge.getLaneNumber("road") == 4
            for k in range(4):
                assert ls.lane.getLength(f"road_{k}") == pytest.approx(1234.5, abs=0.01)
                assert ls.lane.getMaxSpeed(f"road_{k}") == pytest.approx(27.0)
                y = ls.lane.getShape(f"road_{k}")[0][1]
                assert y == pytest.approx(-(4 - k - 0.5) * LANE_WIDTH_M, abs=1e-6)
        finally:
            ls.close()


def test_cell_count_obeys_littles_law_and_eq_t1():
    """E[n] = q * (chord of the cell) / mean speed (Little's law); lambda = bg + r n.
    One hour after the warm-up holds ~100 independent cell residence times (~34 s
    each), so the mean count is known to ~2 %: tolerance 6 %."""
    tp = TrafficParams(duration_s=3780.0, background_rate_hz=3.0, packet_rate_hz=1.25)
    load = cell_load(tp, seed=5)
    s = load.steady
    n = load.vehicles_in_range[s]
    v_bar = np.nanmean(load.mean_speed_in_range_mps[s])
    y = tp.bs_offset_m + tp.lanes * LANE_WIDTH_M / 2
    little = tp.flow_veh_per_h / 3600.0 * 2 * np.sqrt(tp.bs_range_m**2 - y**2) / v_bar
    assert n.mean() == pytest.approx(little, rel=0.06)
    np.testing.assert_array_equal(load.arrival_rate_hz, 3.0 + 1.25 * load.vehicles_in_range)
    assert load.pending <= 2  # demand below the road's capacity: (nearly) all inserted
    assert 0.8 * tp.speed_limit_mps < v_bar < 1.1 * tp.speed_limit_mps
    # half the flow, half the count (same road, free flow)
    load2 = cell_load(tp.replace(flow_veh_per_h=tp.flow_veh_per_h / 2), seed=5)
    assert load2.vehicles_in_range[s].mean() / n.mean() == pytest.approx(0.5, rel=0.1)


def test_demand_above_insertion_capacity_warns():
    """At 1 s steps SUMO inserts at most ~1800 veh/h per lane: 7200 veh/h on 3 lanes
    leaves vehicles waiting, which would understate the load; the user is told."""
    with pytest.warns(UserWarning, match="could not be inserted"):
        cell_load(TrafficParams(duration_s=600.0, flow_veh_per_h=7200.0), seed=1)


def test_trace_depends_only_on_parameters_and_seed():
    tp = TrafficParams(duration_s=400.0, warmup_s=100.0)
    a = cell_load(tp, 11)
    from v2xsafety.traffic.sumo import _cell_load_cached

    _cell_load_cached.cache_clear()  # a fresh SUMO run gives the same trace
    c = cell_load(tp, 11)
    np.testing.assert_array_equal(a.vehicles_in_range, c.vehicles_in_range)
    d = cell_load(tp, 12)
    assert not np.array_equal(a.vehicles_in_range, d.vehicles_in_range)


def test_runs_meet_the_trace_and_queue_at_its_load():
    """Each run's lambda is a step of the steady trace, uniformly chosen; given lambda,
    the warning's queueing delay is Exp(mu - lambda) (KS on the standardised delay)."""
    sc = case_scenario("case2", ["traffic.source=sumo", "comm.scheme=V2I"])
    load = cell_load(sc.traffic, sc.sim.seed)
    steady = load.arrival_rate_hz[load.steady]
    n = 20_000
    lam = arrival_rates(sc.traffic, sc.comm, sc.sim.seed, np.arange(n))
    assert set(np.unique(lam)) <= set(np.unique(steady))
    assert lam.mean() == pytest.approx(steady.mean(), abs=4 * steady.std() / np.sqrt(n))
    d = sample_delivery(sc.comm, sc.sim.seed, np.arange(n), 1, arrival_rate_hz=lam)
    legs = sc.comm.tau_ul_s + sc.comm.tau_dl_s
    z = (sc.comm.service_rate_hz - lam) * (d.informed_s[:, 0] - legs)
    assert stats.kstest(z, "expon").pvalue > ALPHA
    # a run's lambda does not depend on the batch
    later = arrival_rates(sc.traffic, sc.comm, sc.sim.seed, np.arange(100, 110))
    np.testing.assert_array_equal(later, lam[100:110])
    # constant source: comm.arrival_rate_hz
    const = case_scenario("case2")
    lam_c = arrival_rates(const.traffic, const.comm, const.sim.seed, np.arange(5))
    assert np.all(lam_c == const.comm.arrival_rate_hz)


def test_one_sumo_run_per_traffic_section():
    """The trace is cached whatever traffic.source says (the traffic command and the
    engine share it)."""
    from v2xsafety.traffic.sumo import _cell_load_cached

    tp = TrafficParams(duration_s=300.0, warmup_s=60.0)
    _cell_load_cached.cache_clear()
    cell_load(tp, 3)
    cell_load(tp.replace(source="sumo"), 3)
    assert _cell_load_cached.cache_info().misses == 1


def test_overload_is_an_input_error():
    sc = case_scenario("case2", ["traffic.source=sumo", "traffic.packet_rate_hz=4"])
    with pytest.raises(InputError, match="packet_rate_hz.*comm.service_rate_hz"):
        arrival_rates(sc.traffic, sc.comm, sc.sim.seed, np.arange(3))
    with pytest.raises(InputError, match="arrival_rate_hz"):
        sample_delivery(CommParams(scheme="V2I"), 0, np.arange(2), 1, np.array([10.0, 100.0]))
    with pytest.raises(InputError, match="bs_position_m"):
        TrafficParams(road_length_m=500.0, bs_position_m=800.0)


def test_platoon_with_sumo_load_and_parquet_io(tmp_path):
    """The follower table reports each run's load; Parquet I/O works in the same process
    as SUMO (libsumo is built against another pyarrow version)."""
    pq.write_table(pa.table({"a": np.arange(3)}), tmp_path / "before.parquet")
    sc = case_scenario("case2", ["traffic.source=sumo"])
    res = simulate_platoon(sc, scheme="V2I", n_runs=8, n_trace=0)
    tab = res.follower_table()
    lam = arrival_rates(sc.traffic, sc.comm, sc.sim.seed, np.arange(8))
    np.testing.assert_array_equal(tab["arrival_rate_hz"], lam)
    # the engine's warnings were queued at those loads, not at comm.arrival_rate_hz
    v2i = sc.comm.replace(scheme="V2I")
    at_load = sample_delivery(v2i, sc.sim.seed, np.arange(8), 1, arrival_rate_hz=lam)
    np.testing.assert_array_equal(tab["warning_delay_s"], at_load.informed_s[:, 0])
    constant = sample_delivery(v2i, sc.sim.seed, np.arange(8), 1).informed_s[:, 0]
    assert not np.array_equal(tab["warning_delay_s"], constant)
    assert not res.metrics["collision"][:, 1].any()
    pq.write_table(pa.table({"lam": tab["arrival_rate_hz"]}), tmp_path / "after.parquet")
    assert pq.read_table(tmp_path / "after.parquet").num_rows == 8
    nc = simulate_platoon(sc, scheme="NC", n_runs=2, n_trace=0).follower_table()
    assert "arrival_rate_hz" not in nc  # no queue under NC


def test_traffic_cli(tmp_path):
    r = run_cli("traffic", "scenarios/case2.toml", "--json", "--out", str(tmp_path / "t"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)  # stdout is clean JSON
    ld = d["load"]
    assert ld["vehicles_mean"] == pytest.approx(ld["vehicles_little"], rel=0.1)
    assert ld["rho_max"] < 1.0
    import pandas as pd

    t = pd.read_parquet(tmp_path / "t" / "cell_load.parquet")
    steady = t[~t["warmup"]]
    mu, legs = d["service_rate_hz"], 0.015
    expected = legs + float(np.mean(1.0 / (mu - steady["arrival_rate_hz"])))
    # mean over the trace's steps of the conditional mean 1/(mu - lambda), 2e5 draws
    assert d["v2i_delay_s"]["traffic"]["mean"] == pytest.approx(expected, rel=0.01)
    assert d["v2i_delay_s"]["constant"]["mean"] == pytest.approx(legs + 1 / (mu - 80), rel=0.01)
    for f in ("cell_load.csv", "cell_load.png", "cell_load.pdf", "scenario.toml"):
        assert (tmp_path / "t" / f).stat().st_size > 200
    bad = run_main("traffic", "scenarios/case2.toml", "--set", "traffic.packet_rate_hz=5")
    assert bad.returncode == 2 and bad.stderr.startswith("error:")
    assert "packet_rate_hz" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_rush_hour_scenario_file_runs(tmp_path):
    """The example file runs as a new user would run it; every run reports its load."""
    r = run_cli("run", "scenarios/rush_hour_v2i.toml", "--runs", "20", "--json",
                "--out", str(tmp_path))  # fmt: skip
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)["followers"]
    lam = np.array([row["arrival_rate_hz"] for row in rows])
    assert len(rows) == 20 and np.all((lam > 30) & (lam < 100))
    import pandas as pd

    tab = pd.read_parquet(tmp_path / "metrics.parquet")
    np.testing.assert_array_equal(tab["arrival_rate_hz"].to_numpy(), lam)
