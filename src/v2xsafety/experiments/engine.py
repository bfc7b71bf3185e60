"""The scenario engine: the time loop of a platoon braking for a danger.

This file is the engine's stepping, and only that.  The parts it steps are elsewhere,
one obvious file each: the control law (:mod:`v2xsafety.control.laws`: ``consensus``,
``acc``, ``cacc`` or a user's), the lead's behaviour (:mod:`v2xsafety.scenario.lead`),
the warning's delivery (:mod:`v2xsafety.comm`, drawn before the loop into the steps at
which each follower is informed and warned) and the vehicles
(:mod:`v2xsafety.vehicle.kernels`, one packed parameter row per distinct vehicle).

One scenario is a string of N vehicles; vehicle 0 (the lead) faces the danger and
follows its program; each follower learns of the danger when the warning reaches it
(after the delay of the scheme) and from then on follows its control law with the
event-triggered add-on (eq. (4)), whose output, through the actuator limits
(:func:`limit_request`), is the *requested* acceleration fed to the vehicle's low-level
controller, brakes, ABS and tyres.  The time loop is one numba kernel over a batch of
independent scenarios, stepped in blocks of ``BS`` (docs/model.md, "The engine's block
layout"), the blocks shared out over threads; no cross-scenario reductions, so results
do not depend on batch size, block boundaries, order or thread count.

Semantics (docs/assumptions.md, "Controller and scenario"):

* errors against the leader-defined desired trajectory, eq. (1):
  ``p^i = x_i - x_0 + i d + h (v_1 + ... + v_i)`` and ``v^i = v_i - v_0`` (``d`` the
  standstill spacing, ``h`` the optional time headway, 0 by default,
  centre of gravity to centre of gravity), so ``p^0 = v^0 = 0``;
* before the danger the followers are under their law with theta = 0 against the
  cruising lead; from the danger until it is informed (controller step
  ``k_danger + r``, r = ceil(delay / T_s)) a follower holds its speed (requested
  acceleration 0): it does not know of the danger yet (sensor-based laws, ACC and
  CACC, keep running: ``ControlLaw.acts_before_informed``);
* from the warning on, the follower is under eq. (4) with ``theta^i = 1`` if the
  scheme delivers a warning (V2I, SV2I) and ``theta^i = 0`` under NC, where only
  the predecessor's brake status is seen (Sec. 3.1: no add-on);
* the controller is sampled every ``T_s`` and its output held (zero-order hold);
* once an informed vehicle stands still it holds its brakes (the trigger has
  done its work, Sec. 2.2: "until the vehicle is at complete standstill"), and keeps
  holding them if an impact pushes it on (a post-collision brake, docs/assumptions.md,
  "Standstill"); it counts as *stopped* only while it stands still: a push clears the
  flag, and ``stop_time_s`` / ``stopping_distance_m`` are those of its last standstill
  (null when it moves at the end);
* the loop ends early only when no vehicle can move again: every vehicle holds its
  brakes standing still (the lead's program is over: it holds only after
  ``lead_hold_after_s``) and no contact is pending (no overlap left to resolve);
* vehicles that touch collide (``[contact]``, :mod:`v2xsafety.vehicle.contact`, eq.
  (C.2)): a momentum-conserving impulse with restitution and no overlap, so pile-ups are
  physical; with ``contact.enabled = false`` the bodies pass through each other, as the
  paper's crossing position trajectories do.
"""

from __future__ import annotations

import inspect
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic

from v2xsafety.control.laws._dispatch import builtin_law
from v2xsafety.control.laws.base import (
    N_OBS,
    O_A,
    O_GAP,
    O_LEN,
    O_P,
    O_T,
    O_U,
    O_V,
    O_VE,
    O_X,
)  # fmt: skip
from v2xsafety.control.spacing import spacing_errors
from v2xsafety.control.trigger import trigger
from v2xsafety.rng import STREAM_NOISE, key, normal
from v2xsafety.scenario.lead import lead_request
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.contact import resolve_contacts_lane

# The vehicle kernel's block step, imported in this one place (issue 20): BS lanes per
# block, NPL scalar parameter columns per lane, lane_params, init_lanes, step_block.
from v2xsafety.vehicle.kernels import BS, NPL, init_lanes, lane_params, step_block

