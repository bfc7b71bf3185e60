"""The result of a matrix run and its summaries: the printed matrix and the V2X sweep."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "NcapResult",
    "format_matrix",
    "sweep_table",
    "format_sweep",
    "own_fcw_entries",
    "OWN_FCW_SYSTEM",
]


@dataclass
class NcapResult:
    """Rows of a matrix run, one per cell, system and danger rule, and how it was run."""

    protocol: str
    rows: list[dict[str, Any]]
    systems: list[str]
    n_runs: int
    notes: list[str] = field(default_factory=list)
    totals: list[dict[str, Any]] = field(default_factory=list)
    scoring: str = ""
    rules: list[str] = field(default_factory=list)
    n_phases: int = 1
    #: the rule the printed matrix and the heat maps show (the on-board FCW threshold's)
    display_rule: str | None = None


def _cell_label(r: dict) -> str:
    load = f" {r['load']}" if r.get("load") else ""
    role = " FCW" if r.get("function") == "FCW" else ""
    role += " ext." if r.get("range") == "extended" else ""  # 2026's extended range
    if r["test"] == "CCRb":
        return (f"{r['vut_speed_kph']:g} km/h {r['headway_m']:g} m "
                f"-{r['target_decel_mps2']:g}{role}")  # fmt: skip
    return f"{r['vut_speed_kph']:g}/{r['target_speed_kph']:g} km/h{role}{load}"


def _entry(r: dict | None) -> str:
    """One system's entry of a matrix line: '-', 'ok' or the graded impact speed.

    Euro NCAP: with the colour band's letter; R152 (no colours): with ``pass`` or
    ``FAIL`` against the cell's R152 limit (``r152_impact_ok``).
    """
    if r is None:
        return "-"
    if r["avoided"]:
        txt = "ok"
    else:
        txt = f"{r['graded_impact_kph']:.1f}"
        if r["runs"] > 1 and 0 < r["p_avoid"] < 1:
            txt += f" p={r['p_avoid']:.2f}"
    if r.get("protocol") == "r152":
        ok = r.get("r152_impact_ok")
        return txt + ("" if ok is None else " pass" if ok else " FAIL")
    if r.get("colour") and not r["avoided"]:
        txt += f" {r['colour'][0].upper()}"
    return txt


def _test_block(result: NcapResult, test: str, rows: list[dict]) -> list[str]:
    """The lines of one test's matrix: a header, then one line per cell."""
    r152 = result.protocol == "r152"
    what = "the VUT's own" if rows[0]["graded_speed"] == "vut" else "relative"
    ext = "; ext. = extended range" if any(r.get("range") == "extended" for r in rows) else ""
    out = [
        f"{result.protocol} {test}: impact speed [km/h], {what} ('ok' = avoided"
        + (", P(avoid) when random" if result.n_runs > 1 else "")
        + ("; pass/FAIL = within the R152 limit [km/h] of the 'limit' column)" if r152
           else f"; letter = colour band{ext})")
    ]  # fmt: skip
    head = f"  {'cell':<30}" + "".join(f"{s:>14}" for s in result.systems)
    if r152:
        head += f"{'limit':>8}"
    out.append(head)
    cells: dict[str, dict[str, dict]] = {}
    for r in rows:
        cells.setdefault(_cell_label(r), {})[r["system"]] = r
    for label, per in cells.items():
        line = f"  {label:<30}" + "".join(f"{_entry(per.get(s)):>14}" for s in result.systems)
        if r152:
            lim = next(iter(per.values()))["r152_limit_kph"]
            line += f"{'-' if lim is None else f'{lim:g}':>8}"
        out.append(line)
    out.append("")
    return out


