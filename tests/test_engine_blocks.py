"""The engine steps blocks of BS scenarios, lanes innermost (issue 20): every run's result
is that of the run alone, whatever the batch, its size (not a multiple of BS), its order
and the thread count; and the block kernels agree with the row kernels bit for bit."""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from v2xsafety.control.laws import register_law
from v2xsafety.control.laws.base import O_GAP, O_V
from v2xsafety.experiments import engine, simulate_platoon
from v2xsafety.experiments import platoon as platoon_mod
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle import pack_vehicle_params
from v2xsafety.vehicle.contact import resolve_contacts, resolve_contacts_lane

BS = engine.BS
BIG = 3 * BS + 5  # runs 0 .. BIG-1: four blocks, the last one holding 5 runs
# (first run, number of runs) of smaller batches: 1, BS - 1 and BS + 1 runs, starting
# off the block boundaries of the big batch
SUBSETS = ((BIG - 1, 1), (5, BS - 1), (BS + 2, BS + 1))


@njit
def _blocks_gap_law(i, obs, W, theta_i, row):
    return row[0] * (obs[i, O_GAP] - 5.0) + row[1] * (obs[i - 1, O_V] - obs[i, O_V])


register_law("blocks_plugin_law", _blocks_gap_law, pack=lambda sc: [0.5, 1.2], replace=True)

NOISE = "controller.noise_variance_m2ps4=0.01"  # the runs' noise: every lane differs
# name -> (case, overrides, scheme); NC collides in Case 2 (contact resolved)
CONFIGS = {
    "consensus": ("case2", [NOISE], "SV2I"),
    "consensus-nc": ("case2", [NOISE], "NC"),
    "acc": ("case2", ["controller.law=acc", NOISE], "SV2I"),
    "cacc": ("case2", ["controller.law=cacc", NOISE], "V2I"),
    "aeb": ("case2", ["controller.law=aeb", NOISE], "SV2I"),
    "plugin": ("case2", ["controller.law=blocks_plugin_law", NOISE], "SV2I"),
    "pitch": ("case2", ["vehicle.load_transfer=pitch", NOISE], "NC"),
    "bosch": ("case2", ["abs.cycle=bosch", NOISE], "NC"),
    "no-contact": ("case2", ["contact.enabled=false", NOISE], "NC"),
    "case1": ("case1", [NOISE], "SV2I"),
}


def _run(name, first_run, n_runs):
    case, sets, scheme = CONFIGS[name]
    sc = case_scenario(case, sets)
    return simulate_platoon(
        sc, scheme=scheme, n_runs=n_runs, first_run=first_run, n_trace=n_runs, warn=False
    )


