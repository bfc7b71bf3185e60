"""The lead's behaviour as a part: constant deceleration (the paper), phases, tables."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import assert_input_error, run_main
from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.scenario.lead import LEAD_LINEAR, LEAD_SPEED, LEAD_STEP, lead_request


def test_lead_request_kinds():
    t = np.array([0.0, 2.0, 5.0])
    y = np.array([0.0, -6.0, 0.0])
    assert lead_request(LEAD_STEP, t, y, 0.0, 1.9, 10.0) == 0.0
    assert lead_request(LEAD_STEP, t, y, 0.0, 2.0, 10.0) == -6.0
    assert lead_request(LEAD_STEP, t, y, 0.0, 9.0, 10.0) == 0.0
    assert lead_request(LEAD_LINEAR, t, y, 0.0, 1.0, 10.0) == pytest.approx(-3.0)
    assert lead_request(LEAD_LINEAR, t, y, 0.0, 99.0, 10.0) == 0.0
    # speed profile 20 -> 10 m/s over [0, 2] s: slope -5 plus gain (v_ref - v)
    ts, vs = np.array([0.0, 2.0]), np.array([20.0, 10.0])
    assert lead_request(LEAD_SPEED, ts, vs, 2.0, 1.0, 16.0) == pytest.approx(-5.0 + 2.0 * -1.0)


def _lead(res):
    return res.vehicle_trace(0)


def test_constant_decel_default_is_the_papers_lead():
    sc = case_scenario("case2")
    assert sc.lead.behaviour == "constant_decel"
    res = simulate_platoon(sc, scheme="SV2I")
    tr = _lead(res)
    informed = res.time_s > 1.0
    moving = tr["speed_mps"] > 1.0
    # after the danger at t = 0 the lead brakes at danger.lead_decel_mps2 (first-order lags)
    a = tr["accel_mps2"][informed & moving]
    assert np.median(a) == pytest.approx(-sc.danger.lead_decel_mps2, abs=0.2)


def test_phases_cruise_brake_hold_match_kinematics():
    """Cruise 2 s, brake at 4 m/s^2 for 3 s, then hold: the speed after the braking phase
    is v0 - 4 * 3 (within the lags' lost time, stated tolerance 0.6 m/s)."""
    v0 = 85.0 / 3.6
    sc = case_scenario("case2", ["lead.behaviour=phases", "lead.phase_durations_s=[2, 3]",
                                 "lead.phase_accels_mps2=[0, -4]", "sim.horizon_s=8"])  # fmt: skip
    res = simulate_platoon(sc, scheme="SV2I")
    v = _lead(res)["speed_mps"]
    t = res.time_s
    assert v[np.searchsorted(t, 1.9)] == pytest.approx(v0, abs=0.15)
    assert v[np.searchsorted(t, 7.5)] == pytest.approx(v0 - 12.0, abs=0.6)
    # it holds that speed after the last phase
    assert v[np.searchsorted(t, 6.0)] == pytest.approx(v[np.searchsorted(t, 7.9)], abs=0.1)


def test_stationary_and_constant_speed_targets():
    stat = case_scenario("case2", ["platoon.initial_speeds_kph=[0, 50]",
                                   "platoon.initial_gaps_m=[60]", "lead.behaviour=phases",
                                   "lead.phase_durations_s=[100]", "lead.phase_accels_mps2=[0]",
                                   "comm.scheme=NC"])  # fmt: skip
    res = simulate_platoon(stat)
    assert np.nanmax(np.abs(_lead(res)["position_m"])) < 1e-9
    moving = case_scenario("case2", ["platoon.initial_speeds_kph=[60, 60]",
                                     "lead.behaviour=phases", "lead.phase_durations_s=[100]",
                                     "lead.phase_accels_mps2=[0]"])  # fmt: skip
    v = _lead(simulate_platoon(moving))["speed_mps"]
    assert np.nanmax(np.abs(v - 60 / 3.6)) < 0.1


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_speed_table_is_tracked(tmp_path, suffix):
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    table = pa.table({"time_s": [0.0, 2.0, 6.0, 12.0], "speed_mps": [23.6, 23.6, 8.0, 8.0]})
    path = tmp_path / f"lead{suffix}"
    (pq.write_table if suffix == ".parquet" else pcsv.write_csv)(table, path)
    sc = case_scenario("case2", ["lead.behaviour=speed_table", f"lead.table_file={path}",
                                 "sim.horizon_s=12"])  # fmt: skip
    res = simulate_platoon(sc, scheme="SV2I")
    v = _lead(res)["speed_mps"]
    ref = np.interp(res.time_s, [0.0, 2.0, 6.0, 12.0], [23.6, 23.6, 8.0, 8.0])
    late = res.time_s > 1.0
    assert np.nanmax(np.abs(v[late] - ref[late])) < 0.6  # tracking error of the lagged loop


def test_accel_table_and_bad_tables(tmp_path):
    good = tmp_path / "a.csv"
    good.write_text("time_s,accel_mps2\n0,0\n1,-3\n20,-3\n")
    sc = case_scenario("case2", ["lead.behaviour=accel_table", f"lead.table_file={good}"])
    res = simulate_platoon(sc, scheme="SV2I")
    assert res.metrics["stop_time_s"][0, 0] > 0
    bad_col = tmp_path / "b.csv"
    bad_col.write_text("t,accel_mps2\n0,0\n")
    proc = run_main("run", "scenarios/case2.toml", "--set", "lead.behaviour=accel_table",
                   "--set", f"lead.table_file={bad_col}")  # fmt: skip
    assert_input_error(proc, "lead.table_file", "no column 'time_s'")
    nonmono = tmp_path / "c.csv"
    nonmono.write_text("time_s,accel_mps2\n0,0\n2,1\n1,1\n")
    with pytest.raises(InputError, match="increase strictly"):
        simulate_platoon(case_scenario("case2", ["lead.behaviour=accel_table",
                                                 f"lead.table_file={nonmono}"]))  # fmt: skip
    proc = run_main("run", "scenarios/case2.toml", "--set", "lead.behaviour=accel_table",
                   "--set", f"lead.table_file={tmp_path / 'missing.csv'}")  # fmt: skip
    assert_input_error(proc, "lead.table_file", "does not exist")
    proc = run_main("run", "scenarios/case2.toml", "--set", "lead.behaviour=phases",
                   "--set", "lead.phase_durations_s=[1, 2]", "--set",
                   "lead.phase_accels_mps2=[-3]")  # fmt: skip
    assert_input_error(proc, "lead.phase_accels_mps2", "exactly 2")
