"""The engine's time loop: :func:`kernel`, one compiled kernel for every control law.

The loop body is "control, step, measure" (docs/model.md, "The engine's block layout"),
cut by what each part does:

* :func:`kernel`: the batch's blocks in turn, each from its set-up to its final
  metrics, the time loop over controller steps (per batch and per run);
* :func:`control`: every ``T_s``, the controller of the block's live lanes: observe,
  then per vehicle its events (informed, holding, standing), the trigger, the request
  (the lead's program, the law, eq. (4), or nothing) and its limits (per controller
  step);
* :func:`advance`: the ``dt`` steps of a controller step: the vehicle step of the whole
  block through its C callback, the contact test, the per-step metrics and trace samples
  (per step).

``control`` and ``advance`` are compiled functions of their own, each called once per
block and controller step.  Inside them the loops over lanes and vehicles are written
out: a call with array arguments, inlined at numba's IR level or not, costs reference
counts (atomic increments and decrements, several times a vehicle's controller work:
per-vehicle helpers made the engine's own loops 4x slower, ``bench_engine_cpu.py
--trivial-step``), and numba links a callee into its caller and optimises it there
again, so the nest of calls stays flat.  The
rare work (impacts, trace samples, the end of a lane's scenario, set-up and final
metrics) is in :mod:`.lanes`, separately compiled functions called when due.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from v2xsafety.control.laws.base import N_OBS
from v2xsafety.control.trigger import trigger
from v2xsafety.experiments.engine.callback import (
    _call_contacts,
    _call_law,
    _call_step,
    _plane,
    _row,
    _view,
)
from v2xsafety.experiments.engine.lanes import (
    _observe,
    accumulate_metrics,
    count_contacts,
    final_metrics,
    limit_request,
    load_block,
    retire_lanes,
    start_lanes,
    trace_sample,
)
from v2xsafety.experiments.engine.layout import (
    _STOP_SPEED,
    C_ALWAYS,
    C_BONLY,
    C_CONTACT,
    C_D,
    C_DT,
    C_EVERY,
    C_H,
    C_IMPV,
    C_LGAIN,
    C_LHOLD,
    C_LKIND,
    C_LSTART,
    C_NCTRL,
    C_NOISE,
    C_REST,
    C_SUB,
    M_REQ,
    M_SDIST,
    M_TBRAKE,
    M_TSTOP,
    NACC,
)
from v2xsafety.rng import normal
from v2xsafety.scenario.lead import lead_request
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.kernels import BS, NPL

__all__ = ["kernel"]

# the per-vehicle, per-lane quantities of a block: planes of vf[NVF, N, BS] (float) and
# vb[NVB, N, BS] (bool), lanes innermost
V_AREQ = 0  #: the request fed to the vehicle [m/s^2] (noise included)
V_UCTRL = 1  #: the controller's output [m/s^2] (the trace's requested_accel)
V_UPREV = 2  #: the law's last output, observed as O_U [m/s^2]
V_THETA = 3  #: the trigger theta of eq. (3)
V_XBRAKE = 4  #: position when informed [m]
NVF = 5
B_ENGAGED = 0  #: informed of the danger (acts on it)
B_HELD = 1  #: stood still after being informed: holds its brakes from then on
B_STANDING = 2  #: held and standing still now (the metrics' "stopped")
NVB = 3


_ALIGN = 64  #: [bytes] a cache line: one 8-lane zmm load or store never spans two


@njit(cache=True, nogil=True)
def _zeros(size):
    """``size`` float zeros with the data at a multiple of ``_ALIGN`` bytes (a view into a
    slightly longer array; reshape it to the block's shape).

    numba aligns an array's data to 32 bytes, so an 8-wide (64-byte) load of a lane
    block falls across two cache lines where an array starts mid-line: the block step
    runs 5-7 % slower on such arrays (19.6 against 20.9 ns per lane-step, one stop
    stepped through the engine's callback, alternated).  One signature (an int64 size,
    float64) for every caller: each more would be compiled on a cold start."""
    buf = np.zeros(size + _ALIGN // 8)
    off = ((_ALIGN - buf.ctypes.data % _ALIGN) % _ALIGN) // 8
    return buf[off : off + size]


@njit(cache=True, nogil=True)
def control(k, t, b0, nl, live, cfg, st, obs, lengths, timing, danger_k, W, law_rows,
            law_addr, lead_t, lead_v, t_lead0, keys, vf, vb, pv, out):  # fmt: skip
    """The controller at step ``k`` (time ``t`` [s], every T_s, eq. (4)) of every live lane
    of the block (runs ``b0 ..``), lane by lane: observe; per vehicle its events
    (informed from its step ``timing[b, i, 0]``, holding its brakes once it stood still
    informed, standing), the trigger (eq. (3)), then the request: full braking while it
    holds; the lead's program once engaged (or from the start); a follower's law once
    informed (a sensor-based law always, every law before the danger); else 0 (it holds
    its speed); the request's limits and the acceleration noise.

    One call per block and controller step, the loops written out: a call with array
    arguments, inlined or not, costs reference counts (atomic, several times the work of a
    vehicle here), so there is none per lane or vehicle."""
    n = st.shape[0]
    for j in range(nl):
        if not live[j]:
            continue
        b = b0 + j
        obs_j = _plane(obs, j)
        law_row = _row(law_rows, b)
        _observe(obs_j, st, j, n, lengths, cfg[C_D], cfg[C_H], _row(pv, 0), _row(pv, 1),
                 _plane(vf, V_UPREV), t)  # fmt: skip
        for i in range(n):
            inform_k = timing[b, i, 0]
            if k >= inform_k and not vb[B_ENGAGED, i, j]:
                vb[B_ENGAGED, i, j] = True
                vf[V_XBRAKE, i, j] = st[i, vk.S_X * BS + j]
                out[b, i, M_TBRAKE] = t
            engaged = vb[B_ENGAGED, i, j]
            slow = st[i, vk.S_V * BS + j] < _STOP_SPEED
            if engaged and not vb[B_HELD, i, j] and slow:
                if k > inform_k and (i > 0 or t - t_lead0[j] >= cfg[C_LHOLD]):
                    vb[B_HELD, i, j] = True
            held = vb[B_HELD, i, j]
            if held and vb[B_STANDING, i, j] != slow:  # came to rest, or pushed
                vb[B_STANDING, i, j] = slow
                out[b, i, M_SDIST] = st[i, vk.S_X * BS + j] - vf[V_XBRAKE, i, j] if slow else np.nan
                out[b, i, M_TSTOP] = t if slow else np.nan
            vf[V_THETA, i, j] = trigger(k, timing[b, i, 1], held)  # eq. (3)
            if held:
                vf[V_UCTRL, i, j] = vk.FULL_BRAKE_MPS2
                vf[V_AREQ, i, j] = vk.FULL_BRAKE_MPS2
                vf[V_UPREV, i, j] = 0.0
                continue
            if i == 0:
                if engaged or (cfg[C_LSTART] != 0.0 and k < danger_k[b]):
                    u = lead_request(int(cfg[C_LKIND]), lead_t, lead_v, cfg[C_LGAIN],
                                     t - t_lead0[j], st[0, vk.S_V * BS + j])  # fmt: skip
                else:  # cruising towards the danger: hold the speed
                    vf[V_UCTRL, i, j] = 0.0
                    vf[V_AREQ, i, j] = 0.0
                    vf[V_UPREV, i, j] = 0.0
                    continue
            elif engaged or cfg[C_ALWAYS] != 0.0 or k < danger_k[b]:
                # informed (eq. (4)); a sensor-based law; or before the danger
                u = _call_law(law_addr, i, obs_j, W, vf[V_THETA, i, j], law_row)
            else:  # a follower not yet informed: hold the speed
                vf[V_UCTRL, i, j] = 0.0
                vf[V_AREQ, i, j] = 0.0
                vf[V_UPREV, i, j] = 0.0
                continue
            u = limit_request(u, cfg[C_BONLY] != 0.0 and i > 0, engaged)
            vf[V_UCTRL, i, j] = u
            vf[V_UPREV, i, j] = u
            if -u > out[b, i, M_REQ]:
                out[b, i, M_REQ] = -u
            vf[V_AREQ, i, j] = u
            if cfg[C_NOISE] > 0.0:
                vf[V_AREQ, i, j] += cfg[C_NOISE] * normal(keys[i, j], k)


@njit(cache=True, nogil=True)
def prepare_block(pl, ws, live, dt, nmax, flags):
    """Each vehicle's work array ``ws[i]`` prepared for steps ``dt`` [s] of its live lanes
    (the internal steps and the lags' shares, ``vehicle.block.prepare_lanes``: valid for
    the whole run, lanes only leave ``live``), its largest number of internal steps into
    ``nmax[i]`` and its feature flags (``block_flags``: bit 0 a load-dependent tyre,
    bit 1 the Bosch cycle) into ``flags[i]``."""
    nl = np.int64(BS)  # a run-time lane count, as every caller of the block step passes
    for i in range(pl.shape[0]):
        any_ld, any_bosch, any_exact = vk.block_flags(_row(pl, i), live, nl)
        nmax[i] = vk.prepare_lanes(_row(pl, i), _row(ws, i), dt, live, nl, any_exact)
        flags[i] = (1 if any_ld else 0) + (2 if any_bosch else 0)


@njit(cache=True, nogil=True)
def advance(step, cfg, st, pl, vp, krow, vf, live, ws, nmax, flags, gap_len, mass, acc,
            n_imp, dv_imp, trace, b0, nl, n_traced, traced, step_addr, contact_addr):  # fmt: skip
    """The ``dt`` steps of one controller step from step ``step`` on: the vehicle step of
    the whole block (every vehicle, its live lanes), the contacts, the per-step metrics
    and the trace samples; returns the step count after them, or -1 when bumpers met and
    the impacts' C callback is not there (``contact_addr`` 0: the block is to be run
    again with it, :func:`.batch._run_blocks`)."""
    n = st.shape[0]
    dt = cfg[C_DT]
    every = int(cfg[C_EVERY])
    a_req = _plane(vf, V_AREQ)
    for _s in range(int(cfg[C_SUB])):
        for i in range(n):
            _call_step(
                step_addr, _row(st, i), _row(pl, i), vp, _row(krow, i), _row(a_req, i),
                live, _row(ws, i), nmax[i], flags[i],
            )  # fmt: skip
        step += 1
        tt = step * dt
        if count_contacts(st, live, n, gap_len) > 0:
            if contact_addr == 0:
                return np.int64(-1)
            _call_contacts(
                contact_addr, st, live, gap_len, mass, cfg[C_CONTACT] != 0.0, cfg[C_REST],
                cfg[C_IMPV], tt, acc, n_imp, dv_imp,
            )  # fmt: skip
        accumulate_metrics(st, live, n, gap_len, dt, tt, acc)
        if n_traced > 0 and step % every == 0:
            trace_sample(trace, b0, step // every, st, nl, n, _plane(vf, V_UCTRL),
                         _plane(vf, V_THETA), live, traced)  # fmt: skip
    return step


@njit(cache=True, nogil=True, inline="always")
def _shared(vp, vrow, lengths):
    """What the blocks share: each follower's bumper offset (CG to CG minus half of both
    lengths) [m] and each vehicle's mass [kg]."""
    n = vrow.shape[0]
    gap_len = np.zeros(n)
    mass = np.zeros(n)
    for i in range(n):
        if i > 0:
            gap_len[i] = 0.5 * (lengths[i - 1] + lengths[i])
        mass[i] = vp[vrow[i], vk.P_MASS]
    return gap_len, mass