def _bits(a):
    """The bytes of a float array (NaN == NaN, -0.0 != 0.0)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _assert_same_runs(big, small, first_run):
    n = small.traces.shape[0]
    for m, a in small.metrics.items():
        np.testing.assert_array_equal(
            _bits(a), _bits(big.metrics[m][first_run : first_run + n]), err_msg=m
        )
    np.testing.assert_array_equal(_bits(small.traces), _bits(big.traces[first_run : first_run + n]))


@pytest.mark.parametrize("name", list(CONFIGS))
def test_a_run_does_not_depend_on_its_batch(name):
    """Batches of 1, BS - 1, BS + 1 and 3 BS + 5 runs, off the block boundaries: each run's
    metrics and trace bit for bit those of the same run in the big batch."""
    big = _run(name, 0, BIG)
    # the runs really differ, and end at different times (the lanes are frozen one by one)
    assert len(set(big.traces[:, 1, -1, 0].tolist())) > BIG // 2  # the follower's final x
    assert len(set(big.metrics["stop_time_s"][:, 1].tolist())) > 1
    for first, n in SUBSETS:
        _assert_same_runs(big, _run(name, first, n), first)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread only")
@pytest.mark.parametrize("name", ["consensus", "aeb", "plugin"])
def test_a_run_does_not_depend_on_the_thread_count(name):
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = _run(name, 0, BIG)
        numba.set_num_threads(2)
        two = _run(name, 0, BIG)
    finally:
        numba.set_num_threads(before)
    _assert_same_runs(one, two, 0)


def _kernel_inputs(name, n_runs, n_trace):
    """The arguments ``simulate_platoon`` hands ``run_kernel`` for config ``name``."""
    calls = []

    def spy(state, *args, **kw):
        calls.append((state.copy(), args, kw))
        return engine.run_kernel(state, *args, **kw)

    mp = pytest.MonkeyPatch()
    mp.setattr(platoon_mod, "run_kernel", spy)
    try:
        case, sets, scheme = CONFIGS[name]
        simulate_platoon(case_scenario(case, sets), scheme=scheme, n_runs=n_runs,
                         n_trace=n_trace, warn=False)  # fmt: skip
    finally:
        mp.undo()
    return calls[0]


# (threads, chunks of blocks or None for the guided default, given the block count)
_SINGLE = lambda nb: [(b, b + 1) for b in range(nb)][::-1]  # noqa: E731
SCHEDULES = {
    "one thread": (1, None),
    "two threads, guided": (2, None),
    "two threads, static halves": (2, lambda nb: [(0, nb // 2), (nb // 2, nb)]),
    "three threads, single blocks from the end": (3, _SINGLE),
    "two threads, uneven chunks": (2, lambda nb: [(0, 1), (1, nb - 1), (nb - 1, nb)]),
}


@pytest.mark.parametrize(
    ("name", "n_runs", "n_trace"),
    [("consensus-nc", 77, 77), ("aeb", 77, 77), ("consensus", 2000, 40)],
)
def test_a_run_does_not_depend_on_the_schedule(name, n_runs, n_trace, monkeypatch):
    """Batches that do not divide into blocks (77 runs: 2 blocks and 13 runs; 2,000 runs:
    62 blocks and 16 runs), run on 1, 2 and 3 threads under the guided schedule and
    others (static halves, single blocks in reverse order, uneven chunks): metrics,
    traces and final states bit for bit the same."""
    from v2xsafety.experiments.engine import batch, callback

    state, args, kw = _kernel_inputs(name, n_runs, n_trace)
    nb = (n_runs + BS - 1) // BS
    results = {}
    real = batch._run_blocks
    for label, (n_thr, chunks) in SCHEDULES.items():
        todo = None if chunks is None else chunks(nb)
        monkeypatch.setattr(
            batch, "_run_blocks",
            lambda k, n, a, t=n_thr, c=todo: real(k, n, a, n_threads=t, chunks=c),
        )  # fmt: skip
        # as in a new process: the impacts' callback not there yet, so a block whose
        # bumpers meet stops, and runs again from its start with it
        monkeypatch.setattr(callback, "_contacts_c_cache", [])
        st_ = state.copy()
        out, trace = engine.run_kernel(st_, *args, **kw)
        results[label] = (out, trace, st_)
        collided = bool(np.any(out[:, 1:, engine.M_COLL] == 1.0))
        assert bool(callback._contacts_c_cache) == collided, label  # compiled when needed
    ref = results["one thread"]
    assert len(set(ref[0][:, 1, engine.M_TSTOP].tolist())) > 1  # the runs differ
    if name == "consensus-nc":  # collisions: the restart was taken
        assert np.any(ref[0][:, 1, engine.M_COLL] == 1.0)
    for label, res in results.items():
        for a, b in zip(res, ref, strict=True):
            np.testing.assert_array_equal(_bits(a), _bits(b), err_msg=label)


def test_a_batch_without_contact_does_not_compile_the_impacts(monkeypatch):
    """The impacts' C callback (lanes.contacts, about 1 CPU-s cold) is asked for only
    when bumpers meet: not by Case 2 under V2I, by Case 2 under NC (a collision)."""
    from v2xsafety.experiments.engine import callback

    monkeypatch.setattr(callback, "_contacts_c_cache", [])
    res = _run("consensus", 0, BS + 3)  # SV2I
    assert not np.any(res.metrics["collision"] == 1.0)
    assert callback._contacts_c_cache == []
    res = _run("consensus-nc", 0, 3)
    assert np.any(res.metrics["collision"] == 1.0)
    assert len(callback._contacts_c_cache) == 1


@settings(max_examples=200, deadline=None)
@given(n_blocks=st.integers(1, 400), n_threads=st.integers(1, 8))
def test_the_guided_chunks_cover_the_blocks_once_largest_first(n_blocks, n_threads):
    chunks = engine.guided_chunks(n_blocks, n_threads)
    assert chunks[0][0] == 0 and chunks[-1][1] == n_blocks
    assert all(a[1] == b[0] for a, b in zip(chunks[:-1], chunks[1:], strict=True))  # contiguous
    sizes = [hi - lo for lo, hi in chunks]
    assert min(sizes) >= 1 and sizes == sorted(sizes, reverse=True)
    assert sizes[0] <= max(1, n_blocks // (2 * n_threads))  # no thread takes half the batch
    assert sizes[-1] == 1  # the end is single blocks


def callback_address():
    from v2xsafety.experiments.engine import callback

    return callback._contacts_address()


def test_run_blocks_runs_every_block_once_and_hands_on_an_error():
    from v2xsafety.experiments.engine import batch

    seen = []
    lock = __import__("threading").Lock()

    def kernel(lo, hi, tag):
        with lock:
            seen.extend(range(lo, hi))

    batch._run_blocks(kernel, 63, ("x",), n_threads=2)
    assert sorted(seen) == list(range(63))

    # a kernel that stops short (bumpers met, no impacts' callback: the last argument 0)
    # is run again from the block it stopped at, with the callback's address
    calls = []

    def short(lo, hi, addr):
        with lock:
            calls.append((lo, hi, addr))
        return lo if addr == 0 and lo <= 40 < hi else hi

    batch._run_blocks(short, 63, (np.int64(0),), n_threads=2)
    again = [c for c in calls if c[2] != 0]
    assert again and all(c[2] == callback_address() for c in again)
    assert any(lo == 40 or lo <= 40 < hi for lo, hi, a in again)

    def failing(lo, hi):
        if lo <= 40 < hi:
            raise ValueError("block 40")

    with pytest.raises(ValueError, match="block 40"):
        batch._run_blocks(failing, 63, (), n_threads=2)


def test_an_interrupt_outside_a_kernel_call_stops_the_helper_threads():
    """An interrupt that reaches the caller's thread between two kernel calls (here while
    it takes its third chunk) is raised only after the other threads have stopped: they
    take no further chunk, and none runs on in the background."""
    import threading
    import time

    from v2xsafety.experiments.engine import batch

    main = threading.get_ident()

    class Chunks:
        """Single blocks; the caller's thread is interrupted as it takes its third."""

        def __iter__(self):
            taken = 0
            for b in range(400):
                if threading.get_ident() == main:
                    taken += 1
                    if taken == 3:
                        raise KeyboardInterrupt
                yield (b, b + 1)

    seen = []

    def kernel(lo, hi):
        time.sleep(0.002)
        seen.append(lo)

    before = threading.active_count()
    with pytest.raises(KeyboardInterrupt):
        batch._run_blocks(kernel, 400, (), n_threads=2, chunks=Chunks())
    assert threading.active_count() == before  # the helper ended before the raise
    n_done = len(seen)
    time.sleep(0.05)
    assert len(seen) == n_done < 400  # and it took no chunk after the interrupt


