"""The engine's batch: the Python side of the kernel (:func:`run_kernel`), which packs
the arrays, takes the addresses of the law's and the vehicle step's C callbacks and
shares the blocks out over threads (a dynamic, guided schedule: :func:`_run_blocks`).
"""

from __future__ import annotations

import threading

import numba
import numpy as np
from numba import njit

from v2xsafety.control.laws._dispatch import law_of_rows
from v2xsafety.control.laws.base import N_MEM
from v2xsafety.experiments.engine.callback import (
    _contacts_address,
    _law_address,
    _step_address,
)
from v2xsafety.experiments.engine.layout import C_EVERY, C_NCTRL, C_SUB, NCH, NM
from v2xsafety.experiments.engine.loop import kernel
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.kernels import BS

__all__ = ["guided_chunks", "init_rows", "run_kernel"]


@njit(cache=True)
def init_rows(state, v0, x0, vp, vrow):
    """Every vehicle row r rolling freely at speed ``v0[r]`` [m/s] from ``x0[r]`` [m].

    Row r is vehicle ``r % N`` of its scenario, whose parameters are ``vp[vrow[r % N]]``.
    """
    n = vrow.shape[0]
    for r in range(state.shape[0]):
        vk.init_state_row(state, r, v0[r], vp, vrow[r % n])
        state[r, vk.S_X] = x0[r]


def guided_chunks(n_blocks: int, n_threads: int) -> list[tuple[int, int]]:
    """The blocks ``0 .. n_blocks - 1`` cut into contiguous chunks ``(lo, hi)``, largest
    first (a guided schedule): each chunk is the blocks left over ``2 n_threads``, at
    least one block, so the threads start on large chunks (few calls) and end on single
    blocks (an uneven end costs at most about one block).

    >>> guided_chunks(10, 2)
    [(0, 2), (2, 4), (4, 5), (5, 6), (6, 7), (7, 8), (8, 9), (9, 10)]
    """
    chunks, lo, div = [], 0, 2 * max(1, n_threads)
    while lo < n_blocks:
        hi = lo + max(1, (n_blocks - lo) // div)
        chunks.append((lo, hi))
        lo = hi
    return chunks


def _run_blocks(kernel, n_blocks, args, n_threads=None, chunks=None):
    """``kernel(lo, hi, *args)`` over the blocks on ``n_threads`` threads (default
    ``numba.get_num_threads()``), scheduled dynamically: the chunks of blocks
    (``chunks``, default :func:`guided_chunks`) are handed out in turn, each to the
    first thread that is free (the caller's thread is one of them), so a thread that is
    held up (another process on its core) takes fewer blocks instead of delaying the
    batch.  A block's result depends neither on its chunk nor on its thread: every block
    is set up, stepped and measured within one call, from the batch's inputs alone.

    A call costs about 2 us of Python (numba's dispatch of the ~20 arguments, under the
    GIL) against about 7 ms a block of Case 2; the kernel runs without the GIL.

    With more than one thread the kernel is first called on an empty range (``kernel(0,
    0, *args)``) in the caller's thread, so that its cold compile happens there, where an
    interrupt stops it.

    The last argument is the address of the impacts' C callback, 0 while no run of the
    process has needed them (:func:`.loop.kernel`): a call that returns a block ``b <
    hi`` stopped there because bumpers met, and the range is run again from ``b`` with
    the callback compiled (or loaded from the cache) and its address in ``args``.
    """
    n_thr = numba.get_num_threads() if n_threads is None else n_threads
    n_thr = max(1, min(n_thr, n_blocks))
    todo = guided_chunks(n_blocks, n_thr) if chunks is None else chunks
    lock = threading.Lock()
    shared = [args]
    failed: list[BaseException] = []

    def run(lo, hi):
        while True:
            a = shared[0]
            done = kernel(lo, hi, *a)
            if done is None or done >= hi:
                return
            with lock:  # bumpers met in block `done`: the impacts' callback, then again
                if failed:  # another thread failed or the caller was interrupted
                    return  # (it may have been compiling the callback: not again here)
                if shared[0][-1] == 0:
                    shared[0] = shared[0][:-1] + (np.int64(_contacts_address()),)
                elif a[-1] != 0:
                    raise RuntimeError(f"the engine stopped at block {done} with its impacts")
            lo = done

    if n_thr == 1:
        for lo, hi in todo:
            run(lo, hi)
        return
    # compiled (or loaded) here, in the caller's thread, on an empty range: an interrupt
    # of a cold compile stops the call at once, where a helper waiting on numba's
    # compiler lock would have compiled the kernel again (about 10 s) before it stopped
    kernel(0, 0, *shared[0])
    queue = iter(todo)

    def work():
        while not failed:
            with lock:
                chunk = next(queue, None)
            if chunk is None:
                return
            try:
                run(*chunk)
            except BaseException as e:  # handed to the caller; the other threads stop
                failed.append(e)
                return

    helpers = [threading.Thread(target=work, daemon=True) for _ in range(n_thr - 1)]
    for h in helpers:
        h.start()
    try:
        work()
        for h in helpers:
            h.join()
    except BaseException as e:  # e.g. an interrupt outside a kernel call: stop the helpers
        failed.append(e)
        for h in helpers:
            h.join()  # each ends after its current chunk
        raise
    if failed:
        raise failed[0]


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
        np.int64(_contacts_address(compile_=False)),  # 0: compiled when bumpers first meet
    )
    n_blocks = (nb + BS - 1) // BS
    _run_blocks(kernel, n_blocks, args)
    return out, trace
