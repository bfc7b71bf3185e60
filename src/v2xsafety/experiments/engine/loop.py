"""The engine's time loop: :func:`kernel`, one compiled kernel for every control law.

The loop body is "control, step, measure" (docs/model.md, "The engine's block layout"):
every ``T_s`` the controller lane by lane (observe, the law, eq. (4), and the request's
limits), every ``dt`` the vehicle step of the whole block through its C callback, then
the contact test and the per-step metrics; the rare work (impacts, trace samples, the end
of a lane's scenario, set-up and final metrics) is in :mod:`.lanes`, called when due.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from v2xsafety.control.laws.base import N_OBS
from v2xsafety.control.trigger import trigger
from v2xsafety.experiments.engine.callback import _call_law, _call_step, _plane, _row
from v2xsafety.experiments.engine.lanes import (
    _observe,
    accumulate_metrics,
    contacts,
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


@njit(cache=True, nogil=True)
def kernel(
    lo, hi, state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t, lead_v,
    seed, scen_ids, trace, n_trace, out, step_addr, law_addr,
):  # fmt: skip
    """The engine's batch kernel: blocks ``lo .. hi - 1`` of BS scenarios in turn, without
    the GIL (:func:`.batch.run_kernel` runs one call per thread on contiguous ranges of
    blocks).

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
    """
    n = W.shape[0]
    nb = timing.shape[0]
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
    # what the blocks share: bumper offsets (CG to CG minus half of both lengths)
    gap_len = np.zeros(n)
    mass = np.zeros(n)
    for i in range(n):
        if i > 0:
            gap_len[i] = 0.5 * (lengths[i - 1] + lengths[i])
        mass[i] = vp[vrow[i], vk.P_MASS]
    ws = np.empty(vk.NW * BS)  # the vehicle step's work array, reused by every step
    for bl in range(lo, hi):
        b0 = bl * BS
        nl = min(BS, nb - b0)  # lanes holding a run; the rest are padding
        # --- the block: vehicle states (lanes innermost) and their parameters ---
        st = np.zeros((n, vk.NS * BS))
        pl = np.zeros((n, NPL * BS))
        krow = np.empty((n, BS), dtype=np.int64)
        load_block(st, pl, krow, state, vp, vrow, b0, nl)
        # --- per lane ---
        live = np.zeros(BS, dtype=np.bool_)
        traced = np.zeros(BS, dtype=np.bool_)
        t_end = np.zeros(BS)  # end of the last controller step simulated [s]
        t_lead0 = np.zeros(BS)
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
        # held: stood still after being informed, holds its brakes from then on (also
        # when pushed); standing: held and standing still now (the metrics' "stopped")
        held = np.zeros((n, BS), dtype=np.bool_)
        standing = np.zeros((n, BS), dtype=np.bool_)
        # the per-step metrics' accumulators, planes A_* (lanes innermost)
        acc = np.empty((NACC, n, BS))
        n_traced = start_lanes(
            live, traced, t_lead0, keys, out, acc, b0, nl, n_trace, lead_start, danger_k, ts,
            seed, scen_ids,
        )  # fmt: skip
        step = 0
        if n_traced > 0:
            trace_sample(trace, b0, np.int64(0), st, nl, n, u_ctrl, theta, live, traced)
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
                    if held[i, j] and standing[i, j] != slow:  # came to rest, or pushed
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
                        u = _call_law(law_addr, i, obs_j, W, theta[i, j], law_row)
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
                        step_addr, _row(st, i), _row(pl, i), vp, _row(krow, i),
                        _row(a_req, i), dt, live, ws,
                    )  # fmt: skip
                step += 1
                tt = step * dt
                if count_contacts(st, live, n, gap_len) > 0:
                    contacts(
                        st, live, n, gap_len, mass, contact, cfg[C_REST], cfg[C_IMPV], tt,
                        acc, n_imp, dv_imp,
                    )  # fmt: skip
                accumulate_metrics(st, live, n, gap_len, dt, tt, acc)
                if n_traced > 0 and step % trace_every == 0:
                    trace_sample(
                        trace, b0, step // trace_every, st, nl, n, u_ctrl, theta, live,
                        traced,
                    )  # fmt: skip
            # a lane in which nothing can move any more stops being live
            n_live = retire_lanes(
                st, live, held, traced, t_end, (k + 1) * ts, contact, gap_len, trace, b0,
                nl, step // trace_every + 1, u_ctrl, theta,
            )  # fmt: skip
            if n_live == 0:
                break
        # --- the final metrics of each run, and its final state ---
        final_metrics(
            out, state, st, b0, nl, gap_len, held, standing, x_brake, t_end, n_imp,
            dv_imp, acc,
        )  # fmt: skip