def test_the_kernel_compiles_in_the_callers_thread_and_no_helper_compiles_after_an_interrupt(
    monkeypatch,
):
    """With two threads the kernel is first called on an empty range in the caller's
    thread (its cold compile happens there, where an interrupt stops it), and a helper
    that meets bumpers after the caller was interrupted compiles no impacts' callback
    (before, it did, and the interrupt waited for that compile)."""
    import threading
    import time

    from v2xsafety.experiments.engine import batch

    main = threading.get_ident()
    calls = []
    interrupted = threading.Event()

    def kernel(lo, hi, addr):
        calls.append((threading.get_ident(), lo, hi))
        if lo == hi:
            return hi
        interrupted.wait(10.0)  # meets bumpers only after the caller was interrupted
        time.sleep(0.2)
        return lo  # bumpers met in its first block, no callback yet (addr 0)

    compiled = []
    monkeypatch.setattr(batch, "_contacts_address", lambda: compiled.append(1) or 7)

    class Chunks:
        """Single blocks; the caller's thread is interrupted as it takes its first."""

        def __iter__(self):
            for b in range(40):
                if threading.get_ident() == main:
                    interrupted.set()
                    raise KeyboardInterrupt
                yield (b, b + 1)

    with pytest.raises(KeyboardInterrupt):
        batch._run_blocks(kernel, 40, (np.int64(0),), n_threads=2, chunks=Chunks())
    assert calls[0] == (main, 0, 0)  # the compile's call: the caller's, before any other
    assert compiled == []  # nothing compiled once the caller was interrupted


