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
    # issue 22 item 5, second round: sweep.py became a package; the rest split in place
    "v2xsafety.experiments.sweep": [
        "Axis", "parse_axis", "parse_tie", "FOLLOWER_STATS", "start_request",
        "start_gap_error", "FAR_GAP_FRACTION", "equilibrium_note", "SweepResult", "run_sweep",
        "part_key", "check_dask_address", "SWEEP_STATS", "DASK_CONNECT_TIMEOUT_S",
        "_GAP_STATS", "_Job", "_far_reason", "_finished_parts", "_follower_stats",
        "_grid_jobs", "_mean_ci", "_nan_free", "_point_stats", "_read_part", "_run_dask",
        "_submit", "_tables", "_write_part",
    ],
    "v2xsafety.analysis.tuning": [
        "TuneResult", "analytic_tune", "simulate_tune", "gain_scale", "is_stable",
        "_evaluate", "_score",
    ],
    "v2xsafety.analysis.bounds": [
        "KPH", "delay_summary", "expected_delay", "reception_steps_for", "stiffness",
        "slip_limited_decel", "scheme_bounds", "scenario_bounds", "require_paper_parts",
        "position_gain", "DECEL_LIMITS", "FOLLOWER", "SAMPLED_DELAY_RUNS", "_kinematics",
        "_follower", "_has_warning",
    ],
    "v2xsafety.control.laws": [
        "ControlLaw", "N_OBS", "register_law", "unregister_law", "get_law", "law_names",
        "law_sections", "pack_law_row", "warning_response_of", "spacing_policy_of",
        "_default_pack", "_add", "_LAWS", "_BUILTIN_SECTIONS",
    ],
    "v2xsafety.vehicle.tir": [
        "TIR_USED", "TIR_NEUTRAL", "TIR_SCALING_USED", "TIR_SCALING_REFUSED", "read_tir",
        "MAX_TIR_BYTES", "_TIR_CACHE", "_read_tir_cached",
    ],
    "v2xsafety.control.linear": [
        "BUILTIN", "LinearLaw", "VehicleLag", "law_linearization", "require_linearization",
        "numeric_jacobian", "vehicle_lags", "state_feedback", "loop_response", "Loop",
        "loop_modes", "describe", "_cruise_obs",
    ],
    "v2xsafety.analysis.exceedance": ["exceed_probability", "closed_form_exceedance"],
    "v2xsafety.vehicle.params": [
        "ABS_CYCLES", "AbsParams", "BRAKE_DISTRIBUTIONS", "BrakeParams", "CURVE_FIELDS",
        "DYNAMIC_INDEX_RANGE", "LOAD_TRANSFER_MODELS", "MAGIC_FORMULA", "MAX_TIR_BYTES",
        "MU_LOCK_MIN", "PER_VEHICLE_SECTIONS", "PRESETS", "PRESET_NAMES", "SURFACES",
        "TIR_NEUTRAL", "TIR_SCALING_REFUSED", "TIR_SCALING_USED", "TIR_USED", "TyreParams",
        "VehicleParams", "VehicleSections", "_TYRE_DEFAULTS", "_read_tir_cached",
        "_require_uniform", "fill_tyre_curve", "magic_formula_checks", "preset_fields",
        "read_tir",
    ],
    # issue 22 items 2 and 5, third round (HOUSE-2): read from their source at c8b02e8
    "v2xsafety.traffic.coupling": [
        "QueueDraws", "STREAM_QUEUE", "STREAM_TRAFFIC", "_instants", "arrival_rates",
        "queue_draws", "trace_arrival_rates",
    ],
    "v2xsafety.traffic.transient": [
        "MAX_BACKLOG", "MAX_STATES", "TransientQueue", "_Law", "_SUB_RATE", "_TRIM", "_evolve",
        "_sample_step", "_split", "_survival_inverse", "evolve_law", "transient_queue",
    ],
    "v2xsafety.cli.sweep": ["_Tie", "_axes", "_ci", "_num", "register", "run"],
    "v2xsafety.cli.latency": [
        "CHUNK_SAMPLES", "_STAT_KEYS", "_components", "_ms", "_sample_in_chunks", "_stats",
        "_text", "components_help", "register", "run",
    ],
    "v2xsafety.cli.budget": [
        "STEP_NOTE", "_budget_lines", "_causes", "_crit_text", "_exceed_lines", "_failure_lines",
        "_follower_rows", "_ms", "_p", "_per_scheme", "_schemes", "_step", "_summary", "_text",
        "register", "run",
    ],
    "v2xsafety.experiments.metrics": ["follower_metrics"],
    "v2xsafety.control.string_stability": [
        "LOOPS", "StringStability", "_OMEGA", "_grid", "_local_max", "_parabolic_max", "_ratio",
        "_ratio_tiny", "_refine_max", "closed_loop_modes", "law_string_stability",
        "predecessor_transfer", "spacing_error_response", "stability_report",
        "string_stability", "warned_law_note",
    ],
    "v2xsafety.scenario.parts": ["cell_load", "expected_delay_s"],
}  # fmt: skip

