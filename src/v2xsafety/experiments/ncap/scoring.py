"""The protocols' own scoring of a standard AEB test matrix (``v2xsafety ncap``).

Euro NCAP 2026 (Crash Avoidance - Frontal Collisions v1.2, sec. 5.2)
    Each cell gets a colour from its impact speed against the colour bands of its VUT
    speed (speeds of 50 km/h and above use the 50 km/h row): Green for no impact, then
    Yellow, Orange, Brown in 10 km/h steps and Red.  A standard-range cell scores 1,
    0.75, 0.5, 0.25 or 0 by colour; an extended-range cell 1 unless Red.  A test group
    (CCRs, CCRm, CCRb) scores ``mean(standard cells) x max_standard`` plus
    ``band(mean(extended cells) x max_extended)``, the extended part snapped to 0, 50, 75
    or 100 % (the maxima per group: CCRs 1.2 + 0.15, CCRm 2.4 + 0.3, CCRb 1.6 + 0.2).
    With the ``euroncap-rating-2026`` package installed (extra ``rating``), the colours
    and the group score come from the package itself
    (``crash_avoidance.matrix_processing.ComputedTestPoint`` and
    ``crash_avoidance.test_info.compute_predicted_score``); otherwise from
    :func:`colour_2026` and :func:`group_score_2026`, which
    tests/test_ncap_scoring.py checks against the package on the same inputs.
Euro NCAP 2023 (assessment protocol SA - Collision Avoidance v10.4.1, Feb. 2024, sec. 3.3)
    Each cell gets a colour from the impact speed the protocol names (sec. 3.3.1: the
    VUT's own speed at impact for CCRs, AEB and FCW, and CCRb; the relative speed for CCRm)
    against the colour bands of its VUT test speed (:data:`BANDS_2023`, :func:`colour_2023`;
    CCRb takes the CCRs 50 km/h row, sec. 3.3.2), scaled Green 1, Yellow 0.75, Orange 0.5,
    Brown 0.25, Red 0 and multiplied by the points of its test speed
    (:data:`POINTS_2023`): a row's ``points`` are that product, its ``max_points`` the
    speed's points.  A scenario (AEB CCRs, FCW CCRs, CCRm, CCRb) scores the sum of its
    rows' points over the sum of their maxima, times its scenario points
    (:data:`SCENARIO_POINTS_2023`: 1, 0.5, 1, 1; together the 3.5 points of "AEB/AES
    CCR"), and AEB CCRs scores 0 unless every cell up to and including 20 km/h is avoided
    (sec. 3.3's precondition).  The sec. 3.3.2 weighting of the five overlaps
    ((-50 + -75 + 2 x 100 + 75 + 50) / 6) reduces to the 100 % cell's colour here (below).
    Not assessed: the manufacturer's grid prediction, its correction factor and the
    2 km/h verification tolerance (secs. 3.3.2.1-2: a simulation measures every cell), the
    whiplash and CCRm 130 km/h preconditions (sec. 3.3), CCFtap, CCCscp, head-on and HMI.
UN R152
    pass/fail per cell against the table of largest impact speeds; no points.

Only the 100 % overlap (impact location) cells exist in this longitudinal model; the
group scores are those of these cells, as if every impact location of the protocol's
matrix behaved like 100 % (the 2026 robustness layer is not assessed).
"""

from __future__ import annotations

import math
from typing import Any

from v2xsafety.errors import InputError

__all__ = [
    "COLOURS",
    "WEIGHTS",
    "TOTALS_2026",
    "colour_2026",
    "colour_2023",
    "BANDS_2023",
    "POINTS_2023",
    "SCENARIO_POINTS_2023",
    "group_score_2023",
    "extended_band",
    "group_score_2026",
    "rating_package",
    "score_rows",
    "GENERAL_REQUIREMENT_KPH_2026",
    "general_requirement_2026",
]

COLOURS = ("green", "yellow", "orange", "brown", "red")
#: standard-range points per colour (2026 FC v1.2 sec. 5.2; package TestPoint.predicted_score)
WEIGHTS = {"green": 1.0, "yellow": 0.75, "orange": 0.5, "brown": 0.25, "red": 0.0}
#: largest score per test group (package data_model.TOTAL_SCORES)
TOTALS_2026 = {
    "CCRs": {"standard": 1.2, "extended": 0.15},
    "CCRm": {"standard": 2.4, "extended": 0.3},
    "CCRb": {"standard": 1.6, "extended": 0.2},
}
# colours above Green in 10 km/h steps of the impact speed, per VUT speed row [km/h]
_BANDS = {
    10: (),
    20: (),
    30: ("brown",),
    40: ("orange", "brown"),
    50: ("yellow", "orange", "brown"),
}