@pytest.mark.parametrize("name", ["consensus-nc", "aeb", "plugin"])
def test_a_run_does_not_depend_on_the_order_of_the_batch(name, monkeypatch):
    """The kernel's inputs permuted (runs in another order and other blocks): each run's
    results are the same."""
    calls = []

    def spy(state, *args, **kw):
        calls.append((state.copy(), args, kw))
        return engine.run_kernel(state, *args, **kw)

    monkeypatch.setattr(platoon_mod, "run_kernel", spy)
    _run(name, 0, BIG)
    (state, args, kw) = calls[0]
    vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t, lead_v, seed, ids, _ = args
    out, trace = engine.run_kernel(state.copy(), *args[:-1], BIG, **kw)
    rng = np.random.default_rng(7)
    perm = rng.permutation(BIG)
    n = timing.shape[1]
    rows = (perm[:, None] * n + np.arange(n)).ravel()
    out_p, trace_p = engine.run_kernel(
        state[rows], vp, vrow, lengths, timing[perm], danger_k[perm], W, law_rows[perm],
        cfg, lead_t, lead_v, seed, ids[perm], BIG, **kw,
    )  # fmt: skip
    np.testing.assert_array_equal(_bits(out_p), _bits(out[perm]))
    np.testing.assert_array_equal(_bits(trace_p), _bits(trace[perm]))


def test_run_kernel_leaves_the_final_state_in_state():
    """As the row engine did: ``state`` holds every vehicle's final state after the run."""
    calls = []

    def spy(state, *args, **kw):
        res = engine.run_kernel(state, *args, **kw)
        calls.append(state.copy())
        return res

    mp = pytest.MonkeyPatch()
    mp.setattr(platoon_mod, "run_kernel", spy)
    try:
        res = _run("consensus-nc", 0, BS + 3)
    finally:
        mp.undo()
    final = calls[0].reshape(BS + 3, -1, vk.NS)
    np.testing.assert_array_equal(final[:, :, vk.S_X], res.traces[:, :, -1, 0])
    np.testing.assert_array_equal(final[:, :, vk.S_V], res.traces[:, :, -1, 1])


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    steps=st.integers(1, 40),
    load=st.sampled_from(["quasi_static", "pitch"]),
)
def test_block_step_is_the_row_step_lane_by_lane(seed, steps, load):
    """``step_block`` (engine's import) on BS lanes of mixed vehicles, speeds and requests
    equals ``vk.vehicle_step_row`` on each lane's row bit for bit; dead lanes stay as they
    are, bit for bit."""
    from v2xsafety.experiments.engine import NPL, init_lanes, lane_params, step_block

    rng = np.random.default_rng(seed)
    sc = case_scenario("case2", [f"vehicle.load_transfer={load}"])
    vp0 = np.asarray(platoon_mod._vehicle_rows(sc)[0])
    vp = np.vstack([vp0, pack_vehicle_params()[None, :]])
    krow = rng.integers(0, vp.shape[0], BS).astype(np.int64)
    v0 = rng.uniform(0.0, 40.0, BS)
    pl = np.zeros(NPL * BS)
    lane_params(pl, vp, krow)
    cols = [vk.param_column(c) for c in range(NPL)]  # the P_* before the table, the L_*
    np.testing.assert_array_equal(pl.reshape(NPL, BS).T, vp[krow][:, cols])
    blk = np.zeros(vk.NS * BS)
    init_lanes(blk, v0, pl)
    rows = np.zeros((BS, vk.NS))
    for j in range(BS):
        vk.init_state_row(rows, j, v0[j], vp, krow[j])
    np.testing.assert_array_equal(_bits(blk.reshape(vk.NS, BS).T), _bits(rows))
    a_req = rng.choice([-np.inf, -9.0, -3.0, 0.0, 1.5], BS)
    for _ in range(steps):
        live = rng.random(BS) < 0.7
        before = blk.copy()
        step_block(blk, pl, vp, krow, a_req, 0.001, live)
        for j in np.nonzero(live)[0]:
            vk.vehicle_step_row(rows, j, a_req[j], vp, krow[j], 0.001)
        lanes = blk.reshape(vk.NS, BS).T
        np.testing.assert_array_equal(_bits(lanes), _bits(rows))
        dead = ~live
        np.testing.assert_array_equal(_bits(lanes[dead]), _bits(before.reshape(vk.NS, BS).T[dead]))


