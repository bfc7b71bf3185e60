"""Test tiers.

``make test`` runs the default tier, ``pytest -m "not slow"``: every command, every
built-in law and delivery model, the paper's findings and the bit-identity promises.
``make test-all`` (and CI, ``.ci/run``) runs everything, the slow tier included.

A test is in the slow tier when it is marked ``@pytest.mark.slow`` in its file, or when
its name (without parameters: every parametrisation; with ``[id]``: that one) is listed in
:data:`SLOW` below.  The list keeps the tier
in one place: the tests named here were measured (``pytest --durations=0`` on the 2-core
machine) to cost tens of CPU-seconds each, mostly for a numba compile of their own
(a kernel specialisation or a subprocess that compiles a user law), for killed and
resumed processes, Dask clusters or pseudo-terminals, while a faster test guards the
same command or promise in the default tier (named beside each entry).

Two more means keep the default tier short without leaving a check out of it:

* The long per-field property suites of test_fuzz.py (every scenario field, every numeric
  option, random vehicles) take their ``max_examples`` from :func:`tests.helpers.examples`:
  fewer draws when the run is ``-m "not slow"`` (:data:`tests.helpers.DEFAULT_TIER`, set
  here), the full number in ``make test-all`` and in any other run.  Every
  parametrisation still runs in the default tier.
* The input-error checks (exit status 2, one ``error:`` line) run the CLI in the test's
  process (:func:`tests.helpers.run_main`), not in a new interpreter each (about 1 CPU-s
  of imports and kernel loading per call); every command's success path still runs in a
  subprocess, as a user runs it.

The Hypothesis profile loaded here has no deadline and no ``too_slow`` health check, so
no property test depends on how busy the machine is.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

# A shared 2-core CI machine: no property test may fail because an example ran slowly.
# Loaded here, before the test modules, so that every @settings(...) inherits it.
settings.register_profile(
    "v2xsafety", deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("v2xsafety")

#: Slow-tier tests by ``file::name``, each with the default-tier test that still guards
#: the same thing.
SLOW: dict[str, str] = {
    # A user law compiled in a CLI subprocess (cache=False): ~60-250 s.  Default tier:
    # test_user_law_end_to_end_through_the_public_api (the same law, in process).
    "tests/test_laws.py::test_user_law_through_the_cli_with_plugin": "public-API user law",
    # A second compile of the whole braking kernel for its own trace specialisation.
    # Default tier: the other test_vehicle.py standstill and stopping tests.
    "tests/test_vehicle.py::test_standstill_is_held_without_chatter_and_throttle_drives_off": (
        "test_vehicle stopping tests"
    ),
    # Long table-driven lead runs at a fine step.  Default tier: test_lead.py's other
    # table tests (test_accel_table_and_bad_tables).
    "tests/test_lead.py::test_speed_table_is_tracked": "test_accel_table_and_bad_tables",
    # Killed processes, Dask clusters and worker deaths.  Default tier:
    # test_parts_form_one_dataset_and_other_configurations_stay_apart, test_sweep.py.
    "tests/test_sweep_resume.py::test_sweep_killed_and_rerun_equals_uninterrupted": "parts",
    "tests/test_sweep_resume.py::test_sweep_on_dask_killed_and_rerun_equals_uninterrupted": (
        "parts"
    ),
    "tests/test_sweep_resume.py::test_dask_retries_a_point_whose_worker_dies": "parts",
    # Kill-at-every-step tests of the output transactions.  Default tier: the refusal,
    # lock, full-disk and concurrent-writer tests of the same file.
    "tests/test_output_transactions.py::test_a_kill_leaves_the_old_or_the_new_complete_directory": (
        "test_concurrent_runs_never_mix_their_files"
    ),
    "tests/test_output_transactions.py::"
    "test_reproduce_killed_mid_write_and_identical_runs_are_byte_identical": (
        "test_reproduce.py::test_figures_are_byte_identical_across_runs"
    ),
    "tests/test_output_transactions.py::"
    "test_sweep_killed_over_a_complete_output_keeps_it_and_resumes": "test_sweep.py",
    "tests/test_output_transactions.py::test_first_sweep_killed_leaves_only_parts_and_resumes": (
        "test_sweep.py"
    ),
    # A pseudo-terminal per command.  Default tier: test_progress_draws_when_enabled and
    # test_progress_is_silent_when_stderr_is_not_a_terminal.
    "tests/test_progress.py::test_bars_appear_on_a_terminal_and_nowhere_else": "progress",
    # Brute-force Monte Carlo reference of the importance estimator.  Default tier:
    # test_importance_coverage_on_a_known_probability.
    "tests/test_summary.py::test_importance_agrees_with_brute_force_at_95_per_s": "coverage",
    # The bound figure re-simulates the scenario at a fine step.  Default tier: the
    # bounds CLI tests of test_analysis.py.
    "tests/test_analysis.py::test_bound_figure_simulates_the_given_scenario": "bounds CLI",
    # The lite brake drivers against the frozen row kernel (tests/reference), whose cold
    # compile is ~50 CPU-s.  Default tier: the lite drivers against the full ones
    # (test_the_lite_brake_drivers_are_the_full_ones_on_rows_that_need_no_more), which
    # test_vehicle_golden.py checks against the oracle's stored output.
    "tests/test_vehicle_lite.py::"
    "test_the_lite_brake_drivers_are_the_oracle_on_rows_that_need_no_more": "lite = full",
    "tests/test_vehicle_lite.py::test_the_lite_step_is_not_the_full_one_on_a_bosch_row": (
        "lite = full"
    ),
    # The block vehicle step against the frozen pre-block row kernel (tests/reference),
    # whose own cold compile is ~20-35 CPU-s per specialisation.  Default tier:
    # test_vehicle_golden.py (every row of the pool, a whole stop, and the step budgets,
    # against the oracle's stored output; its slow test re-runs the oracle to check the
    # file) and test_reproduction_unchanged.py.
    "tests/test_vehicle_block.py::"
    "test_a_stop_of_every_row_is_bit_identical_over_its_whole_course": (
        "test_vehicle_golden.py::test_a_stop_of_every_row_matches_the_oracle_over_its_whole_course"
    ),
    "tests/test_vehicle_block.py::test_brake_batch_shared_row_and_step_budget": (
        "test_vehicle_golden.py::test_brake_batch_shared_row_and_step_budget_match_the_oracle"
    ),
    "tests/test_vehicle_block.py::test_every_lane_of_step_block_is_the_row_step_bit_for_bit": (
        "test_vehicle_golden.py::test_a_stop_of_every_row_matches_the_oracle_over_its_whole_course"
    ),
    "tests/test_vehicle_block.py::"
    "test_brake_batch_is_the_oracle_and_independent_of_batch_size_and_threads": (
        "test_vehicle.py::test_bit_identical_across_repeats_batch_sizes_and_threads"
    ),
    "tests/test_vehicle_block.py::test_the_row_api_is_one_lane_of_a_block": (
        "test_vehicle_golden.py::test_a_stop_of_every_row_matches_the_oracle_over_its_whole_course"
    ),
    "tests/test_vehicle_block.py::test_brake_trace_is_the_oracle": (
        "test_vehicle_golden.py::test_a_stop_of_every_row_matches_the_oracle_over_its_whole_course"
    ),
    # The exact lags against the old explicit scheme at 10 us, run by the frozen oracle
    # (its cold compile ~25 CPU-s per worker).  Default tier: the closed forms of the same
    # file (test_step_response_of_the_lag_is_the_closed_form,
    # test_ramp_under_the_rate_limit_then_the_exponential_approach) and its property test.
    "tests/test_vehicle_fast_actuators.py::test_exact_lags_at_1_ms_match_the_old_scheme_at_10_us": (
        "test_step_response_of_the_lag_is_the_closed_form"
    ),
    "tests/test_vehicle_fast_actuators.py::test_a_fast_powertrain_matches_the_old_scheme": (
        "test_ramp_under_the_rate_limit_then_the_exponential_approach"
    ),
}


def pytest_configure(config: pytest.Config) -> None:
    """``V2X_COMPILE_LOG=DIR``: record every numba compilation per test (tests/_compile_log.py).

    On the xdist controller of two or more workers, before they start: compile the
    package's kernels once, in two processes side by side (tests/_warm.py), instead of
    once per worker (``V2X_TEST_WARM=0`` skips it)."""
    import os

    from tests import _compile_log, helpers

    helpers.DEFAULT_TIER = config.getoption("markexpr").split() == ["not", "slow"]
    _compile_log.register(config)
    workers = len(getattr(config.option, "tx", None) or [])
    is_worker = hasattr(config, "workerinput")
    if workers >= 2 and not is_worker and not config.option.collectonly:
        if os.environ.get("V2X_TEST_WARM", "1") != "0":
            from tests import _warm

            _warm.warm()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the tests of :data:`SLOW` as ``slow`` (see the module docstring): a name
    without parameters takes every parametrisation, ``name[id]`` that one only."""
    slow = pytest.mark.slow
    for item in items:
        if item.nodeid in SLOW or item.nodeid.split("[", 1)[0] in SLOW:
            item.add_marker(slow)