def rating_package():
    """The ``euroncap_rating_2026`` modules ``(matrix_processing, test_info)``, or None."""
    try:
        from euroncap_rating_2026.crash_avoidance import matrix_processing, test_info
    except Exception:  # not installed, or broken: the reimplementation is used
        return None
    return matrix_processing, test_info


def colour_2026(vut_speed_kph: float, impact_kph: float) -> str:
    """Colour of one cell from its impact speed [km/h] (the reimplementation).

    Green for ``impact_kph <= 0``; else the band ``floor(impact / 10)`` of the VUT
    speed's row (50 km/h and above: the 50 km/h row), Red beyond the last band; the
    boundary belongs to the band above (package ``get_band_color(half_open=True,
    degenerate_first=True)``).

    Raises
    ------
    ValueError
        A VUT speed below 50 km/h that is not one of the rows 10, 20, 30, 40.
    """
    key = 50 if vut_speed_kph >= 50.0 else int(round(vut_speed_kph))
    if key not in _BANDS or abs(key - vut_speed_kph) > 1e-9 and key != 50:
        raise ValueError(f"no 2026 colour bands for a VUT speed of {vut_speed_kph:g} km/h")
    if impact_kph <= 0.0:
        return "green"
    k = int(math.floor(impact_kph / 10.0))
    bands = _BANDS[key]
    return bands[k] if k < len(bands) else "red"


def _colour_package(mp, test: str, vut_speed_kph: float, impact_kph: float) -> str:
    tp = mp.TestPoint(
        row=0, col=1, color=None, test_range=mp.TestRange.STANDARD,
        attributes={"VUT speed": f"{vut_speed_kph:g} km/h"},
    )  # fmt: skip
    ctp = mp.ComputedTestPoint(tp, test_name=test, value=float(impact_kph))
    return str(ctp.measured_color.value)


#: AP SA-CA v10.4.1 sec. 3.3.2 colour bands: per test group and VUT test speed [km/h], the
#: upper edges [km/h] of Green, Yellow, Orange and Brown (None: the row has no such band),
#: on the graded impact speed; an impact at an edge takes the band above, Red from the
#: last edge.  The 50 km/h CCRs/CCRb row is the protocol's text table (Green 0-5, Yellow
#: 5-15, Orange 15-30, Brown 30-40, Red >= 40 km/h); the other rows are its two bar
#: charts (page 9), read from the PDF's vector drawing (bar ends at multiples of 5 km/h
#: to 0.01 km/h).  CCRs 10-20 km/h and CCRm 30-35 km/h have Green only at avoidance
#: (drawn as a 0.5 km/h sliver; sec. 3.3 asks full avoidance up to 20 km/h): None edges,
#: Green for no impact (see :func:`colour_2023`).
BANDS_2023: dict[str, dict[int, tuple[float | None, ...]]] = {
    "CCRs": {
        10: (None, None, None, None), 15: (None, None, None, None),
        20: (None, None, None, None), 25: (5, None, 15, None), 30: (5, 15, 25, None),
        35: (5, 15, 25, None), 40: (5, 15, 25, 35), 45: (5, 15, 25, 35), 50: (5, 15, 30, 40),
        55: (5, 15, 30, 45), 60: (5, 20, 35, 50), 65: (5, 20, 40, 55), 70: (5, 20, 40, 60),
        75: (5, 25, 45, 65), 80: (5, 25, 50, 70),
    },
    "CCRm": {
        30: (5, None, None, None), 35: (5, None, None, None), 40: (5, None, 15, None),
        45: (5, None, 15, None), 50: (5, 15, 25, None), 55: (5, 15, 25, None),
        60: (5, 15, 25, 35), 65: (5, 15, 25, 35), 70: (5, 15, 30, 40), 75: (5, 15, 30, 45),
        80: (5, 20, 35, 50),
    },
}  # fmt: skip
#: AP SA-CA v10.4.1 sec. 3.3.2 table "points available": per scenario and VUT test speed
#: [km/h] (CCRb: every one of its 4 cells 1 point); totals 14, 6, 15 and 4
POINTS_2023: dict[str, dict[int, float]] = {
    "CCRs": {10: 1.0, 15: 2.0, 20: 2.0, 25: 2.0, 30: 2.0, 35: 2.0, 40: 1.0, 45: 1.0, 50: 1.0},
    "CCRs FCW": {55: 1.0, 60: 1.0, 65: 1.0, 70: 1.0, 75: 1.0, 80: 1.0},
    "CCRm": {30: 1.0, 35: 1.0, 40: 1.0, 45: 1.0, 50: 1.0, 55: 1.0, 60: 1.0, 65: 2.0,
             70: 2.0, 75: 2.0, 80: 2.0},
    "CCRb": {50: 1.0},
}  # fmt: skip
#: the same table's "scenario points" (AEB CCRs, FCW CCRs, AEB CCRm, AEB CCRb): 3.5 in all
SCENARIO_POINTS_2023 = {"CCRs": 1.0, "CCRs FCW": 0.5, "CCRm": 1.0, "CCRb": 1.0}
#: AP v10.4.1 sec. 3.3: AEB CCRs scores only with full avoidance up to this test speed
AVOID_UP_TO_KPH_2023 = 20.0


