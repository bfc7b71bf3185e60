"""Standard AEB test scenarios: Euro NCAP AEB Car-to-Car and UN R152, with the V2X warning.

The test catalogue is data (``v2xsafety/data/catalogue/*.toml``, one file per protocol,
every block of cells naming its source); each cell becomes a two-vehicle scenario: the
target (vehicle 0, a lead behaviour of :mod:`v2xsafety.scenario.lead`) and the vehicle
under test (vehicle 1, control law ``aeb``, :mod:`v2xsafety.control.laws.aeb`), at
bumper-to-bumper distances.  The cells are run as the protocols run them:

* an **AEB cell** runs the AEB function alone: no driver brakes (Euro NCAP AEB C2C
  v4.3.1 sec. 8.4.5, UN R152 paras. 6.4/6.5);
* an **FCW cell** runs the FCW with the protocol's brake robot: it brakes
  ``[protocol.fcw_robot] reaction_s`` after the warning at ``decel_mps2`` (``aeb.driver =
  "robot"``); a system without an FCW (``aeb.fcw_ttc_s = 0``) runs it as an AEB cell.

A *system* (``--systems``) is a ``+``-joined set of: ``AEB`` (the function), ``DRIVER``
(a human driver who reacts to brake lights, the FCW and the warning: the driver-assisted
variant, only under this name) and a delivery model (``V2I``, ``SV2I``, ``TRACE``, ...:
the V2X warning).  ``NC`` is none of them.

The V2X warning is sent when the road side detects the danger by an explicit rule
(:class:`DangerRule`), plus a detection latency:

* CCRb: the target's brake onset;
* CCRs, CCRm: the true TTC falls to a threshold (``ttc``), or the bumper gap to a
  distance (``gap``).

The send time is found on the run without the warning (which is the same run up to
that time), interpolated between trace samples, so it is not tied to the controller's
or the sensor's grid.  Results are reported over the forward sensor's sampling phase:
each cell runs at ``n_phases`` phase offsets and the row gives the worst phase (and the
best impact speed).  Runs are deterministic unless the delivery delay is random: then
``n_runs`` Monte Carlo runs per phase give P(avoid) with a Clopper-Pearson interval.
Scoring: :mod:`v2xsafety.experiments.ncap_scoring`.
"""

from __future__ import annotations

import datetime
import math
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from v2xsafety.constants import KPH
from v2xsafety.control.laws.aeb import EVENTS, LAW, aeb_law, event_times
from v2xsafety.control.laws.base import N_OBS, O_GAP, O_T, O_U, O_V
from v2xsafety.errors import InputError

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
]

PROTOCOLS = ("euroncap2023", "euroncap2026", "r152")
TESTS = ("CCRs", "CCRm", "CCRb")
KINDS = ("stationary", "moving", "braking")
FUNCTIONS = ("AEB", "FCW")
ROW_FIELDS = (
    "protocol", "test", "function", "range", "load", "vut_mass_kg", "vut_speed_kph",
    "target_speed_kph", "headway_m", "target_decel_mps2", "system", "v2x_rule", "danger_rule",
    "danger_threshold", "runs", "phases", "avoided", "p_avoid", "p_avoid_ci95",
    "impact_speed_kph", "impact_speed_best_kph", "impact_speed_max_kph",
    "vut_impact_speed_kph", "graded_speed", "graded_impact_kph", "speed_reduction_kph",
    "warning_sent_s", "warning_received_s", "ttc_at_warning_s", "ttc_at_fcw_s", "ttc_at_brake_s",
    "fcw_lead_s",
    "fcw_hmi_ok", "colour", "points", "max_points", "r152_limit_kph", "r152_impact_ok", "r152_pass",
    "r152_lead_ok", "source",
)  # fmt: skip
#: fixed FileHeader date of every exported .xosc (byte-identical reruns; docs/outputs.md)
XOSC_DATE = datetime.datetime(2026, 1, 1, 0, 0, 0)
#: default detection latency of the road side [s] (our assumption, docs/assumptions.md)
DETECTION_LATENCY_S = 0.1


@dataclass(frozen=True)
class TestCell:
    """One cell of a test matrix (speeds [km/h], distances bumper to bumper [m])."""

    __test__ = False  # not a pytest test class
    protocol: str
    test: str
    kind: str  #: stationary, moving or braking
    vut_speed_kph: float
    target_speed_kph: float
    headway_m: float  #: initial bumper-to-bumper gap [m]
    target_decel_mps2: float  #: 0 unless braking
    r152_limit_kph: float | None = None  #: largest allowed relative impact speed, if any
    function: str = "AEB"  #: the protocol's role of the cell: AEB or FCW
    test_range: str | None = None  #: 2026: standard or extended
    load: str | None = None  #: R152: laden or unladen
    added_mass_kg: float = 0.0  #: added to the VUT's vehicle.mass_kg (R152 laden)
    graded_speed: str = "relative"  #: the impact speed the protocol grades: vut or relative
    robot_reaction_s: float = 1.2  #: FCW cells: the brake robot's reaction [s]
    robot_decel_mps2: float = 4.0  #: FCW cells: the brake robot's deceleration [m/s^2]
    fcw_hmi_ttc_s: float | None = None  #: 2023: the FCW (HMI) point's TTC [s]
    warning_lead_s: float | None = None  #: R152: least FCW-to-braking lead [s]
    source: str = ""  #: the catalogue block's source


@dataclass(frozen=True)
class System:
    """What the VUT has: the AEB function, a human driver, the warning's delivery model."""

    name: str
    aeb: bool
    scheme: str  #: "NC": no warning
    driver: bool = False  #: a human driver (the driver-assisted variant)

    @property
    def warned(self) -> bool:
        """Whether a V2X warning is sent."""
        return self.scheme != "NC"

    @property
    def random(self) -> bool:
        """Whether the runs differ (a warning's delay can be random)."""
        return self.warned

    def without_warning(self) -> System:
        """The same vehicle without the V2X warning."""
        return replace(self, name=self.name + "-nowarning", scheme="NC")


