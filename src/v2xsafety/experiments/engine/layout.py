"""The engine's columns: the per-vehicle metrics, the trace channels and the configuration
row, with their column indices (``M_*``, ``C_*``), and the engine's thresholds.

These are the engine's whole interface to its Python shell
(:mod:`v2xsafety.experiments.platoon`): every array the kernel reads or writes is laid
out by the tuples here.
"""

from __future__ import annotations

__all__ = [
    "METRICS",
    "KERNEL_METRICS",
    "DERIVED_METRICS",
    "TRACE_CHANNELS",
    "CFG",
    "NM",
    "NCH",
    "NCFG",
    "SLIP_MIN_SPEED",
]

# Per-vehicle metrics the kernel computes, in this column order (followers are measured
# against their predecessor).
KERNEL_METRICS = (
    "warning_delay_s",
    "collision",
    "collision_time_s",
    "impact_speed_mps",
    "min_gap_m",
    "final_gap_m",
    "max_slip_front",
    "max_slip_rear",
    "max_decel_mps2",
    "max_requested_decel_mps2",
    "abs_active_s",
    "stopping_distance_m",
    "stop_time_s",
    "braking_start_s",
    "crossing_time_s",
    "stopped",
    "impacts",
    "max_impact_delta_v_mps",
)
M_DELAY, M_COLL, M_TCOLL, M_VIMP, M_MINGAP, M_FINGAP = 0, 1, 2, 3, 4, 5
M_SLIPF, M_SLIPR, M_DECEL, M_REQ, M_ABS, M_SDIST, M_TSTOP, M_TBRAKE = 6, 7, 8, 9, 10, 11, 12, 13
M_TCROSS = 14
M_STOPPED = 15  # 1.0 if the vehicle stands still (speed below _STOP_SPEED) at the end
# (stop_time_s and stopping_distance_m: its last standstill after it was informed, NaN when
# it moves at the end: finite stop_time_s implies stopped = 1)
M_NIMP = 16  # impacts the vehicle took part in (vehicle.contact, eq. (C.2))
M_DVIMP = 17  # largest speed change of the vehicle in an impact [m/s]
NM = len(KERNEL_METRICS)
#: The kernel's per-step accumulators, planes of one (NACC, N, BS) array: the metric
#: column each one ends in (A_* the planes).
ACC_COLS = (M_COLL, M_TCOLL, M_VIMP, M_MINGAP, M_SLIPF, M_SLIPR, M_DECEL, M_ABS, M_TCROSS)
A_COLL, A_TCOLL, A_VIMP, A_MINGAP, A_SLIPF, A_SLIPR, A_DECEL, A_ABS, A_TCROSS = range(9)
#: each accumulator's start value (no contact yet, no crossing, no gap seen, ...)
ACC_START = (0.0, float("nan"), float("nan"), float("inf"), 0.0, 0.0, 0.0, 0.0, float("nan"))
NACC = len(ACC_COLS)
#: Metrics derived after the kernel from its columns: the least lateral reserve of each axle,
#: eq. (1.13) at the peak braking slip (v2xsafety.vehicle.combined_slip).
DERIVED_METRICS = ("lateral_reserve_front", "lateral_reserve_rear")
#: Every per-vehicle metric of a platoon run, in output column order.
METRICS = KERNEL_METRICS + DERIVED_METRICS

TRACE_CHANNELS = (
    "position_m",
    "speed_mps",
    "accel_mps2",
    "requested_accel_mps2",
    "slip_front",
    "slip_rear",
    "omega_front_radps",
    "omega_rear_radps",
    "brake_torque_front_nm",
    "brake_torque_rear_nm",
    "abs_front",
    "abs_rear",
    "theta",
    "full_braking",
    "fz_front_n",
    "fz_rear_n",
    "pitch_rad",
)
#: ``requested_accel_mps2`` is the law's request [m/s^2], NaN (null in files) exactly where
#: ``full_braking`` is true: a request at or below ``FULL_BRAKE_MPS2`` asks for whatever the
#: brakes, ABS and tyres give, which is no number (the trace's ``accel_mps2`` is what it gave).
NCH = len(TRACE_CHANNELS)

_STOP_SPEED = 1e-3  # [m/s] below this a vehicle counts as standing still
_PENDING_OVERLAP_M = 1e-9  # [m] an overlap beyond this is a contact still to resolve
# [m/s] slip maxima count only above this speed: near standstill the slip ratio is
# ill-defined and the ABS lets the wheels lock below its cut-off speed by design
SLIP_MIN_SPEED = 1.0


# The engine's configuration row (one per batch): SI values, integers stored as floats.
CFG = (
    "dt_s",  # integration step [s]
    "substeps",  # integration steps per controller sample
    "n_ctrl",  # controller steps of the horizon
    "noise_std_mps2",  # standard deviation of the acceleration noise [m/s^2]
    "trace_every",  # keep every n-th integration step in traces
    "standstill_spacing_m",  # d of the spacing policy, CG to CG [m]
    "time_headway_s",  # h of the spacing policy [s]
    "max_accel_mps2",  # controller.max_accel_mps2 [m/s^2] (informative: set in vp's rows)
    "brake_only_after_warning",  # 1: an informed follower never requests > 0
    "law_acts_before_informed",  # 1: sensor-based law, runs at every step
    "lead_kind",  # LEAD_STEP, LEAD_LINEAR or LEAD_SPEED
    "lead_gain_per_s",  # speed tracking gain of a speed profile [1/s]
    "lead_hold_after_s",  # profile time from which the lead may hold its brakes [s]
    "lead_from_start",  # 1: the lead's profile time counts from t = 0, else from the danger
    "contact",  # 1: vehicles collide (vehicle.contact, eq. (C.2)); 0: they pass through
    "restitution",  # coefficient of restitution e
    "impact_count_speed_mps",  # closing speed above which an impact is counted [m/s]
)
(C_DT, C_SUB, C_NCTRL, C_NOISE, C_EVERY, C_D, C_H, C_AMAX, C_BONLY, C_ALWAYS, C_LKIND,
 C_LGAIN, C_LHOLD, C_LSTART, C_CONTACT, C_REST, C_IMPV) = range(len(CFG))  # fmt: skip
NCFG = len(CFG)
