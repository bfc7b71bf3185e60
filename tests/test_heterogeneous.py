"""Vehicles as parts: the list rule, presets, packed rows of heterogeneous platoons."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pytest

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.errors import InputError
from v2xsafety.scenario import Scenario, dump_scenario, load_scenario, scenario_from_dict
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.braking import (
    pack_platoon_vehicles,
    pack_vehicle_params,
    simulate_braking,
    vehicle_lateral_reserve,
    vehicle_lengths,
)
from v2xsafety.vehicle.params import (
    AbsParams,
    BrakeParams,
    TyreParams,
    VehicleParams,
    VehicleSections,
)
from v2xsafety.vehicle.presets import PRESETS

THREE = ["platoon.initial_speeds_kph=[80, 90, 95]", "platoon.initial_gaps_m=[20, 20]"]


# --- the list rule ----------------------------------------------------------------------


def test_scalar_stays_scalar_and_applies_to_all():
    sc = load_scenario(None, ["vehicle.mass_kg=2500"])
    assert sc.vehicle.mass_kg == 2500.0 and isinstance(sc.vehicle.mass_kg, float)
    assert sc.vehicle.n_values() == 1
    assert all(sc.vehicle_sections(i).vehicle.mass_kg == 2500.0 for i in range(2))
    assert sc.vehicle.for_vehicle(1) is sc.vehicle


def test_list_of_n_one_value_per_vehicle():
    sc = load_scenario(None, ["vehicle.mass_kg=[1580, 2500]"])
    assert sc.vehicle.mass_kg == (1580.0, 2500.0)
    assert sc.vehicle.n_values() == 2
    secs = sc.vehicle_sections(1)
    assert isinstance(secs, VehicleSections)
    assert secs.vehicle.mass_kg == 2500.0 and secs.vehicle.per_vehicle_lists() == {}
    assert sc.vehicle_sections(0).vehicle.mass_kg == 1580.0
    assert secs.vehicle.wheelbase_m == VehicleParams().wheelbase_m


def test_string_and_bool_fields_follow_the_rule():
    sc = load_scenario(None, ['tyre.surface=["dry", "WET"]', "abs.enabled=[true, false]"])
    assert sc.tyre.surface == ("dry", "wet")
    assert sc.vehicle_sections(1).tyre.surface == "wet"
    assert sc.vehicle_sections(1).abs.enabled is False
    assert sc.vehicle_sections(0).abs.enabled is True


def test_wrong_length_is_input_error_from_python():
    with pytest.raises(InputError) as exc:
        load_scenario(None, ["vehicle.mass_kg=[1580, 2500, 1800]"])
    assert str(exc.value) == (
        "vehicle.mass_kg has 3 values: allowed 1 (all vehicles) or 2 "
        "(one per vehicle of platoon.initial_speeds_kph)"
    )
    with pytest.raises(InputError, match=r"^brakes\.tau_p_s has 2 values.* or 3 "):
        load_scenario(None, [*THREE, "brakes.tau_p_s=[0.05, 0.06]"])


def test_wrong_length_is_exit_2_on_the_cli():
    proc = run_main("scenario", "--set", "vehicle.mass_kg=[1580, 2500, 1800]")
    assert_input_error(proc, "vehicle.mass_kg has 3 values", "2 (one per vehicle")


def test_element_range_error_names_field_index():
    with pytest.raises(InputError) as exc:
        load_scenario(None, ["vehicle.mass_kg=[1580, -3.0]"])
    assert str(exc.value) == ("vehicle.mass_kg[1] = -3.0 is out of range: allowed [100, 60000] kg")
    with pytest.raises(InputError, match=r"^tyre\.surface\[0\] = 'mud' is not allowed"):
        load_scenario(None, ['tyre.surface=["mud", "dry"]'])
    with pytest.raises(InputError, match=r"^abs\.enabled\[1\] = 1 has the wrong type"):
        load_scenario(None, ["abs.enabled=[true, 1]"])
    with pytest.raises(InputError, match=r"^vehicle\.mass_kg = \[\] has no values"):
        load_scenario(None, ["vehicle.mass_kg=[]"])


def test_element_range_error_on_the_cli():
    proc = run_main("scenario", "--set", "vehicle.mass_kg=[1580, -3.0]")
    assert_input_error(proc, "vehicle.mass_kg[1] = -3.0 is out of range")


def test_cross_field_checks_run_per_vehicle():
    with pytest.raises(InputError) as exc:
        load_scenario(None, ["vehicle.cg_to_front_axle_m=[0.9, 2.5]"])
    assert str(exc.value).startswith("vehicle.cg_to_front_axle_m[1] = 2.5 is out of range")
    # the checked field is scalar, the other one varies: the vehicle is named
    with pytest.raises(InputError) as exc:
        load_scenario(None, ["vehicle.wheelbase_m=[2.34, 0.5]"])
    assert "(vehicle 1)" in str(exc.value) and str(exc.value).startswith("vehicle.")
    with pytest.raises(InputError, match=r"^abs\.reapply_slip_factor\[0\] = 1\.5"):
        load_scenario(None, ["abs.reapply_slip_factor=[1.5, 0.7]"])
    with pytest.raises(InputError, match=r"^tyre\.r_hy1\[1\] = 0\.1 is out of range for"):
        load_scenario(None, ["tyre.r_hy1=[5.7e-6, 0.1]"])
    # each vehicle is fine on its own even though mixed values would not be
    sc = load_scenario(
        None, ["vehicle.wheelbase_m=[2.34, 3.0]", "vehicle.cg_to_front_axle_m=[1, 2.5]"]
    )
    assert sc.vehicle_sections(1).vehicle.cg_to_front_axle_m == 2.5


def test_lists_of_one_section_must_agree_in_length():
    with pytest.raises(InputError, match="mass_kg has 2 values but length_m has 3"):
        VehicleParams(mass_kg=[1500.0, 2000.0], length_m=[4.0, 4.5, 5.0])
    assert VehicleParams(mass_kg=[1580.0], length_m=[4.0, 5.0]).for_vehicle(1).mass_kg == 1580.0


def test_dt_check_uses_the_fastest_vehicle():
    with pytest.raises(
        InputError, match=r"^sim\.dt_s = 0\.001 is out of range: allowed \[1e-05, 0\.0005\]"
    ):
        load_scenario(None, ["brakes.tau_p_s=[0.05, 0.0005]"])


def test_for_vehicle_index_checks():
    v = VehicleParams(mass_kg=[1580.0, 2500.0])
    with pytest.raises(IndexError):
        v.for_vehicle(2)
    with pytest.raises(InputError, match="vehicle 2 is out of range: allowed 0 to 1"):
        Scenario(vehicle=v).vehicle_sections(2)


def test_dump_load_round_trip_with_lists(tmp_path):
    sc = load_scenario(
        None,
        [*THREE, 'vehicle.preset=["car", "van", "car"]', 'tyre.surface=["dry", "wet", "dry"]',
         "abs.enabled=[true, true, false]"],
    )  # fmt: skip
    text = dump_scenario(sc)
    assert 'preset = ["car", "van", "car"]' in text
    p = tmp_path / "het.toml"
    p.write_text(text)
    back = load_scenario(p)
    assert back == sc
    assert back.vehicle.mass_kg == (1580.0, 2500.0, 1580.0)


def test_uniform_scenarios_are_unchanged():
    # no list, no preset: the resolved text of the defaults keeps every value scalar
    d = Scenario().to_dict()
    for sec in ("vehicle", "tyre", "brakes", "abs"):
        assert not any(isinstance(v, list) for v in d[sec].values()), sec
    assert d["vehicle"]["preset"] == "car"


def test_describe_lists_every_field_and_the_list_rule():
    proc = run_cli("scenario", "--describe", "--json")
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)
    for cls in (VehicleParams, TyreParams, BrakeParams, AbsParams):
        for name in (f.name for f in fields(cls)):
            row = rows[f"{cls.section}.{name}"]
            assert "a list with one per vehicle" in row["doc"], name
    assert "car | van" in rows["vehicle.preset"]["allowed"]
    assert "per vehicle" not in rows["platoon.initial_gaps_m"]["doc"]


# --- presets ----------------------------------------------------------------------------


def test_car_preset_is_the_defaults_exactly():
    assert VehicleParams.from_preset("car") == VehicleParams()
    assert BrakeParams.from_preset("car") == BrakeParams()
    assert load_scenario(None, ['vehicle.preset="car"']) == Scenario()


def test_van_preset_values_are_the_cited_table():
    v = VehicleParams.from_preset("van")
    b = BrakeParams.from_preset("van")
    assert v.preset == "van"
    for key, value in PRESETS["van"]["vehicle"].items():
        assert getattr(v, key) == value, key
    for key, value in PRESETS["van"]["brakes"].items():
        assert getattr(b, key) == value, key
    assert v.mass_kg == 2500.0
    assert v.wheelbase_m == pytest.approx(2.4719, abs=1e-4)  # CommonRoad LENA + LENB
    assert v.cg_height_m == pytest.approx(0.7478, abs=1e-4)
    sc = load_scenario(None, ['vehicle.preset="van"'])
    assert sc.vehicle == v and sc.brakes == b


def test_explicit_field_beats_preset():
    sc = load_scenario(
        None, ['vehicle.preset="van"', "vehicle.mass_kg=2800", "brakes.max_torque_front_nm=7000"]
    )
    assert sc.vehicle.mass_kg == 2800.0
    assert sc.vehicle.length_m == PRESETS["van"]["vehicle"]["length_m"]
    assert sc.brakes.max_torque_front_nm == 7000.0
    assert VehicleParams.from_preset("van", mass_kg=2800.0).mass_kg == 2800.0


def test_per_vehicle_preset_list():
    sc = load_scenario(None, ['vehicle.preset=["car", "van"]'])
    assert sc.vehicle.preset == ("car", "van")
    assert sc.vehicle.mass_kg == (1580.0, 2500.0)
    assert sc.vehicle.air_density_kgpm3 == 1.2  # not in any preset: stays scalar
    assert sc.vehicle_sections(1).vehicle == VehicleParams.from_preset("van")
    assert sc.vehicle_sections(1).brakes == BrakeParams.from_preset("van")
    assert sc.vehicle_sections(0).vehicle == VehicleParams()
    # an explicit scalar applies to both, over both presets
    sc2 = load_scenario(None, ['vehicle.preset=["car", "van"]', "vehicle.length_m=5.0"])
    assert sc2.vehicle.length_m == 5.0
    assert VehicleParams.from_preset(["car", "van"]) == sc.vehicle


def test_unknown_preset_is_input_error():
    with pytest.raises(
        InputError, match=r"^vehicle\.preset = 'truck' is not allowed: choose one of car, van"
    ):
        load_scenario(None, ['vehicle.preset="truck"'])
    with pytest.raises(InputError, match=r"^vehicle\.preset\[1\] = 'bus' is not allowed"):
        load_scenario(None, ['vehicle.preset=["car", "bus"]'])
    proc = run_main("scenario", "--set", 'vehicle.preset=["car", "van", "van"]')
    assert_input_error(proc, "vehicle.preset has 3 values")


def test_van_stops_at_the_adac_distance():
    """The van's brake caps were calibrated (quasi-static load transfer, eq. 1.3) to ADAC's
    47.8 m; with the pitch mode (1.3b), the default since, it stops in 48.05 m (+0.21 m),
    not recalibrated (docs/assumptions.md)."""
    for load_transfer, expect in (("quasi_static", 47.8), ("pitch", 48.05)):
        sc = load_scenario(
            None, ['vehicle.preset=["car", "van"]', f"vehicle.load_transfer={load_transfer}"]
        )
        d_van = simulate_braking(sc, [100.0], vehicle=1).summary()["stopping_distance_m"]
        d_car = simulate_braking(sc, [100.0], vehicle=0).summary()["stopping_distance_m"]
        assert d_van == pytest.approx(expect, abs=0.15)
        ref = simulate_braking(load_scenario(None, [f"vehicle.load_transfer={load_transfer}"]),
                               [100.0])  # fmt: skip
        assert d_car == ref.summary()["stopping_distance_m"]


# --- packed rows ------------------------------------------------------------------------


def test_pack_uniform_is_one_row():
    sc = load_scenario(None, THREE)
    vp, vrow = pack_platoon_vehicles(sc)
    assert vp.shape == (1, k.NP) and vp.dtype == np.float64
    assert vrow.dtype == np.int64 and vrow.tolist() == [0, 0, 0]
    np.testing.assert_array_equal(vp[0], pack_vehicle_params(sc))


def test_pack_car_van():
    sc = load_scenario(None, ['vehicle.preset=["car", "van"]'])
    vp, vrow = pack_platoon_vehicles(sc)
    assert vp.shape == (2, k.NP) and vrow.tolist() == [0, 1]
    np.testing.assert_array_equal(vp[0], pack_vehicle_params())
    assert vp[1, k.P_MASS] == 2500.0
    np.testing.assert_allclose(vehicle_lengths(sc), [4.7, 4.569])


def test_pack_car_van_car_shares_rows():
    sc = load_scenario(None, [*THREE, 'vehicle.preset=["car", "van", "car"]'])
    vp, vrow = pack_platoon_vehicles(sc)
    assert vp.shape[0] == 2 and vrow.tolist() == [0, 1, 0]
    # equal values written as a list are still one row
    sc2 = load_scenario(None, [*THREE, "vehicle.mass_kg=[1580, 1580, 1580]"])
    assert pack_platoon_vehicles(sc2)[0].shape[0] == 1


def test_pack_vehicle_params_refuses_lists_clearly():
    sc = load_scenario(None, ["vehicle.mass_kg=[1580, 2500]"])
    with pytest.raises(InputError, match="pack_platoon_vehicles"):
        pack_vehicle_params(sc)
    row = pack_vehicle_params(sc.vehicle_sections(1))
    assert row[k.P_MASS] == 2500.0


def test_lateral_reserve_per_vehicle():
    sc = load_scenario(None, ["tyre.reserve_slip_angle_deg=[2.0, 5.0]"])
    g = vehicle_lateral_reserve(sc, np.array([[0.1, 0.1]]))
    assert g.shape == (1, 2) and g[0, 0] != g[0, 1]
    with pytest.raises(InputError):
        vehicle_lateral_reserve(sc, np.array([0.1, 0.1, 0.1]))


def test_brake_cli_vehicle_option():
    args = ("brake", "--set", 'vehicle.preset=["car", "van"]', "--json")
    lead = json.loads(run_cli(*args).stdout)
    van = run_cli(*args, "--vehicle", "1")
    assert van.returncode == 0, van.stderr
    assert json.loads(van.stdout)["stopping_distance_m"] > lead["stopping_distance_m"] + 5.0
    assert_input_error(run_main(*args, "--vehicle", "2"), "vehicle 2 is out of range", "platoon.")


def test_bounds_use_the_first_follower():
    from v2xsafety.analysis.bounds import slip_limited_decel, stiffness

    het = load_scenario(None, ['vehicle.preset=["car", "van"]'])
    van = load_scenario(None, ['vehicle.preset="van"'])
    assert stiffness(het) == stiffness(van)
    assert slip_limited_decel(het, 0.1, "axle") == slip_limited_decel(van, 0.1, "axle")
    assert scenario_from_dict({}) == Scenario()
