"""Cost of the SUMO cell load and of the string-stability analysis (not a timed test).

Usage: ``.venv/bin/python benchmarks/bench_traffic.py [--repeat R] [--json]``.
Times one uncached SUMO run of the default ``[traffic]`` section (3 lanes, 3600 veh/h,
900 s at 1 s steps) and reports simulated vehicle-steps per second; the transient
M(t)/M/1 law through that trace (docs/model.md (8.3)) alone and with 10,000 sampled
instants, and through an overloaded trace (lambda 1.1 mu); then ``string_stability``
for strings of 5, 20 and 100 vehicles (the paper's gains).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from _timing import best_of  # benchmarks/_timing.py
from v2xsafety.control.consensus import Gains
from v2xsafety.control.params import ConsensusParams
from v2xsafety.control.string_stability import string_stability
from v2xsafety.traffic.params import TrafficParams
from v2xsafety.traffic.sumo import _cell_load_cached, cell_load
from v2xsafety.traffic.transient import transient_queue


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    tp = TrafficParams()

    def sumo_run():
        _cell_load_cached.cache_clear()
        return cell_load(tp, 0)

    t_sumo = best_of(sumo_run, args.repeat)
    load = sumo_run()
    # vehicles on the whole road ~ flow * length / speed; those in the cell are counted
    veh_steps = float(tp.flow_veh_per_h / 3600 * tp.road_length_m / tp.speed_limit_mps) * (
        tp.n_steps
    )
    out = {
        "sumo": {
            "wall_s": t_sumo,
            "steps": tp.n_steps,
            "vehicle_steps_per_s": veh_steps / t_sumo,
            "mean_in_cell": float(load.vehicles_in_range[load.steady].mean()),
        },
        "string_stability_s": {},
    }
    mu = 100.0
    lam = load.arrival_rate_hz
    rng = np.random.default_rng(0)
    b = 10_000
    at = {
        "at_steps": rng.integers(0, lam.size, b),
        "at_fracs": rng.random(b),
        "uniforms": rng.random(b),
    }
    transient_queue(lam[:5], mu, tp.step_s, **{k: v[:3] % 5 for k, v in at.items()})  # compile
    out["transient_queue_s"] = {
        "law": best_of(lambda: transient_queue(lam, mu, tp.step_s), args.repeat),
        "law_and_10000_runs": best_of(lambda: transient_queue(lam, mu, tp.step_s, **at), 1),
        "overload_law": best_of(
            lambda: transient_queue(np.full(lam.size, 1.1 * mu), mu, tp.step_s), 1
        ),
    }
    g = Gains.from_params(ConsensusParams())
    for n in (5, 20, 100):
        out["string_stability_s"][n] = best_of(
            lambda n=n: string_stability(g, n, "predecessor", 1.0), args.repeat
        )
    if args.json:
        print(json.dumps(out))
        return
    s = out["sumo"]
    print(
        f"SUMO cell load: {s['steps']} steps in {s['wall_s']:.2f} s "
        f"(~{s['vehicle_steps_per_s'] / 1e3:.0f} k vehicle-steps/s, {s['mean_in_cell']:.1f} "
        "vehicles in the cell)"
    )
    q = out["transient_queue_s"]
    print(
        f"transient queue through the trace: law {q['law']:.3f} s, with 10,000 runs "
        f"{q['law_and_10000_runs']:.3f} s; overloaded (lambda = 1.1 mu) {q['overload_law']:.2f} s"
    )
    for n, t in out["string_stability_s"].items():
        print(f"string stability, {n:3d} vehicles: {t * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
