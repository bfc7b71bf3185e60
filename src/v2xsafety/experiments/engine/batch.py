"""The engine's batch: the Python side of the kernel (:func:`run_kernel`), which packs
the arrays, takes the addresses of the law's and the vehicle step's C callbacks and
shares the blocks out over threads.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numba import njit

from v2xsafety.control.laws._dispatch import law_of_rows
from v2xsafety.control.laws.base import N_MEM
from v2xsafety.experiments.engine.callback import _law_address, _step_address
from v2xsafety.experiments.engine.layout import C_EVERY, C_NCTRL, C_SUB, NCH, NM
from v2xsafety.experiments.engine.loop import kernel
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.kernels import BS

__all__ = ["init_rows", "run_kernel"]


@njit(cache=True)
def init_rows(state, v0, x0, vp, vrow):
    """Every vehicle row r rolling freely at speed ``v0[r]`` [m/s] from ``x0[r]`` [m].

    Row r is vehicle ``r % N`` of its scenario, whose parameters are ``vp[vrow[r % N]]``.
    """
    n = vrow.shape[0]
    for r in range(state.shape[0]):
        vk.init_state_row(state, r, v0[r], vp, vrow[r % n])
        state[r, vk.S_X] = x0[r]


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
    memory: np.ndarray | None = None,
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
        A user law's kernel; None runs the built-in law coded in ``law_rows[:, 0]``
        (that law's own kernel when every row has the same code, else the switch over
        all of them: :func:`v2xsafety.control.laws._dispatch.law_of_rows`).  Either is
        called through its C callback (:func:`.callback.law_cfunc`: cached for the
        built-in laws, compiled once per process for a user's law), by the one cached
        :func:`.loop.kernel`.
    memory : ndarray (B, N, N_MEM), optional
        Filled with each run's law memory cells at its end (``obs[i, O_MEM:]``), from
        which the law's published events are read; None keeps none.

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
    law_rows = np.ascontiguousarray(law_rows, dtype=np.float64)
    law = law_of_rows(law_rows) if law_kernel is None else law_kernel
    args = (
        state,
        vp,
        np.ascontiguousarray(vrow, dtype=np.int64),
        np.ascontiguousarray(lengths, dtype=np.float64),
        np.ascontiguousarray(timing, dtype=np.int64),
        np.ascontiguousarray(danger_k, dtype=np.int64),
        np.ascontiguousarray(W, dtype=np.float64),
        law_rows,
        np.ascontiguousarray(cfg, dtype=np.float64),
        np.ascontiguousarray(lead_t, dtype=np.float64),
        np.ascontiguousarray(lead_v, dtype=np.float64),
        np.uint64(seed),
        scen_ids,
        trace,
        int(n_trace),
        out,
        np.zeros((0, n, N_MEM)) if memory is None else memory,
        np.int64(_step_address(vk.needs_full_step(vp))),  # the lite step if it suffices
        np.int64(_law_address(law)),
    )
    n_blocks = (nb + BS - 1) // BS
    _run_blocks(kernel, n_blocks, args)
    return out, trace