@dataclass(frozen=True)
class DangerRule:
    """The road side's danger criterion for CCRs/CCRm (CCRb: always the brake onset).

    ``kind = "ttc"``: the true TTC (bumper gap / closing speed) falls to ``threshold``
    [s]; ``"gap"``: the bumper gap falls to ``threshold`` [m].  The warning is sent
    ``latency_s`` after the criterion is met.
    """

    kind: str
    threshold: float
    latency_s: float = DETECTION_LATENCY_S

    def label(self, test: str) -> str:
        """The rule as printed and in the rows' ``danger_rule``."""
        lat = f" +{self.latency_s:g}s"
        if test == "CCRb":
            return "brake onset" + lat
        unit = "s" if self.kind == "ttc" else "m"
        return f"{self.kind.upper()}<={self.threshold:g}{unit}" + lat


def _catalogue_path(protocol: str) -> Path:
    return Path(str(resources.files("v2xsafety") / "data" / "catalogue" / f"{protocol}.toml"))


def load_catalogue(protocol: str, path: str | Path | None = None) -> dict[str, Any]:
    """The catalogue of ``protocol`` as a dict (the package's file, or ``path``).

    Raises
    ------
    InputError
        Unknown protocol, or a file that does not exist or is not TOML.
    """
    if path is None:
        if protocol not in PROTOCOLS:
            raise InputError(
                f"--protocol = {protocol!r} is not allowed: choose one of {', '.join(PROTOCOLS)}"
            )
        path = _catalogue_path(protocol)
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"catalogue {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"catalogue {str(p)!r} cannot be read: {exc}") from None
    if "tests" not in data or not isinstance(data["tests"], dict):
        raise InputError(f"catalogue {str(p)!r} has no [tests.*] tables")
    return data


def _floats(t: dict, key: str, where: str) -> list[float]:
    v = t.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, int | float) for x in v):
        raise InputError(f"{where}.{key} must be a list of numbers, got {v!r}")
    return [float(x) for x in v]


def r152_limit(table: dict, speed_kph: float, load: str) -> float | None:
    """Largest allowed impact speed [km/h] of the R152 table at a relative speed.

    The table's rounding rule: a speed not in the table takes the value of the next
    higher speed that is; above the last row, None (no value is invented).
    """
    rows = sorted((float(k), v) for k, v in table.items())
    for s, entry in rows:
        if s >= speed_kph - 1e-9:
            return float(entry[0 if load == "laden" else 1])
    return None


def _limit(t: dict, v_vut: float, v_tgt: float, load: str) -> float | None:
    table = t.get("max_impact_kph")
    if isinstance(table, dict):
        return r152_limit(table, v_vut - v_tgt, load)
    up_to = t.get("max_impact_relative_up_to_kph")
    if up_to is not None and v_vut - v_tgt <= float(up_to):
        return 0.0
    return None


def catalogue_cells(
    protocol: str, test: str | None = None, path: str | Path | None = None
) -> list[TestCell]:
    """The cells of one protocol (all its tests, or ``test``), in catalogue order.

    Raises
    ------
    InputError
        Unknown protocol or test, a test the protocol lacks (names ``--test``), or a
        malformed block (names the block and the field).
    """
    data = load_catalogue(protocol, path)
    proto = data.get("protocol", {})
    name = str(proto.get("name", protocol))
    tests = data["tests"]
    if test is not None:
        canon = {k.lower(): k for k in TESTS}
        if test.lower() not in canon:
            raise InputError(f"--test = {test!r} is not allowed: choose one of {', '.join(TESTS)}")
        test = canon[test.lower()]
        if test not in tests:
            raise InputError(
                f"--test = {test!r} is not in protocol {name!r}: it has {', '.join(tests)}"
            )
    start_ttc = float(proto.get("start_ttc_s", 4.0))
    robot = proto.get("fcw_robot", {})
    loads = proto.get("load", {})
    common = {
        "robot_reaction_s": float(robot.get("reaction_s", 1.2)),
        "robot_decel_mps2": float(robot.get("decel_mps2", 4.0)),
        "fcw_hmi_ttc_s": proto.get("fcw_hmi_ttc_s"),
        "warning_lead_s": proto.get("warning_lead_s"),
    }
    cells: list[TestCell] = []
    for tname, t in tests.items():
        if test is not None and tname != test:
            continue
        where = f"[tests.{tname}]"
        kind = t.get("target")
        if kind not in KINDS:
            raise InputError(f"{where}.target = {kind!r} is not allowed: choose {', '.join(KINDS)}")
        graded = str(t.get("graded_speed", "relative"))
        blocks = t.get("cells", [t])  # one block: the old flat layout
        for bi, blk in enumerate(blocks):
            bw = f"{where}.cells[{bi}]" if "cells" in t else where
            function = str(blk.get("function", "AEB"))
            if function not in FUNCTIONS:
                raise InputError(f"{bw}.function = {function!r} is not allowed: AEB or FCW")
            load = blk.get("load")
            added = 0.0
            if load is not None:
                if load not in loads:
                    raise InputError(
                        f"{bw}.load = {load!r} is not allowed: choose one of "
                        f"{', '.join(loads) or '(none: add [protocol.load.<name>])'}"
                    )
                added = float(loads[load].get("added_mass_kg", 0.0))
            base = dict(common, function=function, test_range=blk.get("range"), load=load,
                        added_mass_kg=added, graded_speed=graded,
                        source=str(blk.get("source", proto.get("source", ""))))  # fmt: skip
            vuts = _floats(blk, "vut_speeds_kph", bw)
            if "target_speeds_kph" in blk:
                tgts = _floats(blk, "target_speeds_kph", bw)
                if len(tgts) != len(vuts):
                    raise InputError(
                        f"{bw}.target_speeds_kph has {len(tgts)} entries: exactly {len(vuts)} "
                        "needed (one per vut_speeds_kph)"
                    )
            elif t.get("target_speed_kph", blk.get("target_speed_kph")) == "vut":
                tgts = list(vuts)
            else:
                tgts = [float(blk.get("target_speed_kph", t.get("target_speed_kph", 0.0)))] * len(
                    vuts
                )
            for v, vt in zip(vuts, tgts, strict=True):
                if kind == "braking":
                    heads = _floats(blk, "headways_m", bw) + [
                        th * v * KPH for th in _floats(blk, "time_headways_s", bw)
                    ]
                    decels = _floats(blk, "target_decels_mps2", bw)
                    if not heads or not decels:
                        raise InputError(f"{bw} needs headways and target_decels_mps2")
                    for h in heads:
                        for a in decels:
                            cells.append(TestCell(name, tname, kind, v, vt, h, a, None, **base))
                    continue
                closing = (v - vt) * KPH
                if closing <= 0:
                    raise InputError(f"{bw}: VUT {v:g} km/h does not close on the target {vt:g}")
                lim = _limit(t, v, vt, load or "unladen") if name == "r152" else None
                cells.append(
                    TestCell(name, tname, kind, v, vt, start_ttc * closing, 0.0, lim, **base)
                )
    return cells


