"""Running the cells through the engine: one cell under its systems, and a whole matrix.

Results are reported over the forward sensor's sampling phase: each cell runs at
``n_phases`` phase offsets and the row gives the worst phase (and the best impact
speed).  A phase with a warning first runs without it, to find the send time on that
run (:func:`v2xsafety.experiments.ncap.criterion.danger_time`), then with it.  Runs are
deterministic unless the delivery delay is random: then ``n_runs`` Monte Carlo runs per
phase give P(avoid) with a Clopper-Pearson interval.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from v2xsafety.errors import InputError
from v2xsafety.experiments.ncap.catalogue import TestCell, catalogue_cells, load_catalogue
from v2xsafety.experiments.ncap.cell import cell_scenario, half_length
from v2xsafety.experiments.ncap.criterion import DangerRule, danger_time, onboard_rule
from v2xsafety.experiments.ncap.measure import phase_measures
from v2xsafety.experiments.ncap.result import NcapResult
from v2xsafety.experiments.ncap.row import cell_row
from v2xsafety.experiments.ncap.system import System, parse_systems

__all__ = ["phase_offsets", "simulate", "run_cell", "run_matrix"]


def phase_offsets(period_s: float, n: int) -> list[float]:
    """``n`` sensor phase offsets spread over one period [s]: ``k period / n``."""
    return [k * period_s / n for k in range(n)]


def simulate(sc, runs: int):
    """``runs`` traced runs of a cell's scenario (the engine's warnings silenced)."""
    from v2xsafety.experiments.platoon import simulate_platoon

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a VUT following a moving target keeps moving
        return simulate_platoon(sc, n_runs=runs, n_trace=runs)


class _Plain:
    """The runs without the warning, one per (AEB, driver, phase), simulated once."""

    def __init__(self, cell: TestCell, base, seed):
        self.cell, self.base, self.seed = cell, base, seed
        self.cache: dict[tuple, tuple] = {}

    def __call__(self, s: System, ph: float):
        key = (s.aeb, s.driver, ph)
        if key not in self.cache:
            sc = cell_scenario(self.cell, s.without_warning() if s.warned else s, self.base,
                               self.seed, phase_s=ph)  # fmt: skip
            self.cache[key] = (sc, simulate(sc, 1))
        return self.cache[key]


def _phase(cell, s, rule, ph, plain, *, n_runs, base, seed) -> tuple[dict, float | None]:
    """Measures of one phase of a system and rule, and its send time [s] (None: never)."""
    sc0, res0 = plain(s, ph)
    if rule is None:
        return phase_measures(cell, sc0, res0, None), None
    t0 = danger_time(res0, half_length(sc0), rule, cell.test)
    t_w = None if t0 is None else t0 + rule.latency_s
    if t_w is None or t_w >= sc0.sim.horizon_s - sc0.controller.sample_time_s:
        return phase_measures(cell, sc0, res0, None), None  # never warned
    sc = cell_scenario(cell, s, base, seed, warning_time_s=t_w, phase_s=ph)
    runs = n_runs if s.random else 1
    return phase_measures(cell, sc, simulate(sc, runs), t_w), t_w


def run_cell(
    cell: TestCell,
    system: System | list[System],
    *,
    n_runs: int = 20,
    base=None,
    seed=None,
    rules: list[DangerRule] | None = None,
    n_phases: int = 1,
) -> dict | list[dict]:
    """Simulate one cell under one system (or several): result rows (:data:`ROW_FIELDS`).

    Parameters
    ----------
    cell : TestCell
    system : System or list of System
        One system gives one row (with one rule), a list gives a list of rows.
    n_runs : int
        Monte Carlo runs per phase when the warning's delay is random (else one run).
    base : Scenario, optional
        Vehicles, ``[aeb]`` and ``[comm]`` to start from (defaults otherwise).
    seed : int, optional
        Seed of the delivery draws (default ``sim.seed`` of ``base``).
    rules : list of DangerRule, optional
        The road side's danger criteria; a system with a warning gives one row per rule
        (default: the TTC rule at ``aeb.fcw_ttc_s``, the on-board FCW threshold).
    n_phases : int
        Sensor phase offsets (:func:`phase_offsets`); rows give the worst phase.

    Returns
    -------
    row : dict, or list of dict
        ``avoided`` (every run of every phase), ``p_avoid`` with its Clopper-Pearson
        ``p_avoid_ci95``; of the worst phase: ``impact_speed_kph`` (mean relative impact
        speed, 0 when avoided), ``vut_impact_speed_kph`` (the VUT's own speed at impact),
        ``graded_impact_kph`` (the one the protocol grades), ``speed_reduction_kph``
        (test speed minus the VUT's speed at the last trace sample before contact),
        ``warning_sent_s`` / ``warning_received_s`` / ``ttc_at_warning_s``,
        ``ttc_at_fcw_s`` and ``ttc_at_brake_s`` (true TTC at the FCW and the first
        braking request; null where none or not closing), ``fcw_lead_s``;
        ``impact_speed_best_kph`` over the phases; the R152 pass and lead checks.
    """
    from v2xsafety.scenario import load_scenario

    systems = [system] if isinstance(system, System) else list(system)
    base = base if base is not None else load_scenario(None)
    aeb = base.section_params("aeb")
    if rules is None:
        rules = [onboard_rule(aeb)]
    offsets = phase_offsets(aeb.sensor_period_s, max(int(n_phases), 1))
    masses = base.vehicle.values_of("mass_kg")
    m_vut = float(masses[min(1, len(masses) - 1)]) + cell.added_mass_kg
    plain = _Plain(cell, base, seed)
    rows: list[dict] = []
    for s in systems:
        for rule in rules if s.warned else [None]:
            done = [_phase(cell, s, rule, ph, plain, n_runs=n_runs, base=base, seed=seed)
                    for ph in offsets]  # fmt: skip
            row = cell_row(cell, s, rule, [m for m, _ in done], [t for _, t in done])
            row["vut_mass_kg"] = m_vut
            if aeb.fcw_ttc_s == 0.0:  # AP v10.4.1 sec. 3.3.6: "not applicable to AEB only"
                row["fcw_hmi_ok"] = None
            rows.append(row)
    return rows[0] if isinstance(system, System) and len(rows) == 1 else rows


def _cells_note(cells: list[TestCell], aeb) -> str:
    """How the AEB and FCW cells ran (who brakes), consistent with an AEB-only system."""
    if not cells:
        return "no cells"
    c = cells[0]
    fcw = any(x.function == "FCW" for x in cells)
    if aeb.fcw_ttc_s == 0.0:
        return ("AEB cells" + (" and FCW cells" if fcw else "") + ": the function alone, no "
                "driver, no brake robot (aeb.fcw_ttc_s = 0: an AEB-only system, no FCW"
                + (", so the FCW cells ran as AEB cells, TP v4.3.1 sec. 8.2.2.1" if fcw
                   else "") + ")")  # fmt: skip
    text = "AEB cells: the function alone, no driver"
    if fcw:
        text += (f"; FCW cells: the FCW and the brake robot ({c.robot_reaction_s:g} s after "
                 f"the FCW, {c.robot_decel_mps2:g} m/s^2)")  # fmt: skip
    return text


def _robot_note(cells: list[TestCell], aeb) -> str | None:
    """Whether the brake robot can change anything with this ``[aeb]`` (else None).

    At a constant closing speed the robot brakes at TTC ``fcw_ttc_s - reaction``; when that
    is at or below ``partial_ttc_s`` and its deceleration does not exceed the partial
    stage's, the function already brakes at least as hard when the robot starts.
    """
    fcw = [c for c in cells if c.function == "FCW"]
    if not fcw or aeb.fcw_ttc_s == 0.0:
        return None
    c = fcw[0]
    t_robot = aeb.fcw_ttc_s - c.robot_reaction_s
    if t_robot <= aeb.partial_ttc_s + 1e-9 and c.robot_decel_mps2 <= aeb.partial_decel_mps2:
        return (f"FCW cells: the robot's {c.robot_decel_mps2:g} m/s^2 starts at the FCW + "
                f"{c.robot_reaction_s:g} s (TTC about {t_robot:.2g} s), when the partial stage "
                f"(TTC <= {aeb.partial_ttc_s:g} s) already brakes at "
                f"{aeb.partial_decel_mps2:g} m/s^2: with this [aeb] the robot changes nothing, "
                "the FCW cells run as AEB cells would")  # fmt: skip
    return None


#: what the 2023 scoring leaves out (AP SA-CA v10.4.1), printed with every 2023 run
_UNASSESSED_2023 = (
    "2023, not assessed (AP SA-CA v10.4.1): the manufacturer's grid prediction and its "
    "correction factors (sec. 3.3.2.1; a simulation measures every cell); the CCRm "
    "precondition (sec. 3.3: similar performance at 130/70 km/h as at 80/20 km/h); the AEB "
    "CCRs whiplash precondition (front seat rated Good, sec. 3.3); the HMI points (sec. "
    "3.3.6); CCFtap, CCCscp and head-on"
)


def _notes(cells: list[TestCell], n_phases: int, term: str, scoring: str, aeb) -> list[str]:
    """The notes every matrix run prints (how the cells ran, what is not modelled)."""
    robot = _robot_note(cells, aeb)
    return [
        _cells_note(cells, aeb),
        *([robot] if robot else []),
        f"results: the worst of {n_phases} sensor sampling phase(s); impact speeds relative "
        "(VUT - target) at first contact unless the protocol grades the VUT's own speed",
        "V2X warning: sent when the road side's rule is met (CCRb: the target's brake "
        "onset), plus its detection latency; see danger_rule and warning_sent_s",
        f"lateral position does not enter this longitudinal model: the 100 % {term} cells only",
        f"scoring: {scoring}",
    ]


#: the R152 note of a matrix with warned systems
_R152_V2X_NOTE = (
    "R152 V2X rows: the 0.8 s warning-lead rule (para. 5.2.1.1) is not assessed "
    "(the warned AEB brakes at the warning's reception): r152_lead_ok and r152_pass "
    "are null there; r152_impact_ok gives the impact limit alone"
)


def _display_rule(rules: list[DangerRule], fcw_ttc_s: float) -> str | None:
    """The rule the printed matrix shows: the on-board FCW threshold's, else the first."""
    labels = [r.label("CCRs") for r in rules]
    onboard = [r.label("CCRs") for r in rules
               if r.kind == "ttc" and abs(r.threshold - fcw_ttc_s) < 1e-12]  # fmt: skip
    return onboard[0] if onboard else (labels[0] if labels else None)


def run_matrix(
    protocol: str,
    *,
    test: str | None = None,
    systems: str | list[System] = "NC,AEB,AEB+V2I,AEB+SV2I",
    n_runs: int = 20,
    base=None,
    seed: int | None = None,
    catalogue: str | Path | None = None,
    rules: list[DangerRule] | None = None,
    n_phases: int = 3,
) -> NcapResult:
    """Run every cell of ``protocol`` (or of one ``test``) under every system and rule.

    Returns
    -------
    NcapResult
        ``rows`` as :func:`run_cell` gives them (cells in catalogue order, then systems in
        the order given, then rules), scored by
        :func:`v2xsafety.experiments.ncap.scoring.score_rows`, with the ``totals`` per
        test group and protocol.
    """
    from v2xsafety.experiments.ncap.scoring import score_rows
    from v2xsafety.scenario import load_scenario

    if n_runs < 1:
        raise InputError(f"--runs = {n_runs} is out of range: allowed [1, inf)")
    if n_phases < 1:
        raise InputError(f"--phases = {n_phases} is out of range: allowed [1, inf)")
    syst = parse_systems(systems) if isinstance(systems, str) else list(systems)
    cells = catalogue_cells(protocol, test, catalogue)
    base = base if base is not None else load_scenario(None)
    aeb = base.section_params("aeb")
    if rules is None:
        rules = [onboard_rule(aeb)]
    rows: list[dict] = []
    for c in cells:
        rows += run_cell(c, syst, n_runs=n_runs, base=base, seed=seed, rules=rules,
                         n_phases=n_phases)  # fmt: skip
    proto = cells[0].protocol if cells else protocol
    term = (
        load_catalogue(protocol, catalogue)
        .get("protocol", {})
        .get("impact_location_term", "overlap")
    )
    totals, scoring = score_rows(proto, rows)
    notes = _notes(cells, n_phases, term, scoring, aeb)
    if any(s.driver for s in syst):
        notes.append("systems with DRIVER: a human driver brakes, which no protocol allows in "
                     "its AEB cells (Euro NCAP TP v4.3.1 sec. 8.4.5): their "
                     + ("verdicts" if proto == "r152" else "points")
                     + " are not a protocol result (protocol_result = false)")  # fmt: skip
    if proto == "euroncap2023":
        notes.append(_UNASSESSED_2023)
    if proto == "r152" and any(s.warned for s in syst):
        notes.append(_R152_V2X_NOTE)
    return NcapResult(proto, rows, [s.name for s in syst], n_runs, notes, totals, scoring,
                      [r.label("CCRs") for r in rules], n_phases,
                      _display_rule(rules, aeb.fcw_ttc_s))  # fmt: skip
