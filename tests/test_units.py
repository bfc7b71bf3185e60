"""The long units split by concern (issue 22, item 5): every former name still imports
from where it did, and the parts keep their contracts."""

from __future__ import annotations

import importlib
import subprocess
import sys

import numpy as np
import pytest

#: the public names of each module before the split (read from its source at 40b4be8)
FORMER = {
    "v2xsafety.experiments.ncap": [
        "PROTOCOLS", "TESTS", "KINDS", "FUNCTIONS", "ROW_FIELDS", "XOSC_DATE",
        "DETECTION_LATENCY_S", "TestCell", "System", "DangerRule", "load_catalogue",
        "r152_limit", "catalogue_cells", "parse_systems", "parse_thresholds", "cell_scenario",
        "MIN_CLOSING_KPH", "danger_time", "phase_offsets", "run_cell", "NcapResult",
        "run_matrix", "format_matrix", "sweep_table", "format_sweep", "export_xosc",
        "PROFILE_STEP_S", "target_profile", "xosc_name",
    ],
    "v2xsafety.experiments.ncap_scoring": [
        "COLOURS", "WEIGHTS", "TOTALS_2026", "colour_2026", "colour_2023", "extended_band",
        "group_score_2026", "rating_package", "score_rows", "_colour_package",
        "_group_score_package",
    ],
    "v2xsafety.outdir": [
        "MANIFEST", "MANIFEST_FORMAT", "OutputLockWarning", "OutputTransaction",
        "check_output_target", "invocation", "open_output", "recover", "verify_output",
    ],
    "v2xsafety.analysis.budget": [
        "BUDGET_SCHEME", "DEFAULT_GRID", "DEFAULT_SAMPLES", "DEFAULT_TOL_S", "FixedDelays",
        "FollowerBudget", "LatencyBudget", "budget_scenario", "check_budget_parts",
        "clopper_pearson", "closed_form_exceedance", "exceed_probability", "cause_stages",
        "failure_by_cause", "DEFAULT_CAUSE_RUNS", "latency_budget", "simulate_delays",
        "warning_schemes", "_follower_budget",
    ],
}  # fmt: skip


@pytest.mark.parametrize("module", sorted(FORMER))
def test_every_former_name_imports_from_where_it_did(module):
    mod = importlib.import_module(module)
    missing = [n for n in FORMER[module] if not hasattr(mod, n)]
    assert not missing, f"{module} lost {missing}"
    assert set(getattr(mod, "__all__", ())) <= set(dir(mod))


def test_the_scoring_alias_is_the_same_code():
    old = importlib.import_module("v2xsafety.experiments.ncap_scoring")
    new = importlib.import_module("v2xsafety.experiments.ncap.scoring")
    assert old.score_rows is new.score_rows and old.__all__ == new.__all__


def _phase(v_rel, *, own=1.0, t_fcw=1.0, t_brake=2.0):
    v = np.asarray(v_rel, dtype=float)
    n = v.size
    return {
        "coll": v > 0, "v_rel": v, "v_vut": v + own, "red": np.full(n, 5.0),
        "t_fcw": np.full(n, t_fcw), "t_brake": np.full(n, t_brake), "ttc_f": np.full(n, 2.5),
        "ttc_b": np.full(n, 1.5), "recv": np.full(n, np.nan), "ttc_w": float("nan"),
    }  # fmt: skip


def test_a_row_has_the_documented_columns_and_the_worst_phase():
    from v2xsafety.experiments.ncap import ROW_FIELDS, System, TestCell
    from v2xsafety.experiments.ncap.row import cell_row

    cell = TestCell("euroncap2023", "CCRs", "stationary", 50.0, 0.0, 55.6, 0.0)
    phases = [_phase([0.0, 0.0]), _phase([10.0, 0.0]), _phase([4.0, 6.0], own=3.0, t_brake=4.0)]
    row = cell_row(cell, System("AEB", True, "NC"), None, phases, [None, None, None])
    assert tuple(row) == ROW_FIELDS  # the CSV's column order
    # the worst phase is the first of the largest mean relative impact speed (5 km/h)
    assert row["impact_speed_kph"] == 5.0 and row["impact_speed_best_kph"] == 0.0
    assert row["impact_speed_max_kph"] == 10.0
    assert row["vut_impact_speed_kph"] == 6.0  # the worst phase's own (the last: 8)
    # P(avoid) over every run of every phase: 3 of 6
    assert row["p_avoid"] == 0.5 and not row["avoided"]
    lo, hi = row["p_avoid_ci95"]
    assert lo < 0.5 < hi
    assert row["fcw_lead_s"] == 1.0 and row["headway_m"] == 55.6  # the last phase's: 3


def test_outdir_runs_as_a_module():
    out = subprocess.run([sys.executable, "-m", "v2xsafety.outdir"], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert out.returncode == 2 and "usage: python -m v2xsafety.outdir DIR" in out.stderr


def test_the_tir_reader_is_importable_from_vehicle_params():
    """The .tir reader moved to vehicle/tir.py; vehicle.params re-exports the same objects."""
    from v2xsafety.vehicle import params, tir

    for name in ("read_tir", "MAX_TIR_BYTES", "TIR_USED", "TIR_NEUTRAL", "TIR_SCALING_USED",
                 "TIR_SCALING_REFUSED", "_read_tir_cached"):  # fmt: skip
        assert getattr(params, name) is getattr(tir, name), name