def parse_systems(text: str) -> list[System]:
    """``"NC,AEB,AEB+V2I,AEB+DRIVER"`` -> systems (a scheme: any registered delivery model).

    Raises
    ------
    InputError
        An empty list or an unknown system (names ``--systems``).
    """
    from v2xsafety.comm.models import scheme_names

    canon = {s.lower(): s for s in scheme_names()}
    out: list[System] = []
    for item in [s.strip() for s in str(text).split(",") if s.strip()]:
        parts = [p.strip().lower() for p in item.split("+")]
        aeb = "aeb" in parts
        driver = "driver" in parts
        rest = [p for p in parts if p not in ("aeb", "driver")]
        if (
            len(rest) > 1
            or (rest and rest[0] not in canon)
            or parts.count("aeb") > 1
            or parts.count("driver") > 1
            or (rest == ["nc"] and len(parts) > 1)
        ):
            raise InputError(
                f"--systems entry {item!r} is not a system: use NC, or AEB, DRIVER and a "
                f"scheme joined by '+' (e.g. AEB+V2I), a scheme one of {', '.join(scheme_names())}"
            )
        scheme = canon[rest[0]] if rest else "NC"
        tokens = (["AEB"] if aeb else []) + (["DRIVER"] if driver else [])
        tokens += [] if scheme == "NC" else [scheme]
        out.append(System("+".join(tokens) or "NC", aeb, scheme, driver))
    if not out:
        raise InputError("--systems is empty: give e.g. NC,AEB,AEB+V2I,AEB+SV2I")
    return out


def parse_thresholds(text: str | None, where: str = "--v2x-sweep") -> list[float]:
    """``"1.6,2.0,3"`` -> sorted distinct positive thresholds.

    Raises
    ------
    InputError
        A value that is not a number in (0, 30] (names ``where``).
    """
    if text is None or not str(text).strip():
        return []
    out = []
    for item in str(text).split(","):
        try:
            x = float(item)
        except ValueError:
            raise InputError(f"{where} entry {item.strip()!r} is not a number") from None
        if not 0.0 < x <= 30.0 or not math.isfinite(x):
            raise InputError(f"{where} entry {item.strip()!r} is out of range: allowed (0, 30]")
        out.append(x)
    return sorted(set(out))


def _aeb_section(sc, cell: TestCell, system: System, phase_s: float):
    """The ``[aeb]`` section of a cell and system (who brakes, the response, the phase)."""
    aeb = sc.section_params("aeb")
    fcw_cell = cell.function == "FCW" and system.aeb and aeb.fcw_ttc_s > 0.0
    kw: dict[str, Any] = {"enabled": system.aeb, "sensor_phase_s": phase_s}
    if system.driver:
        kw["driver"] = "human"
    elif fcw_cell or (cell.function == "FCW" and not system.aeb and system.warned):
        kw.update(driver="robot", driver_reaction_s=cell.robot_reaction_s,
                  driver_decel_mps2=cell.robot_decel_mps2)  # fmt: skip
    else:
        kw["driver"] = "none"
    if not system.aeb:
        kw["warning_response"] = "alert"  # without the function the warning only informs
    return aeb.replace(**kw)


