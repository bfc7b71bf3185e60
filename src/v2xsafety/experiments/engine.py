"""The scenario engine: a platoon braking for a danger, on the batched vehicle kernels.

One scenario is a string of N vehicles; vehicle 0 (the lead) faces the danger
and brakes with its own ADAS; each follower learns of the danger when the
warning reaches it (after the delay of the scheme, :mod:`v2xsafety.comm`) and
from then on follows the consensus law with the event-triggered add-on
(eq. (4)), whose output is the *requested* acceleration fed to the vehicle's
low-level controller, brakes, ABS and tyres (:mod:`v2xsafety.vehicle`).  The
time loop is one numba kernel over a batch of independent scenarios (parallel
over scenarios; no cross-scenario reductions, so results do not depend on batch
size or thread count).

Semantics (docs/assumptions.md, "Controller and scenario"):

* errors against the leader-defined desired trajectory, eq. (1):
  ``p^i = x_i - x_0 + i d + h (v_1 + ... + v_i)`` and ``v^i = v_i - v_0`` (``d`` the
  standstill spacing, ``h`` the optional time headway, 0 by default,
  centre of gravity to centre of gravity), so ``p^0 = v^0 = 0``;
* before the danger the followers are under eq. (1) with theta = 0 against the
  cruising lead; from the danger until it is informed (controller step
  ``k_danger + r``, r = ceil(delay / T_s)) a follower holds its speed (requested
  acceleration 0): it does not know of the danger yet;
* from the warning on, the follower is under eq. (4) with ``theta^i = 1`` if the
  scheme delivers a warning (V2I, SV2I) and ``theta^i = 0`` under NC, where only
  the predecessor's brake status is seen (Sec. 3.1: no add-on);
* the controller is sampled every ``T_s`` and its output held (zero-order hold);
* once an informed vehicle stands still it holds its brakes (the trigger has
  done its work, Sec. 2.2: "until the vehicle is at complete standstill");
* there are no contact forces: after a collision the bodies pass through each
  other, as the paper's crossing position trajectories do.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from v2xsafety.control.consensus import consensus_input
from v2xsafety.rng import STREAM_NOISE, key, normal
from v2xsafety.vehicle import kernels as vk

__all__ = [
    "METRICS",
    "KERNEL_METRICS",
    "DERIVED_METRICS",
    "TRACE_CHANNELS",
    "init_rows",
    "run_kernel",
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
)
M_DELAY, M_COLL, M_TCOLL, M_VIMP, M_MINGAP, M_FINGAP = 0, 1, 2, 3, 4, 5
M_SLIPF, M_SLIPR, M_DECEL, M_REQ, M_ABS, M_SDIST, M_TSTOP, M_TBRAKE = 6, 7, 8, 9, 10, 11, 12, 13
M_TCROSS = 14
NM = len(KERNEL_METRICS)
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
)
NCH = len(TRACE_CHANNELS)

_STOP_SPEED = 1e-3  # [m/s] below this an informed vehicle counts as standing still
# [m/s] slip maxima count only above this speed: near standstill the slip ratio is
# ill-defined and the ABS lets the wheels lock below its cut-off speed by design
SLIP_MIN_SPEED = 1.0


@njit(cache=True)
def init_rows(state, v0, x0, vp):
    """Every row r rolling freely at speed ``v0[r]`` [m/s] from position ``x0[r]`` [m].

    ``vp`` holds one parameter row shared by every vehicle (identical vehicles).
    """
    for r in range(state.shape[0]):
        vk.init_state_row(state, r, v0[r], vp, 0)
        state[r, vk.S_X] = x0[r]


@njit(cache=True)
def _write_trace(trace, b, j, state, r0, n, u_ctrl, theta):
    for i in range(n):
        r = r0 + i
        trace[b, i, j, 0] = state[r, vk.S_X]
        trace[b, i, j, 1] = state[r, vk.S_V]
        trace[b, i, j, 2] = state[r, vk.S_A]
        trace[b, i, j, 3] = u_ctrl[i] if u_ctrl[i] != vk.FULL_BRAKE_MPS2 else np.nan
        trace[b, i, j, 4] = state[r, vk.S_KAPPA_F]
        trace[b, i, j, 5] = state[r, vk.S_KAPPA_R]
        trace[b, i, j, 6] = state[r, vk.S_OMEGA_F]
        trace[b, i, j, 7] = state[r, vk.S_OMEGA_R]
        trace[b, i, j, 8] = state[r, vk.S_TB_F]
        trace[b, i, j, 9] = state[r, vk.S_TB_R]
        trace[b, i, j, 10] = state[r, vk.S_ABS_F]
        trace[b, i, j, 11] = state[r, vk.S_ABS_R]
        trace[b, i, j, 12] = theta[i]


@njit(cache=True)
def _simulate_one(
    b,
    state,
    vp,
    inform_k,
    addon_k,
    W,
    gains,
    spacing,
    lead_decel,
    danger_k,
    length,
    dt,
    substeps,
    n_ctrl,
    noise_std,
    seed,
    scen_id,
    trace_every,
    trace,
    do_trace,
    out,
):
    n = W.shape[0]
    r0 = b * n
    ts = dt * substeps
    p = np.zeros(n)
    v = np.zeros(n)
    a_req = np.zeros(n)
    u_ctrl = np.zeros(n)
    theta = np.zeros(n)
    engaged = np.zeros(n, dtype=np.bool_)
    stopped = np.zeros(n, dtype=np.bool_)
    x_brake = np.zeros(n)
    keys = np.zeros(n, dtype=np.uint64)
    for i in range(n):
        keys[i] = key(seed, scen_id, i, STREAM_NOISE)
        out[b, i, M_DELAY] = np.nan  # filled in by the Python shell
        out[b, i, M_COLL] = 0.0
        out[b, i, M_TCOLL] = np.nan
        out[b, i, M_VIMP] = np.nan
        out[b, i, M_MINGAP] = np.inf
        out[b, i, M_SLIPF] = 0.0
        out[b, i, M_SLIPR] = 0.0
        out[b, i, M_DECEL] = 0.0
        out[b, i, M_REQ] = 0.0
        out[b, i, M_ABS] = 0.0
        out[b, i, M_SDIST] = np.nan
        out[b, i, M_TSTOP] = np.nan
        out[b, i, M_TBRAKE] = np.nan
        out[b, i, M_TCROSS] = np.nan
    cp, cv, cp0, cv0, dcp, dcv = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    step = 0
    if do_trace:
        _write_trace(trace, b, 0, state, r0, n, u_ctrl, theta)
    for k in range(n_ctrl):
        t = k * ts
        # --- controller, sampled every T_s (eq. (4)) ---
        x0 = state[r0, vk.S_X]
        v0 = state[r0, vk.S_V]
        hv = 0.0  # sum of h v_m over the vehicles ahead (time-headway part of the spacing)
        for i in range(n):
            if i > 0:
                hv += spacing[1] * state[r0 + i, vk.S_V]
            p[i] = state[r0 + i, vk.S_X] - x0 + i * spacing[0] + hv
            v[i] = state[r0 + i, vk.S_V] - v0
        for i in range(n):
            if k >= inform_k[i] and not engaged[i]:
                engaged[i] = True
                x_brake[i] = state[r0 + i, vk.S_X]
                out[b, i, M_TBRAKE] = t
            if engaged[i] and not stopped[i] and k >= addon_k[i]:
                theta[i] = 1.0  # the warning has arrived: eq. (3), until standstill
            if (
                engaged[i]
                and not stopped[i]
                and state[r0 + i, vk.S_V] < _STOP_SPEED
                and k > inform_k[i]
            ):
                stopped[i] = True
                theta[i] = 0.0
                out[b, i, M_SDIST] = state[r0 + i, vk.S_X] - x_brake[i]
                out[b, i, M_TSTOP] = t
            if stopped[i]:
                u_ctrl[i] = vk.FULL_BRAKE_MPS2
                a_req[i] = vk.FULL_BRAKE_MPS2
                continue
            if engaged[i]:
                if i == 0:
                    u = -lead_decel
                else:
                    u = consensus_input(i, p, v, W, theta[i], cp, cv, cp0, cv0, dcp, dcv)
            elif k < danger_k and i > 0:
                # before the danger the platoon is under consensus control (theta = 0)
                u = consensus_input(i, p, v, W, 0.0, cp, cv, cp0, cv0, dcp, dcv)
            else:
                # the lead cruising, or a follower not yet informed: hold the speed
                u_ctrl[i] = 0.0
                a_req[i] = 0.0
                continue
            u_ctrl[i] = u
            if -u > out[b, i, M_REQ]:
                out[b, i, M_REQ] = -u
            a_req[i] = u
            if noise_std > 0.0:
                a_req[i] += noise_std * normal(keys[i], k)
        # --- vehicle dynamics, every dt ---
        for _s in range(substeps):
            for i in range(n):
                vk.vehicle_step_row(state, r0 + i, a_req[i], vp, 0, dt)
            step += 1
            tt = step * dt
            for i in range(n):
                r = r0 + i
                if state[r, vk.S_V] >= SLIP_MIN_SPEED:
                    kf = abs(state[r, vk.S_KAPPA_F])
                    kr = abs(state[r, vk.S_KAPPA_R])
                    if kf > out[b, i, M_SLIPF]:
                        out[b, i, M_SLIPF] = kf
                    if kr > out[b, i, M_SLIPR]:
                        out[b, i, M_SLIPR] = kr
                if -state[r, vk.S_A] > out[b, i, M_DECEL]:
                    out[b, i, M_DECEL] = -state[r, vk.S_A]
                if state[r, vk.S_ABS_F] != 0.0 or state[r, vk.S_ABS_R] != 0.0:
                    out[b, i, M_ABS] += dt
                if i > 0:
                    gap = state[r - 1, vk.S_X] - state[r, vk.S_X] - length
                    if gap < out[b, i, M_MINGAP]:
                        out[b, i, M_MINGAP] = gap
                    if gap <= 0.0 and out[b, i, M_COLL] == 0.0:
                        out[b, i, M_COLL] = 1.0
                        out[b, i, M_TCOLL] = tt
                        out[b, i, M_VIMP] = state[r, vk.S_V] - state[r - 1, vk.S_V]
                    # the position trajectories cross (CG reaches the predecessor's CG)
                    if gap + length <= 0.0 and np.isnan(out[b, i, M_TCROSS]):
                        out[b, i, M_TCROSS] = tt
            if do_trace and step % trace_every == 0:
                j = step // trace_every
                if j < trace.shape[2]:
                    _write_trace(trace, b, j, state, r0, n, u_ctrl, theta)
        # every vehicle stands still holding its brakes: nothing changes any more
        all_stopped = True
        for i in range(n):
            all_stopped = all_stopped and stopped[i]
        if all_stopped:
            if do_trace:
                j0 = step // trace_every + 1
                for j in range(j0, trace.shape[2]):
                    _write_trace(trace, b, j, state, r0, n, u_ctrl, theta)
            break
    for i in range(1, n):
        out[b, i, M_FINGAP] = state[r0 + i - 1, vk.S_X] - state[r0 + i, vk.S_X] - length
    out[b, 0, M_MINGAP] = np.nan
    out[b, 0, M_FINGAP] = np.nan


@njit(cache=True, parallel=True)
def _platoon_kernel(
    state,
    vp,
    inform_k,
    addon_k,
    W,
    gains,
    spacing,
    lead_decel,
    danger_k,
    length,
    dt,
    substeps,
    n_ctrl,
    noise_std,
    seed,
    scen_ids,
    trace_every,
    trace,
    n_trace,
    out,
):
    nb = inform_k.shape[0]
    for b in prange(nb):
        _simulate_one(
            b,
            state,
            vp,
            inform_k[b],
            addon_k[b],
            W,
            gains[b],
            spacing,
            lead_decel[b],
            danger_k[b],
            length,
            dt,
            substeps,
            n_ctrl,
            noise_std,
            seed,
            scen_ids[b],
            trace_every,
            trace,
            b < n_trace,
            out,
        )


def run_kernel(
    state: np.ndarray,
    vp: np.ndarray,
    inform_k: np.ndarray,
    addon_k: np.ndarray,
    W: np.ndarray,
    gains: np.ndarray,
    spacing: np.ndarray,
    lead_decel: np.ndarray,
    danger_k: np.ndarray,
    length: float,
    dt: float,
    substeps: int,
    n_ctrl: int,
    noise_std: float,
    seed: int,
    scen_ids: np.ndarray,
    trace_every: int,
    n_trace: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the batched platoon kernel (arrays in, arrays out); see :func:`simulate_platoon`.

    ``state`` (B*N, NS) holds one row per vehicle, scenario-major; ``vp`` (1, NP) the
    parameter row every (identical) vehicle shares; ``inform_k`` (B, N) the controller
    step at which each vehicle starts to act and ``addon_k`` (B, N) the step from which
    its add-on is on (theta = 1, the warning's reception; NEVER without one);
    ``spacing`` is (d, h): standstill spacing [m] and time headway [s], the desired gap
    to the predecessor being d + h v_i; ``gains`` (B, 6) holds each run's SI gains
    (cp, cv, cp0, cv0, delta_cp, delta_cv), so one batch can sweep the gains.
    Returns ``metrics`` (B, N, len(KERNEL_METRICS)) and ``trace`` (n_trace, N, samples, NCH).
    """
    nb, n = inform_k.shape
    n_samples = (n_ctrl * substeps) // trace_every + 1
    trace = np.full((max(n_trace, 1), n, n_samples if n_trace > 0 else 1, NCH), np.nan)
    out = np.zeros((nb, n, NM))
    _platoon_kernel(
        state,
        vp,
        np.ascontiguousarray(inform_k, dtype=np.int64),
        np.ascontiguousarray(addon_k, dtype=np.int64),
        W,
        gains,
        np.ascontiguousarray(spacing, dtype=np.float64),
        lead_decel,
        np.ascontiguousarray(danger_k, dtype=np.int64),
        float(length),
        float(dt),
        int(substeps),
        int(n_ctrl),
        float(noise_std),
        np.uint64(seed),
        scen_ids,
        int(trace_every),
        trace,
        int(n_trace),
        out,
    )
    return out, trace
