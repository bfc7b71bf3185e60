"""The two-vehicle scenario of one cell and system: the target, the VUT, its ``[aeb]``.

The cells are run as the protocols run them:

* an **AEB cell** runs the AEB function alone: no driver brakes (Euro NCAP AEB C2C
  v4.3.1 sec. 8.4.5, UN R152 paras. 6.4/6.5);
* an **FCW cell** runs the FCW with the protocol's brake robot: it brakes
  ``[protocol.fcw_robot] reaction_s`` after the warning at ``decel_mps2`` (``aeb.driver =
  "robot"``); a system without an FCW (``aeb.fcw_ttc_s = 0``) runs it as an AEB cell.
"""

from __future__ import annotations

import math
from typing import Any

from v2xsafety.constants import KPH
from v2xsafety.experiments.ncap.catalogue import TestCell
from v2xsafety.experiments.ncap.system import System

__all__ = ["aeb_section", "cell_scenario", "half_length"]


def aeb_section(sc, cell: TestCell, system: System, phase_s: float):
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


def _target(sc, cell: TestCell):
    """The target's lead profile and the cell's horizon before rounding [s]."""
    v_vut, v_tgt = cell.vut_speed_kph * KPH, cell.target_speed_kph * KPH
    if cell.kind == "braking":
        t_stop = v_tgt / cell.target_decel_mps2
        lead = sc.lead.replace(
            behaviour="phases", phase_durations_s=(t_stop + 1.0,),
            phase_accels_mps2=(-cell.target_decel_mps2,), time_origin="start",
        )  # fmt: skip
        closing_end = t_stop + (cell.headway_m + v_vut * t_stop) / max(v_vut, 1.0)
        return lead, 4.0 + closing_end
    lead = sc.lead.replace(
        behaviour="phases", phase_durations_s=(1.0,), phase_accels_mps2=(0.0,),
        time_origin="start",
    )  # fmt: skip
    return lead, cell.headway_m / ((v_vut - v_tgt) or 1.0) + 2.0 + v_vut / 4.0


def _vut_vehicle(vehicle, cell: TestCell):
    """``[vehicle]`` with the VUT's (vehicle 1's) mass raised by ``cell.added_mass_kg``."""
    if not cell.added_mass_kg:
        return vehicle
    masses = vehicle.values_of("mass_kg")
    m = [float(masses[min(i, len(masses) - 1)]) for i in (0, 1)]
    return vehicle.replace(mass_kg=(m[0], m[1] + cell.added_mass_kg))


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
    :func:`aeb_section` sets it and its mass raised by ``cell.added_mass_kg``.  The
    warning is sent at ``warning_time_s`` (the scripted danger; the target's profile runs
    from the start, ``lead.time_origin = "start"``).
    """
    from v2xsafety.scenario import load_scenario
    from v2xsafety.scenario.schema import PlatoonParams

    sc = base if base is not None else load_scenario(None)
    lead, horizon = _target(sc, cell)
    horizon = float(min(max(horizon, 5.0), 60.0))
    aeb = aeb_section(sc, cell, system, phase_s)
    ts = sc.controller.sample_time_s
    horizon_s = math.ceil(horizon / ts) * ts
    t_warn = float(warning_time_s) if system.warned else 0.0
    return sc.replace(
        platoon=PlatoonParams(
            initial_speeds_kph=(cell.target_speed_kph, cell.vut_speed_kph),
            initial_gaps_m=(cell.headway_m,),
            initial_gap_reference="bumper",
        ),
        vehicle=_vut_vehicle(sc.vehicle, cell),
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


def half_length(sc) -> float:
    """Half the target's and the VUT's summed lengths [m]: CG distance minus bumper gap."""
    return 0.5 * sum(sc.vehicle_sections(i).vehicle.length_m for i in (0, 1))