def cell_scenario(
    cell: TestCell,
    system: System,
    base=None,
    seed: int | None = None,
    *,
    warning_time_s: float = 0.0,
    phase_s: float = 0.0,
):
    """The two-vehicle scenario of one cell and system (``base``: vehicles, [aeb], comm).

    The target is vehicle 0: ``stationary`` (speed 0), ``moving`` (its speed) or
    ``braking`` (requests ``-target_decel_mps2`` from t = 0 until it stands, then holds
    its brakes; its brake pressure lag makes it reach the deceleration within 1 s and it
    follows the profile to standstill, tested in tests/test_ncap_protocols.py).  The VUT
    is vehicle 1 under ``controller.law = "aeb"`` with ``[aeb]`` as
    :func:`_aeb_section` sets it and its mass raised by ``cell.added_mass_kg``.  The
    warning is sent at ``warning_time_s`` (the scripted danger; the target's profile runs
    from the start, ``lead.time_origin = "start"``).
    """
    from v2xsafety.scenario import load_scenario
    from v2xsafety.scenario.schema import PlatoonParams

    sc = base if base is not None else load_scenario(None)
    v_vut, v_tgt = cell.vut_speed_kph * KPH, cell.target_speed_kph * KPH
    if cell.kind == "braking":
        t_stop = v_tgt / cell.target_decel_mps2
        lead = sc.lead.replace(
            behaviour="phases", phase_durations_s=(t_stop + 1.0,),
            phase_accels_mps2=(-cell.target_decel_mps2,), time_origin="start",
        )  # fmt: skip
        closing_end = t_stop + (cell.headway_m + v_vut * t_stop) / max(v_vut, 1.0)
        horizon = 4.0 + closing_end
    else:
        lead = sc.lead.replace(
            behaviour="phases", phase_durations_s=(1.0,), phase_accels_mps2=(0.0,),
            time_origin="start",
        )  # fmt: skip
        horizon = cell.headway_m / ((v_vut - v_tgt) or 1.0) + 2.0 + v_vut / 4.0
    horizon = float(min(max(horizon, 5.0), 60.0))
    aeb = _aeb_section(sc, cell, system, phase_s)
    ts = sc.controller.sample_time_s
    horizon_s = math.ceil(horizon / ts) * ts
    vehicle = sc.vehicle
    if cell.added_mass_kg:
        masses = vehicle.values_of("mass_kg")
        m = [float(masses[min(i, len(masses) - 1)]) for i in (0, 1)]
        vehicle = vehicle.replace(mass_kg=(m[0], m[1] + cell.added_mass_kg))
    t_warn = float(warning_time_s) if system.warned else 0.0
    return sc.replace(
        platoon=PlatoonParams(
            initial_speeds_kph=(cell.target_speed_kph, cell.vut_speed_kph),
            initial_gaps_m=(cell.headway_m,),
            initial_gap_reference="bumper",
        ),
        vehicle=vehicle,
        controller=sc.controller.replace(law="aeb", noise_variance_m2ps4=0.0),
        comm=sc.comm.replace(scheme=system.scheme, reaction_time_s=aeb.driver_reaction_s),
        danger=sc.danger.replace(mode="scripted", time_s=min(t_warn, horizon_s - ts)),
        lead=lead,
        sim=sc.sim.replace(
            horizon_s=horizon_s,
            trace_every=sc.control_substeps,
            seed=sc.sim.seed if seed is None else seed,
        ),
        aeb=aeb,
    )


@njit(cache=True)
def _replay(trace, row, ts, out):
    """FCW and first braking time of the AEB vehicle (vehicle 1) of each traced run.

    Re-runs :func:`aeb_law` over the trace, sampled once per controller step: sample k is
    the state at the start of controller step k, the lead's request of step k - 1 (its
    brake lights) and theta of step k (sample k + 1).  ``out[b] = (t_fcw, t_brake)``
    [s], NaN when none.
    """
    obs = np.zeros((2, N_OBS))
    W = np.zeros((2, 2))
    ev = np.empty(len(EVENTS))  # (fcw, brake): the law's published events
    n_s = trace.shape[2]
    for b in range(trace.shape[0]):
        obs[:, :] = 0.0
        out[b, 0] = np.nan
        out[b, 1] = np.nan
        for k in range(n_s - 1):
            for i in range(2):
                obs[i, O_T] = k * ts
                obs[i, O_V] = trace[b, i, k, 1]
            u_lead = trace[b, 0, k, 3]
            obs[0, O_U] = 0.0 if np.isnan(u_lead) else u_lead
            obs[0, O_GAP] = np.inf
            obs[1, O_GAP] = trace[b, 0, k, 0] - trace[b, 1, k, 0]  # CG distance, fixed below
            obs[1, O_GAP] -= row[-1]
            theta = trace[b, 1, k + 1, 12]
            aeb_law(1, obs, W, theta, row[:-1])
            event_times(obs, 1, ev)
            if not np.isnan(ev[0]) and np.isnan(out[b, 0]):
                out[b, 0] = ev[0]
            if not np.isnan(ev[1]) and np.isnan(out[b, 1]):
                out[b, 1] = ev[1]
            if not np.isnan(out[b, 0]) and not np.isnan(out[b, 1]):
                break


#: least closing speed at which a TTC is reported [km/h] (docs/assumptions.md): half the
#: smallest closing speed of any CCRs/CCRm cell (10 km/h); at the protocols' gaps (>= 12 m)
#: a slower closing gives TTCs above 8.6 s, beyond any threshold a function acts on
MIN_CLOSING_KPH = 5.0


def _ttc_at(res, run: int, t: float, half: float) -> float:
    """True TTC [s] of the VUT at time ``t`` [s] of a traced run.

    NaN (a null column) where none exists: no event, a gap already closed, or a closing
    speed below :data:`MIN_CLOSING_KPH` (the target has not begun to close: in CCRb the
    warned VUT acts 0.17 s after the target's brake onset, at closing speeds of at most
    2.3 km/h and "TTCs" of 17-250 s).
    """
    if t is None or not np.isfinite(t):
        return float("nan")
    dt = res.time_s[1] - res.time_s[0]
    tr = res.traces[run]
    j = min(int(math.floor(t / dt + 1e-9)), tr.shape[1] - 2)
    w = t / dt - j
    gap = (1 - w) * (tr[0, j, 0] - tr[1, j, 0]) + w * (tr[0, j + 1, 0] - tr[1, j + 1, 0]) - half
    dv = (1 - w) * (tr[1, j, 1] - tr[0, j, 1]) + w * (tr[1, j + 1, 1] - tr[0, j + 1, 1])
    return float(gap / dv) if dv >= MIN_CLOSING_KPH * KPH and gap >= 0 else float("nan")


