"""Samples per second of the warning-delay samplers (not a timed test).

Usage: ``.venv/bin/python benchmarks/bench_comm.py [--samples N] [--repeat R]``.
Each figure is the best of R runs of N first-follower delays (scenarios 0..N-1),
after one warm-up call that compiles (or loads) the numba kernels.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from _timing import best_of  # benchmarks/_timing.py
from v2xsafety.comm import CommParams, sample_mm1, sample_slotted, sample_warning_delays

CASES = {
    "NC fixed": CommParams(scheme="NC"),
    "NC lognormal": CommParams(scheme="NC", reaction_time_model="lognormal"),
    "V2I stationary M/M/1": CommParams(scheme="V2I"),
    "V2I slotted (1 ms, stationary start)": CommParams(scheme="V2I", queue_model="slotted"),
    "V2I slotted (1 ms, 2000-slot warm-up)": CommParams(
        scheme="V2I", queue_model="slotted", slot_warmup=2000
    ),
    "SV2I": CommParams(scheme="SV2I"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    n = args.samples
    idx = np.arange(n)
    rows = {}
    for name, c in CASES.items():
        m = n // 100 if c.slot_warmup else n  # the warm-up case is ~4000 draws per sample
        sub = idx[:m]
        dt = best_of(lambda c=c, sub=sub: sample_warning_delays(c, 0, sub, 1), args.repeat)
        rows[name] = m / dt
    dt = best_of(lambda: sample_mm1(80.0, 100.0, 0, idx), args.repeat)
    rows["queue only: M/M/1 PASTA construction"] = n / dt
    dt = best_of(lambda: sample_slotted(80.0, 100.0, 1e-3, 0, idx), args.repeat)
    rows["queue only: slotted 1 ms"] = n / dt
    c5 = CommParams(scheme="V2I", arrival_rate_hz=80.0)
    dt = best_of(lambda: sample_warning_delays(c5, 0, idx[: n // 10], 5), args.repeat)
    rows["V2I stationary, 5 followers (per scenario)"] = (n // 10) / dt
    if args.json:
        print(json.dumps(rows))
    else:
        for k, v in rows.items():
            print(f"{k:<45} {v:>14,.0f} samples/s")


if __name__ == "__main__":
    main()
