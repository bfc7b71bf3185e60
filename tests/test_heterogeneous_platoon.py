"""Heterogeneous platoons in the engine: every vehicle with its own parameters."""

from __future__ import annotations

import numpy as np

from tests.helpers import assert_input_error, run_main
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.experiments.platoon import _vehicle_rows
from v2xsafety.vehicle import kernels as vk

LEAD_METRICS = ("max_decel_mps2", "max_slip_front", "max_slip_rear", "stopping_distance_m",
                "stop_time_s", "abs_active_s", "lateral_reserve_front")  # fmt: skip


def test_van_behind_car_changes_the_follower_not_the_lead():
    car = simulate_platoon(case_scenario("case2"), scheme="SV2I")
    van = simulate_platoon(case_scenario("case2", ["vehicle.mass_kg=[1580, 2500]"]),
                           scheme="SV2I")  # fmt: skip
    for m in LEAD_METRICS:
        np.testing.assert_array_equal(van.metrics[m][:, 0], car.metrics[m][:, 0], err_msg=m)
    assert van.metrics["max_slip_front"][0, 1] != car.metrics["max_slip_front"][0, 1]
    assert van.metrics["stopping_distance_m"][0, 1] != car.metrics["stopping_distance_m"][0, 1]
    # the lead's trajectory is the same, bit for bit
    np.testing.assert_array_equal(van.vehicle_trace(0)["position_m"],
                                  car.vehicle_trace(0)["position_m"])  # fmt: skip


def test_van_preset_uses_its_own_length_in_the_gap():
    sc = case_scenario("case2", ['vehicle.preset=["car", "van"]'])
    res = simulate_platoon(sc, scheme="SV2I")
    lengths = [sc.vehicle_sections(i).vehicle.length_m for i in range(2)]
    tr0, tr1 = res.vehicle_trace(0), res.vehicle_trace(1)
    gap = tr0["position_m"] - tr1["position_m"] - 0.5 * (lengths[0] + lengths[1])
    assert np.isclose(res.metrics["final_gap_m"][0, 1], gap[-1], atol=1e-9)
    assert res.metrics["min_gap_m"][0, 1] <= np.nanmin(gap) + 1e-9


def test_identical_vehicles_share_one_row():
    four = ["platoon.initial_speeds_kph=[85,110,110,110]", "platoon.initial_gaps_m=[20,20,20]"]
    vp, vrow = _vehicle_rows(case_scenario("case2", four))
    assert vp.shape == (1, vk.NP) and vrow.tolist() == [0, 0, 0, 0]
    vp, vrow = _vehicle_rows(case_scenario("case2", [
        "platoon.initial_speeds_kph=[85,110,110]", "platoon.initial_gaps_m=[20,20]",
        "vehicle.mass_kg=[1580,2500,1580]"]))  # fmt: skip
    assert vp.shape[0] == 2 and vrow.tolist() == [0, 1, 0]


def test_wrong_list_length_is_an_input_error():
    proc = run_main("run", "scenarios/case2.toml", "--set", "vehicle.mass_kg=[1580,2500,3000]")
    assert_input_error(proc, "vehicle.mass_kg has 3 values", "2")


def test_still_moving_vehicles_are_flagged_and_named():
    import warnings

    from v2xsafety.experiments.platoon import HorizonWarning

    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        res = simulate_platoon(case_scenario("case2", ["sim.horizon_s=1"]), scheme="SV2I")
    assert not res.metrics["stopped"][0].any()
    assert np.isnan(res.metrics["stop_time_s"][0, 1])
    msgs = [str(w.message) for w in got if issubclass(w.category, HorizonWarning)]
    assert len(msgs) == 1 and "vehicles 0, 1 still move" in msgs[0]
    done = simulate_platoon(case_scenario("case2"), scheme="SV2I")
    assert done.metrics["stopped"][0].all()
    assert done.follower_table()["stopped"].dtype == bool


def test_danger_after_horizon_and_overlap_at_start_are_input_errors():
    assert_input_error(run_main("run", "scenarios/case2.toml", "--set", "danger.time_s=20"),
                       "danger.time_s = 20.0", "sim.horizon_s")  # fmt: skip
    assert_input_error(run_main("run", "scenarios/case2.toml", "--set", "danger.time_s=1e17"),
                       "danger.time_s")  # fmt: skip
    proc = run_main("run", "scenarios/case2.toml", "--set", "platoon.initial_gaps_m=[5.0]",
                   "--set", "vehicle.length_m=10")  # fmt: skip
    assert_input_error(proc, "platoon.initial_gaps_m[0] = 5.0", "overlap")