def danger_time(res, half: float, rule: DangerRule, test: str) -> float | None:
    """When the rule is met on a traced run without the warning [s] (None: never).

    CCRb: 0 (the brake onset).  Else the first time ``gap <= threshold * dv`` (TTC) or
    ``gap <= threshold`` (distance), linearly interpolated between trace samples.
    """
    if test == "CCRb":
        return 0.0
    tr = res.traces[0]
    gap = tr[0, :, 0] - tr[1, :, 0] - half
    dv = tr[1, :, 1] - tr[0, :, 1]
    f = gap - rule.threshold * dv if rule.kind == "ttc" else gap - rule.threshold
    idx = np.nonzero(f <= 0.0)[0]
    if idx.size == 0:
        return None
    j = int(idx[0])
    if j == 0:
        return 0.0
    t = res.time_s
    return float(t[j - 1] + f[j - 1] / (f[j - 1] - f[j]) * (t[j] - t[j - 1]))


def _simulate(sc, runs: int):
    from v2xsafety.experiments.platoon import simulate_platoon

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a VUT following a moving target keeps moving
        return simulate_platoon(sc, n_runs=runs, n_trace=runs)


def _phase_result(cell: TestCell, sc, res, t_warn: float | None) -> dict[str, Any]:
    """Per-run measures of one simulated phase."""
    runs = res.metrics["collision"].shape[0]
    coll = res.metrics["collision"][:, 1] > 0.5
    v_rel = np.where(coll, res.metrics["impact_speed_mps"][:, 1], 0.0) / KPH
    half = 0.5 * sum(sc.vehicle_sections(i).vehicle.length_m for i in (0, 1))
    ts = sc.controller.sample_time_s
    times = np.full((runs, 2), np.nan)
    _replay(res.traces, np.append(LAW.row(sc), half), ts, times)
    dt_tr = res.time_s[1] - res.time_s[0]
    red, v_vut_imp = np.empty(runs), np.zeros(runs)
    ttc_f, ttc_b, recv = np.empty(runs), np.empty(runs), np.full(runs, np.nan)
    for b in range(runs):
        v_vut = res.traces[b, 1, :, 1]
        if coll[b]:  # the last trace sample before contact
            tc = res.metrics["collision_time_s"][b, 1]
            j = max(min(int(math.ceil(tc / dt_tr - 1e-9)) - 1, v_vut.size - 1), 0)
            red[b] = cell.vut_speed_kph - v_vut[j] / KPH
            v_vut_imp[b] = v_rel[b] + res.traces[b, 0, j, 1] / KPH
        else:
            red[b] = cell.vut_speed_kph - np.nanmin(v_vut) / KPH
        ttc_f[b] = _ttc_at(res, b, times[b, 0], half)
        ttc_b[b] = _ttc_at(res, b, times[b, 1], half)
        th = np.nonzero(res.traces[b, 1, :, 12] >= 0.5)[0]
        if th.size:
            recv[b] = res.time_s[th[0]]
    # CCRb's rule is the brake onset: the constant-speed TTC there is no criterion (null)
    ttc_w = (_ttc_at(res, 0, t_warn, half) if t_warn is not None and cell.test != "CCRb"
             else float("nan"))  # fmt: skip
    return {
        "coll": coll, "v_rel": v_rel, "v_vut": v_vut_imp, "red": red, "t_fcw": times[:, 0],
        "t_brake": times[:, 1], "ttc_f": ttc_f, "ttc_b": ttc_b, "recv": recv, "ttc_w": ttc_w,
    }  # fmt: skip


