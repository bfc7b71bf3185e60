"""The protocols' scoring: colour bands and points (Euro NCAP 2026 CA Frontal Collisions
v1.2 sec. 5.2; 2023 AP SA - Collision Avoidance v10.4.1 sec. 3.3), group totals, and the
2026 reimplementation against euroncap-rating-2026."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from v2xsafety.errors import InputError
from v2xsafety.experiments.ncap_scoring import (
    BANDS_2023,
    POINTS_2023,
    SCENARIO_POINTS_2023,
    TOTALS_2026,
    WEIGHTS,
    colour_2023,
    colour_2026,
    extended_band,
    group_score_2026,
    rating_package,
    score_rows,
)


@pytest.mark.parametrize(
    "vut,impact,colour",
    [
        # FC v1.2 sec. 5.2 bands (as the rating tool encodes them): 10 and 20 km/h avoid or
        # fail; 30: Brown below 10; 40: Orange below 10, Brown below 20; >= 50: Yellow,
        # Orange, Brown in 10 km/h steps; the boundary belongs to the band above
        (10, 0.0, "green"), (10, 0.1, "red"), (20, 5.0, "red"),
        (30, 9.99, "brown"), (30, 10.0, "red"),
        (40, 8.0, "orange"), (40, 10.0, "brown"), (40, 19.9, "brown"), (40, 20.0, "red"),
        (50, 9.99, "yellow"), (50, 10.0, "orange"), (50, 29.9, "brown"), (50, 30.0, "red"),
        (130, 25.0, "brown"),
    ],
)  # fmt: skip
def test_2026_colour_bands(vut, impact, colour):
    assert colour_2026(vut, impact) == colour


def test_issue21_example_ccrs_40_with_8kph_scores_less_than_score_fraction():
    """Issue 21: CCRs 40 km/h with an 8 km/h impact, 0.80 under the old score_fraction.
    2026 (FC v1.2 sec. 5.2): Orange, 0.50.  2023 (AP SA-CA v10.4.1 sec. 3.3.2, the CCRs
    chart's 40 km/h row: Green below 5, Yellow 5-15 km/h): Yellow, 0.75 (the issue's 0.50
    is the 2026 figure)."""
    assert WEIGHTS[colour_2026(40, 8.0)] == 0.5
    assert WEIGHTS[colour_2023(40, 8.0)] == 0.75 < 0.80


@pytest.mark.parametrize("test", ["CCRs", "CCRb"])
@pytest.mark.parametrize(
    "impact,colour",
    [
        # AP SA-CA v10.4.1 sec. 3.3.2, the text table for CCRs and CCRb at 50 km/h:
        # Green 0-5, Yellow 5 <= v < 15, Orange 15 <= v < 30, Brown 30 <= v < 40, Red >= 40
        (0.0, "green"), (4.99, "green"), (5.0, "yellow"), (14.99, "yellow"),
        (15.0, "orange"), (29.99, "orange"), (30.0, "brown"), (39.99, "brown"),
        (40.0, "red"), (50.0, "red"),
    ],
)  # fmt: skip
def test_2023_text_table_at_50kph(test, impact, colour):
    """CCRb is graded "as a CCRs test with a 50 km/h VUT test speed" (sec. 3.3.2)."""
    assert colour_2023(50, impact, test) == colour


@pytest.mark.parametrize(
    "test,vut,impact,colour",
    [
        # AP SA-CA v10.4.1 sec. 3.3.2, the two bar charts (page 9), bar ends
        # CCRs 80: Green < 5, Yellow < 25, Orange < 50, Brown < 70, Red up to 80
        ("CCRs", 80, 24.9, "yellow"), ("CCRs", 80, 25.0, "orange"), ("CCRs", 80, 49.9, "orange"),
        ("CCRs", 80, 50.0, "brown"), ("CCRs", 80, 69.9, "brown"), ("CCRs", 80, 70.0, "red"),
        # CCRs 70 and 75 (the dry-road FCW cells): Yellow below 20 and 25 km/h
        ("CCRs", 70, 11.2, "yellow"), ("CCRs", 70, 20.0, "orange"), ("CCRs", 75, 21.4, "yellow"),
        # CCRs 35: no Brown (Orange < 25, then Red); 25: no Yellow (Green < 5, Orange < 15)
        ("CCRs", 35, 24.9, "orange"), ("CCRs", 35, 25.0, "red"),
        ("CCRs", 25, 4.9, "green"), ("CCRs", 25, 5.0, "orange"), ("CCRs", 25, 15.0, "red"),
        # CCRs 10, 15, 20: Green only when avoided (sec. 3.3: full avoidance up to 20 km/h)
        ("CCRs", 10, 0.0, "green"), ("CCRs", 15, 0.1, "red"), ("CCRs", 20, 4.0, "red"),
        # CCRm, relative impact speed: 30 and 35 Green < 5 else Red; 40 Orange 5-15;
        # 80: Yellow < 20, Orange < 35, Brown < 50
        ("CCRm", 30, 4.9, "green"), ("CCRm", 30, 5.0, "red"), ("CCRm", 40, 5.0, "orange"),
        ("CCRm", 40, 15.0, "red"), ("CCRm", 80, 19.9, "yellow"), ("CCRm", 80, 20.0, "orange"),
        ("CCRm", 80, 35.0, "brown"), ("CCRm", 80, 49.9, "brown"), ("CCRm", 80, 50.0, "red"),
    ],
)  # fmt: skip
def test_2023_chart_rows(test, vut, impact, colour):
    assert colour_2023(vut, impact, test) == colour


def test_2023_points_table():
    """AP SA-CA v10.4.1 sec. 3.3.2, "points available": totals AEB CCRs 14, FCW CCRs 6,
    CCRm 15, CCRb 4 x 1; scenario points 1, 0.5, 1, 1 = the 3.5 points of AEB/AES CCR."""
    assert sum(POINTS_2023["CCRs"].values()) == 14.0
    assert POINTS_2023["CCRs"][10] == 1.0 and POINTS_2023["CCRs"][35] == 2.0
    assert POINTS_2023["CCRs"][40] == 1.0
    assert sum(POINTS_2023["CCRs FCW"].values()) == 6.0
    assert sum(POINTS_2023["CCRm"].values()) == 15.0
    assert POINTS_2023["CCRm"][60] == 1.0 and POINTS_2023["CCRm"][65] == 2.0
    assert 4 * POINTS_2023["CCRb"][50] == 4.0
    assert sum(SCENARIO_POINTS_2023.values()) == 3.5
    assert SCENARIO_POINTS_2023["CCRs FCW"] == 0.5
    # every row of the bands has its points, and no points row lacks bands
    assert set(BANDS_2023["CCRs"]) == set(POINTS_2023["CCRs"]) | set(POINTS_2023["CCRs FCW"])
    assert set(BANDS_2023["CCRm"]) == set(POINTS_2023["CCRm"])


ROWS_2023 = [(t, v) for t in ("CCRs", "CCRm") for v in BANDS_2023[t]]


@settings(max_examples=300)
@given(row=st.sampled_from(ROWS_2023), a=st.floats(0.0, 90.0), b=st.floats(0.0, 90.0))
def test_2023_a_lower_impact_never_scores_less(row, a, b):
    test, v = row
    lo, hi = min(a, b), max(a, b)
    assert WEIGHTS[colour_2023(v, lo, test)] >= WEIGHTS[colour_2023(v, hi, test)]


@settings(max_examples=300)
@given(r1=st.sampled_from(ROWS_2023), r2=st.sampled_from(ROWS_2023), x=st.floats(0.0, 90.0))
def test_2023_the_same_impact_at_a_higher_test_speed_never_scores_less(r1, r2, x):
    """The bands only widen with the test speed: a property of the protocol's charts that
    a mistyped edge would break."""
    if r1[0] != r2[0]:
        return
    slow, fast = min(r1[1], r2[1]), max(r1[1], r2[1])
    assert WEIGHTS[colour_2023(fast, x, r1[0])] >= WEIGHTS[colour_2023(slow, x, r1[0])]


def test_extended_band_snaps_to_quarters():
    assert extended_band(0.049, 0.1) == 0.0
    assert extended_band(0.05, 0.1) == 0.05
    assert extended_band(0.074, 0.1) == 0.05
    assert extended_band(0.075, 0.1) == pytest.approx(0.075)
    assert extended_band(0.1, 0.1) == 0.1


def test_group_score_closed_form():
    g = group_score_2026("CCRb", [("green", "standard"), ("orange", "standard"),
                                  ("red", "extended"), ("yellow", "extended")])  # fmt: skip
    assert g["standard"] == pytest.approx((1.0 + 0.5) / 2 * 1.6)
    assert g["extended"] == pytest.approx(0.5 * 0.2)  # half the extended cells not red
    assert g["max_total"] == pytest.approx(1.8)


def _row(test, vut, v, function="AEB"):
    return {"system": "AEB", "v2x_rule": None, "test": test, "vut_speed_kph": vut,
            "graded_impact_kph": v, "range": None, "function": function}  # fmt: skip


def test_2023_totals_per_scenario_and_protocol():
    """AP SA-CA v10.4.1 sec. 3.3.2: a row scores colour scaling x its speed's points; a
    scenario its rows' share of their points x its scenario points; the protocol their
    sum out of 3.5."""
    rows = [_row("CCRs", 15, 0.0), _row("CCRs", 40, 8.0),  # 2 x 1 + 1 x 0.75
            _row("CCRs", 70, 11.2, "FCW"),  # Yellow: 0.75 of 1
            _row("CCRm", 70, 12.0),  # Yellow: 0.75 x 2
            _row("CCRb", 50, 5.9)]  # Yellow: 0.75 x 1  # fmt: skip
    totals, source = score_rows("euroncap2023", rows)
    assert "v10.4.1" in source
    assert [r["points"] for r in rows] == [2.0, 0.75, 0.75, 1.5, 0.75]
    assert [r["max_points"] for r in rows] == [2.0, 1.0, 1.0, 2.0, 1.0]
    by = {t["test"]: t for t in totals}
    assert by["CCRs"]["points"] == pytest.approx(2.75 / 3.0 * 1.0)
    assert by["CCRs"]["precondition"] == "met" and by["CCRs"]["max_grid_points"] == 3.0
    assert by["CCRs FCW"]["points"] == pytest.approx(0.75 * 0.5)
    assert by["CCRs FCW"]["max_points"] == 0.5
    assert by["CCRm"]["points"] == pytest.approx(0.75) and by["CCRb"]["points"] == 0.75
    assert by["all"]["max_points"] == 3.5
    assert by["all"]["points"] == pytest.approx(2.75 / 3 + 0.375 + 0.75 + 0.75)


def test_2023_ccrs_precondition_avoidance_up_to_20kph():
    """AP SA-CA v10.4.1 sec. 3.3: AEB CCRs points only with full avoidance up to and
    including 20 km/h; one impact at 20 km/h zeroes the scenario, not the others."""
    rows = [_row("CCRs", 20, 1.0), _row("CCRs", 50, 0.0), _row("CCRs", 60, 0.0, "FCW")]
    totals, _ = score_rows("euroncap2023", rows)
    by = {t["test"]: t for t in totals}
    assert by["CCRs"]["points"] == 0.0 and by["CCRs"]["grid_points"] == 1.0
    assert by["CCRs"]["precondition"].startswith("not met: impact at 20 km/h")
    assert by["CCRs FCW"]["points"] == 0.5 and by["CCRs FCW"]["precondition"] is None


def test_a_cell_without_a_protocol_row_is_an_input_error():
    with pytest.raises(InputError, match="CCRs 52 km/h cannot be scored under euroncap2023"):
        score_rows("euroncap2023", [_row("CCRs", 52, 3.0)])
    with pytest.raises(InputError, match="euroncap2026"):
        score_rows("euroncap2026", [_row("CCRs", 35, 3.0)])


_PKG = rating_package()
needs_pkg = pytest.mark.skipif(_PKG is None, reason="euroncap-rating-2026 (extra rating) absent")

SPEEDS = st.sampled_from([10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110, 120, 130])
IMPACTS = st.one_of(
    st.floats(0.0, 80.0, allow_nan=False),
    st.sampled_from([0.0, 10.0, 20.0, 30.0, 9.999999, 10.000001]),
)


@needs_pkg
@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(vut=SPEEDS, impact=IMPACTS, test=st.sampled_from(["CCRs", "CCRm", "CCRb"]))
def test_colour_reimplementation_matches_the_rating_package(vut, impact, test):
    from v2xsafety.experiments.ncap_scoring import _colour_package

    assert colour_2026(vut, impact) == _colour_package(_PKG[0], test, vut, impact)


@needs_pkg
@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    test=st.sampled_from(sorted(TOTALS_2026)),
    cells=st.lists(
        st.tuples(st.sampled_from(["green", "yellow", "orange", "brown", "red"]),
                  st.sampled_from(["standard", "extended"])),
        min_size=1, max_size=20,
    ),
)  # fmt: skip
def test_group_score_reimplementation_matches_the_rating_package(test, cells):
    from v2xsafety.experiments.ncap_scoring import _group_score_package

    ours = group_score_2026(test, cells)
    pkg = _group_score_package(_PKG, test, cells)
    assert ours["standard"] == pytest.approx(pkg["standard"], abs=1e-12)
    assert ours["extended"] == pytest.approx(pkg["extended"], abs=1e-12)


@needs_pkg
def test_package_totals_are_the_ones_encoded():
    from euroncap_rating_2026.crash_avoidance import data_model

    for test, tot in TOTALS_2026.items():
        assert data_model.TOTAL_SCORES[test]["Standard"] == tot["standard"]
        assert data_model.TOTAL_SCORES[test]["Extended"] == tot["extended"]


def test_the_printed_matrix_marks_the_2026_extended_range():
    """Issue 21, item 3: standard and extended ranges marked (2026 CCRb 90-130 km/h are
    extended, euroncap-rating-2026 EXTENDED_RANGE_CELLS): in the rows and in the print."""
    from v2xsafety.experiments.ncap import NcapResult, format_matrix

    rows = []
    for vut, rng in ((80, "standard"), (90, "extended")):
        r = {"test": "CCRb", "vut_speed_kph": vut, "target_speed_kph": vut, "headway_m": 25.0,
             "target_decel_mps2": 4.0, "function": "AEB", "range": rng, "load": None,
             "system": "AEB", "v2x_rule": None, "graded_speed": "relative", "avoided": False,
             "graded_impact_kph": 11.4, "runs": 1, "p_avoid": 0.0}  # fmt: skip
        rows.append(r)
    totals, scoring = score_rows("euroncap2026", rows)
    text = format_matrix(NcapResult("euroncap2026", rows, ["AEB"], 1, [], totals, scoring))
    assert "90 km/h 25 m -4 ext." in text and "80 km/h 25 m -4 ext." not in text
    assert "ext. = extended range" in text


def _row26(vut, v, test="CCRs", system="AEB"):
    return {"system": system, "v2x_rule": None, "test": test, "vut_speed_kph": vut,
            "graded_impact_kph": v, "range": "standard", "function": "AEB",
            "target_speed_kph": 20.0 if test == "CCRm" else (vut if test == "CCRb" else 0.0),
            "headway_m": 12.0, "target_decel_mps2": 4.0 if test == "CCRb" else 0.0,
            "load": None, "graded_speed": "relative", "avoided": v == 0.0, "runs": 1,
            "p_avoid": float(v == 0.0)}  # fmt: skip


def test_2026_general_requirement_zeroes_frontal_collisions():
    """euroncap-rating-2026 ``compute_score.check_general_requirements_rules``: any
    standard CCRs cell at <= 20 km/h not Green zeroes every Frontal Collision score.  A
    CCRs 10 km/h impact at 3 km/h gave 3.45 of 3.6 before; now 0, and why is printed."""
    from v2xsafety.experiments.ncap import NcapResult, format_matrix

    rows = [_row26(10, 3.0), _row26(20, 0.0), _row26(30, 0.0), _row26(50, 0.0, "CCRm"),
            _row26(50, 0.0, "CCRb")]  # fmt: skip
    totals, scoring = score_rows("euroncap2026", rows)
    by = {t["test"]: t for t in totals}
    assert all(by[t]["points"] == 0.0 for t in ("CCRs", "CCRm", "CCRb", "all"))
    assert by["all"]["points_before_rule"] == pytest.approx(2 / 3 * 1.2 + 2.4 + 1.6)
    assert by["all"]["precondition"].startswith("not met: CCRs 10 km/h red")
    text = format_matrix(NcapResult("euroncap2026", rows, ["AEB"], 1, [], totals, scoring))
    assert "AEB Frontal Collisions (2026 general requirement): not met" in text
    ok, _ = score_rows("euroncap2026", [_row26(10, 0.0), _row26(20, 0.0), _row26(50, 0.0, "CCRm")])
    assert {t["test"]: t for t in ok}["all"]["points"] == pytest.approx(1.2 + 2.4)
    assert {t["test"]: t for t in ok}["all"]["precondition"] == "met"
    # without a CCRs cell <= 20 km/h the rule is not assessed (None), nothing zeroed
    only_m, _ = score_rows("euroncap2026", [_row26(50, 0.0, "CCRm")])
    assert {t["test"]: t for t in only_m}["all"]["precondition"] is None


def _package_fails(colours: dict[int, str]) -> bool:
    """Whether the package's own rule fails Frontal Collisions for these CCRs colours.

    Builds the prediction sheet the package reads (the CCRs matrix at the top: 8 VUT
    speed rows 10-80 km/h, 7 impact-location columns, the standard range columns 1-5),
    every impact location of a speed row given that row's 100 % colour as ``ncap``
    scores it, and runs ``check_general_requirements_rules`` on one Frontal Collision
    load case; True when it zeroed it.
    """
    import importlib

    import pandas as pd

    cs = importlib.import_module("euroncap_rating_2026.crash_avoidance.compute_score")
    from euroncap_rating_2026.crash_avoidance.test_info import LoadcaseScore

    ncol = 10  # MATRIX_INDICES["CCRs"]: start_col 3, 7 columns
    sheet = [["VUT speed"] + [None] * (ncol - 1)]  # the matrix's header row (row index 0)
    for k in range(8):
        c = colours.get(10 * (k + 1), "green")
        sheet.append([f"{10 * (k + 1)} km/h"] + [None] * 2 + [c] * 7)
    pred = pd.DataFrame(sheet, columns=["CCRs"] + [f"c{j}" for j in range(1, ncol)])
    dfs = {"FC - Car & PTW pred. (bg)": pred, "FC - Ped & Cyc pred. (bg)": pd.DataFrame({"x": []})}
    lcs = LoadcaseScore("CCRs", 1.0, 0.1, 0.0, 1.1)
    scen = pd.DataFrame({"Stage element": ["Frontal Collisions"], "Score": [1.1]})
    cs.check_general_requirements_rules(
        dfs, {"Frontal Collisions": {"Car & PTW": {"CCRs": lcs}}}, scen
    )
    return lcs.total_score == 0.0 and float(scen["Score"].iloc[0]) == 0.0


@needs_pkg
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    impacts=st.lists(st.sampled_from([0.0, 0.0, 3.0, 9.0, 15.0, 25.0]), min_size=8,
                     max_size=8),
)  # fmt: skip
def test_general_requirement_matches_the_rating_package(impacts):
    """The same CCRs impact speeds (10-80 km/h) through our scoring and through the
    package's own check_general_requirements_rules: zeroed in both or in neither."""
    import logging

    logging.getLogger("euroncap_rating_2026").setLevel(logging.ERROR)
    rows = [_row26(10 * (k + 1), v) for k, v in enumerate(impacts)]
    totals, _ = score_rows("euroncap2026", rows)
    ours = {t["test"]: t for t in totals}["all"]
    pkg = _package_fails({int(r["vut_speed_kph"]): r["colour"] for r in rows})
    assert (ours["precondition"] != "met") == pkg
    if pkg:
        assert ours["points"] == 0.0 and all(t["points"] == 0.0 for t in totals)


@needs_pkg
def test_the_package_sheet_reads_the_cells_it_is_given():
    """The sheet of :func:`_package_fails` is read where the package reads it: a Red
    10 km/h or a Yellow 20 km/h row fails, a Red 30 km/h row does not (not <= 20 km/h)."""
    import logging

    logging.getLogger("euroncap_rating_2026").setLevel(logging.ERROR)
    assert _package_fails({10: "red"}) and _package_fails({20: "yellow"})
    assert not _package_fails({30: "red"}) and not _package_fails({})