@settings(max_examples=100, deadline=None)
@given(
    n=st.integers(2, 6),
    j=st.integers(0, BS - 1),
    seed=st.integers(0, 2**32 - 1),
    e=st.floats(0.0, 1.0),
)
def test_contact_on_a_lane_is_the_contact_on_rows(n, j, seed, e):
    """``resolve_contacts_lane`` on lane j of a block is ``resolve_contacts`` on the
    string's rows, bit for bit (pile-ups included), and leaves the other lanes alone."""
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(3.5, 12.0, n)
    gap_len = np.r_[0.0, 0.5 * (lengths[:-1] + lengths[1:])]
    mass = rng.uniform(800.0, 40000.0, n)
    rows = np.zeros((n, vk.NS))
    rows[:, vk.S_V] = rng.uniform(0.0, 30.0, n)
    rows[:, vk.S_X] = -np.cumsum(gap_len + rng.uniform(-0.3, 0.2, n))
    blk = rng.normal(size=(n, vk.NS * BS))
    blk[:, vk.S_X * BS + j] = rows[:, vk.S_X]
    blk[:, vk.S_V * BS + j] = rows[:, vk.S_V]
    others = blk.copy()
    ni_r, dv_r, ni_l, dv_l = (np.zeros(n) for _ in range(4))
    a = resolve_contacts(rows, 0, n, gap_len, mass, e, 0.1, ni_r, dv_r)
    b = resolve_contacts_lane(blk, BS, j, n, gap_len, mass, e, 0.1, ni_l, dv_l)
    assert a == b
    np.testing.assert_array_equal(_bits(blk[:, vk.S_X * BS + j]), _bits(rows[:, vk.S_X]))
    np.testing.assert_array_equal(_bits(blk[:, vk.S_V * BS + j]), _bits(rows[:, vk.S_V]))
    np.testing.assert_array_equal(_bits(ni_l), _bits(ni_r))
    np.testing.assert_array_equal(_bits(dv_l), _bits(dv_r))
    blk[:, vk.S_X * BS + j] = others[:, vk.S_X * BS + j]
    blk[:, vk.S_V * BS + j] = others[:, vk.S_V * BS + j]
    np.testing.assert_array_equal(_bits(blk), _bits(others))


def test_the_engine_calls_the_block_step_through_its_c_callback_unchanged():
    """The engine calls the block step through a C callback (block_step_cfunc of
    step_prepared, each vehicle's work array prepared once per block by prepare_block):
    on the same block it gives the direct call's result (step_block, which prepares at
    every step) bit for bit, also when lanes leave ``live`` after the preparation, and it
    is keyed on the step's own source file (numba then recompiles it when that file
    changes)."""
    import ctypes

    from v2xsafety.experiments.engine import NPL, block_step_cfunc, lane_params, step_block
    from v2xsafety.experiments.engine.loop import prepare_block
    from v2xsafety.vehicle.kernels import NW, step_prepared

    cb = block_step_cfunc(step_prepared)
    assert cb._pyfunc.__code__.co_filename == step_block.py_func.__code__.co_filename
    rng = np.random.default_rng(3)
    vp = np.vstack([pack_vehicle_params(), pack_vehicle_params()])
    krow = rng.integers(0, 2, BS).astype(np.int64)
    pl = np.zeros(NPL * BS)
    lane_params(pl, vp, krow)
    blk = np.zeros(vk.NS * BS)
    engine.init_lanes(blk, rng.uniform(5.0, 40.0, BS), pl)
    a_req = rng.choice([-np.inf, -4.0, 0.0, 1.0], BS)
    live = rng.random(BS) < 0.8
    direct = blk.copy()
    ws = np.full((1, NW * BS), np.nan)  # any contents: prepared, then written before read
    nmax, flags = np.zeros(1), np.zeros(1, dtype=np.int64)
    prepare_block(pl.reshape(1, -1), ws, live, 0.001, nmax, flags)
    for s in range(30):
        if s == 15:  # lanes leave live (as the engine retires them); none joins
            live &= rng.random(BS) < 0.5
        step_block(direct, pl, vp, krow, a_req, 0.001, live)
        p = [ctypes.c_void_p(a.ctypes.data) for a in (blk, pl, vp)]
        cb.ctypes(*p, vp.shape[0], vp.shape[1], ctypes.c_void_p(krow.ctypes.data),
                  ctypes.c_void_p(a_req.ctypes.data), ctypes.c_void_p(live.ctypes.data),
                  ctypes.c_void_p(ws.ctypes.data), nmax[0], int(flags[0]))  # fmt: skip
    np.testing.assert_array_equal(_bits(blk), _bits(direct))


def _law_rows(name):
    """The law rows and neighbour graph the engine gets for config ``name`` (small batch)."""
    calls = []

    def spy(state, vp, vrow, lengths, timing, danger_k, W, law_rows, *args, **kw):
        calls.append((W.copy(), law_rows.copy(), kw.get("law_kernel")))
        return engine.run_kernel(state, vp, vrow, lengths, timing, danger_k, W, law_rows,
                                 *args, **kw)  # fmt: skip

    mp = pytest.MonkeyPatch()
    mp.setattr(platoon_mod, "run_kernel", spy)
    try:
        _run(name, 0, 3)
    finally:
        mp.undo()
    return calls[0]


