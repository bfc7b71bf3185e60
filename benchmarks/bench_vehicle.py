"""Benchmark of the vehicle braking kernels (a script, not a test).

Runs a batch of 10,000 straight-line full-braking stops from 100 km/h on dry
asphalt with ABS at dt = 1 ms and prints vehicle-steps per second, plus the
wall time of a single stop after compilation.  Because the machine may be
shared, it also prints the rate per CPU-second of this process (wall-clock
contention does not enter it) and takes the best of ``--repeat`` runs.

Usage::

    python benchmarks/bench_vehicle.py [--runs 10000] [--repeat 3] [--threads N]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle import pack_vehicle_params, simulate_braking
from v2xsafety.vehicle.braking import run_braking_batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--dt", type=float, default=0.001)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)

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