def _row_key(vut_speed_kph: float, rows: dict) -> int:
    key = int(round(vut_speed_kph))
    if key not in rows or abs(key - vut_speed_kph) > 1e-9:
        raise ValueError(
            f"VUT speed {vut_speed_kph:g} km/h has no row (rows: "
            f"{', '.join(str(k) for k in rows)} km/h)"
        )
    return key


def colour_2023(vut_speed_kph: float, impact_kph: float, test: str = "CCRs") -> str:
    """Colour of a 2023 cell from its graded impact speed [km/h] (AP v10.4.1 sec. 3.3.2).

    ``test`` is ``CCRs`` (AEB and FCW cells), ``CCRm`` (relative impact speed) or ``CCRb``
    (the CCRs 50 km/h row whatever its speed, "equivalent to a CCRs test with a 50 km/h
    VUT test speed").  Green for no impact (``impact_kph <= 0``) and below the first edge
    of :data:`BANDS_2023`; an impact at an edge takes the band above ("5 <= v < 15");
    Red from the last edge, and for any impact in a row without bands.

    Raises
    ------
    ValueError
        A test other than these, or a VUT speed that is not one of the test's rows.
    """
    if test not in ("CCRs", "CCRm", "CCRb"):
        raise ValueError(f"no 2023 colour bands for test {test!r}")
    rows = BANDS_2023["CCRm" if test == "CCRm" else "CCRs"]
    edges = rows[50] if test == "CCRb" else rows[_row_key(vut_speed_kph, rows)]
    if impact_kph <= 0.0:
        return "green"
    for colour, below in zip(COLOURS, edges, strict=False):
        if below is not None and impact_kph < below:
            return colour
    return "red"


def _group_2023(r: dict[str, Any]) -> str:
    """The 2023 scenario of a row: CCRs cells 55-80 km/h are the FCW CCRs scenario."""
    return "CCRs FCW" if r["test"] == "CCRs" and r.get("function") == "FCW" else r["test"]