@pytest.mark.parametrize("name", ["consensus", "acc", "cacc", "aeb", "plugin"])
def test_the_law_through_its_c_callback_is_the_direct_call(name):
    """The engine calls every law through its C callback (law_cfunc): on the same
    observations (memory cells included), graph, trigger and row it returns the direct
    call's request bit for bit, and leaves ``obs`` as the direct call does."""
    import ctypes

    from v2xsafety.control.laws._dispatch import builtin_law, law_of_rows
    from v2xsafety.control.laws.base import N_OBS

    W, law_rows, law_kernel = _law_rows(name)
    law = builtin_law if law_kernel is None else law_kernel
    # the engine calls a batch of one built-in law through that law's own callback
    cb = engine.law_cfunc(law if law_kernel is not None else law_of_rows(law_rows))
    rng = np.random.default_rng(11)
    n = W.shape[0]
    W = np.ascontiguousarray(W, dtype=np.float64)
    row = np.ascontiguousarray(law_rows[0], dtype=np.float64)
    for _ in range(20):
        obs = rng.normal(scale=10.0, size=(n, N_OBS))
        obs_c = obs.copy()
        for i in range(1, n):
            theta = float(rng.integers(0, 2))
            u = law(i, obs, W, theta, row)
            u_c = cb.ctypes(i, ctypes.c_void_p(obs_c.ctypes.data), n, N_OBS,
                            ctypes.c_void_p(W.ctypes.data), theta,
                            ctypes.c_void_p(row.ctypes.data), row.shape[0])  # fmt: skip
            assert _bits(np.array([u_c])) == _bits(np.array([u])), (i, u, u_c)
        np.testing.assert_array_equal(_bits(obs_c), _bits(obs))


def test_one_engine_kernel_serves_every_law():
    """Built-in laws and a user's plugin law all run in the one cached engine kernel (a
    law is a C callback): running them compiles no second specialisation of it."""
    for name in ("consensus", "acc", "plugin"):
        _run(name, 0, 2)
    assert len(engine.kernel.signatures) == 1


@pytest.mark.parametrize("name", ["consensus", "acc", "cacc", "aeb"])
def test_call_law_is_the_law_bit_for_bit(name):
    """callback.call_law (the law through the engine's C callback, as initial_requests and
    so the equilibrium warning call it) gives the law's own value and memory bit for bit."""
    from v2xsafety.control.laws.base import N_OBS, O_MEM, O_P, O_VE, O_X
    from v2xsafety.experiments.engine.callback import call_law

    sc = case_scenario("case2", [f"controller.law={name}"])
    law = sc.law_part()
    row = platoon_mod.parts.law_row(sc, law)
    W = platoon_mod.adjacency(2, sc.controller.topology)
    rng = np.random.default_rng(7)
    for _ in range(20):
        obs = np.zeros((2, N_OBS))
        obs[:, :O_MEM] = rng.normal(0.0, 10.0, (2, O_MEM))
        obs[1, O_X], obs[1, O_P], obs[1, O_VE] = -20.0, rng.normal(), rng.normal()
        mem_c, mem_d = obs.copy(), obs.copy()
        got = call_law(law.kernel, 1, mem_c, W, 1.0, row)
        want = float(law.kernel.py_func(1, mem_d, W, 1.0, row))  # the law's Python source
        assert got == want or (np.isnan(got) and np.isnan(want))
        assert np.array_equal(mem_c, mem_d, equal_nan=True)  # the memory it writes


def test_the_equilibrium_check_compiles_no_law_dispatcher(tmp_path):
    """initial_requests calls the law through its C callback: on an empty cache the law's
    dispatcher is never compiled (it was, for aeb about 0.6 CPU-s of a cold first run)."""
    code = (
        "import warnings; warnings.simplefilter('ignore')\n"
        "from v2xsafety.experiments.paper import case_scenario\n"
        "from v2xsafety.experiments.platoon import initial_requests\n"
        "sc = case_scenario('case2', ['controller.law=aeb'])\n"
        "print(initial_requests(sc)[0], len(sc.law_part().kernel.signatures))\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.split()  # fmt: skip
    assert float(out[0]) < 0.0 and out[1] == "0"