@njit(cache=True, nogil=True)
def kernel(
    lo, hi, state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t, lead_v,
    seed, scen_ids, trace, n_trace, out, memory, step_addr, law_addr, contact_addr,
):  # fmt: skip
    """The engine's batch kernel: blocks ``lo .. hi - 1`` of BS scenarios in turn, without
    the GIL (:func:`.batch._run_blocks` hands chunks of contiguous blocks out to the
    threads as they come free: any number of calls, in any order, on any thread).

    The control law and the vehicle step are C callbacks, called through their addresses
    ``law_addr`` (:func:`.callback.law_cfunc`) and ``step_addr``
    (:func:`.callback.block_step_cfunc`): neither is inlined nor linked, so this one
    kernel, in numba's on-disk cache, serves every law, and a user's law compiles only
    its own callback.

    Lane ``j`` of block ``bl`` is run ``b = bl * BS + j``.  The controller (every T_s) is
    a loop over the live lanes calling the law with each lane's own observation array;
    the vehicle step, the contact test and the per-step metrics are lane loops over the
    whole block, masked by ``live``.  A lane whose scenario is over (nothing can move any
    more) stops being live: its state and metrics are frozen bit for bit, so every run's
    results are those of a run alone.

    The impacts are a C callback too, at ``contact_addr`` (:func:`.callback.contacts_cfunc`),
    0 while no run of the process needed them: the kernel then stops at the first block
    whose bumpers meet and returns its index (else ``hi``), and is called again from that
    block with the callback (the block is set up again from the batch's inputs: its
    results are the same bits).
    """
    n = W.shape[0]
    nb = timing.shape[0]
    ts = cfg[C_DT] * int(cfg[C_SUB])
    every = int(cfg[C_EVERY])
    gap_len, mass = _shared(vp, vrow, lengths)
    # every array allocated flat with an int64 size, then reshaped: one compiled
    # allocation per dtype (each form of np.zeros / np.empty is compiled on a cold start)
    bs = np.int64(BS)
    # each vehicle's work array of the vehicle step, prepared once per block
    ws = _zeros(n * (vk.NW * bs)).reshape((n, vk.NW * bs))
    for bl in range(lo, hi):
        b0 = bl * BS
        nl = min(BS, nb - b0)  # lanes holding a run; the rest are padding
        # the block: vehicle states (lanes innermost) and their parameters, their lane
        # blocks at cache-line boundaries (_zeros)
        st = _zeros(n * (vk.NS * bs)).reshape((n, vk.NS * bs))
        pl = _zeros(n * (NPL * bs)).reshape((n, NPL * bs))
        krow = np.empty(n * bs, dtype=np.int64).reshape((n, bs))
        load_block(st, pl, krow, state, vp, vrow, b0, nl)
        # per lane; per vehicle and lane (planes V_*, B_*); the metrics' accumulators A_*
        live = np.zeros(bs, dtype=np.bool_)
        traced = np.zeros(bs, dtype=np.bool_)
        t_end = np.zeros(bs)  # end of the last controller step simulated [s]
        t_lead0 = np.zeros(bs)
        obs = np.zeros(bs * n * N_OBS).reshape((bs, n, np.int64(N_OBS)))
        pv = np.zeros(2 * n).reshape((np.int64(2), n))  # observation rows p^i, v^i (eq. (1))
        n_imp = np.zeros(bs * n).reshape((bs, n))
        dv_imp = np.zeros(bs * n).reshape((bs, n))
        vf = _zeros(NVF * n * bs).reshape((np.int64(NVF), n, bs))
        vb = np.zeros(NVB * n * bs, dtype=np.bool_).reshape((np.int64(NVB), n, bs))
        keys = np.empty(n * bs, dtype=np.uint64).reshape((n, bs))  # live lanes': start_lanes
        acc = _zeros(NACC * n * bs).reshape((np.int64(NACC), n, bs))
        n_traced = start_lanes(live, traced, t_lead0, keys, out, acc, b0, nl, n_trace,
                               cfg[C_LSTART] != 0.0, danger_k, ts, seed, scen_ids)  # fmt: skip
        nmax = np.zeros(n)
        flags = np.empty(n, dtype=np.int64)  # every vehicle's: prepare_block
        prepare_block(pl, ws, live, cfg[C_DT], nmax, flags)
        u_ctrl, theta = _plane(vf, V_UCTRL), _plane(vf, V_THETA)
        if n_traced > 0:
            trace_sample(trace, b0, np.int64(0), st, nl, n, u_ctrl, theta, live, traced)
        step = np.int64(0)
        for k in range(int(cfg[C_NCTRL])):
            # every array as a view without a reference count (_view)
            control(k, k * ts, b0, nl, _view(live), _view(cfg), _view(st), _view(obs),
                    _view(lengths), _view(timing), _view(danger_k), _view(W),
                    _view(law_rows), law_addr, _view(lead_t), _view(lead_v),
                    _view(t_lead0), _view(keys), _view(vf), _view(vb), _view(pv),
                    _view(out))  # fmt: skip
            step = advance(step, _view(cfg), _view(st), _view(pl), _view(vp), _view(krow),
                           _view(vf), _view(live), _view(ws), _view(nmax), _view(flags),
                           _view(gap_len), _view(mass), _view(acc), _view(n_imp),
                           _view(dv_imp), _view(trace), b0, nl, n_traced, _view(traced),
                           step_addr, contact_addr)  # fmt: skip
            if step < 0:  # bumpers met, and the impacts are not compiled: back to Python
                return bl
            # a lane in which nothing can move any more stops being live
            n_live = retire_lanes(
                st, live, _plane(vb, B_HELD), traced, t_end, (k + 1) * ts,
                cfg[C_CONTACT] != 0.0, gap_len, trace, b0, nl, step // every + 1, u_ctrl,
                theta,
            )  # fmt: skip
            if n_live == 0:
                break
        # and the law's memory cells, when it publishes events (memory has rows)
        final_metrics(out, state, st, b0, nl, gap_len, _plane(vb, B_HELD),
                      _plane(vb, B_STANDING), _plane(vf, V_XBRAKE), t_end, n_imp, dv_imp,
                      acc, memory, obs)  # fmt: skip
    return hi