def group_score_2023(group: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Score of one 2023 scenario from its scored rows (``points``, ``max_points``).

    Returns
    -------
    dict
        ``points`` (scenario points), ``max_points`` (:data:`SCENARIO_POINTS_2023`),
        ``grid_points`` and ``max_grid_points`` (the rows' per-speed points) and
        ``precondition`` (AEB CCRs: ``"met"`` or why not, sec. 3.3; else None).
    """
    got = sum(r["points"] for r in rows)
    top = sum(r["max_points"] for r in rows)
    scen = SCENARIO_POINTS_2023[group]
    pre = None
    if group == "CCRs":
        hit = sorted({r["vut_speed_kph"] for r in rows
                      if r["vut_speed_kph"] <= AVOID_UP_TO_KPH_2023 + 1e-9
                      and r["graded_impact_kph"] > 0.0})  # fmt: skip
        pre = "met" if not hit else (
            "not met: impact at " + ", ".join(f"{v:g}" for v in hit) + " km/h (<= 20 km/h "
            "must be avoided, AP v10.4.1 sec. 3.3): 0 points")  # fmt: skip
    pts = 0.0 if (pre not in (None, "met") or top <= 0.0) else got / top * scen
    return {"points": pts, "max_points": scen, "grid_points": got, "max_grid_points": top,
            "precondition": pre}  # fmt: skip


def extended_band(score: float, total: float) -> float:
    """An extended-range score snapped to 0, 50, 75 or 100 % of ``total`` (6 dp edges)."""
    s = round(score, 6)
    if s < round(0.5 * total, 6):
        return 0.0
    if s < round(0.75 * total, 6):
        return 0.5 * total
    if s < round(total, 6):
        return 0.75 * total
    return float(total)


def group_score_2026(test: str, cells: list[tuple[str, str]]) -> dict[str, float]:
    """Score of one 2026 test group from ``(colour, range)`` pairs (the reimplementation).

    Returns
    -------
    dict
        ``standard``, ``extended`` and ``total`` points, and their maxima ``max_*``.
    """
    tot = TOTALS_2026[test]
    std = [WEIGHTS[c] for c, r in cells if r == "standard"]
    ext = [0.0 if c == "red" else 1.0 for c, r in cells if r == "extended"]
    s = sum(std) / len(std) * tot["standard"] if std else 0.0
    e = extended_band(sum(ext) / len(ext) * tot["extended"], tot["extended"]) if ext else 0.0
    return {
        "standard": s, "extended": e, "total": s + e,
        "max_standard": tot["standard"] if std else 0.0,
        "max_extended": tot["extended"] if ext else 0.0,
        "max_total": (tot["standard"] if std else 0.0) + (tot["extended"] if ext else 0.0),
    }  # fmt: skip


#: euroncap-rating-2026 ``compute_score.check_general_requirements_rules``: all Frontal
#: Collision scores are 0 when any standard-range CCRs cell at this VUT speed or below is
#: not Green [km/h]
GENERAL_REQUIREMENT_KPH_2026 = 20.0


def general_requirement_2026(rows: list[dict[str, Any]]) -> str | None:
    """The 2026 Frontal Collision general requirement over one system's scored rows.

    euroncap-rating-2026 (``crash_avoidance.compute_score.check_general_requirements_rules``)
    fails Frontal Collisions, and zeroes every one of its scores, when any standard-range
    CCRs test point at a VUT speed <= 20 km/h is not Green (its other conditions, the
    verification sheets' general requirements and the CPNA 75 % / 10 km/h cells, are
    outside a car-to-car rear matrix).

    Returns
    -------
    str or None
        ``"met"``, or ``"not met: ..."`` naming the cells and their colours; None when
        the rows hold no such cell (``--test`` without CCRs: not assessed).
    """
    low = [r for r in rows if r["test"] == "CCRs" and r.get("range", "standard") == "standard"
           and r["vut_speed_kph"] <= GENERAL_REQUIREMENT_KPH_2026 + 1e-9]  # fmt: skip
    if not low:
        return None
    bad = [r for r in low if r["colour"] != "green"]
    if not bad:
        return "met"
    cells = ", ".join(f"{r['vut_speed_kph']:g} km/h {r['colour']}" for r in bad)
    return (f"not met: CCRs {cells} (every standard CCRs cell <= 20 km/h must be Green, "
            "euroncap-rating-2026 check_general_requirements_rules): every Frontal "
            "Collision score 0")  # fmt: skip


def _group_score_package(pkg, test: str, cells: list[tuple[str, str]]) -> dict[str, float]:
    mp, ti = pkg
    from euroncap_rating_2026 import common

    points = [
        mp.TestPoint(
            row=k, col=1, color=common.PredictionColor(c),
            test_range=mp.TestRange.STANDARD if r == "standard" else mp.TestRange.EXTENDED,
        )
        for k, (c, r) in enumerate(cells)
    ]  # fmt: skip
    s, e = ti.compute_predicted_score(test, points)
    ref = group_score_2026(test, cells)
    return {**ref, "standard": float(s), "extended": float(e), "total": float(s) + float(e)}


def _source(protocol: str, pkg) -> str:
    """Where the scores come from: the rating package, the reimplementation, a note."""
    source = "n/a (pass/fail)" if protocol == "r152" else "reimplementation"
    if pkg is not None:
        from importlib.metadata import version

        source = f"euroncap-rating-2026 {version('euroncap-rating-2026')}"
    if protocol == "euroncap2023":
        source = (
            "AP SA-CA v10.4.1 sec. 3.3.2: colour bands per test speed, points per speed, "
            "scenario points (AEB CCRs 1, FCW CCRs 0.5, CCRm 1, CCRb 1; 3.5 in all)"
        )
    return source


def _score_row(protocol: str, pkg, r: dict[str, Any]) -> None:
    """``colour``, ``points`` and ``max_points`` of one row, in place."""
    v = r["graded_impact_kph"]
    if protocol == "r152" or v is None:
        r["colour"], r["points"], r["max_points"] = None, None, None
        return
    if protocol == "euroncap2026":
        c = colour_2026(r["vut_speed_kph"], v)  # raises for a speed without a 2026 row
        if pkg is not None:
            c = _colour_package(pkg[0], r["test"], r["vut_speed_kph"], v)
        r["colour"] = c
        ext = r["range"] == "extended"
        r["points"] = (0.0 if c == "red" else 1.0) if ext else WEIGHTS[c]
        r["max_points"] = 1.0
    else:
        r["colour"] = c = colour_2023(r["vut_speed_kph"], v, r["test"])
        pts = POINTS_2023[_group_2023(r)]
        key = 50 if r["test"] == "CCRb" else _row_key(r["vut_speed_kph"], pts)
        r["max_points"] = pts[key]
        r["points"] = WEIGHTS[c] * r["max_points"]


def _group_total(protocol: str, pkg, test: str, rs: list[dict]) -> dict[str, float]:
    """Points and their maximum of one test group's rows (2026: the split as well)."""
    if protocol == "euroncap2026":
        cells = [(r["colour"], r["range"]) for r in rs]
        g = (
            _group_score_package(pkg, test, cells)
            if pkg is not None
            else group_score_2026(test, cells)
        )
        return {"points": g["total"], "max_points": g["max_total"],
                "standard": g["standard"], "extended": g["extended"]}  # fmt: skip
    return group_score_2023(test, rs)


def score_rows(protocol: str, rows: list[dict[str, Any]]) -> tuple[list[dict], str]:
    """Colour and points of every row (in place) and the totals per group and system.

    Parameters
    ----------
    protocol : str
        ``euroncap2023``, ``euroncap2026`` or ``r152`` (no points).
    rows : list of dict
        :func:`v2xsafety.experiments.ncap.run_matrix` rows; each gets ``colour``,
        ``points`` and ``max_points``.

    Returns
    -------
    totals : list of dict
        One per (system, danger rule, test group) and one ``test = "all"`` per (system,
        rule): ``points``, ``max_points`` (for 2026 also the standard/extended split; for
        2023 the groups are the scenarios CCRs, CCRs FCW, CCRm, CCRb, their ``points`` the
        scenario points, with ``grid_points``, ``max_grid_points`` and ``precondition``
        from :func:`group_score_2023`).
    source : str
        ``"euroncap-rating-2026 <version>"``, ``"reimplementation"`` or the 2023/R152 note.
    """
    pkg = rating_package() if protocol == "euroncap2026" else None
    source = _source(protocol, pkg)
    for r in rows:
        try:
            _score_row(protocol, pkg, r)
        except ValueError as exc:  # an edited catalogue's cell the protocol does not score
            raise InputError(
                f"catalogue cell {r['test']} {r['vut_speed_kph']:g} km/h cannot be scored "
                f"under {protocol}: {exc}"
            ) from None
    if protocol == "r152":
        return [], source
    group = _group_2023 if protocol == "euroncap2023" else (lambda r: r["test"])
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["system"], r["v2x_rule"], group(r)), []).append(r)
    totals: list[dict] = []
    overall: dict[tuple, dict] = {}
    for (system, rule, test), rs in groups.items():
        t = _group_total(protocol, pkg, test, rs)
        # a DRIVER system's points: not a protocol result (no driver in the AEB cells)
        ok = all(r.get("protocol_result", True) for r in rs)
        totals.append({"system": system, "protocol_result": ok, "v2x_rule": rule,
                       "test": test, "cells": len(rs), **t})  # fmt: skip
        o = overall.setdefault((system, rule), {"protocol_result": ok, "points": 0.0,
                                                "max_points": 0.0, "cells": 0})  # fmt: skip
        o["points"] += t["points"]
        o["max_points"] += t["max_points"]
        o["cells"] += len(rs)
    if protocol == "euroncap2026":
        _apply_general_requirement(rows, totals, overall)
    for (system, rule), o in overall.items():
        totals.append({"system": system, "v2x_rule": rule, "test": "all", **o})
    return totals, source


def _apply_general_requirement(rows: list[dict], totals: list[dict], overall: dict) -> None:
    """2026: zero every group of a (system, rule) that fails the general requirement.

    The group's points before the rule stay as ``points_before_rule``; the failure is the
    ``precondition`` of the system's ``all`` entry (printed under the totals).
    """
    for (system, rule), o in overall.items():
        mine = [r for r in rows if r["system"] == system and r["v2x_rule"] == rule]
        # a warned system's CCRs rows of this rule (CCRb rows carry the first rule only)
        pre = general_requirement_2026(mine)
        o["precondition"] = pre
        if pre in (None, "met"):
            continue
        o["points_before_rule"] = o["points"]
        o["points"] = 0.0
        for t in totals:
            if t["system"] == system and t["v2x_rule"] == rule:
                t["points_before_rule"] = t["points"]
                t.update(points=0.0, standard=0.0, extended=0.0)