__all__ = [
    "METRICS",
    "KERNEL_METRICS",
    "DERIVED_METRICS",
    "TRACE_CHANNELS",
    "init_rows",
    "run_kernel",
    "limit_request",
    "CFG",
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


@intrinsic
def _sub_ptr(typingctx, arr, i):
    """Pointer to ``arr[i]`` of a C-contiguous array (its first element)."""
    if not (isinstance(arr, types.Array) and arr.layout == "C" and arr.ndim >= 2):
        return None
    if not isinstance(i, types.Integer):
        return None
    sig = types.CPointer(arr.dtype)(arr, i)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        size = context.get_constant(types.intp, 1)
        for d in range(1, signature.args[0].ndim):
            size = builder.mul(size, builder.extract_value(ary.shape, d))
        return builder.gep(ary.data, [builder.mul(args[1], size)])

    return sig, codegen


@njit(cache=True, inline="always")
def _row(a, i):
    """``a[i]`` of a 2-D C array as a view without a reference count (numba's views
    increment and decrement the parent's count atomically, several times the cost of the
    engine's own work per lane); only for immediate use while ``a`` is alive."""
    return carray(_sub_ptr(a, i), (a.shape[1],))


@njit(cache=True, inline="always")
def _plane(a, i):
    """``a[i]`` of a 3-D C array as a 2-D view without a reference count (see _row)."""
    return carray(_sub_ptr(a, i), (a.shape[1], a.shape[2]))


# The block step behind a C function pointer: the engine calls it through its address
# (an argument of the kernel), so the engine's compiled code holds no copy of the vehicle
# step (numba would link the step's IR into every caller and optimise it there again) and
# the engine's cache entries do not depend on the vehicle kernel's source.
_STEP_C_SIG = types.void(
    types.voidptr, types.voidptr, types.voidptr, types.intp, types.intp, types.voidptr,
    types.voidptr, types.float64, types.voidptr,
)  # fmt: skip


_STEP_C_SRC = """
def _step_c(st, pl, vp, n_vp, n_cols, krow, a_req, dt, live):
    step(carray(st, (NSL,), float64), carray(pl, (NPLL,), float64),
         carray(vp, (n_vp, n_cols), float64), carray(krow, (BS,), int64),
         carray(a_req, (BS,), float64), dt, carray(live, (BS,), bool_))
"""


def block_step_cfunc(step, cache=True):
    """``step`` (a block step with the signature of ``step_block``) as a C callback
    ``(st*, pl*, vp*, n_vp, n_cols, krow*, a_req*, dt, live*)`` for the engine.

    The callback is compiled as if it were written in ``step``'s own source file, so
    numba keys its cache entry on that file (a change of the vehicle kernel recompiles
    it; numba checks only the file a function is written in).
    """
    ns = {"__name__": step.py_func.__module__, "step": step, "carray": carray,
          "float64": np.float64, "int64": np.int64, "bool_": np.bool_, "NSL": vk.NS * BS,
          "NPLL": NPL * BS, "BS": BS}  # fmt: skip
    exec(compile(_STEP_C_SRC, inspect.getfile(step.py_func), "exec"), ns)
    return cfunc(_STEP_C_SIG, cache=cache)(ns["_step_c"])


@intrinsic
def _call_step(typingctx, addr, st, pl, vp, krow, a_req, dt, live):
    """Call the block step at address ``addr`` (:func:`block_step_cfunc`) on these arrays."""
    if not isinstance(addr, types.Integer):
        return None
    sig = types.void(addr, st, pl, vp, krow, a_req, dt, live)

    def codegen(context, builder, signature, args):
        a = signature.args
        vp_ = context.make_array(a[3])(context, builder, args[3])
        i8p = ir.IntType(8).as_pointer()
        i64 = ir.IntType(64)

        def ptr(k):
            ary = context.make_array(a[k])(context, builder, args[k])
            return builder.bitcast(ary.data, i8p)

        fnty = ir.FunctionType(
            ir.VoidType(), [i8p, i8p, i8p, i64, i64, i8p, i8p, ir.DoubleType(), i8p]
        )
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        dt_ = context.cast(builder, args[6], a[6], types.float64)
        builder.call(
            fn,
            [ptr(1), ptr(2), builder.bitcast(vp_.data, i8p), builder.extract_value(vp_.shape, 0),
             builder.extract_value(vp_.shape, 1), ptr(4), ptr(5), dt_, ptr(7)],
        )  # fmt: skip
        return context.get_dummy_value()

    return sig, codegen


_step_c_cache: list = []


def _step_address() -> int:
    """Address of the package's block step as a C callback (compiled or loaded once)."""
    if not _step_c_cache:
        _step_c_cache.append(block_step_cfunc(step_block))
    return _step_c_cache[0].address


@njit(cache=True)
def init_rows(state, v0, x0, vp, vrow):
    """Every vehicle row r rolling freely at speed ``v0[r]`` [m/s] from ``x0[r]`` [m].

    Row r is vehicle ``r % N`` of its scenario, whose parameters are ``vp[vrow[r % N]]``.
    """
    n = vrow.shape[0]
    for r in range(state.shape[0]):
        vk.init_state_row(state, r, v0[r], vp, vrow[r % n])
        state[r, vk.S_X] = x0[r]


@njit(cache=True, inline="always")
def limit_request(u, brake_only, informed):
    """The limits on any law's requested acceleration [m/s^2], in one place.

    With ``brake_only`` (controller.brake_only_after_warning), once the vehicle is
    informed of the danger, at most 0.  At the bottom a request at or below
    ``FULL_BRAKE_MPS2`` means full braking, which the brakes, ABS and tyres limit
    physically.  The ceiling of ISO 15622 (controller.max_accel_mps2) is a limit on the
    acceleration the vehicle *achieves*, so the powertrain applies it
    (:mod:`v2xsafety.vehicle.kernels`, ``P_ACCEL_CAP``, eq. (1.8)): the law's request is
    kept as written (the paper's law asks +5.3 m/s^2 for about 0.1 s in Case 1, which the
    0.3 s powertrain lag turns into +0.8 m/s^2), and no law drives a vehicle faster than
    the ceiling however much it asks (+36 m/s^2 from a 40 m gap in Case 2).
    """
    if brake_only and informed and u > 0.0:
        u = 0.0
    return u


@njit(cache=True)
def _write_trace(trace, b, s, st, j, n, u_ctrl, theta):
    """Trace sample ``s`` of run ``b`` from lane ``j`` of its block (every vehicle)."""
    for i in range(n):
        row = st[i]
        trace[b, i, s, 0] = row[vk.S_X * BS + j]
        trace[b, i, s, 1] = row[vk.S_V * BS + j]
        trace[b, i, s, 2] = row[vk.S_A * BS + j]
        full = u_ctrl[i, j] <= vk.FULL_BRAKE_MPS2  # as the vehicle kernel reads a_req
        trace[b, i, s, 3] = np.nan if full else u_ctrl[i, j]
        trace[b, i, s, 4] = row[vk.S_KAPPA_F * BS + j]
        trace[b, i, s, 5] = row[vk.S_KAPPA_R * BS + j]
        trace[b, i, s, 6] = row[vk.S_OMEGA_F * BS + j]
        trace[b, i, s, 7] = row[vk.S_OMEGA_R * BS + j]
        trace[b, i, s, 8] = row[vk.S_TB_F * BS + j]
        trace[b, i, s, 9] = row[vk.S_TB_R * BS + j]
        trace[b, i, s, 10] = row[vk.S_ABS_F * BS + j]
        trace[b, i, s, 11] = row[vk.S_ABS_R * BS + j]
        trace[b, i, s, 12] = theta[i, j]
        trace[b, i, s, 13] = 1.0 if full else 0.0
        trace[b, i, s, 14] = row[vk.S_FZ_F * BS + j]
        trace[b, i, s, 15] = row[vk.S_FZ_R * BS + j]
        trace[b, i, s, 16] = row[vk.S_PITCH * BS + j]


@njit(cache=True, inline="always")
def _observe(obs, st, j, n, lengths, d, h, p, v, u_prev, t):
    """Fill the observation rows of the scenario in lane ``j`` (columns O_* of
    control.laws.base); ``obs`` is that lane's own (N, N_OBS) array.

    The law's memory cells (``O_MEM`` on) are left as the law wrote them.
    """
    for i in range(n):
        obs[i, O_T] = t
        obs[i, O_X] = st[i, vk.S_X * BS + j]
        obs[i, O_V] = st[i, vk.S_V * BS + j]
        obs[i, O_A] = st[i, vk.S_A * BS + j]
        obs[i, O_U] = u_prev[i, j]
        obs[i, O_LEN] = lengths[i]
        if i == 0:
            obs[i, O_GAP] = np.inf
        else:
            gap_len = 0.5 * (lengths[i - 1] + lengths[i])
            obs[i, O_GAP] = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gap_len
        p[i] = obs[i, O_X]
        v[i] = obs[i, O_V]
    spacing_errors(p, v, d, h, p, v)  # in place: x -> p^i, v -> v^i (eq. (1))
    for i in range(n):
        obs[i, O_P] = p[i]
        obs[i, O_VE] = v[i]


def _make_simulate(law, cache):
    """The engine's time loop of one block of BS scenarios with the control law ``law``.

    The law is a closure variable, not an argument: numba compiles its call like any
    other, and the kernel of the built-in laws stays in numba's on-disk cache (a kernel
    taking a function as an argument cannot be cached).  User laws get their kernel
    compiled once per process (``cache=False``: their closures must not share the
    built-ins' cache entries).  The vehicle step is called through its C callback
    (``step_addr``, :func:`block_step_cfunc`), neither inlined nor linked, so a user law
    compiles only this loop.

    Layout (docs/model.md, "The engine's block layout"): lane ``j`` of block ``bl`` is run
    ``b = bl * BS + j``; vehicle i's state is the lane block ``st[i]`` (field c of lane j
    at ``st[i, c * BS + j]``) and every per-vehicle quantity is an (N, BS) array, lanes
    innermost.  The controller (every T_s) is a loop over the live lanes calling the law
    with each lane's own observation array; the vehicle step, the contact test and the
    per-step metrics are lane loops over the whole block, masked by ``live``.  A lane
    whose scenario is over (nothing can move any more) stops being live: its state and
    metrics are frozen bit for bit, so every run's results are those of a run alone.
    """

    @njit(cache=cache)
    def _simulate_block(
        bl, state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t, lead_v,
        seed, scen_ids, trace, n_trace, out, step_addr,
    ):  # fmt: skip
        n = W.shape[0]
        b0 = bl * BS
        nl = min(BS, timing.shape[0] - b0)  # lanes holding a run; the rest are padding
        dt = cfg[C_DT]
        substeps = int(cfg[C_SUB])
        n_ctrl = int(cfg[C_NCTRL])
        noise_std = cfg[C_NOISE]
        trace_every = int(cfg[C_EVERY])
        brake_only = cfg[C_BONLY] != 0.0
        always = cfg[C_ALWAYS] != 0.0
        lead_kind = int(cfg[C_LKIND])
        lead_start = cfg[C_LSTART] != 0.0
        contact = cfg[C_CONTACT] != 0.0
        ts = dt * substeps
        # --- the block: vehicle states (lanes innermost) and their parameters ---
        st = np.zeros((n, vk.NS * BS))
        pl = np.zeros((n, NPL * BS))
        krow = np.empty((n, BS), dtype=np.int64)
        v_pad = np.zeros(BS)
        for i in range(n):
            for j in range(BS):
                krow[i, j] = vrow[i]
            lane_params(pl[i], vp, krow[i])
            init_lanes(st[i], v_pad, pl[i])  # padding lanes: standing still, never live
        for j in range(nl):
            r0 = (b0 + j) * n
            for i in range(n):
                for c in range(vk.NS):
                    st[i, c * BS + j] = state[r0 + i, c]
        gap_len = np.zeros(n)
        mass = np.zeros(n)
        for i in range(n):
            if i > 0:
                gap_len[i] = 0.5 * (lengths[i - 1] + lengths[i])
            mass[i] = vp[vrow[i], vk.P_MASS]
        # --- per lane ---
        live = np.zeros(BS, dtype=np.bool_)
        traced = np.zeros(BS, dtype=np.bool_)
        t_end = np.zeros(BS)  # end of the last controller step simulated [s]
        t_lead0 = np.zeros(BS)
        for j in range(nl):
            live[j] = True
            traced[j] = b0 + j < n_trace
            t_lead0[j] = 0.0 if lead_start else danger_k[b0 + j] * ts
        n_traced = 0
        for j in range(nl):
            if traced[j]:
                n_traced += 1
        obs = np.zeros((BS, n, N_OBS))
        p = np.zeros(n)
        v = np.zeros(n)
        n_imp = np.zeros((BS, n))
        dv_imp = np.zeros((BS, n))
        # --- per vehicle and lane (N, BS) ---
        a_req = np.zeros((n, BS))
        u_ctrl = np.zeros((n, BS))
        u_prev = np.zeros((n, BS))
        theta = np.zeros((n, BS))
        x_brake = np.zeros((n, BS))
        keys = np.zeros((n, BS), dtype=np.uint64)
        engaged = np.zeros((n, BS), dtype=np.bool_)
        # held: stood still after being informed, holds its brakes from then on (also when
        # pushed); standing: held and standing still now (the "stopped" of the metrics)
        held = np.zeros((n, BS), dtype=np.bool_)
        standing = np.zeros((n, BS), dtype=np.bool_)
        # the per-step metrics, lanes innermost
        m_coll = np.zeros((n, BS))
        m_tcoll = np.full((n, BS), np.nan)
        m_vimp = np.full((n, BS), np.nan)
        m_mingap = np.full((n, BS), np.inf)
        m_slipf = np.zeros((n, BS))
        m_slipr = np.zeros((n, BS))
        m_decel = np.zeros((n, BS))
        m_abs = np.zeros((n, BS))
        m_tcross = np.full((n, BS), np.nan)
        for j in range(nl):
            b = b0 + j
            for i in range(n):
                keys[i, j] = key(seed, scen_ids[b], i, STREAM_NOISE)
                out[b, i, M_DELAY] = np.nan  # filled in by the Python shell
                out[b, i, M_REQ] = 0.0
                out[b, i, M_SDIST] = np.nan
                out[b, i, M_TSTOP] = np.nan
                out[b, i, M_TBRAKE] = np.nan
            if traced[j]:
                _write_trace(trace, b, 0, st, j, n, u_ctrl, theta)
        step = 0
        for k in range(n_ctrl):
            t = k * ts
            # --- controller, sampled every T_s (eq. (4)), lane by lane ---
            for j in range(nl):
                if not live[j]:
                    continue
                b = b0 + j
                obs_j = _plane(obs, j)
                law_row = _row(law_rows, b)
                _observe(obs_j, st, j, n, lengths, cfg[C_D], cfg[C_H], p, v, u_prev, t)
                for i in range(n):
                    inform_k = timing[b, i, 0]
                    if k >= inform_k and not engaged[i, j]:
                        engaged[i, j] = True
                        x_brake[i, j] = st[i, vk.S_X * BS + j]
                        out[b, i, M_TBRAKE] = t
                    slow = st[i, vk.S_V * BS + j] < _STOP_SPEED
                    if engaged[i, j] and not held[i, j] and slow:
                        if k > inform_k and (i > 0 or t - t_lead0[j] >= cfg[C_LHOLD]):
                            held[i, j] = True
                    if held[i, j] and standing[i, j] != slow:  # came to rest, or pushed on
                        standing[i, j] = slow
                        out[b, i, M_SDIST] = (
                            st[i, vk.S_X * BS + j] - x_brake[i, j] if slow else np.nan
                        )
                        out[b, i, M_TSTOP] = t if slow else np.nan
                    theta[i, j] = trigger(k, timing[b, i, 1], held[i, j])  # eq. (3)
                    if held[i, j]:
                        u_ctrl[i, j] = vk.FULL_BRAKE_MPS2
                        a_req[i, j] = vk.FULL_BRAKE_MPS2
                        u_prev[i, j] = 0.0
                        continue
                    if i == 0:
                        if engaged[0, j] or (lead_start and k < danger_k[b]):
                            u = lead_request(
                                lead_kind, lead_t, lead_v, cfg[C_LGAIN], t - t_lead0[j],
                                st[0, vk.S_V * BS + j],
                            )  # fmt: skip
                        else:  # cruising towards the danger
                            u_ctrl[0, j] = 0.0
                            a_req[0, j] = 0.0
                            u_prev[0, j] = 0.0
                            continue
                    elif engaged[i, j] or always or k < danger_k[b]:
                        # informed (eq. (4)); a sensor-based law; or before the danger
                        u = law(i, obs_j, W, theta[i, j], law_row)
                    else:
                        # a follower not yet informed: hold the speed
                        u_ctrl[i, j] = 0.0
                        a_req[i, j] = 0.0
                        u_prev[i, j] = 0.0
                        continue
                    u = limit_request(u, brake_only and i > 0, engaged[i, j])
                    u_ctrl[i, j] = u
                    u_prev[i, j] = u
                    if -u > out[b, i, M_REQ]:
                        out[b, i, M_REQ] = -u
                    a_req[i, j] = u
                    if noise_std > 0.0:
                        a_req[i, j] += noise_std * normal(keys[i, j], k)
            # --- vehicle dynamics, every dt, the whole block at once ---
            for _s in range(substeps):
                for i in range(n):
                    _call_step(
                        step_addr, _row(st, i), _row(pl, i), vp, _row(krow, i), _row(a_req, i),
                        dt, live,
                    )  # fmt: skip
                step += 1
                tt = step * dt
                # contacts: any live lane whose bumpers meet? (a reduction over the block;
                # the rare lanes in contact are then handled one by one)
                n_contact = 0
                for i in range(1, n):
                    gl = gap_len[i]
                    for j in range(BS):
                        gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gl
                        n_contact += live[j] & (gap <= 0.0)
                if n_contact > 0:
                    for j in range(BS):
                        if not live[j]:
                            continue
                        touching = False
                        for i in range(1, n):  # first contact: before the impact is resolved
                            xa_j = st[i - 1, vk.S_X * BS + j]
                            gap = xa_j - st[i, vk.S_X * BS + j] - gap_len[i]
                            if gap < 0.0:
                                touching = True
                            if gap <= 0.0 and m_coll[i, j] == 0.0:
                                m_coll[i, j] = 1.0
                                m_tcoll[i, j] = tt
                                m_vimp[i, j] = st[i, vk.S_V * BS + j] - st[i - 1, vk.S_V * BS + j]
                        if contact and touching:
                            resolve_contacts_lane(
                                st, BS, j, n, gap_len, mass, cfg[C_REST], cfg[C_IMPV],
                                n_imp[j], dv_imp[j],
                            )  # fmt: skip
                # the per-step metrics: one select loop over the lanes per accumulator
                for i in range(n):
                    for j in range(BS):
                        kf = abs(st[i, vk.S_KAPPA_F * BS + j])
                        upd = live[j] & (st[i, vk.S_V * BS + j] >= SLIP_MIN_SPEED)
                        m_slipf[i, j] = kf if upd & (kf > m_slipf[i, j]) else m_slipf[i, j]
                    for j in range(BS):
                        kr = abs(st[i, vk.S_KAPPA_R * BS + j])
                        upd = live[j] & (st[i, vk.S_V * BS + j] >= SLIP_MIN_SPEED)
                        m_slipr[i, j] = kr if upd & (kr > m_slipr[i, j]) else m_slipr[i, j]
                    for j in range(BS):
                        dec = -st[i, vk.S_A * BS + j]
                        m_decel[i, j] = dec if live[j] & (dec > m_decel[i, j]) else m_decel[i, j]
                    for j in range(BS):
                        on = (st[i, vk.S_ABS_F * BS + j] != 0.0) | (
                            st[i, vk.S_ABS_R * BS + j] != 0.0
                        )
                        m_abs[i, j] = m_abs[i, j] + dt if live[j] & on else m_abs[i, j]
                for i in range(1, n):
                    gl = gap_len[i]
                    for j in range(BS):
                        gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gl
                        low = live[j] & (gap < m_mingap[i, j])
                        m_mingap[i, j] = gap if low else m_mingap[i, j]
                    for j in range(BS):
                        # the position trajectories cross (CG reaches the predecessor's CG)
                        gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gl
                        cross = live[j] & (gap + gl <= 0.0) & np.isnan(m_tcross[i, j])
                        m_tcross[i, j] = tt if cross else m_tcross[i, j]
                if n_traced > 0 and step % trace_every == 0:
                    s = step // trace_every
                    if s < trace.shape[2]:
                        for j in range(nl):
                            if live[j] and traced[j]:
                                _write_trace(trace, b0 + j, s, st, j, n, u_ctrl, theta)
            # every vehicle stands still holding its brakes and no contact is pending:
            # nothing can move any more (a pushed vehicle is not standing, so it runs on);
            # such a lane stops being live, its state and metrics frozen from here on
            n_live = 0
            for j in range(nl):
                if not live[j]:
                    continue
                t_end[j] = (k + 1) * ts
                at_rest = True
                for i in range(n):
                    at_rest = at_rest and held[i, j] and st[i, vk.S_V * BS + j] < _STOP_SPEED
                    if contact and i > 0:
                        gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gap_len[i]
                        at_rest = at_rest and gap >= -_PENDING_OVERLAP_M
                if at_rest:
                    live[j] = False
                    if traced[j]:
                        for s in range(step // trace_every + 1, trace.shape[2]):
                            _write_trace(trace, b0 + j, s, st, j, n, u_ctrl, theta)
                else:
                    n_live += 1
            if n_live == 0:
                break
        # --- the final metrics of each run, and its final state ---
        for j in range(nl):
            b = b0 + j
            r0 = b * n
            for i in range(n):
                vx = st[i, vk.S_V * BS + j]
                out[b, i, M_COLL] = m_coll[i, j]
                out[b, i, M_TCOLL] = m_tcoll[i, j]
                out[b, i, M_VIMP] = m_vimp[i, j]
                out[b, i, M_MINGAP] = m_mingap[i, j]
                out[b, i, M_SLIPF] = m_slipf[i, j]
                out[b, i, M_SLIPR] = m_slipr[i, j]
                out[b, i, M_DECEL] = m_decel[i, j]
                out[b, i, M_ABS] = m_abs[i, j]
                out[b, i, M_TCROSS] = m_tcross[i, j]
                out[b, i, M_STOPPED] = 1.0 if vx < _STOP_SPEED else 0.0
                if held[i, j] and not standing[i, j] and out[b, i, M_STOPPED] == 1.0:
                    # came to rest again within the last step (the next would have seen it)
                    out[b, i, M_SDIST] = st[i, vk.S_X * BS + j] - x_brake[i, j]
                    out[b, i, M_TSTOP] = t_end[j]
                if out[b, i, M_STOPPED] == 0.0:  # moving at the end: no last standstill
                    out[b, i, M_TSTOP] = np.nan
                    out[b, i, M_SDIST] = np.nan
                out[b, i, M_NIMP] = n_imp[j, i]
                out[b, i, M_DVIMP] = dv_imp[j, i] if n_imp[j, i] > 0 else np.nan
                for c in range(vk.NS):
                    state[r0 + i, c] = st[i, c * BS + j]
            for i in range(1, n):
                out[b, i, M_FINGAP] = (
                    st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gap_len[i]
                )
            out[b, 0, M_MINGAP] = np.nan
            out[b, 0, M_FINGAP] = np.nan

    return _simulate_block


def _make_kernel(simulate_block, cache=False):
    """The batch kernel over ``simulate_block``: blocks ``lo .. hi - 1`` in turn, without
    the GIL (:func:`run_kernel` runs one per thread on contiguous ranges of blocks)."""

    @njit(cache=cache, nogil=True)
    def kernel(
        lo, hi, state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t, lead_v,
        seed, scen_ids, trace, n_trace, out, step_addr,
    ):  # fmt: skip
        for bl in range(lo, hi):
            simulate_block(
                bl, state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t,
                lead_v, seed, scen_ids, trace, n_trace, out, step_addr,
            )  # fmt: skip

    return kernel


_simulate_builtin = _make_simulate(builtin_law, cache=True)


@njit(cache=True, nogil=True)
def _kernel_builtin(
    lo, hi, state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t, lead_v,
    seed, scen_ids, trace, n_trace, out, step_addr,
):  # fmt: skip
    for bl in range(lo, hi):
        _simulate_builtin(
            bl, state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t,
            lead_v, seed, scen_ids, trace, n_trace, out, step_addr,
        )  # fmt: skip


def _run_blocks(kernel, n_blocks, args):
    """``kernel`` over the blocks, on ``numba.get_num_threads()`` threads: contiguous,
    equal ranges of blocks (as a static prange schedules them); a block's result does not
    depend on its thread."""
    n_thr = max(1, min(numba.get_num_threads(), n_blocks))
    if n_thr == 1:
        kernel(0, n_blocks, *args)
        return
    edges = [n_blocks * t // n_thr for t in range(n_thr + 1)]
    with ThreadPoolExecutor(n_thr) as pool:
        jobs = [pool.submit(kernel, edges[t], edges[t + 1], *args) for t in range(n_thr)]
        for job in jobs:
            job.result()


_user_kernels: dict[int, tuple[object, object]] = {}


def _user_kernel(law_kernel):
    """The (memoised) batch kernel of a user law; the law is kept alive beside it."""
    k = _user_kernels.get(id(law_kernel))
    if k is None:
        k = (law_kernel, _make_kernel(_make_simulate(law_kernel, cache=False)))
        _user_kernels[id(law_kernel)] = k
    return k[1]


def run_kernel(
    state: np.ndarray,
    vp: np.ndarray,
    vrow: np.ndarray,
    lengths: np.ndarray,
    timing: np.ndarray,
    danger_k: np.ndarray,
    W: np.ndarray,
    law_rows: np.ndarray,
    cfg: np.ndarray,
    lead_t: np.ndarray,
    lead_v: np.ndarray,
    seed: int,
    scen_ids: np.ndarray,
    n_trace: int,
    law_kernel=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the batched platoon kernel (arrays in, arrays out); see :func:`simulate_platoon`.

    Parameters
    ----------
    state : ndarray (B*N, NS)
        One row per vehicle, scenario-major (:mod:`v2xsafety.vehicle.kernels`).
    vp : ndarray (U, NP)
        One parameter row per distinct vehicle; ``vrow`` (N,) the row of each vehicle.
    lengths : ndarray (N,)
        Body lengths [m] (bumper gaps: CG to CG minus half of both lengths).
    timing : ndarray of int64 (B, N, 2)
        Per run and vehicle the controller step at which it is informed (starts to act)
        and the step from which its add-on is on (theta = 1, the warning's reception;
        a huge value if never).
    danger_k : ndarray of int64 (B,)
        Controller step of the danger.
    W : ndarray (N, N)
        Neighbour graph.
    law_rows : ndarray (B, L)
        Each run's packed law row (so one batch can sweep a law's parameters).
    cfg : ndarray (NCFG,)
        The configuration row, fields :data:`CFG`.
    lead_t, lead_v : ndarray (K,)
        The lead's program (:class:`v2xsafety.scenario.lead.LeadProgram`).
    seed : int
        Seed of the acceleration noise.
    scen_ids : ndarray of int64 (B,)
        Monte Carlo indices of the runs.
    n_trace : int
        Trace the first ``n_trace`` runs.
    law_kernel : numba dispatcher, optional
        A user law's kernel; None runs the built-in law coded in ``law_rows[:, 0]``.

    Returns
    -------
    metrics : ndarray (B, N, len(KERNEL_METRICS))
    trace : ndarray (n_trace, N, samples, NCH)
    """
    nb, n = timing.shape[0], timing.shape[1]
    n_ctrl, substeps, every = int(cfg[C_NCTRL]), int(cfg[C_SUB]), int(cfg[C_EVERY])
    n_samples = (n_ctrl * substeps) // every + 1
    trace = np.full((max(n_trace, 1), n, n_samples if n_trace > 0 else 1, NCH), np.nan)
    out = np.zeros((nb, n, NM))
    args = (
        state,
        vp,
        np.ascontiguousarray(vrow, dtype=np.int64),
        np.ascontiguousarray(lengths, dtype=np.float64),
        np.ascontiguousarray(timing, dtype=np.int64),
        np.ascontiguousarray(danger_k, dtype=np.int64),
        W,
        np.ascontiguousarray(law_rows, dtype=np.float64),
        np.ascontiguousarray(cfg, dtype=np.float64),
        np.ascontiguousarray(lead_t, dtype=np.float64),
        np.ascontiguousarray(lead_v, dtype=np.float64),
        np.uint64(seed),
        scen_ids,
        trace,
        int(n_trace),
        out,
        np.int64(_step_address()),
    )
    n_blocks = (nb + BS - 1) // BS
    kernel = _kernel_builtin if law_kernel is None else _user_kernel(law_kernel)
    _run_blocks(kernel, n_blocks, args)
    return out, trace
