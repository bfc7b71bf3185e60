"""Benchmark of the vehicle braking kernels (a script, not a test).

Runs a batch of 10,000 straight-line full-braking stops from 100 km/h on dry
asphalt with ABS at dt = 1 ms and prints vehicle-steps per second, plus the
wall time of a single stop after compilation.  Because the machine may be
shared, it also prints the rate per CPU-second of this process (wall-clock
contention does not enter it) and takes the best of ``--repeat`` runs.

``--vectorization`` instead prints, per lane loop of the block step
(:mod:`v2xsafety.vehicle.block`), the packed (``zmm``, ``ymm``) and scalar double
operations of its assembly as LLVM compiles it into a caller (docs/model.md, "Which loops
vectorize"); ``V2XSAFETY_SIMD=256`` gives LLVM's default width (v2xsafety/_simd.py).

``--fast-actuators`` instead prints the CPU-seconds per simulated second of stops with fast
actuators (``brakes.tau_p_s = 0.001``, ``brakes.max_torque_rate_nmps = 1e7``), with and
without ABS, against the default stop, and their ratio (docs/model.md, (1.11b): the fast
brake lag is updated exactly and forces no internal steps; the issue's target: at most 3).
With ``--bosch`` the ABS-on stops use the Bosch cycle, whose phase 2 stops the build-up on
the wheel's deceleration and so needs internal steps of its own with a fast actuator
(``vehicle.braking.internal_step``).

``--bosch`` runs the same stops with the Bosch ABS cycle (``abs.cycle = "bosch"``, eq. 1.10b)
instead of the default slip cycle (1.10).

Usage::

    python benchmarks/bench_vehicle.py [--runs 10000] [--repeat 3] [--threads N] [--bosch]
    python benchmarks/bench_vehicle.py --vectorization
    python benchmarks/bench_vehicle.py --fast-actuators [--runs 2000] [--repeat 3] [--bosch]
"""

from __future__ import annotations

import argparse
import re
import time

import numba
import numpy as np

from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle import pack_vehicle_params, simulate_braking
from v2xsafety.vehicle.braking import run_braking_batch


def vectorization() -> None:
    """Packed vs scalar double operations of each lane loop, compiled into a caller."""
    from v2xsafety.vehicle import block as B

    bs = B.BS
    vp = pack_vehicle_params()[None, :]
    krow = np.zeros(bs, np.int64)
    pl = np.zeros(B.NPL * bs)
    B.lane_params(pl, vp, krow)
    st = np.zeros(k.NS * bs)
    B.init_lanes(st, np.full(bs, 20.0), pl)
    ws = np.zeros(B.NW * bs)
    live = np.ones(bs, np.bool_)
    a = np.full(bs, -np.inf)
    loops = {
        "internal-step count": (
            lambda pl, ws, live: B._lanes_substeps(pl, ws, 0.001, live, bs, False),
            (pl, ws, live),
        ),
        "loads, pitch (1.3)/(1.3b)": (
            lambda st, pl, ws, live: B._lanes_loads(st, pl, ws, live, 0.0, bs),
            (st, pl, ws, live),
        ),
        "loads, no pitch lane (flat)": (
            lambda st, pl, ws, live: B._lanes_loads_flat(st, pl, ws, live, 0.0, bs),
            (st, pl, ws, live),
        ),
        "load factors (1.6b)": (
            lambda st, pl, ws: B._lanes_load_scales(st, pl, ws, bs),
            (st, pl, ws),
        ),
        "controller, EBD, slip cycle": (
            lambda st, pl, ws, a: B._lanes_control(st, pl, ws, a, bs),
            (st, pl, ws, a),
        ),
        "controller, load factors 1": (
            lambda st, pl, ws, a: B._lanes_control_unit(st, pl, ws, a, bs),
            (st, pl, ws, a),
        ),
        "Bosch cycle (1.10b)": (
            lambda st, pl, ws, live: B._lanes_bosch(st, pl, ws, live, 0.0, bs),
            (st, pl, ws, live),
        ),
        "table index (1.6a)": (lambda st, pl, ws: B._lanes_index(st, pl, ws, bs), (st, pl, ws)),
        "table index, load factors 1": (
            lambda st, pl, ws: B._lanes_index_unit(st, pl, ws, bs),
            (st, pl, ws),
        ),
        "table gather": (
            lambda ws, vp, krow, live: B._gather(ws, vp, krow, live, 0.0, bs),
            (ws, vp, krow, live),
        ),
        "step, common path": (
            lambda st, pl, ws, live: B._lanes_step_common(st, pl, ws, live, 0.0, bs),
            (st, pl, ws, live),
        ),
        "step, common, load factors 1": (
            lambda st, pl, ws, live: B._lanes_step_common_unit(st, pl, ws, live, 0.0, bs),
            (st, pl, ws, live),
        ),
        "step, full path": (
            lambda st, pl, ws, live: B._lanes_step_rare(st, pl, ws, live, 0.0, bs),
            (st, pl, ws, live),
        ),
    }
    feats = numba.config.CPU_FEATURES or ""
    width = "512-bit preferred" if "-prefer-256-bit" in feats else "LLVM's default width"
    print(f"({width}; packed = ymm (4 doubles) and zmm (8 doubles) operations)")
    print(f"{'loop':30s} {'zmm':>7s} {'ymm':>7s} {'scalar':>7s} {'vdivpd':>7s}")
    for name, (call, args) in loops.items():
        caller = numba.njit(call)
        caller(*args)
        asm = next(iter(caller.inspect_asm().values()))
        zmm = len(re.findall(r"\bv\w+pd\s+[^\n]*%zmm", asm))
        ymm = len(re.findall(r"\bv\w+pd\s+[^\n]*%ymm", asm))
        scalar = len(re.findall(r"\bv(?:mul|add|sub|div|max|min|sqrt)sd\b", asm))
        divp = len(re.findall(r"\bvdivpd\b", asm))
        print(f"{name:30s} {zmm:7d} {ymm:7d} {scalar:7d} {divp:7d}")


