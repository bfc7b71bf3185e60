"""Standard AEB test scenarios: Euro NCAP AEB Car-to-Car and UN R152, with the V2X warning.

The test catalogue is data (``v2xsafety/data/catalogue/*.toml``, one file per protocol,
every block of cells naming its source); each cell becomes a two-vehicle scenario: the
target (vehicle 0, a lead behaviour of :mod:`v2xsafety.scenario.lead`) and the vehicle
under test (vehicle 1, control law ``aeb``, :mod:`v2xsafety.control.laws.aeb`), at
bumper-to-bumper distances.  Read from the top down, a matrix run is:

====================  ================================================================
``catalogue``         the protocols' cells (:class:`TestCell`) from the catalogue files
``system``            what the VUT has (:class:`System`): AEB, a driver, the warning
``criterion``         the road side's danger rule (:class:`DangerRule`), when it is met,
                      the true TTC on a traced run
``cell``              the two-vehicle scenario of one cell and system
``run``               running the cells through the engine (:func:`run_cell`,
                      :func:`run_matrix`): per phase, without and with the warning
``measure``           per-run measures of one phase (impact, events, TTCs)
``row``               one result row per cell, system and rule (:data:`ROW_FIELDS`)
``scoring``           the protocols' colours, points and group totals
``result``            :class:`NcapResult`, the printed matrix and the V2X sweep table
``export``            OpenSCENARIO export of a cell (:func:`export_xosc`)
====================  ================================================================

Every name of the former single module ``experiments/ncap.py`` is importable from here.
"""

from v2xsafety.experiments.ncap.catalogue import (
    FUNCTIONS,
    KINDS,
    PROTOCOLS,
    TESTS,
    TestCell,
    catalogue_cells,
    load_catalogue,
    r152_limit,
)
from v2xsafety.experiments.ncap.cell import cell_scenario
from v2xsafety.experiments.ncap.criterion import (
    DETECTION_LATENCY_S,
    MIN_CLOSING_KPH,
    DangerRule,
    danger_time,
    parse_thresholds,
)
from v2xsafety.experiments.ncap.export import (
    PROFILE_STEP_S,
    XOSC_DATE,
    export_xosc,
    target_profile,
    xosc_name,
)
from v2xsafety.experiments.ncap.result import NcapResult, format_matrix, format_sweep, sweep_table
from v2xsafety.experiments.ncap.row import ROW_FIELDS
from v2xsafety.experiments.ncap.run import phase_offsets, run_cell, run_matrix
from v2xsafety.experiments.ncap.system import System, parse_systems

__all__ = [
    "PROTOCOLS",
    "TESTS",
    "TestCell",
    "System",
    "DangerRule",
    "load_catalogue",
    "catalogue_cells",
    "parse_systems",
    "parse_thresholds",
    "cell_scenario",
    "run_cell",
    "run_matrix",
    "format_matrix",
    "format_sweep",
    "ROW_FIELDS",
    "export_xosc",
    "xosc_name",
    "NcapResult",
    "XOSC_DATE",
    "target_profile",
    # importable from the former module as well
    "KINDS",
    "FUNCTIONS",
    "DETECTION_LATENCY_S",
    "MIN_CLOSING_KPH",
    "PROFILE_STEP_S",
    "r152_limit",
    "danger_time",
    "phase_offsets",
    "sweep_table",
]
