"""Standard AEB tests: catalogue, bumper gaps, the aeb law's kinematics, the matrix, the CLI."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.constants import KPH
from v2xsafety.errors import InputError
from v2xsafety.experiments.ncap import (
    TestCell,
    catalogue_cells,
    cell_scenario,
    parse_systems,
    run_cell,
    run_matrix,
)
from v2xsafety.scenario import load_scenario

NC, AEB, DRIVER = parse_systems("NC,AEB,DRIVER")
# a later, weaker AEB on a wet road, so that some cells end in an impact
HARD = ["tyre.surface=wet", "aeb.partial_ttc_s=1.0", "aeb.full_ttc_s=0.6", "aeb.fcw_ttc_s=1.8"]


def _speeds(cells, test, function=None):
    return [c.vut_speed_kph for c in cells
            if c.test == test and (function is None or c.function == function)]  # fmt: skip


def test_catalogue_matches_the_protocols():
    """Cells of TP AEB C2C v4.3.1 (as vectorgrp/OSC-NCAP-scenarios AEB_C2C_2023 encodes
    it), of the 2026 rating tool's matrices and of UN R152 paras. 6.4/6.5."""
    c23 = catalogue_cells("euroncap2023")
    assert _speeds(c23, "CCRs", "AEB") == list(range(10, 55, 5))
    assert _speeds(c23, "CCRs", "FCW") == list(range(55, 85, 5))  # the FCW tests 55-80
    assert {c.target_speed_kph for c in c23 if c.test == "CCRs"} == {0.0}
    assert _speeds(c23, "CCRm") == list(range(30, 85, 5))
    assert {c.target_speed_kph for c in c23 if c.test == "CCRm"} == {20.0}
    ccrb = {(c.vut_speed_kph, c.target_speed_kph, c.headway_m, c.target_decel_mps2)
            for c in c23 if c.test == "CCRb"}  # fmt: skip
    assert ccrb == {(50, 50, h, a) for h in (12.0, 40.0) for a in (2.0, 6.0)}
    assert all(c.source for c in c23)  # every cell names its source
    assert {c.graded_speed for c in c23 if c.test in ("CCRs", "CCRb")} == {"vut"}
    c26 = catalogue_cells("euroncap2026")
    assert _speeds(c26, "CCRs") == [10, 20, 30, 40, 50, 60, 70, 80]
    assert {c.test_range for c in c26 if c.test != "CCRb"} == {"standard"}
    m26 = [(c.vut_speed_kph, c.target_speed_kph) for c in c26 if c.test == "CCRm"]
    assert m26[0] == (30, 20) and m26[-1] == (130, 70)
    assert all(t == (20 if v <= 80 else v - 60) for v, t in m26)
    b26 = [c for c in c26 if c.test == "CCRb"]
    assert all(c.target_decel_mps2 == 4.0 and c.vut_speed_kph == c.target_speed_kph for c in b26)
    assert all(c.headway_m == pytest.approx(c.vut_speed_kph * KPH * 1.0) for c in b26)
    # euroncap-rating-2026 EXTENDED_RANGE_CELLS["CCRb"]: rows 6-10 (90-130 km/h) extended
    assert [c.vut_speed_kph for c in b26 if c.test_range == "extended"] == [90, 100, 110, 120, 130]
    r = catalogue_cells("r152")
    assert [(c.test, c.load, c.vut_speed_kph, c.r152_limit_kph) for c in r] == [
        ("CCRs", "unladen", 20, 0.0), ("CCRs", "unladen", 42, 0.0), ("CCRs", "unladen", 60, 35.0),
        ("CCRs", "laden", 20, 0.0), ("CCRs", "laden", 40, 0.0), ("CCRs", "laden", 42, 10.0),
        ("CCRs", "laden", 60, 35.0),
        ("CCRm", "unladen", 30, 0.0), ("CCRm", "unladen", 60, 0.0),
        ("CCRm", "laden", 30, 0.0), ("CCRm", "laden", 60, 0.0),
    ]  # fmt: skip
    # stationary and moving targets start 4 s before impact, bumper to bumper
    assert c23[0].headway_m == pytest.approx(4.0 * 10 * KPH)