#: the functions this round split (they had 96-148 lines), and the most lines of code each
#: may have now: the function without its docstring
SPLIT = {
    "v2xsafety.analysis.tuning:simulate_tune": 60,
    "v2xsafety.control.laws:register_law": 60,
    "v2xsafety.vehicle.tir:_read_tir_cached": 60,
    "v2xsafety.analysis.bounds:scheme_bounds": 60,
    "v2xsafety.experiments.sweep:run_sweep": 60,
    "v2xsafety.analysis.exceedance:exceed_probability": 60,
    "v2xsafety.control.linear:numeric_jacobian": 60,
    # third round (HOUSE-2): 78-95 lines of code (the first four), the rest 47-58 code
    # lines with their docstrings 82-98 lines in all
    "v2xsafety.control.string_stability:law_string_stability": 60,
    "v2xsafety.cli.sweep:run": 60,
    "v2xsafety.cli.latency:run": 60,
    "v2xsafety.cli.budget:register": 60,
    "v2xsafety.experiments.metrics:follower_metrics": 60,
    "v2xsafety.experiments.platoon:simulate_platoon": 60,
    "v2xsafety.traffic.transient:transient_queue": 60,
}


def _code_lines(fn) -> int:
    """Lines of ``fn``'s source, its docstring left out."""
    import ast
    import inspect
    import textwrap

    node = ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    n = node.end_lineno - node.lineno + 1
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        n -= first.end_lineno - first.lineno + 1
    return n


@pytest.mark.parametrize("name", sorted(SPLIT))
def test_a_split_unit_fits_on_a_screen(name):
    module, _, attr = name.partition(":")
    n = _code_lines(getattr(importlib.import_module(module), attr))
    assert n <= SPLIT[name], f"{name} has {n} lines of code"


def test_the_sweep_package_has_one_reason_to_change_per_module():
    """grid, start, stats, parts, cluster, result: each below 300 lines, the package's
    objects are the modules' own (no copies)."""
    from pathlib import Path

    import v2xsafety.experiments.sweep as sw
    from v2xsafety.experiments.sweep import cluster, grid, parts, result, start, stats

    for mod in (grid, start, stats, parts, cluster, result):
        n = len(Path(mod.__file__).read_text().splitlines())
        assert n < 300, f"{mod.__name__} has {n} lines"
    assert sw.Axis is grid.Axis and sw._point_stats is stats._point_stats
    assert sw._read_part is parts._read_part and sw.check_dask_address is cluster.check_dask_address
    assert sw.SweepResult is result.SweepResult and sw.start_request is start.start_request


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


def test_the_tyre_curves_are_importable_from_vehicle_params():
    """The surface presets and curve checks moved to vehicle/surfaces.py; vehicle.params
    re-exports the same objects."""
    from v2xsafety.vehicle import params, surfaces

    for name in surfaces.__all__:
        assert getattr(params, name) is getattr(surfaces, name), name


def test_run_sweep_runs_the_point_function_the_package_holds(monkeypatch):
    """benchmarks/measure_cost.py stubs ``sweep._point_stats`` on the package, as it did on
    the single module: run_sweep must look it up there (no simulation runs here)."""
    import v2xsafety.experiments.sweep as sw
    from v2xsafety.scenario import load_scenario

    stub = {s: 0.5 for s in sw.SWEEP_STATS}
    stub["followers"] = [{s: 0.25 for s in sw.FOLLOWER_STATS}]
    calls = []
    monkeypatch.setattr(sw, "_point_stats", lambda *a, **k: calls.append(a[1:3]) or dict(stub))
    base = load_scenario("scenarios/case2.toml")
    res = sw.run_sweep(base, [sw.parse_axis("danger.lead_decel_mps2=2:8:3")],
                       schemes=("V2I", "NC"), n_runs=2)  # fmt: skip
    assert len(calls) == 6 and res.computed == 6
    assert res.columns["scheme"] == ["V2I"] * 3 + ["NC"] * 3  # scheme, then grid order
    assert res.columns["collision_probability"] == [0.5] * 6
    assert res.followers["min_gap_m_mean"] == [0.25] * 6
