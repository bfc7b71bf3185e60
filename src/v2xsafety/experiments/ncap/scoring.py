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
Euro NCAP 2023 (assessment protocol SA - Collision Avoidance v10.4.1)
    A STAND-IN, not the 2023 protocol's scoring: the colour bands and the per-speed
    points of v10.4.1 could not be read from the sources available to this project
    (docs/assumptions.md, "ncap scoring").  The colour is read on the impact speed the
    protocol names (the VUT's own speed at impact for CCRs and CCRb, the relative speed
    for CCRm) against the 2026 bands, their edges linearly interpolated between the
    neighbouring 10 km/h rows (:func:`colour_2023`; at 10, 20, ..., 50 km/h and above
    exactly the 2026 rows), so that a lower impact speed, or the same impact at a higher
    test speed, never scores less.  Every cell weighs 1 point (``points`` = its colour
    weight, ``max_points`` = 1): the printed group totals are "points out of the number
    of cells", not Euro NCAP points.
UN R152
    pass/fail per cell against the table of largest impact speeds; no points.

Only the 100 % overlap (impact location) cells exist in this longitudinal model; the
group scores are those of these cells, as if every impact location of the protocol's
matrix behaved like 100 % (the robustness layer is not assessed).
"""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    "COLOURS",
    "WEIGHTS",
    "TOTALS_2026",
    "colour_2026",
    "colour_2023",
    "extended_band",
    "group_score_2026",
    "rating_package",
    "score_rows",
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


def colour_2023(vut_speed_kph: float, impact_kph: float) -> str:
    """Colour of a 2023 cell (the stand-in): the 2026 bands with interpolated edges.

    The 2026 rows 10 ... 50 km/h put the upper edges of Brown, Orange and Yellow at the
    impact speeds ``V - 20``, ``V - 30`` and ``V - 40`` km/h of the row's VUT speed V
    (an edge at or below 0 means no such band: rows 10 and 20 are Red unless avoided);
    these are linear in V, so interpolating them between the neighbouring rows gives the
    same formula at any V in [10, 50] (e.g. 35 km/h: Brown below 15 km/h), and from
    50 km/h the 50 km/h row.  Green for ``impact_kph <= 0``; an impact at an edge takes
    the band above (as in :func:`colour_2026`).  Monotone: a lower impact speed, or a
    higher V at the same impact, never gives a worse colour
    (tests/test_ncap_scoring.py).
    """
    if impact_kph <= 0.0:
        return "green"
    top = min(float(vut_speed_kph), 50.0)
    for colour, below in (("yellow", 40.0), ("orange", 30.0), ("brown", 20.0)):
        if impact_kph < top - below:
            return colour
    return "red"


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
            "2023 STAND-IN: 2026 colour bands (edges interpolated between the 10 km/h "
            "rows), 1 point per cell; v10.4.1's bands and points are not encoded"
        )
    return source


def _score_row(protocol: str, pkg, r: dict[str, Any]) -> None:
    """``colour``, ``points`` and ``max_points`` of one row, in place."""
    v = r["graded_impact_kph"]
    if protocol == "r152" or v is None:
        r["colour"], r["points"], r["max_points"] = None, None, None
        return
    if protocol == "euroncap2026":
        c = (
            _colour_package(pkg[0], r["test"], r["vut_speed_kph"], v)
            if pkg is not None
            else colour_2026(r["vut_speed_kph"], v)
        )
        r["colour"] = c
        ext = r["range"] == "extended"
        r["points"] = (0.0 if c == "red" else 1.0) if ext else WEIGHTS[c]
    else:
        r["colour"] = c = colour_2023(r["vut_speed_kph"], v)
        r["points"] = WEIGHTS[c]
    r["max_points"] = 1.0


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
    return {"points": sum(r["points"] for r in rs), "max_points": float(len(rs))}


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
        rule): ``points``, ``max_points`` (and for 2026 the standard/extended split).
    source : str
        ``"euroncap-rating-2026 <version>"``, ``"reimplementation"`` or the 2023/R152 note.
    """
    pkg = rating_package() if protocol == "euroncap2026" else None
    source = _source(protocol, pkg)
    for r in rows:
        _score_row(protocol, pkg, r)
    if protocol == "r152":
        return [], source
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["system"], r["v2x_rule"], r["test"]), []).append(r)
    totals: list[dict] = []
    overall: dict[tuple, dict] = {}
    for (system, rule, test), rs in groups.items():
        t = _group_total(protocol, pkg, test, rs)
        totals.append({"system": system, "v2x_rule": rule, "test": test, "cells": len(rs),
                       **t})  # fmt: skip
        o = overall.setdefault((system, rule), {"points": 0.0, "max_points": 0.0, "cells": 0})
        o["points"] += t["points"]
        o["max_points"] += t["max_points"]
        o["cells"] += len(rs)
    for (system, rule), o in overall.items():
        totals.append({"system": system, "v2x_rule": rule, "test": "all", **o})
    return totals, source