def _totals_block(result: NcapResult, rule: str | None) -> list[str]:
    """The lines of the score per test group and system."""
    warned = any(r["v2x_rule"] is not None for r in result.rows)
    out = [f"score per test group ({result.scoring})"
           + (f"; V2X rows: {rule}" if warned and rule else "")]  # fmt: skip
    tests = list(dict.fromkeys(t["test"] for t in result.totals))
    out.append(f"  {'system':<16}" + "".join(f"{t:>16}" for t in tests))
    for s in result.systems:
        line = f"  {s:<16}"
        for t in tests:
            hit = [x for x in result.totals if x["system"] == s and x["test"] == t
                   and x["v2x_rule"] in (None, rule)]  # fmt: skip
            txt = "-" if not hit else f"{hit[0]['points']:.3g}/{hit[0]['max_points']:.3g}"
            line += f"{txt:>16}"
        if any(x["system"] == s and x.get("protocol_result") is False for x in result.totals):
            line += "  (not a protocol result: a driver brakes)"
        out.append(line)
    for x in result.totals:  # 2023: AEB CCRs 0 without avoidance up to 20 km/h; 2026: all 0
        if x.get("precondition") not in (None, "met") and x["v2x_rule"] in (None, rule):
            what = "Frontal Collisions (2026 general requirement)" if (
                result.protocol == "euroncap2026") else x["test"]  # fmt: skip
            out.append(f"  {x['system']} {what}: {x['precondition']}")
    out.append("")
    return out


def format_matrix(result: NcapResult, rule: str | None = None) -> str:
    """The printed matrix: one line per cell, per system the graded impact speed.

    'ok' = avoided in every run and phase; with ``rule`` (a ``danger_rule`` label of the
    CCRs/CCRm rows), the warned systems' rows of that rule (default: ``result.display_rule``).
    Then the totals per test group and protocol.
    """
    rule = rule if rule is not None else result.display_rule
    out: list[str] = []
    by_test: dict[str, list[dict]] = {}
    for r in result.rows:
        if r["v2x_rule"] not in (None, rule):
            continue
        by_test.setdefault(r["test"], []).append(r)
    for test, rows in by_test.items():
        out += _test_block(result, test, rows)
    if result.totals:
        out += _totals_block(result, rule)
    if result.protocol == "r152":
        bad = [r for r in result.rows if r["r152_lead_ok"] is False]
        out.append(
            "R152 warning lead >= 0.8 s: "
            + ("held in every AEB row" if not bad else f"violated in {len(bad)} rows")
        )
    out.extend(f"note: {n}" for n in result.notes)
    return "\n".join(out)


def _sweep_entry(s: str, b: str, rule: str, test: str, pairs: list[tuple]) -> dict[str, Any]:
    """One sweep entry from the (warned row, row without the warning) pairs of a group."""
    thr = pairs[0][0]["danger_threshold"]
    return {
        "system": s, "base": b, "v2x_rule": rule, "danger_rule":
        pairs[0][0]["danger_rule"], "threshold": thr,
        "test": test, "cells": len(pairs),
        "benefit_kph": float(np.mean([o["graded_impact_kph"] - w["graded_impact_kph"]
                                      for w, o in pairs])),
        "avoided": sum(w["avoided"] for w, _ in pairs),
        "avoided_base": sum(o["avoided"] for _, o in pairs),
        "points": sum(w["points"] or 0.0 for w, _ in pairs),
        "points_base": sum(o["points"] or 0.0 for _, o in pairs),
    }  # fmt: skip