def test_bumper_gaps_are_cg_gaps_plus_half_lengths():
    sc = load_scenario(
        None,
        [
            "platoon.initial_speeds_kph=[50,50,50]",
            "platoon.initial_gaps_m=[10,20]",
            "vehicle.length_m=[4,5,6]",
        ],
    )
    assert sc.cg_gaps_m() == (10.0, 20.0)  # default: CG to CG, unchanged
    bb = sc.replace(platoon=sc.platoon.replace(initial_gap_reference="bumper"))
    assert bb.cg_gaps_m() == pytest.approx((10 + 4.5, 20 + 5.5))
    with pytest.raises(InputError, match="initial_gaps_m"):
        sc.replace(platoon=sc.platoon.replace(initial_gaps_m=(4.0, 20.0)))  # CG: overlap
    bb.replace(platoon=bb.platoon.replace(initial_gaps_m=(0.5, 0.5)))  # bumper: fine


def _sim(cell, system, overrides=()):
    from v2xsafety.experiments.platoon import simulate_platoon

    sc = cell_scenario(cell, system, load_scenario(None, list(overrides)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the VUT still moves after an impact
        return sc, simulate_platoon(sc, n_runs=1, n_trace=1)


def test_no_aeb_no_driver_hits_a_stationary_target_at_full_speed():
    cell = TestCell("t", "CCRs", "stationary", 40.0, 0.0, 30.0, 0.0)
    _, res = _sim(cell, NC)
    assert res.metrics["collision"][0, 1] == 1.0
    # the VUT holds its speed (the powertrain compensates the resistances): within 0.5 km/h
    assert res.metrics["impact_speed_mps"][0, 1] / KPH == pytest.approx(40.0, abs=0.5)
    # it hits when the gap is closed at constant speed (within a controller step and the lag)
    assert res.metrics["collision_time_s"][0, 1] == pytest.approx(30.0 / (40 * KPH), abs=0.05)


def test_aeb_cells_have_no_driver():
    """TP AEB C2C v4.3.1 sec. 8.4.5 / R152 6.4: nobody brakes for the brake lights in an AEB
    cell.  The function off, a braking target with brake lights: the VUT never brakes,
    and with DRIVER (the driver-assisted variant, its own system name) it does."""
    cell = TestCell("t", "CCRb", "braking", 50.0, 50.0, 12.0, 6.0)
    sc, res = _sim(cell, NC)
    assert sc.section_params("aeb").driver == "none"
    assert np.nanmin(res.traces[0, 1, :, 3]) >= -1e-9  # never a braking request
    sc_d, res_d = _sim(cell, DRIVER)
    assert sc_d.section_params("aeb").driver == "human"
    assert np.nanmin(res_d.traces[0, 1, :, 3]) < -5.0  # the human driver brakes


def _closed_form_impact(v0, gap, a_t, t_react, d):
    """Relative-motion closed form: target brakes at a_t from t = 0 to standstill, the VUT
    holds v0 until t_react and then brakes at d; relative impact speed [m/s] or 0."""
    t = np.linspace(0.0, 30.0, 300_001)
    v_t = np.maximum(v0 - a_t * t, 0.0)
    x_t = gap + np.where(t < v0 / a_t, v0 * t - 0.5 * a_t * t**2, v0**2 / (2 * a_t))
    tb = np.clip(t - t_react, 0.0, None)
    v_v = np.maximum(v0 - d * tb, 0.0)
    x_v = v0 * np.minimum(t, t_react) + np.where(
        tb < v0 / d, v0 * tb - 0.5 * d * tb**2, v0**2 / (2 * d)
    )
    hit = np.nonzero(x_v >= x_t)[0]
    return 0.0 if hit.size == 0 else float(v_v[hit[0]] - v_t[hit[0]])


@pytest.mark.parametrize("gap,a_t,rt", [(12.0, 6.0, 1.2), (8.0, 6.0, 1.5)])
def test_driver_only_matches_the_relative_motion_closed_form(gap, a_t, rt):
    """AEB off, a human driver: brakes (6 m/s^2) rt after the brake lights.

    Tolerance 1.5 km/h: both vehicles build their brake pressure with the same first-order
    lag (brakes.tau_p_s) and the brake lights show one controller step late, which the
    closed form leaves out.
    """
    v0 = 50 * KPH
    cell = TestCell("t", "CCRb", "braking", 50.0, 50.0, gap, a_t)
    _, res = _sim(cell, DRIVER, [f"aeb.driver_reaction_s={rt}", "aeb.driver_decel_mps2=6"])
    v_sim = res.metrics["impact_speed_mps"][0, 1] if res.metrics["collision"][0, 1] else 0.0
    v_cf = _closed_form_impact(v0, gap, a_t, rt, 6.0)
    assert v_cf > 1.0  # the cell collides
    assert v_sim / KPH == pytest.approx(v_cf / KPH, abs=1.5)


def test_fcw_cell_robot_brakes_as_the_protocol_says():
    """An FCW cell: the brake robot brakes 1.2 s after the FCW at 4 m/s^2 (TP v4.3.1 FCW
    tests, the catalogue's [protocol.fcw_robot]); the function's own braking off.  The
    impact speed matches the closed form v^2 = v0^2 - 2 d (v0 (TTC_fcw - 1.2)) for a
    stationary target, within 2 km/h (the brake pressure lag)."""
    cell = next(c for c in catalogue_cells("euroncap2023", "CCRs") if c.vut_speed_kph == 80)
    assert (cell.function, cell.robot_reaction_s, cell.robot_decel_mps2) == ("FCW", 1.2, 4.0)
    base = load_scenario(None, ["aeb.partial_ttc_s=0", "aeb.full_ttc_s=0"])
    row = run_cell(cell, AEB, base=base)
    assert row["fcw_lead_s"] == pytest.approx(1.2, abs=0.011)
    v0 = 80 * KPH
    d = v0 * (row["ttc_at_fcw_s"] - 1.2)
    v_cf = np.sqrt(max(v0**2 - 2 * 4.0 * d, 0.0)) / KPH
    assert not row["avoided"]
    assert row["impact_speed_kph"] == pytest.approx(v_cf, abs=2.0)
    # an AEB-only system (no FCW) runs the FCW cell as an AEB test: no robot
    sc = cell_scenario(cell, AEB, load_scenario(None, ["aeb.fcw_ttc_s=0", "aeb.partial_ttc_s=0",
                                                      "aeb.full_ttc_s=0"]))  # fmt: skip
    assert sc.section_params("aeb").driver == "none"


def test_aeb_brakes_in_stages_at_its_ttc_thresholds():
    cell = TestCell("t", "CCRs", "stationary", 50.0, 0.0, 4.0 * 50 * KPH, 0.0)
    row = run_cell(cell, AEB, n_phases=3)
    assert row["avoided"]
    # FCW at the sampled TTC 2.6 s and partial braking at 1.6 s: the sensor's sample and
    # latency (0.05 + 0.05 s) make the true TTC up to 0.1 s smaller
    assert 2.6 - 0.12 <= row["ttc_at_fcw_s"] <= 2.6 + 1e-6
    assert 1.6 - 0.12 <= row["ttc_at_brake_s"] <= 1.6 + 1e-6


def test_v2x_warning_never_worse_than_aeb_alone():
    base = load_scenario(None, HARD)
    res = run_matrix("euroncap2023", systems="AEB,AEB+V2I,AEB+SV2I", n_runs=3, base=base,
                     n_phases=2)  # fmt: skip
    by = {}
    for r in res.rows:
        key = (r["test"], r["vut_speed_kph"], r["target_speed_kph"], r["headway_m"],
               r["target_decel_mps2"])  # fmt: skip
        by.setdefault(key, {})[r["system"]] = r
    assert any(not per["AEB"]["avoided"] for per in by.values())  # the check has teeth
    for key, per in by.items():
        for s in ("AEB+V2I", "AEB+SV2I"):
            assert per[s]["impact_speed_max_kph"] <= per["AEB"]["impact_speed_kph"] + 1e-6, key
            assert per[s]["p_avoid"] >= per["AEB"]["p_avoid"], key


def test_r152_matrix_passes_the_aeb_and_fails_no_system():
    # No wall-clock bound here (a shared machine): speed is measured by benchmarks/.
    res = run_matrix("r152", systems="NC,AEB,AEB+SV2I", n_runs=5)
    aeb = [r for r in res.rows if r["system"] == "AEB"]
    assert all(r["r152_pass"] for r in aeb)
    nc = [r for r in res.rows if r["system"] == "NC"]
    assert not any(r["r152_pass"] for r in nc)


def test_results_reproducible_by_seed():
    cell = catalogue_cells("euroncap2023", "CCRm")[-1]
    (s,) = parse_systems("AEB+V2I")
    base = load_scenario(None, HARD)
    a = run_cell(cell, s, n_runs=4, base=base, seed=7)
    b = run_cell(cell, s, n_runs=4, base=base, seed=7)
    assert a == b


@pytest.mark.parametrize(
    "args,needles",
    [
        (["--test", "CCRx"], ["--test", "CCRx"]),
        (["--systems", "AEB+LTE"], ["--systems", "AEB+LTE"]),
        (["--systems", "AEB+DRIVER+DRIVER"], ["--systems"]),
        (["--protocol", "r152", "--test", "CCRb"], ["CCRb", "r152"]),
        (["--protocol", "ncap1999"], ["--protocol", "ncap1999"]),
        (["--v2x-sweep", "1,abc"], ["--v2x-sweep", "abc"]),
        (["--v2x-sweep", "1,-2"], ["--v2x-sweep", "-2"]),
        (["x.toml", "--scenario", "y.toml"], ["twice"]),
    ],
)
def test_cli_input_errors(args, needles):
    assert_input_error(run_main("ncap", *args), *needles)


_CATALOGUE_2023 = Path(__file__).resolve().parents[1] / (
    "src/v2xsafety/data/catalogue/euroncap2023.toml"
)


@pytest.mark.parametrize(
    "old,new,needles",
    [
        ("start_ttc_s = 4.0", 'start_ttc_s = "abc"',
         ["[protocol] start_ttc_s", "'abc'", "(0, 30] s"]),
        ("decel_mps2 = 4.0", 'decel_mps2 = "x"',
         ["[protocol.fcw_robot] decel_mps2", "'x'", "(0, 15] m/s^2"]),
        ("reaction_s = 1.2", "reaction_s = -0.5",
         ["[protocol.fcw_robot] reaction_s", "-0.5", "[0, 10] s"]),
        ("fcw_hmi_ttc_s = 1.2", "fcw_hmi_ttc_s = true", ["[protocol] fcw_hmi_ttc_s", "True"]),
        ('graded_speed = "relative"', 'graded_speed = "both"',
         ["[tests.CCRm] graded_speed", "vut or relative"]),
        ("decel_rise_s = 1.0", 'decel_rise_s = "1s"', ["[tests.CCRb] decel_rise_s"]),
        ("headways_m = [12.0, 40.0]", "headways_m = [12.0, -40.0]",
         ["[[tests.CCRb.cells]] #1 headways_m", "-40.0", "[0, 10000] m"]),
        ("reaction_s = 1.2", "reaction = 1.2",
         ["[protocol.fcw_robot] reaction is not a catalogue field", "reaction_s"]),
        ("vut_speeds_kph = [50]", 'vut_speeds_kph = ["50"]',
         ["[[tests.CCRb.cells]] #1 vut_speeds_kph", "a list of numbers"]),
    ],
)  # fmt: skip
def test_cli_catalogue_scalar_errors(tmp_path: Path, old, new, needles):
    """A user catalogue with a scalar of the wrong type or out of range: one line
    ``error: <field as written in the file> = <value> ... <allowed range>``, exit 2, no
    traceback (it was a ValueError traceback, rc 1, before any check)."""
    text = _CATALOGUE_2023.read_text(encoding="utf-8")
    assert text.count(old) >= 1, old
    f = tmp_path / "edited.toml"
    f.write_text(text.replace(old, new, 1), encoding="utf-8")
    proc = run_main("ncap", "--catalogue", str(f), "--systems", "NC", "--phases", "1")
    assert_input_error(proc, *needles)
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_cli_json_and_xosc_export(tmp_path: Path):
    import json

    pytest.importorskip("scenariogeneration")  # extra [openscenario]; in the test extras

    proc = run_cli("ncap", "--protocol", "euroncap2023", "--test", "CCRb", "--systems",
                   "NC,AEB", "--json", "--export-xosc", str(tmp_path))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert len(out["rows"]) == 8
    for k in ("test", "vut_speed_kph", "target_speed_kph", "headway_m", "target_decel_mps2",
              "system", "avoided", "impact_speed_kph", "speed_reduction_kph",
              "ttc_at_fcw_s", "ttc_at_brake_s", "colour", "points", "source"):  # fmt: skip
        assert k in out["rows"][0]
    assert {t["test"] for t in out["totals"]} == {"CCRb", "all"}
    files = sorted(tmp_path.glob("*.xosc"))
    assert len(files) == 4
    root = ET.parse(files[0]).getroot()
    assert root.tag == "OpenSCENARIO"
    assert {e.get("name") for e in root.iter("ScenarioObject")} == {"VUT", "Target"}
    xsd = _xosc_schema()
    if xsd is not None:  # scenariogeneration's wheel does not ship the XSD today
        import xmlschema

        assert xmlschema.XMLSchema(str(xsd)).is_valid(str(files[0]))


def test_cli_takes_the_scenario_positionally(tmp_path: Path):
    """Issue 24 item 9: a positional scenario file like the other commands; --scenario
    stays as an alias and gives the same answer."""
    import json

    f = tmp_path / "s.toml"
    f.write_text("[aeb]\nfcw_ttc_s = 2.0\n", encoding="utf-8")
    common = ("--protocol", "r152", "--test", "CCRs", "--systems", "AEB", "--phases", "1",
              "--json")  # fmt: skip
    a = run_cli("ncap", str(f), *common)
    b = run_main("ncap", "--scenario", str(f), *common)
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ra, rb = json.loads(a.stdout)["rows"], json.loads(b.stdout)["rows"]
    assert ra == rb
    assert ra[0]["ttc_at_fcw_s"] < 2.0 + 1e-6  # the file's FCW threshold was used


def _xosc_schema():
    try:
        import scenariogeneration
    except ImportError:
        pytest.skip("scenariogeneration (extra [openscenario]) is not installed")
    root = Path(scenariogeneration.__file__).parent.parent / "schemas"
    found = sorted(root.glob("OpenSCENARIO_1_*.xsd")) if root.is_dir() else []
    return found[-1] if found else None


def test_cli_sweep_writes_its_table_and_figure(tmp_path: Path):
    import csv

    out = tmp_path / "o"
    proc = run_cli("ncap", "--protocol", "euroncap2023", "--test", "CCRs", "--systems",
                   "AEB,AEB+V2I", "--phases", "1", "--runs", "2", "--v2x-sweep", "1,4",
                   "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "V2X benefit against the danger threshold" in proc.stdout
    for f in ("ncap.csv", "ncap_totals.csv", "ncap_v2x_sweep.csv",
              "ncap_euroncap2023_v2x_sweep.png", "ncap_euroncap2023_CCRs.png"):  # fmt: skip
        assert (out / f).is_file(), f
    with open(out / "ncap_v2x_sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    v2x = [r for r in rows if r["system"] == "AEB+V2I"]
    assert [float(r["threshold"]) for r in v2x] == [1.0, 2.6, 4.0]  # the FCW's 2.6 added
    assert all(float(r["benefit_kph"]) >= 0.0 for r in rows)
    # the baseline the warning at the FCW threshold is to beat: the AEB without V2X, its
    # partial braking moved to its own FCW threshold (issue 21 review)
    (own,) = [r for r in rows if r["system"] == "AEB@FCW"]
    assert own["base"] == "AEB" and float(own["threshold"]) == 2.6 and own["v2x_rule"] == ""
    at_fcw = next(r for r in v2x if float(r["threshold"]) == 2.6)
    assert int(own["avoided"]) >= int(at_fcw["avoided"])  # it avoids what the warning avoids
    assert "AEB@FCW: the AEB without V2X" in proc.stdout
