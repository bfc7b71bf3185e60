"""OpenSCENARIO 1.x export of a cell (``v2xsafety ncap --export-xosc``), byte-identical reruns."""

from __future__ import annotations

import datetime
from dataclasses import replace
from pathlib import Path

import numpy as np

from v2xsafety.constants import KPH
from v2xsafety.errors import InputError
from v2xsafety.experiments.ncap.catalogue import TestCell
from v2xsafety.experiments.ncap.cell import cell_scenario
from v2xsafety.experiments.ncap.run import simulate
from v2xsafety.experiments.ncap.system import System

__all__ = ["XOSC_DATE", "PROFILE_STEP_S", "export_xosc", "target_profile", "xosc_name"]

#: fixed FileHeader date of every exported .xosc (byte-identical reruns; docs/outputs.md)
XOSC_DATE = datetime.datetime(2026, 1, 1, 0, 0, 0)
#: time step of the exported CCRb target profile [s]
PROFILE_STEP_S = 0.1


def _xosc():
    try:
        from scenariogeneration import xosc
    except ImportError:
        raise InputError(
            "--export-xosc needs the scenariogeneration package: pip install "
            "'v2xsafety[openscenario]'"
        ) from None
    return xosc


def _rear_offset(v) -> float:
    """The CG (body centre) ahead of the rear axle [m]."""
    return v.wheelbase_m - v.cg_to_front_axle_m


def _vehicle(xosc, name: str, v):
    """An OpenSCENARIO vehicle from a ``[vehicle]`` section (reference point: rear axle)."""
    bb = xosc.BoundingBox(1.8, v.length_m, 1.5, _rear_offset(v), 0.0, 0.75)
    dia, z = 2.0 * v.wheel_radius_m, v.wheel_radius_m
    fa = xosc.Axle(0.5, dia, 1.6, v.wheelbase_m, z)
    ra = xosc.Axle(0.0, dia, 1.6, 0.0, z)
    return xosc.Vehicle(name, xosc.VehicleCategory.car, bb, fa, ra, 70.0, 10.0, 12.0)


def _init(xosc, cell: TestCell, vehs, x_cg_tgt: float):
    """Both vehicles' start positions and speeds; the VUT's rear axle at x = 0."""
    init = xosc.Init()
    step = xosc.TransitionDynamics(xosc.DynamicsShapes.step, xosc.DynamicsDimension.time, 0.0)
    x_vut = 0.0  # the VUT's rear axle
    x_tgt = x_vut + _rear_offset(vehs[1]) + x_cg_tgt - _rear_offset(vehs[0])
    for name, x, v in (("VUT", x_vut, cell.vut_speed_kph), ("Target", x_tgt,
                                                            cell.target_speed_kph)):  # fmt: skip
        init.add_init_action(name, xosc.TeleportAction(xosc.WorldPosition(x, 0.0, 0.0, 0.0)))
        init.add_init_action(name, xosc.AbsoluteSpeedAction(v * KPH, step))
    return init


def _target_maneuver(xosc, cell: TestCell, base):
    """The braking target's one event at t = 0: the speed profile the engine runs."""
    start = xosc.ValueTrigger(
        "start", 0.0, xosc.ConditionEdge.none,
        xosc.SimulationTimeCondition(0.0, xosc.Rule.greaterThan),
    )  # fmt: skip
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
    return man


def _scenario_name(cell: TestCell) -> str:
    name = f"{cell.protocol}_{cell.test}_{cell.vut_speed_kph:g}_{cell.target_speed_kph:g}"
    if cell.kind == "braking":
        name += f"_{cell.headway_m:g}m_{cell.target_decel_mps2:g}"
    if cell.load:
        name += f"_{cell.load}"
    return name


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
    xosc = _xosc()
    sc = cell_scenario(cell, System("NC", False, "NC"), base)
    vehs = [sc.vehicle_sections(i).vehicle for i in (0, 1)]
    entities = xosc.Entities()
    entities.add_scenario_object("VUT", _vehicle(xosc, "vut", vehs[1]))
    entities.add_scenario_object("Target", _vehicle(xosc, "target", vehs[0]))
    init = _init(xosc, cell, vehs, sc.cg_gaps_m()[0])
    stop = xosc.ValueTrigger(
        "stop", 0.0, xosc.ConditionEdge.rising,
        xosc.SimulationTimeCondition(sc.sim.horizon_s, xosc.Rule.greaterThan), "stop",
    )  # fmt: skip
    sb = xosc.StoryBoard(init, stop)
    if cell.kind == "braking":
        sb.add_maneuver(_target_maneuver(xosc, cell, base), "Target")
    scen = xosc.Scenario(
        _scenario_name(cell), "v2xsafety", xosc.ParameterDeclarations(), entities, sb,
        xosc.RoadNetwork(), xosc.Catalog(), creation_date=XOSC_DATE,
    )  # fmt: skip
    out = Path(path)
    scen.write_xml(str(out))
    return out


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
    res = simulate(sc, 1)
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