def sweep_table(result: NcapResult) -> list[dict[str, Any]]:
    """V2X benefit per danger threshold: one entry per (warned system, rule, test group).

    ``benefit_kph``: the mean graded impact speed of the system without the warning
    minus with it (over the group's cells); ``avoided``: cells avoided with the warning
    (and without: ``avoided_base``); ``points`` with the warning (``points_base``).
    """
    base_name = {s: s.replace("+" + s.split("+")[-1], "") if "+" in s else "NC"
                 for s in result.systems}  # fmt: skip
    idx: dict[tuple, dict] = {}
    for r in result.rows:
        idx[(r["system"], r["danger_rule"], r["test"], _cell_label(r))] = r
    out = []
    for s in result.systems:
        b = base_name[s]
        if b not in result.systems or b == s:
            continue
        rules = [x for x in dict.fromkeys(r["v2x_rule"] for r in result.rows
                                          if r["system"] == s) if x is not None]  # fmt: skip
        for rule in rules:
            for test in dict.fromkeys(r["test"] for r in result.rows):
                if test == "CCRb" and rule != rules[0]:
                    continue  # CCRb's rule is the brake onset whatever the threshold
                pairs = [(r, idx.get((b, None, test, _cell_label(r))))
                         for r in result.rows if r["system"] == s and r["v2x_rule"] == rule
                         and r["test"] == test]  # fmt: skip
                pairs = [(w, o) for w, o in pairs if o is not None]
                if pairs:
                    out.append(_sweep_entry(s, b, rule, test, pairs))
    return out


#: the sweep's baseline: the AEB without V2X, partial braking from its own FCW threshold
OWN_FCW_SYSTEM = "AEB@FCW"


def own_fcw_entries(result: NcapResult, own: NcapResult, fcw_ttc_s: float) -> list[dict]:
    """Sweep entries of the AEB braking at its own FCW threshold, against plain ``AEB``.

    ``own`` is the matrix of ``AEB`` alone with ``aeb.partial_ttc_s = fcw_ttc_s`` (no
    V2X): what the warning at the on-board FCW threshold is to beat, since the warned AEB
    starts partial braking at the warning's arrival (``warning_response = "brake"``).
    One entry per test group, in the columns of :func:`sweep_table` (``v2x_rule`` null).
    """
    idx = {(r["test"], _cell_label(r)): r for r in result.rows
           if r["system"] == "AEB" and r["v2x_rule"] is None}  # fmt: skip
    out = []
    for test in dict.fromkeys(r["test"] for r in own.rows):
        pairs = [(r, idx.get((test, _cell_label(r)))) for r in own.rows if r["test"] == test]
        pairs = [(w, o) for w, o in pairs if o is not None]
        if pairs:
            e = _sweep_entry(OWN_FCW_SYSTEM, "AEB", None, test, pairs)
            e.update(danger_rule=f"no V2X: partial TTC<={fcw_ttc_s:g}s", threshold=fcw_ttc_s)
            out.append(e)
    return out


def format_sweep(result: NcapResult, tab: list[dict] | None = None) -> str:
    """The V2X benefit as a function of the danger threshold, as a table.

    ``tab``: the entries to print (default :func:`sweep_table`; the CLI adds the
    :func:`own_fcw_entries` baseline).
    """
    tab = sweep_table(result) if tab is None else tab
    if not tab:
        return ""
    lines = [
        "V2X benefit against the danger threshold (mean graded impact speed removed by the "
        "warning [km/h]; cells avoided with/without; the rows' points with/without)",
        f"  {'system':<14}{'test':<6}{'rule':<28}{'benefit':>9}{'avoided':>10}{'points':>14}",
    ]
    for t in tab:
        lines.append(
            f"  {t['system']:<14}{t['test']:<6}{t['danger_rule']:<28}"
            f"{round(t['benefit_kph'], 2) + 0.0:>9.2f}"  # + 0.0: no "-0.00" for a -1e-12
            f"{t['avoided']:>5}/{t['avoided_base']:<4}"
            f"{t['points']:>7.2f}/{t['points_base']:<6.2f}"
        )
    own = [t for t in tab if t["system"] == OWN_FCW_SYSTEM]
    if own:
        lines.append(
            f"  {OWN_FCW_SYSTEM}: the AEB without V2X, its partial braking moved to its own "
            f"FCW threshold (aeb.partial_ttc_s = {own[0]['threshold']:g} s). The warned AEB "
            "starts partial braking at the warning's arrival (warning_response = brake), so "
            "this is the baseline the warning at the FCW threshold is to beat")  # fmt: skip
    return "\n".join(lines)