def _med(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def _row(cell: TestCell, system: System, rule: DangerRule | None, phases: list[dict],
         t_warn: list[float | None]) -> dict[str, Any]:  # fmt: skip
    from v2xsafety.experiments.summary import clopper_pearson

    means = [float(p["v_rel"].mean()) for p in phases]
    w = int(np.argmax(means))  # the worst phase (first of equals)
    p = phases[w]
    runs = p["coll"].size
    n_all = int(sum(q["coll"].size for q in phases))  # a never-warned phase has 1 run
    k = int(sum(int((~q["coll"]).sum()) for q in phases))
    lo, hi = clopper_pearson(k, n_all)
    vut_imp = float(p["v_vut"].mean())
    graded = vut_imp if cell.graded_speed == "vut" else means[w]
    fcw = _med(p["ttc_f"])
    lead = _med(p["t_brake"] - p["t_fcw"])
    lim = cell.r152_limit_kph
    lead_ok = None
    if cell.warning_lead_s is not None and system.aeb and not system.warned:
        leads = [q["t_brake"] - q["t_fcw"] for q in phases]
        lead_ok = bool(all(np.all(np.isfinite(x) & (x >= cell.warning_lead_s - 1e-9))
                           for x in leads))  # fmt: skip
    impact_ok = None if lim is None else bool(
        max(q["v_rel"].max() for q in phases) <= lim + 1e-9)  # fmt: skip
    # R152 passes when the impact limit holds and the warning leads braking by 0.8 s; with
    # the V2X warning (braking starts at its reception) the lead rule is not assessed, so
    # neither is the pass: null (docs/outputs.md); without an AEB function there is no
    # FCW to lead: the impact limit alone
    if impact_ok is None or (lead_ok is None and system.warned):
        r152_pass = None
    else:
        r152_pass = impact_ok and (lead_ok is not False)
    return {
        "protocol": cell.protocol,
        "test": cell.test,
        "function": cell.function,
        "range": cell.test_range,
        "load": cell.load,
        "vut_mass_kg": None,  # filled by run_cell
        "vut_speed_kph": cell.vut_speed_kph,
        "target_speed_kph": cell.target_speed_kph,
        "headway_m": round(cell.headway_m, 3),
        "target_decel_mps2": cell.target_decel_mps2,
        "system": system.name,
        "v2x_rule": None if rule is None else rule.label("CCRs"),
        "danger_rule": None if rule is None else rule.label(cell.test),
        "danger_threshold": None if rule is None or cell.test == "CCRb" else rule.threshold,
        "runs": runs,
        "phases": len(phases),
        "avoided": bool(k == n_all),
        "p_avoid": k / n_all,
        "p_avoid_ci95": [lo, hi],
        "impact_speed_kph": means[w],
        "impact_speed_best_kph": min(means),
        "impact_speed_max_kph": float(max(q["v_rel"].max() for q in phases)),
        "vut_impact_speed_kph": vut_imp,
        "graded_speed": cell.graded_speed,
        "graded_impact_kph": graded,
        "speed_reduction_kph": float(np.median(p["red"])),
        "warning_sent_s": t_warn[w],
        "warning_received_s": _med(p["recv"]),
        "ttc_at_warning_s": _med([p["ttc_w"]]),
        "ttc_at_fcw_s": fcw,
        "ttc_at_brake_s": _med(p["ttc_b"]),
        "fcw_lead_s": lead,
        "fcw_hmi_ok": None if cell.fcw_hmi_ttc_s is None or not system.aeb
        else bool(fcw is not None and fcw > cell.fcw_hmi_ttc_s),
        "colour": None,
        "points": None,
        "max_points": None,
        "r152_limit_kph": lim,
        "r152_impact_ok": impact_ok,
        "r152_pass": r152_pass,
        "r152_lead_ok": lead_ok,
        "source": cell.source,
    }  # fmt: skip


def phase_offsets(period_s: float, n: int) -> list[float]:
    """``n`` sensor phase offsets spread over one period [s]: ``k period / n``."""
    return [k * period_s / n for k in range(n)]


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
        rules = [DangerRule("ttc", aeb.fcw_ttc_s if aeb.fcw_ttc_s > 0 else 2.6)]
    offsets = phase_offsets(aeb.sensor_period_s, max(int(n_phases), 1))
    masses = base.vehicle.values_of("mass_kg")
    m_vut = float(masses[min(1, len(masses) - 1)]) + cell.added_mass_kg
    cache: dict[tuple, tuple] = {}

    def plain(s: System, ph: float):
        key = (s.aeb, s.driver, ph)
        if key not in cache:
            sc = cell_scenario(cell, s.without_warning() if s.warned else s, base, seed,
                               phase_s=ph)  # fmt: skip
            cache[key] = (sc, _simulate(sc, 1))
        return cache[key]

    rows: list[dict] = []
    for s in systems:
        for rule in rules if s.warned else [None]:
            phases, sent = [], []
            for ph in offsets:
                sc0, res0 = plain(s, ph)
                if rule is None:
                    phases.append(_phase_result(cell, sc0, res0, None))
                    sent.append(None)
                    continue
                half = 0.5 * sum(sc0.vehicle_sections(i).vehicle.length_m for i in (0, 1))
                t0 = danger_time(res0, half, rule, cell.test)
                t_w = None if t0 is None else t0 + rule.latency_s
                if t_w is None or t_w >= sc0.sim.horizon_s - sc0.controller.sample_time_s:
                    phases.append(_phase_result(cell, sc0, res0, None))  # never warned
                    sent.append(None)
                    continue
                sc = cell_scenario(cell, s, base, seed, warning_time_s=t_w, phase_s=ph)
                runs = n_runs if s.random else 1
                phases.append(_phase_result(cell, sc, _simulate(sc, runs), t_w))
                sent.append(t_w)
            row = _row(cell, s, rule, phases, sent)
            row["vut_mass_kg"] = m_vut
            rows.append(row)
    return rows[0] if isinstance(system, System) and len(rows) == 1 else rows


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
        :func:`v2xsafety.experiments.ncap_scoring.score_rows`, with the ``totals`` per
        test group and protocol.
    """
    from v2xsafety.experiments.ncap_scoring import score_rows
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
        rules = [DangerRule("ttc", aeb.fcw_ttc_s if aeb.fcw_ttc_s > 0 else 2.6)]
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
    notes = [
        "AEB cells: the function alone, no driver; FCW cells: the FCW and the brake robot "
        f"({cells[0].robot_reaction_s:g} s, {cells[0].robot_decel_mps2:g} m/s^2)"
        if cells
        else "no cells",
        f"results: the worst of {n_phases} sensor sampling phase(s); impact speeds relative "
        "(VUT - target) at first contact unless the protocol grades the VUT's own speed",
        "V2X warning: sent when the road side's rule is met (CCRb: the target's brake "
        "onset), plus its detection latency; see danger_rule and warning_sent_s",
        f"lateral position does not enter this longitudinal model: the 100 % {term} cells only",
        f"scoring: {scoring}",
    ]
    if proto == "r152" and any(s.warned for s in syst):
        notes.append(
            "R152 V2X rows: the 0.8 s warning-lead rule (para. 5.2.1.1) is not assessed "
            "(the warned AEB brakes at the warning's reception): r152_lead_ok and r152_pass "
            "are null there; r152_impact_ok gives the impact limit alone"
        )
    labels = [r.label("CCRs") for r in rules]
    onboard = [r.label("CCRs") for r in rules
               if r.kind == "ttc" and abs(r.threshold - aeb.fcw_ttc_s) < 1e-12]  # fmt: skip
    display = onboard[0] if onboard else (labels[0] if labels else None)
    return NcapResult(proto, rows, [s.name for s in syst], n_runs, notes, totals, scoring,
                      labels, n_phases, display)  # fmt: skip


def _cell_label(r: dict) -> str:
    load = f" {r['load']}" if r.get("load") else ""
    role = " FCW" if r.get("function") == "FCW" else ""
    if r["test"] == "CCRb":
        return (f"{r['vut_speed_kph']:g} km/h {r['headway_m']:g} m "
                f"-{r['target_decel_mps2']:g}{role}")  # fmt: skip
    return f"{r['vut_speed_kph']:g}/{r['target_speed_kph']:g} km/h{role}{load}"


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
    r152 = result.protocol == "r152"
    for test, rows in by_test.items():
        what = "the VUT's own" if rows[0]["graded_speed"] == "vut" else "relative"
        out.append(
            f"{result.protocol} {test}: impact speed [km/h], {what} ('ok' = avoided"
            + (", P(avoid) when random" if result.n_runs > 1 else "")
            + "; letter = colour band)"
        )
        head = f"  {'cell':<30}" + "".join(f"{s:>14}" for s in result.systems)
        if r152:
            head += f"{'limit':>8}"
        out.append(head)
        cells: dict[str, dict[str, dict]] = {}
        for r in rows:
            cells.setdefault(_cell_label(r), {})[r["system"]] = r
        for label, per in cells.items():
            line = f"  {label:<30}"
            for s in result.systems:
                r = per.get(s)
                if r is None:
                    txt = "-"
                elif r["avoided"]:
                    txt = "ok"
                else:
                    txt = f"{r['graded_impact_kph']:.1f}"
                    if r["runs"] > 1 and 0 < r["p_avoid"] < 1:
                        txt += f" p={r['p_avoid']:.2f}"
                    if r.get("colour"):
                        txt += f" {r['colour'][0].upper()}"
                line += f"{txt:>14}"
            if r152:
                first = next(iter(per.values()))
                lim = first["r152_limit_kph"]
                line += f"{'-' if lim is None else f'{lim:g}':>8}"
            out.append(line)
        out.append("")
    if result.totals:
        warned = any(r["v2x_rule"] is not None for r in result.rows)
        out.append(f"score per test group ({result.scoring})"
                   + (f"; V2X rows: {rule}" if warned and rule else ""))  # fmt: skip
        tests = list(dict.fromkeys(t["test"] for t in result.totals))
        out.append(f"  {'system':<16}" + "".join(f"{t:>16}" for t in tests))
        for s in result.systems:
            line = f"  {s:<16}"
            for t in tests:
                hit = [x for x in result.totals if x["system"] == s and x["test"] == t
                       and x["v2x_rule"] in (None, rule)]  # fmt: skip
                txt = "-" if not hit else f"{hit[0]['points']:.3g}/{hit[0]['max_points']:.3g}"
                line += f"{txt:>16}"
            out.append(line)
        out.append("")
    if r152:
        bad = [r for r in result.rows if r["r152_lead_ok"] is False]
        out.append(
            "R152 warning lead >= 0.8 s: "
            + ("held in every AEB row" if not bad else f"violated in {len(bad)} rows")
        )

    out.extend(f"note: {n}" for n in result.notes)
    return "\n".join(out)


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
                if not pairs:
                    continue
                thr = pairs[0][0]["danger_threshold"]
                out.append({
                    "system": s, "base": b, "v2x_rule": rule, "danger_rule":
                    pairs[0][0]["danger_rule"], "threshold": thr,
                    "test": test, "cells": len(pairs),
                    "benefit_kph": float(np.mean([o["graded_impact_kph"] - w["graded_impact_kph"]
                                                  for w, o in pairs])),
                    "avoided": sum(w["avoided"] for w, _ in pairs),
                    "avoided_base": sum(o["avoided"] for _, o in pairs),
                    "points": sum(w["points"] or 0.0 for w, _ in pairs),
                    "points_base": sum(o["points"] or 0.0 for _, o in pairs),
                })  # fmt: skip
    return out


def format_sweep(result: NcapResult) -> str:
    """The V2X benefit as a function of the danger threshold, as a table."""
    tab = sweep_table(result)
    if not tab:
        return ""
    lines = [
        "V2X benefit against the danger threshold (mean graded impact speed removed by the "
        "warning [km/h]; cells avoided with/without; cell points with/without)",
        f"  {'system':<14}{'test':<6}{'rule':<22}{'benefit':>9}{'avoided':>10}{'points':>14}",
    ]
    for t in tab:
        lines.append(
            f"  {t['system']:<14}{t['test']:<6}{t['danger_rule']:<22}{t['benefit_kph']:>9.2f}"
            f"{t['avoided']:>5}/{t['avoided_base']:<4}"
            f"{t['points']:>7.2f}/{t['points_base']:<6.2f}"
        )
    return "\n".join(lines)


def export_xosc(cell: TestCell, path: str | Path, base=None) -> Path:
    """Write one cell as an OpenSCENARIO 1.x file (needs the ``openscenario`` extra).

    Two vehicles on a straight road (no road file: positions are world coordinates along
    x).  Each entity's reference point is its rear axle (OpenSCENARIO practice): the
    bounding box centre (the body centre, where the engine puts the CG) sits
    ``wheelbase_m - cg_to_front_axle_m`` ahead of it, the front axle ``wheelbase_m``
    ahead; wheel diameter ``2 wheel_radius_m``; all from each vehicle's ``[vehicle]``.
    The VUT's rear axle is at x = 0 and its front bumper ``headway_m`` behind the
    target's rear bumper.  A braking target gets one event at t = 0: a speed profile
    action (``followingMode = "position"``) through the speeds the engine's target runs
    (:func:`target_profile`: the deceleration reached within 1 s, followed through
    2 km/h to standstill), not a step to ``target_decel_mps2``.  The VUT's own systems
    are not in the file (OpenSCENARIO describes the test, not the function).  The run stops at the
    horizon of :func:`cell_scenario`.  The FileHeader date is fixed (:data:`XOSC_DATE`)
    so that reruns are byte-identical.

    Raises
    ------
    InputError
        scenariogeneration is not installed.
    """
    try:
        from scenariogeneration import xosc
    except ImportError:
        raise InputError(
            "--export-xosc needs the scenariogeneration package: pip install "
            "'v2xsafety[openscenario]'"
        ) from None
    sc = cell_scenario(cell, System("NC", False, "NC"), base)
    vehs = [sc.vehicle_sections(i).vehicle for i in (0, 1)]
    x_cg_tgt = sc.cg_gaps_m()[0]

    def rear_offset(v) -> float:  # CG (body centre) ahead of the rear axle [m]
        return v.wheelbase_m - v.cg_to_front_axle_m

    def vehicle(name: str, v):
        bb = xosc.BoundingBox(1.8, v.length_m, 1.5, rear_offset(v), 0.0, 0.75)
        dia, z = 2.0 * v.wheel_radius_m, v.wheel_radius_m
        fa = xosc.Axle(0.5, dia, 1.6, v.wheelbase_m, z)
        ra = xosc.Axle(0.0, dia, 1.6, 0.0, z)
        return xosc.Vehicle(name, xosc.VehicleCategory.car, bb, fa, ra, 70.0, 10.0, 12.0)

    entities = xosc.Entities()
    entities.add_scenario_object("VUT", vehicle("vut", vehs[1]))
    entities.add_scenario_object("Target", vehicle("target", vehs[0]))
    init = xosc.Init()
    step = xosc.TransitionDynamics(xosc.DynamicsShapes.step, xosc.DynamicsDimension.time, 0.0)
    x_vut = 0.0  # the VUT's rear axle
    x_tgt = x_vut + rear_offset(vehs[1]) + x_cg_tgt - rear_offset(vehs[0])
    for name, x, v in (("VUT", x_vut, cell.vut_speed_kph), ("Target", x_tgt,
                                                            cell.target_speed_kph)):  # fmt: skip
        init.add_init_action(name, xosc.TeleportAction(xosc.WorldPosition(x, 0.0, 0.0, 0.0)))
        init.add_init_action(name, xosc.AbsoluteSpeedAction(v * KPH, step))
    start = xosc.ValueTrigger(
        "start", 0.0, xosc.ConditionEdge.none,
        xosc.SimulationTimeCondition(0.0, xosc.Rule.greaterThan),
    )  # fmt: skip
    stop = xosc.ValueTrigger(
        "stop", 0.0, xosc.ConditionEdge.rising,
        xosc.SimulationTimeCondition(sc.sim.horizon_s, xosc.Rule.greaterThan), "stop",
    )  # fmt: skip
    sb = xosc.StoryBoard(init, stop)
    if cell.kind == "braking":
        times, speeds = target_profile(cell, base)
        brake = xosc.Event("target_brakes", xosc.Priority.override)
        brake.add_trigger(start)
        brake.add_action(
            "brake",
            xosc.SpeedProfileAction(
                [float(v) for v in speeds], xosc.FollowingMode.position,
                [float(x) for x in times],
            ),
        )  # fmt: skip
        man = xosc.Maneuver("target_maneuver")
        man.add_event(brake)
        sb.add_maneuver(man, "Target")
    name = f"{cell.protocol}_{cell.test}_{cell.vut_speed_kph:g}_{cell.target_speed_kph:g}"
    if cell.kind == "braking":
        name += f"_{cell.headway_m:g}m_{cell.target_decel_mps2:g}"
    if cell.load:
        name += f"_{cell.load}"
    scen = xosc.Scenario(
        name, "v2xsafety", xosc.ParameterDeclarations(), entities, sb,
        xosc.RoadNetwork(), xosc.Catalog(), creation_date=XOSC_DATE,
    )  # fmt: skip
    out = Path(path)
    scen.write_xml(str(out))
    return out


#: time step of the exported CCRb target profile [s]
PROFILE_STEP_S = 0.1


def target_profile(cell: TestCell, base=None) -> tuple[np.ndarray, np.ndarray]:
    """The braking target's speed profile as the engine runs it, for the export.

    The target of a CCRb cell does not react to the VUT, so its speed trace is that of
    the cell under ``NC`` with the VUT 1 km behind (no contact disturbs it): one run of
    :func:`cell_scenario`, sampled every
    :data:`PROFILE_STEP_S` from t = 0 until it stands (the brake pressure lag reaches the
    deceleration within ``decel_rise_s`` = 1 s, then it follows the profile through
    ``profile_end_kph`` = 2 km/h to standstill, as the engine does).  Returns the
    duration of each segment [s] (OpenSCENARIO ``SpeedProfileEntry`` ``time``: from the
    previous entry) and the speed at its end [m/s], the last one 0; deterministic, so
    the export stays byte-identical.
    """
    sc = cell_scenario(replace(cell, headway_m=1000.0), System("NC", False, "NC"), base)
    res = _simulate(sc, 1)
    t, v = res.time_s, res.traces[0, 0, :, 1]
    stop = np.nonzero(v <= 1e-6)[0]
    t_end = float(t[stop[0]]) if stop.size else float(t[-1])
    grid = np.arange(PROFILE_STEP_S, t_end - 1e-9, PROFILE_STEP_S)
    speeds = np.append(np.interp(grid, t, v), 0.0)
    knots = np.append(grid, t_end)
    durations = np.diff(np.concatenate([[0.0], knots]))
    return np.round(durations, 6), np.round(speeds, 6)


def xosc_name(cell: TestCell) -> str:
    """File name of a cell's OpenSCENARIO export (decimal points written as ``p``)."""

    def num(x: float) -> str:
        return f"{x:g}".replace(".", "p")

    tail = (
        f"_{num(cell.headway_m)}m_{num(cell.target_decel_mps2)}mps2"
        if cell.kind == "braking"
        else ""
    )
    if cell.load:
        tail += f"_{cell.load}"
    speeds = f"vut{num(cell.vut_speed_kph)}_tgt{num(cell.target_speed_kph)}"
    return f"{cell.protocol}_{cell.test}_{speeds}{tail}.xosc"
