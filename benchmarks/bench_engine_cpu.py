"""CPU time per scenario of the platoon engine on one thread (not a timed test).

Usage: ``NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_engine_cpu.py [--runs B]
[--repeat R] [--law L] [--set SECTION.KEY=VALUE ...] [--threads T] [--trivial-step]
[--speedup T] [--occupancy T] [--json] [--perf-map]`` (e.g. ``--set
vehicle.load_transfer=pitch``: the case files keep the quasi-static load transfer).  Case
2 of the paper under NC, V2I and SV2I, one batch of B runs, best of R, measured in
process CPU time: on a shared machine this moves far less with the other load than wall
time does, so it is the figure to compare two versions of the engine with (run both
alternately).

``--threads T`` (T > 1) measures wall time instead, with T numba threads (start the
process with ``NUMBA_NUM_THREADS >= T``); ``--wall`` measures wall time on one thread: the
parallel speed-up is the rate of ``--threads 2`` over that of ``--wall`` (on an idle
machine).

``--speedup T`` measures the parallel speed-up in one process: per scheme, alternately one
batch on one thread and one on T threads (wall time, best of R each), so a change of the
machine's load falls on both; it prints both rates and their ratio (start the process with
``NUMBA_NUM_THREADS >= T``; meaningful on an idle machine, where it is at most T).

``--occupancy T`` measures how well the blocks are shared out over T threads, a figure
that moves little with the machine's other load (a speed-up does not): per scheme and
batch, the time between the first and the last thread's end (the tail, when a thread is
idle and the batch waits) and the share of the batch's wall time the T threads spend in
kernel calls (median of R batches).

``--trivial-step`` measures the engine without the vehicle: its block step is replaced by
a kinematic one (``v += max(a_req, -8) dt``, a few flops a lane), a C callback the
engine's cached kernel calls as it calls the vehicle's, so the rate is that of the
engine's own loops (controller, contact test, per-step metrics, bookkeeping); it also
prints the engine's cost per scenario-step (all vehicles of one scenario advanced by one dt) [ns].

``--perf-map`` writes ``/tmp/perf-<pid>.map`` at the end, the address and name of every
compiled function numba holds (also those loaded from its cache, which numba's
``NUMBA_ENABLE_PROFILING`` does not list), so that ``perf record`` / ``perf report`` on
this process name the kernels: ``perf record -F 4000 -o p.data python
benchmarks/bench_engine_cpu.py --trivial-step --perf-map`` then ``perf report -i p.data
--sort sym``.

Each line also gives the simulated time per scenario [s] (about the last vehicle's stop,
the horizon when some vehicle still moves at its end: the engine stops a scenario when
nothing can move any more) and so the simulated scenario-seconds per CPU-second: two laws
whose runs last differently long compare by this one.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario


def _trivial_engine():
    """Patch the engine's time loop to run on a kinematic vehicle step (--trivial-step)."""
    from numba import njit

    from v2xsafety.control.laws._dispatch import law_of_rows
    from v2xsafety.control.laws.base import N_MEM
    from v2xsafety.experiments import engine
    from v2xsafety.experiments import platoon as platoon_mod
    from v2xsafety.vehicle import kernels as vk
    from v2xsafety.vehicle.block import W_H, W_NF

    bs = engine.BS
    cx, cv, ca = vk.S_X * bs, vk.S_V * bs, vk.S_A * bs
    ch, cn = W_H * bs, W_NF * bs

    # error_model="numpy": no zero-division branch (dt > 0), so the lane loop vectorizes
    # and the stand-in costs little next to the engine it measures
    @njit(error_model="numpy")
    def kinematic_step(st, pl, vp, krow, a_req, live, ws, nl, nmax, any_ld, any_bosch):
        for j in range(bs):  # selects, no branch: a vector loop
            dt = ws[ch + j] * ws[cn + j]  # the step prepared (prepare_lanes): h n
            v = st[cv + j]
            a = a_req[j] if a_req[j] > -8.0 else -8.0
            nv = v + a * dt
            nv = nv if nv > 0.0 else 0.0
            st[ca + j] = (nv - v) / dt if live[j] else st[ca + j]
            st[cx + j] = st[cx + j] + nv * dt if live[j] else st[cx + j]
            st[cv + j] = nv if live[j] else v

    step_c = engine.block_step_cfunc(kinematic_step, cache=False)
    steps = [0]

    def run_kernel(state, vp, vrow, lengths, timing, danger_k, W, law_rows, cfg, lead_t,
                   lead_v, seed, scen_ids, n_trace, law_kernel=None, memory=None):  # fmt: skip
        out = np.zeros((timing.shape[0], timing.shape[1], engine.NM))
        trace = np.full((1, timing.shape[1], 1, engine.NCH), np.nan)
        f64 = [
            np.ascontiguousarray(a, np.float64) for a in (lengths, law_rows, cfg, lead_t, lead_v)
        ]
        i64 = [np.ascontiguousarray(a, np.int64) for a in (vrow, timing, danger_k, scen_ids)]
        W = np.ascontiguousarray(W, np.float64)
        # the last: the impacts' callback, 0 until bumpers first meet (engine._run_blocks)
        args = (state, vp, i64[0], f64[0], i64[1], i64[2], W, f64[1], f64[2], f64[3], f64[4],
                np.uint64(seed), i64[3], trace, 0, out,
                np.zeros((0, timing.shape[1], N_MEM)) if memory is None else memory,
                np.int64(step_c.address),
                np.int64(engine._law_address(law_kernel or law_of_rows(f64[1]))),
                np.int64(0))  # fmt: skip
        engine._run_blocks(engine.kernel, (timing.shape[0] + engine.BS - 1) // engine.BS, args)
        # scenario-steps: each run is stepped until it is at rest (about its latest stop)
        t_end = np.nanmax(out[:, :, engine.M_TSTOP], axis=1)
        horizon = cfg[engine.C_NCTRL] * cfg[engine.C_SUB] * cfg[engine.C_DT]
        t_end = np.where(np.isnan(t_end), horizon, t_end)
        steps[0] += int(np.sum(np.round(t_end / cfg[engine.C_DT])))
        return out, trace

    platoon_mod.run_kernel = run_kernel
    return steps


def _write_perf_map() -> str:
    """``/tmp/perf-<pid>.map`` (perf's format for JIT code: start, size, name in hex) of
    every function of every compiled numba dispatcher and cfunc alive; returns its path.

    The size of each function is taken up to the next known address (numba does not
    keep it), so a name may also cover the padding after its function."""
    import gc
    import os

    from numba.core.ccallback import CFunc
    from numba.core.registry import CPUDispatcher, cpu_target

    libs = []
    for o in gc.get_objects():
        if isinstance(o, CPUDispatcher):
            libs += [cres.library for cres in o.overloads.values()]
        elif isinstance(o, CFunc):
            libs.append(o._library)
    engine = cpu_target.target_context.codegen()._engine._ee
    syms = {}
    for lib in libs:
        for mod in (getattr(lib, "_shared_module", None), getattr(lib, "_final_module", None)):
            for f in [] if mod is None else mod.functions:
                addr = 0 if f.is_declaration else engine.get_function_address(f.name)
                if addr:
                    syms[addr] = f.name
    addrs = sorted(syms)
    path = f"/tmp/perf-{os.getpid()}.map"
    with open(path, "w") as fh:
        for k, a in enumerate(addrs):
            size = addrs[k + 1] - a if k + 1 < len(addrs) else 0x10000
            fh.write(f"{a:x} {min(size, 0x100000):x} {syms[a]}\n")
    return path


def _simulated_s(res, horizon_s: float) -> float:
    """The mean simulated time per scenario [s]: its last vehicle's stop, or the horizon
    when a vehicle still moves at the end."""
    t_stop = res.metrics["stop_time_s"]
    moving = res.metrics["stopped"] < 1.0
    with np.errstate(all="ignore"):
        last = np.nanmax(np.where(np.isnan(t_stop), -np.inf, t_stop), axis=1)
    return float(np.mean(np.where(moving.any(axis=1), horizon_s, last)))


def _speedup(args) -> None:
    """--speedup T: one-thread and T-thread wall rates, alternated batch by batch."""
    import numba

    sc = case_scenario("case2", [f"controller.law={args.law}", *args.set])
    out = {}
    for scheme in ("NC", "V2I", "SV2I"):
        simulate_platoon(sc, scheme=scheme, n_runs=50, n_trace=0, warn=False)  # compile/load
        best = {1: float("inf"), args.speedup: float("inf")}
        for _ in range(args.repeat):
            for thr in best:
                numba.set_num_threads(thr)
                t = time.perf_counter()
                simulate_platoon(sc, scheme=scheme, n_runs=args.runs, n_trace=0, warn=False)
                best[thr] = min(best[thr], time.perf_counter() - t)
        one, many = args.runs / best[1], args.runs / best[args.speedup]
        out[scheme] = {"one_thread": one, f"{args.speedup}_threads": many, "ratio": many / one}
    if args.json:
        print(json.dumps(out))
        return
    print(f"Case 2, law {args.law}, {args.runs} runs, wall time, 1 against {args.speedup} "
          "threads (alternated, best of each):")  # fmt: skip
    for s, r in out.items():
        print(f"  {s:<5} {r['one_thread']:8.0f} / {r[f'{args.speedup}_threads']:8.0f} "
              f"scenarios per second: {r['ratio']:.2f}x")  # fmt: skip


def _occupancy(args) -> None:
    """--occupancy T: the tail and the threads' busy share of each batch on T threads."""
    import threading

    import numba

    from v2xsafety.experiments.engine import batch

    numba.set_num_threads(args.occupancy)
    calls = []
    kernel = batch.kernel

    def timed(lo, hi, *a):
        t0 = time.perf_counter()
        done = kernel(lo, hi, *a)
        calls.append((threading.get_ident(), t0, time.perf_counter()))
        return done

    batch.kernel = timed
    sc = case_scenario("case2", [f"controller.law={args.law}", *args.set])
    out = {}
    for scheme in ("NC", "V2I", "SV2I"):
        simulate_platoon(sc, scheme=scheme, n_runs=50, n_trace=0, warn=False)  # compile/load
        tails, busy = [], []
        for _ in range(args.repeat):
            calls.clear()
            t = time.perf_counter()
            simulate_platoon(sc, scheme=scheme, n_runs=args.runs, n_trace=0, warn=False)
            wall = time.perf_counter() - t
            ends: dict[int, float] = {}
            for tid, _a, b in calls:
                ends[tid] = max(ends.get(tid, 0.0), b)
            tails.append(max(ends.values()) - min(ends.values()) if len(ends) > 1 else 0.0)
            busy.append(sum(b - a for _, a, b in calls) / (args.occupancy * wall))
        out[scheme] = {"tail_ms": float(np.median(tails)) * 1e3, "busy": float(np.median(busy)),
                       "calls": len(calls)}  # fmt: skip
    if args.json:
        print(json.dumps(out))
        return
    print(f"Case 2, law {args.law}, {args.runs} runs on {args.occupancy} threads (median of "
          f"{args.repeat} batches):")  # fmt: skip
    for s, r in out.items():
        print(f"  {s:<5} tail {r['tail_ms']:6.1f} ms, threads busy {100 * r['busy']:5.1f} % "
              f"of the wall, {r['calls']} kernel calls")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--law", default="consensus")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--wall", action="store_true", help="wall time (default with --threads > 1)")
    ap.add_argument("--speedup", type=int, default=0, metavar="T",
                    help="wall rate on T threads over that on one, alternated")  # fmt: skip
    ap.add_argument("--occupancy", type=int, default=0, metavar="T",
                    help="tail and busy share of T threads per batch")  # fmt: skip
    ap.add_argument("--trivial-step", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--perf-map", action="store_true", help="write /tmp/perf-<pid>.map")
    args = ap.parse_args()
    clock = time.perf_counter if args.wall or args.threads > 1 else time.process_time
    import numba

    numba.set_num_threads(args.threads)  # the threads the engine shares its blocks over
    if args.speedup > 1:
        _speedup(args)
        return
    if args.occupancy > 1:
        _occupancy(args)
        return
    steps = _trivial_engine() if args.trivial_step else None
    sc = case_scenario("case2", [f"controller.law={args.law}", *args.set])
    out = {}
    for scheme in ("NC", "V2I", "SV2I"):
        simulate_platoon(sc, scheme=scheme, n_runs=50, n_trace=0, warn=False)  # compile/load
        best = float("inf")
        if steps is not None:
            steps[0] = 0
        for _ in range(args.repeat):
            t = clock()
            res = simulate_platoon(sc, scheme=scheme, n_runs=args.runs, n_trace=0, warn=False)
            best = min(best, clock() - t)
        out[scheme] = args.runs / best
        out[f"{scheme}_sim_s"] = _simulated_s(res, sc.sim.horizon_s)
        if steps is not None:
            out[f"{scheme}_ns_per_scenario_step"] = best / (steps[0] / args.repeat) * 1e9
    if args.perf_map:
        out["perf_map"] = _write_perf_map()
    if args.json:
        print(json.dumps(out))
        return
    extra = f", {' '.join(args.set)}" if args.set else ""
    what = "CPU time (set NUMBA_NUM_THREADS=1)"
    if clock is time.perf_counter:
        what = f"wall time, {args.threads} thread(s)"
    if args.trivial_step:
        what += ", kinematic vehicle step (the engine alone)"
    print(f"Case 2, law {args.law}{extra}, {args.runs} runs, {what}:")
    for s in ("NC", "V2I", "SV2I"):
        line = f"  {s:<5} {out[s]:8.0f} scenarios per second"
        sim = out[f"{s}_sim_s"]
        line += f" ({sim:5.2f} s simulated each: {out[s] * sim:7.0f} scenario-s per second)"
        if steps is not None:
            line += f", {out[f'{s}_ns_per_scenario_step']:6.1f} ns per scenario-step"
        print(line)
    if args.perf_map:
        print(f"perf map: {out['perf_map']}")


if __name__ == "__main__":
    main()
