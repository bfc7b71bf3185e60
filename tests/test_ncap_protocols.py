"""Standard AEB tests against the protocols' numbers: R152 table and lead, the CCRb target
profile, the V2X danger rule, the honest output columns and the OpenSCENARIO export."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from v2xsafety.constants import KPH
from v2xsafety.experiments.ncap import (
    DangerRule,
    catalogue_cells,
    cell_scenario,
    export_xosc,
    load_catalogue,
    parse_systems,
    r152_limit,
    run_cell,
    run_matrix,
    xosc_name,
)
from v2xsafety.scenario import load_scenario

NC, AEB, AEB_V2I = parse_systems("NC,AEB,AEB+V2I")


def test_r152_table_and_its_next_higher_speed_rule():
    """UN R152 para. 5.2.1.4, M1, stationary target: largest impact speed [km/h] laden /
    unladen: up to 40 -> 0 / 0; 42 -> 10 / 0; 45 -> 15 / 15; 50 -> 25 / 25; 55 -> 30 / 30;
    60 -> 35 / 35.  A speed between rows takes the next higher row."""
    table = load_catalogue("r152")["tests"]["CCRs"]["max_impact_kph"]
    assert sorted(float(k) for k in table) == [10, 15, 20, 25, 30, 35, 40, 42, 45, 50, 55, 60]
    for s, laden, unladen in [(10, 0, 0), (35, 0, 0), (40, 0, 0), (42, 10, 0), (45, 15, 15),
                              (50, 25, 25), (55, 30, 30), (60, 35, 35)]:  # fmt: skip
        assert r152_limit(table, s, "laden") == laden
        assert r152_limit(table, s, "unladen") == unladen
    assert r152_limit(table, 41, "laden") == 10.0  # -> 42
    assert r152_limit(table, 43, "unladen") == 15.0  # -> 45
    assert r152_limit(table, 61, "laden") is None  # beyond the table: nothing invented


def test_r152_laden_mass_comes_from_the_load_condition():
    cells = catalogue_cells("r152", "CCRs")
    laden = next(c for c in cells if c.load == "laden")
    unladen = next(c for c in cells if c.load == "unladen")
    base = load_scenario(None, ["vehicle.mass_kg=1500"])
    m = lambda c: cell_scenario(c, AEB, base).vehicle_sections(1).vehicle.mass_kg  # noqa: E731
    assert m(unladen) == 1500.0
    assert m(laden) == 1500.0 + 400.0  # [protocol.load.laden] added_mass_kg
    assert cell_scenario(laden, AEB, base).vehicle_sections(0).vehicle.mass_kg == 1500.0


def test_r152_warning_lead_has_a_margin_at_every_sensor_phase():
    """R152 para. 5.2.1.1: the collision warning at least 0.8 s before emergency braking.
    The default FCW (2.6 s) leads partial braking (1.6 s) by 1.0 s; over 5 sensor phases
    the lead stays >= 0.8 s + 0.15 s (the margin covers the 0.1 s sampling + latency)."""
    for cell in catalogue_cells("r152"):
        row = run_cell(cell, AEB, n_phases=5)
        assert row["r152_lead_ok"] is True, cell
        assert row["fcw_lead_s"] >= 0.8 + 0.15, cell


@pytest.mark.parametrize("protocol", ["euroncap2023", "euroncap2026"])
def test_ccrb_target_reaches_its_deceleration_within_1s_and_follows_it_to_2kph(protocol):
    """The CCRb target profile: the nominal deceleration within 1 s of the onset, then
    followed (within 0.25 m/s^2) down to 2 km/h (catalogue decel_rise_s, profile_end_kph)."""
    from v2xsafety.experiments.platoon import simulate_platoon

    spec = load_catalogue(protocol)["tests"]["CCRb"]
    assert (spec["decel_rise_s"], spec["profile_end_kph"]) == (1.0, 2.0)
    for cell in catalogue_cells(protocol, "CCRb")[:4]:
        sc = cell_scenario(cell, AEB_V2I)  # the VUT stays clear: the profile is undisturbed
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = simulate_platoon(sc, n_runs=1, n_trace=1)
        assert res.metrics["collision"][0, 1] == 0.0
        t, a, v = res.time_s, res.traces[0, 0, :, 2], res.traces[0, 0, :, 1]
        assert np.any((t <= 1.0) & (-a >= 0.95 * cell.target_decel_mps2))
        held = (t >= 1.0) & (v > 2.0 * KPH)
        assert held.any()
        assert np.all(np.abs(-a[held] - cell.target_decel_mps2) <= 0.25)
        # TP v4.3.1 sec. 8.2.2.3: once the deceleration is reached, "within +/- 0.5 km/h of
        # the reference speed profile, derived from the desired deceleration, until the
        # vehicle speed equals 2km/h" (also the sec. 8.4.2 table: GVT deceleration state
        # +/- 0.5 km/h).  Our reading: the reference starts where the deceleration is
        # reached (95 %, at t_r <= 1 s) from the speed there; docs/assumptions.md gives the
        # offset against a reference from the brake onset itself (the brake lag's a x tau)
        k_r = int(np.argmax(-a >= 0.95 * cell.target_decel_mps2))
        ref = v[k_r] - cell.target_decel_mps2 * (t - t[k_r])
        window = (t >= t[k_r]) & (v > 2.0 * KPH)
        assert t[k_r] <= 1.0 and window.sum() > 10
        assert np.max(np.abs(v[window] - ref[window])) <= 0.5 * KPH


def test_warning_time_follows_the_ttc_rule_in_closed_form():
    """CCRs 50 km/h starts at TTC 4 s; the AEB does not brake before TTC 1.6 s, so a TTC
    rule at 2.0 s with 0.1 s latency sends at t = 4.0 - 2.0 + 0.1 = 2.1 s, when the true
    TTC is 1.9 s; the rows trace it.  Tolerance 0.02 s: the VUT holds its speed only within
    about 0.5 km/h (the powertrain compensates the resistances with a lag)."""
    cell = next(c for c in catalogue_cells("euroncap2023", "CCRs") if c.vut_speed_kph == 50)
    row = run_cell(cell, AEB_V2I, n_runs=2, rules=[DangerRule("ttc", 2.0, 0.1)])
    assert row["warning_sent_s"] == pytest.approx(2.1, abs=0.02)
    assert row["ttc_at_warning_s"] == pytest.approx(1.9, abs=0.02)
    assert row["warning_received_s"] >= row["warning_sent_s"]
    assert row["danger_rule"] == "TTC<=2s +0.1s" and row["danger_threshold"] == 2.0
    # a gap rule: 20 m of bumper gap at 50 km/h closing = TTC 1.44 s -> sent 4 - 1.44 + 0.1
    g = run_cell(cell, AEB_V2I, n_runs=2, rules=[DangerRule("gap", 20.0, 0.1)])
    assert g["warning_sent_s"] == pytest.approx(4.0 - 20.0 / (50 * KPH) + 0.1, abs=0.02)


def test_ccrb_warning_at_brake_onset_has_no_ttc():
    cell = catalogue_cells("euroncap2023", "CCRb")[0]
    row = run_cell(cell, AEB_V2I, n_runs=2, rules=[DangerRule("ttc", 2.6, 0.1)])
    assert row["warning_sent_s"] == pytest.approx(0.1)
    assert row["danger_rule"] == "brake onset +0.1s" and row["danger_threshold"] is None
    assert row["ttc_at_warning_s"] is None  # the rule is the brake onset, not a TTC


def test_speed_reduction_is_read_before_contact():
    """Issue 21: 67.1 km/h 'reduction' with a 28.7 km/h impact at 80 km/h was read after
    contact.  Now the test speed minus the VUT's speed at the last sample before contact:
    reduction + VUT impact speed = test speed, within one controller step of braking."""
    cell = next(c for c in catalogue_cells("euroncap2023", "CCRs") if c.vut_speed_kph == 80)
    row = run_cell(cell, AEB)
    assert not row["avoided"]
    assert row["speed_reduction_kph"] + row["vut_impact_speed_kph"] == pytest.approx(80, abs=0.6)


def test_results_depend_on_the_sensor_phase_and_rows_report_the_worst():
    """2023 CCRb 12 m / -6 m/s^2 under the AEB alone: the impact speed depends on the sensor
    phase (measured, 3 phases, with the VUT held at its test speed: 5.9 km/h at the worst,
    0.8 km/h at the best); the row gives the worst phase and the best impact speed."""
    cell = next(c for c in catalogue_cells("euroncap2023", "CCRb")
                if c.headway_m == 12.0 and c.target_decel_mps2 == 6.0)  # fmt: skip
    row = run_cell(cell, AEB, n_phases=5)
    assert row["impact_speed_kph"] > row["impact_speed_best_kph"] + 1.0
    assert row["phases"] == 5 and 0.0 <= row["p_avoid"] < 1.0
    one = run_cell(cell, AEB, n_phases=1)
    assert one["impact_speed_kph"] <= row["impact_speed_kph"] + 1e-9


def test_sweep_includes_the_onboard_fcw_threshold():
    from v2xsafety.cli.common import CliParser
    from v2xsafety.cli.ncap import _rules, register

    p = CliParser(prog="v2xsafety")
    register(p.add_subparsers())
    args = p.parse_args(["ncap", "--v2x-sweep", "1.0,4.0"])
    rules = _rules(args, load_scenario(None))
    assert [r.threshold for r in rules] == [1.0, 2.6, 4.0]  # aeb.fcw_ttc_s = 2.6 added
    res = run_matrix("euroncap2023", test="CCRs", systems="AEB,AEB+V2I", n_runs=2,
                     rules=rules, n_phases=1)  # fmt: skip
    from v2xsafety.experiments.ncap import sweep_table

    tab = sweep_table(res)
    assert [t["threshold"] for t in tab] == [1.0, 2.6, 4.0]
    assert all(t["benefit_kph"] >= -1e-9 for t in tab)


def _vehicles(root):
    return {o.get("name"): o.find("Vehicle") for o in root.iter("ScenarioObject")}


def test_xosc_export_is_byte_identical_rear_axle_referenced_from_vehicle(tmp_path: Path):
    pytest.importorskip("scenariogeneration")
    cell = catalogue_cells("euroncap2023", "CCRb")[0]
    base = load_scenario(None, ["vehicle.wheelbase_m=2.34", "vehicle.cg_to_front_axle_m=0.936",
                                "vehicle.wheel_radius_m=0.3"])  # fmt: skip
    a = export_xosc(cell, tmp_path / ("a_" + xosc_name(cell)), base)
    b = export_xosc(cell, tmp_path / ("b_" + xosc_name(cell)), base)
    assert a.read_bytes() == b.read_bytes()  # fixed FileHeader date
    root = ET.parse(a).getroot()
    assert root.find("FileHeader").get("date") == "2026-01-01T00:00:00"
    veh = _vehicles(root)["VUT"]
    lr = 2.34 - 0.936
    assert float(veh.find("BoundingBox/Center").get("x")) == pytest.approx(lr)
    assert float(veh.find("Axles/FrontAxle").get("positionX")) == pytest.approx(2.34)
    assert float(veh.find("Axles/RearAxle").get("positionX")) == pytest.approx(0.0)
    assert float(veh.find("Axles/FrontAxle").get("wheelDiameter")) == pytest.approx(0.6)
    # the rear axles sit so that the bumper gap is the cell's headway
    xs = {}
    for priv in root.iter("Private"):
        wp = priv.find(".//TeleportAction/Position/WorldPosition")
        xs[priv.get("entityRef")] = float(wp.get("x"))
    length = 4.7
    gap = (xs["Target"] + lr - length / 2) - (xs["VUT"] + lr + length / 2)
    assert gap == pytest.approx(cell.headway_m)


def test_heat_maps_are_not_strips_and_name_the_impact_location(tmp_path: Path):
    """Issue 24 item 8: the 2023 CCRb map (one speed, four conditions) was a 2303 x 258 px
    strip; the axes now swap so that every panel has room."""
    import matplotlib.image as mpimg

    from v2xsafety.plots.ncap import ncap_figures

    res = run_matrix("euroncap2023", test="CCRb", systems="NC,AEB", n_runs=1, n_phases=1)
    png = [p for p in ncap_figures(res, tmp_path) if p.suffix == ".png"]
    h, w = mpimg.imread(png[0]).shape[:2]
    assert h >= 350 and w / h < 4.0, (w, h)
    res26 = run_matrix("euroncap2026", test="CCRs", systems="AEB", n_runs=1, n_phases=1)
    assert any("100 % impact location" in n for n in res26.notes)


#: the test's speed tolerance [km/h]: the robot holds the VUT at the test speed; Euro NCAP's
#: tolerance on the VUT speed is + 1.0 km/h in the constant state (TP AEB C2C v4.3.1 sec.
#: 8.4.2, its table of boundary conditions; GVT 0 +/- 1.0 km/h) and R152's a few km/h; we ask
#: much less: 0.25 km/h either way
SPEED_TOL_KPH = 0.25


@pytest.mark.parametrize("protocol", ["euroncap2023", "euroncap2026", "r152"])
def test_no_system_scores_zero_and_hits_at_the_test_speed(protocol):
    """Review of issue 21: a car with no system earned points (2026 CCRm 0.164/2.4, 2023
    0.75/11) because it lost 0.12-0.15 km/h while "holding" its speed and hit just under
    the band edges.  Now its impact speed is the closing speed (CCRs/CCRm) and its own
    impact speed the test speed (CCRb) within the tolerance, every cell Red, every group
    and the protocol 0 points; R152 fails every cell."""
    res = run_matrix(protocol, systems="NC", n_runs=1, n_phases=1)
    assert res.rows
    for r in res.rows:
        assert not r["avoided"], r
        assert abs(r["vut_impact_speed_kph"] - r["vut_speed_kph"]) <= SPEED_TOL_KPH, r
        if r["test"] != "CCRb":
            closing = r["vut_speed_kph"] - r["target_speed_kph"]
            assert abs(r["impact_speed_kph"] - closing) <= SPEED_TOL_KPH, r
        if protocol == "r152":
            assert r["r152_pass"] is False and r["points"] is None
        else:
            assert r["colour"] == "red" and r["points"] == 0.0, r
    if protocol != "r152":
        groups = {t["test"] for t in res.totals}
        # 2023: AP v10.4.1 sec. 3.3.2 scores FCW CCRs (55-80 km/h) as a scenario of its own
        fcw = {"CCRs FCW"} if protocol == "euroncap2023" else set()
        assert groups == {"CCRs", "CCRm", "CCRb", "all"} | fcw
        assert all(t["points"] == 0.0 and t["max_points"] > 0 for t in res.totals)


def test_ccrb_v2x_rows_have_no_ttc_where_the_target_has_not_begun_to_close():
    """Review of issue 21: 2023 CCRb V2X rows gave ttc_at_fcw_s / ttc_at_brake_s of
    17.5-253.7 s: the warned VUT warns and brakes 0.17 s after the target's onset, at a
    closing speed below MIN_CLOSING_KPH: null.  The AEB alone (FCW near TTC 2.6 s) keeps
    its TTCs."""
    from v2xsafety.experiments.ncap import MIN_CLOSING_KPH

    assert MIN_CLOSING_KPH == 5.0
    for cell in catalogue_cells("euroncap2023", "CCRb"):
        w = run_cell(cell, AEB_V2I, n_runs=2, rules=[DangerRule("ttc", 2.6, 0.1)])
        assert w["ttc_at_fcw_s"] is None and w["ttc_at_brake_s"] is None, cell
        assert w["ttc_at_warning_s"] is None
        a = run_cell(cell, AEB)
        assert 2.0 < a["ttc_at_fcw_s"] <= 2.6 + 1e-9 and a["ttc_at_brake_s"] < a["ttc_at_fcw_s"]


def test_r152_v2x_rows_leave_the_lead_rule_and_the_pass_unassessed():
    """Review of issue 21: R152 V2X rows had r152_lead_ok null and r152_pass True.  The
    pass is null now (the 0.8 s lead rule is not assessed for a warned system, the notes
    say so); r152_impact_ok keeps the impact check.  AEB rows: pass = impact and lead."""
    cell = next(c for c in catalogue_cells("r152", "CCRs") if c.vut_speed_kph == 60)
    w = run_cell(cell, AEB_V2I, n_runs=2)
    assert w["r152_lead_ok"] is None and w["r152_pass"] is None
    assert w["r152_impact_ok"] is True
    a = run_cell(cell, AEB)
    assert a["r152_lead_ok"] is True and a["r152_pass"] is True and a["r152_impact_ok"] is True
    res = run_matrix("r152", test="CCRm", systems="AEB,AEB+V2I", n_runs=1, n_phases=1)
    assert any("not assessed" in n and "r152_pass" in n for n in res.notes)
    res = run_matrix("r152", test="CCRm", systems="AEB", n_runs=1, n_phases=1)
    assert not any("not assessed" in n for n in res.notes)


def test_printed_matrix_names_the_v2x_rule_only_when_a_warning_runs():
    from v2xsafety.experiments.ncap import format_matrix

    res = run_matrix("euroncap2023", test="CCRm", systems="AEB,AEB+DRIVER,DRIVER", n_runs=1,
                     n_phases=1)  # fmt: skip
    assert "V2X rows" not in format_matrix(res)
    res = run_matrix("euroncap2023", test="CCRm", systems="AEB,AEB+V2I", n_runs=1, n_phases=1)
    assert "V2X rows: TTC<=2.6s +0.1s" in format_matrix(res)


def test_xosc_ccrb_target_is_the_profile_the_engine_runs(tmp_path: Path):
    """Review of issue 21: the export was a step deceleration to 0.  Now a SpeedProfileAction
    through the engine's target speeds: the deceleration reached within 1 s (not at once),
    then followed to standstill through 2 km/h; byte-identical across reruns."""
    pytest.importorskip("scenariogeneration")
    from v2xsafety.experiments.platoon import simulate_platoon

    cell = next(c for c in catalogue_cells("euroncap2023", "CCRb") if c.target_decel_mps2 == 6)
    a = export_xosc(cell, tmp_path / ("a_" + xosc_name(cell)))
    b = export_xosc(cell, tmp_path / ("b_" + xosc_name(cell)))
    assert a.read_bytes() == b.read_bytes()
    import scenariogeneration

    xsd = sorted((Path(scenariogeneration.__file__).parent.parent / "schemas").glob(
        "OpenSCENARIO_1_3*.xsd"))  # fmt: skip
    if xsd:  # the schema the export declares (OpenSCENARIO 1.3)
        xmlschema = pytest.importorskip("xmlschema")
        xmlschema.XMLSchema(str(xsd[-1])).validate(str(a))
    root = ET.parse(a).getroot()
    prof = root.find(".//SpeedProfileAction")
    assert prof is not None and prof.get("followingMode") == "position"
    entries = prof.findall("SpeedProfileEntry")
    dt = np.array([float(e.get("time")) for e in entries])
    v = np.array([float(e.get("speed")) for e in entries])
    t = np.cumsum(dt)
    assert v[-1] == 0.0 and np.all(np.diff(v) <= 1e-9)
    v0 = cell.target_speed_kph * KPH
    acc = -np.diff(np.concatenate([[v0], v])) / dt
    assert acc[0] < 0.9 * cell.target_decel_mps2  # a rise, not a step
    assert np.all(np.abs(acc[(t > 1.0) & (v > 2.0 * KPH)] - cell.target_decel_mps2) <= 0.25)
    # the entries are the engine's target speeds (a run where the VUT stays clear)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate_platoon(cell_scenario(cell, AEB_V2I), n_runs=1, n_trace=1)
    assert res.metrics["collision"][0, 1] == 0.0
    assert np.allclose(v[:-1], np.interp(t[:-1], res.time_s, res.traces[0, 0, :, 1]), atol=1e-5)


def test_p_avoid_counts_the_runs_each_phase_ran():
    """Found by the property test once the VUT held its speed: a phase where the danger rule
    is never met runs once (no warning, deterministic) while a warned phase runs n_runs; the
    share avoided counted n_runs for every phase (0.75 with every run avoided)."""
    from v2xsafety.experiments.ncap import TestCell

    base = load_scenario(None, ["tyre.surface=wet", "aeb.partial_ttc_s=1.0",
                                "aeb.full_ttc_s=0.6", "aeb.fcw_ttc_s=1.8"])  # fmt: skip
    cell = TestCell("p", "CCRs", "stationary", 15.0, 0.0, 4.0 * 15.0 / 3.6, 0.0)
    w = run_cell(cell, AEB_V2I, n_runs=2, base=base, rules=[DangerRule("ttc", 0.84375, 0.0)],
                 n_phases=2)  # fmt: skip
    assert w["avoided"] and w["p_avoid"] == 1.0 and w["p_avoid_ci95"][1] == 1.0


def test_2023_hmi_warning_ttc_is_assessed_in_the_fcw_ccrs_cells_only():
    """AP SA-CA v10.4.1 sec. 3.3.6: the supplementary warning counts "when it is issued at a
    TTC > 1.2s (applying to FCW CCRs 55~80km/h including all overlaps)": ``fcw_hmi_ok`` is
    a verdict there and null in AEB CCRs and CCRb cells (it read False in a warned CCRb
    row whose warning came before the target began to close)."""
    ccrs = catalogue_cells("euroncap2023", "CCRs")
    fcw = run_cell(next(c for c in ccrs if c.vut_speed_kph == 70), AEB, n_phases=1)
    assert fcw["function"] == "FCW" and fcw["ttc_at_fcw_s"] > 1.2
    assert fcw["fcw_hmi_ok"] is True
    for cell in (next(c for c in ccrs if c.vut_speed_kph == 50),
                 catalogue_cells("euroncap2023", "CCRb")[1]):  # fmt: skip
        assert run_cell(cell, AEB, n_phases=1)["fcw_hmi_ok"] is None, cell


def test_2023_aeb_only_system_runs_the_fcw_cells_as_aeb_tests():
    """TP AEB C2C v4.3.1 sec. 8.2.2.1: an "AEB only" system is tested with AEB at 10-80 km/h
    (the "AEB + FCW" one with FCW and the brake robot at 55-80).  ``aeb.fcw_ttc_s = 0`` (no
    FCW; the aeb law refused it before) runs the 70 km/h cell without the robot: no FCW,
    no HMI point (AP v10.4.1 sec. 3.3.6), and no more speed removed than with the robot."""
    base = load_scenario(None, ["aeb.fcw_ttc_s=0"])
    cell = next(c for c in catalogue_cells("euroncap2023", "CCRs") if c.vut_speed_kph == 70)
    assert cell.function == "FCW"
    assert cell_scenario(cell, AEB, base).section_params("aeb").driver == "none"
    assert cell_scenario(cell, AEB).section_params("aeb").driver == "robot"
    alone = run_cell(cell, AEB, base=base, n_phases=1)
    robot = run_cell(cell, AEB, n_phases=1)
    # AP v10.4.1 sec. 3.3.6, NOTE: "The supplementary warning point is not applicable to AEB
    # only systems": no verdict (null), not a fail
    assert alone["ttc_at_fcw_s"] is None and alone["fcw_hmi_ok"] is None
    assert alone["graded_impact_kph"] >= robot["graded_impact_kph"] - 1e-9
    assert alone["graded_impact_kph"] < cell.vut_speed_kph  # the function still brakes
    res = run_matrix("euroncap2023", test="CCRs", systems="AEB", n_runs=1, n_phases=1,
                     base=base)  # fmt: skip
    assert any("AEB-only" in n for n in res.notes)
    assert {t["test"] for t in res.totals} == {"CCRs", "CCRs FCW", "all"}
    # the notes agree: no note says the FCW cells ran with the robot
    assert not any("and the brake robot" in n for n in res.notes), res.notes
    assert "no brake robot" in res.notes[0] and "FCW cells ran as AEB cells" in res.notes[0]
    assert all(r["fcw_hmi_ok"] is None for r in res.rows)


def test_ttc_columns_are_null_unless_every_run_has_one():
    """Issue 21 item 5 ("TTC columns null where no TTC exists"), with the CLI's defaults
    (20 runs x 3 phases): in 2023 CCRb 12 m / -6 m/s^2 the V2X warning arrives 0.1-0.2 s
    after the target's brake onset, when it has not begun to close, except in the few runs
    whose delivery is late; the median over those few (7.67 s before) is not the row's
    TTC: null.  The AEB alone has a TTC at its FCW in its one run: a value."""
    from v2xsafety.experiments.ncap.row import _med

    assert _med([1.0, 2.0, 3.0]) == 2.0
    assert _med([1.0, np.nan, 3.0]) is None and _med([]) is None
    cell = next(c for c in catalogue_cells("euroncap2023", "CCRb")
                if (c.headway_m, c.target_decel_mps2) == (12.0, 6.0))  # fmt: skip
    w, a = run_cell(cell, [AEB_V2I, AEB], n_runs=20, n_phases=3)
    assert w["runs"] == 20 and w["phases"] == 3
    assert w["ttc_at_fcw_s"] is None and w["ttc_at_brake_s"] is None
    assert a["ttc_at_fcw_s"] is not None and 1.0 < a["ttc_at_fcw_s"] < 3.0


def test_fcw_robot_note_says_when_the_robot_changes_nothing():
    """TP v4.3.1 sec. 8.4.6: the robot brakes 1.2 s after the FCW at 4 m/s^2.  With the
    default [aeb] (FCW at TTC 2.6 s, partial 4 m/s^2 from TTC 1.6 s) it starts at TTC about
    1.4 s, when the partial stage already brakes as hard: the printed notes say so.  An
    [aeb] whose partial stage starts later (TTC 1.0 s) leaves the robot a role: no note."""
    from v2xsafety.experiments.ncap.run import _robot_note

    cells = catalogue_cells("euroncap2023", "CCRs")
    aeb = load_scenario(None).section_params("aeb")
    note = _robot_note(cells, aeb)
    assert note is not None and "changes nothing" in note and "TTC about 1.4 s" in note
    assert _robot_note(cells, aeb.replace(partial_ttc_s=1.0, full_ttc_s=0.6)) is None
    assert _robot_note(cells, aeb.replace(fcw_ttc_s=0.0)) is None  # AEB-only: no robot
    assert _robot_note([c for c in cells if c.function == "AEB"], aeb) is None


def test_2023_notes_name_what_the_scoring_does_not_assess():
    """AP SA-CA v10.4.1: the correction factors (sec. 3.3.2.1), the CCRm 130/70 km/h and
    the whiplash preconditions (sec. 3.3) are not assessed; the printed notes say so."""
    res = run_matrix("euroncap2023", test="CCRb", systems="NC", n_runs=1, n_phases=1)
    text = " ".join(res.notes)
    for needle in ("3.3.2.1", "correction factors", "130/70 km/h", "whiplash"):
        assert needle in text, needle
    r152 = run_matrix("r152", test="CCRm", systems="NC", n_runs=1, n_phases=1)
    assert not any("3.3.2.1" in n for n in r152.notes)


def test_driver_variants_are_not_a_protocol_result():
    """TP v4.3.1 sec. 8.4.5: no driver braking in AEB cells; a DRIVER system keeps its
    numbers but rows and totals mark them protocol_result = false, and the print says so."""
    from v2xsafety.experiments.ncap import format_matrix

    cell = catalogue_cells("euroncap2023", "CCRb")[0]
    aeb, drv = run_cell(cell, parse_systems("AEB,AEB+DRIVER"), n_phases=1)
    assert aeb["protocol_result"] is True and drv["protocol_result"] is False
    res = run_matrix("euroncap2023", test="CCRb", systems="AEB,AEB+DRIVER", n_runs=1,
                     n_phases=1)  # fmt: skip
    by = {(t["system"], t["test"]): t for t in res.totals}
    assert by[("AEB+DRIVER", "all")]["protocol_result"] is False
    assert by[("AEB", "all")]["protocol_result"] is True
    assert by[("AEB+DRIVER", "all")]["points"] >= 0.0  # the numbers are kept
    lines = format_matrix(res).splitlines()
    drv_line = next(ln for ln in lines if ln.strip().startswith("AEB+DRIVER") and "/" in ln)
    assert "not a protocol result" in drv_line
    assert not any("not a protocol result" in ln for ln in lines
                   if ln.strip().startswith("AEB ") and "/" in ln)  # fmt: skip
    assert any("systems with DRIVER" in n for n in res.notes)


def test_r152_print_gives_pass_or_fail_against_the_limit_and_no_colours():
    """UN R152 para. 5.2.1.4 grades pass/fail against the table's permitted impact speed:
    the printed matrix says pass/FAIL per system, and nothing of colour bands."""
    from v2xsafety.experiments.ncap import format_matrix

    res = run_matrix("r152", test="CCRs", systems="NC,AEB", n_runs=1, n_phases=1)
    text = format_matrix(res)
    assert "colour" not in text and "pass/FAIL = within the R152 limit" in text
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("60/0 km/h unladen"))
    assert "60.0 FAIL" in line and "ok pass" in line and line.rstrip().endswith("35")
    nc = [r for r in res.rows if r["system"] == "NC"]
    assert all(r["r152_impact_ok"] is False for r in nc)