def fast_actuators(runs: int, repeat: int, dt: float, bosch: bool = False) -> None:
    """CPU-s per simulated second of fast-actuator stops against default stops (with
    ``bosch``, the ABS-on stops under the Bosch cycle, eq. 1.10b)."""
    from v2xsafety.vehicle import AbsParams, BrakeParams

    fast = BrakeParams(tau_p_s=0.001, max_torque_rate_nmps=1e7)
    on = {"abs": AbsParams(cycle="bosch")} if bosch else {}
    cases = {
        "default": dict(on),
        "default, ABS off": {"abs": AbsParams(enabled=False)},
        "fast actuators": {"brakes": fast, **on},
        "fast actuators, ABS off": {"brakes": fast, "abs": AbsParams(enabled=False)},
    }
    v0 = np.full(runs, 100.0 / 3.6)
    a_req = np.full(runs, -np.inf)
    rows = {name: pack_vehicle_params(**kw)[None, :] for name, kw in cases.items()}
    for vp in rows.values():
        run_braking_batch(vp, v0[:2], a_req[:2], dt)  # compile / load cache
    best = dict.fromkeys(rows, np.inf)
    for _ in range(repeat):  # the cases alternately, the best of each
        for name, vp in rows.items():
            c0 = time.process_time()
            out = run_braking_batch(vp, v0, a_req, dt)
            cpu = time.process_time() - c0
            best[name] = min(best[name], cpu / float(out[:, k.M_STEPS].sum() * dt))
    print(f"{'stop (100 km/h, dry, dt = ' + str(dt * 1e3) + ' ms)':34s} {'h_max':>9s} "
          f"{'CPU-s / simulated s':>20s} {'ratio':>6s}")  # fmt: skip
    ref = {"default": best["default"], "default, ABS off": best["default, ABS off"]}
    for name, vp in rows.items():
        base = ref["default, ABS off" if "ABS off" in name else "default"]
        h = vp[0, k.P_H_MAX]
        print(f"{name:34s} {h * 1e3:7.3f}ms {best[name]:20.3e} {best[name] / base:6.2f}")
    cycle = "Bosch cycle (1.10b)" if bosch else "slip cycle (1.10)"
    print(f"({runs} stops per batch, {numba.get_num_threads()} threads, best of {repeat}; "
          f"ABS on: the {cycle}; ratio against the default stop with the same ABS "
          "setting)")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--dt", type=float, default=0.001)
    ap.add_argument("--vectorization", action="store_true")
    ap.add_argument("--fast-actuators", action="store_true")
    ap.add_argument("--bosch", action="store_true", help='abs.cycle = "bosch" (eq. 1.10b)')
    args = ap.parse_args()
    if args.vectorization:
        vectorization()
        return
    numba.set_num_threads(args.threads)
    if args.fast_actuators:
        fast_actuators(args.runs, args.repeat, args.dt, args.bosch)
        return

    if args.bosch:
        from v2xsafety.vehicle import AbsParams

        row = pack_vehicle_params(abs=AbsParams(cycle="bosch"))
    else:
        row = pack_vehicle_params()
    vp = row[None, :]  # identical vehicles share one parameter row
    v0 = np.full(args.runs, 100.0 / 3.6)
    a_req = np.full(args.runs, -np.inf)
    run_braking_batch(vp, v0[:2], a_req[:2], args.dt)  # compile / load cache

    best_wall = best_cpu = 0.0
    for _ in range(args.repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = run_braking_batch(vp, v0, a_req, args.dt)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        steps = float(out[:, k.M_STEPS].sum())
        best_wall = max(best_wall, steps / wall)
        best_cpu = max(best_cpu, steps / cpu)
    print(f"ABS cycle                     {'bosch (1.10b)' if args.bosch else 'slip (1.10)'}")
    print(f"threads                       {args.threads}")
    print(f"runs x steps                  {args.runs} x {steps / args.runs:.0f}")
    print(f"vehicle-steps/s (wall)        {best_wall / 1e6:.2f} M")
    print(f"vehicle-steps/s per CPU-s     {best_cpu / 1e6:.2f} M (x threads = ideal wall rate)")

    simulate_braking(None, [100.0])  # compile the single-run path
    t_best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        res = simulate_braking(None, [100.0])
        t_best = min(t_best, time.perf_counter() - t0)
    print(
        f"single stop (simulate_braking) {t_best * 1e3:.2f} ms wall, "
        f"{res.metrics['stopping_distance_m'][0]:.2f} m"
    )


if __name__ == "__main__":
    main()
