"""Measure the per-unit costs of :mod:`v2xsafety.cost` (not a test).

Run from the repository root::

    PYTHONPATH=src python benchmarks/measure_cost.py [--quick]

Memory: the peak of the Python + numpy heap (tracemalloc) of a command above the heap
before it, after a warm-up call that compiles the kernels; pyarrow's own pool (which
tracemalloc does not see) is printed beside it.  Time: CPU seconds (every thread) of
the work, per unit.  Each figure is a difference of two sizes, so the fixed costs
cancel.  Prints one line per constant with the value to put into src/v2xsafety/cost.py.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time
import tracemalloc

SPEEDS8 = "platoon.initial_speeds_kph=[85,110,110,110,110,110,110,110]"
GAPS8 = "platoon.initial_gaps_m=[20,30,30,30,30,30,30]"


def _vehicles(n: int) -> list[str]:
    if n == 2:
        return []
    speeds = ",".join(["85"] + ["110"] * (n - 1))
    gaps = ",".join(["20"] + ["30"] * (n - 2))
    return ["--set", f"platoon.initial_speeds_kph=[{speeds}]",
            "--set", f"platoon.initial_gaps_m=[{gaps}]"]  # fmt: skip


def peak_bytes(fn) -> tuple[float, float]:
    """(tracemalloc peak above the start [B], pyarrow pool peak [B]) of ``fn()``."""
    import pyarrow as pa

    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    pool0 = pa.total_allocated_bytes()
    with contextlib.redirect_stdout(io.StringIO()):
        fn()
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    return float(peak), float(max(pa.default_memory_pool().max_memory() - pool0, 0))


def cli(args: list[str]) -> None:
    from v2xsafety.cli import main

    rc = main(args)
    if rc != 0:
        raise SystemExit(f"command failed ({rc}): {' '.join(args)}")


def run_cmd(n: int, runs: int, *extra: str, out: str | None = None) -> list[str]:
    a = ["run", "scenarios/case2.toml", "--scheme", "V2I", "--runs", str(runs), *_vehicles(n)]
    return a + list(extra) + (["--out", out] if out else [])


def measure_run(tmp: str, quick: bool) -> dict[str, float]:
    """Per run and vehicle: a chunk's working set, the kept summary, the kept --json rows.

    A 3 s horizon (the memory per run does not depend on it) keeps the runs cheap.  A
    fixed peak of about 10 MB (scenario, first chunk's trace, imports) hides smaller
    differences, so the chunk's figure compares two sizes that both exceed it, and the
    kept figures are the heap growth (not the peak) of holding the chunks' arrays.
    """
    import v2xsafety.cli.run as run_mod
    from v2xsafety.experiments.platoon import simulate_platoon
    from v2xsafety.experiments.summary import SummaryAccumulator
    from v2xsafety.scenario import load_scenario

    n = 8
    short = ("--set", "sim.horizon_s=3")
    lo, hi = (2500, 5000) if quick else (5000, 10000)
    with contextlib.redirect_stdout(io.StringIO()):  # warm-up: compile, import the writers
        cli(run_cmd(n, 1, *short))
        cli(run_cmd(n, 1, *short, "--json"))
        cli(run_cmd(n, 1, *short, out=f"{tmp}/w"))
    res = {}
    run_mod.CHUNK_RUNS = 10_000  # one chunk each
    for label, out in (("text", None), ("out", f"{tmp}/o")):
        p1, a1 = peak_bytes(lambda o=out: cli(run_cmd(n, lo, *short, out=o)))
        p2, a2 = peak_bytes(lambda o=out: cli(run_cmd(n, hi, *short, out=o)))
        res[f"chunk_{label}"] = (p2 - p1) / (hi - lo) / n
        res[f"chunk_{label}_arrow"] = (a2 - a1) / (hi - lo) / n
    ov = [a for a in _vehicles(n) if a != "--set"] + ["sim.horizon_s=3", "comm.scheme=V2I"]
    sc = load_scenario("scenarios/case2.toml", ov)
    b, k = 1000, 10
    # --json: every chunk's result is kept until its rows are printed
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    kept = [simulate_platoon(sc, n_runs=b, first_run=i * b, n_trace=0, warn=False)
            for i in range(k)]  # fmt: skip
    res["json"] = (tracemalloc.get_traced_memory()[0] - base) / (b * k) / n
    # the summary: compact copies of each chunk, and their concatenation at the end
    base = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    acc = SummaryAccumulator()
    for part in kept:
        acc.add(part.metrics)
    acc.summaries()
    res["kept"] = (tracemalloc.get_traced_memory()[1] - base) / (b * k) / n
    tracemalloc.stop()
    del kept, acc
    return res


def measure_trace(tmp: str) -> float:
    """Per trace sample and vehicle, with --out (trace array, its table, the Parquet file)."""
    n = 2
    base = ["--set", "sim.trace_every=1"]
    with contextlib.redirect_stdout(io.StringIO()):  # warm-up
        cli(run_cmd(n, 1, *base, "--set", "sim.horizon_s=15", out=f"{tmp}/t0"))
    p1, _ = peak_bytes(lambda: cli(run_cmd(n, 1, *base, "--set", "sim.horizon_s=60",
                                           out=f"{tmp}/t1")))  # fmt: skip
    p2, _ = peak_bytes(lambda: cli(run_cmd(n, 1, *base, "--set", "sim.horizon_s=150",
                                           out=f"{tmp}/t2")))  # fmt: skip
    from v2xsafety.cost import trace_samples
    from v2xsafety.scenario import load_scenario

    s1 = trace_samples(load_scenario("scenarios/case2.toml", ["sim.trace_every=1",
                                                              "sim.horizon_s=60"]))  # fmt: skip
    s2 = trace_samples(load_scenario("scenarios/case2.toml", ["sim.trace_every=1",
                                                              "sim.horizon_s=150"]))  # fmt: skip
    return (p2 - p1) / (s2 - s1) / n


_RSS_CODE = """
import contextlib, io, resource, sys
from v2xsafety.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(sys.argv[1:])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


def rss_bytes(args: list[str]) -> float:
    """Peak resident set size [B] of ``v2xsafety ARGS`` in a fresh process."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH="src")
    proc = subprocess.run([sys.executable, "-c", _RSS_CODE, *args], capture_output=True,
                          text=True, env=env, check=True)  # fmt: skip
    return float(proc.stdout.split()[-1])


def measure_trace_rss(tmp: str) -> float:
    """Per trace sample and vehicle, as peak RSS of two fresh processes (with --out): it
    sees pyarrow's buffers and the Parquet writer, which tracemalloc does not."""
    from v2xsafety.cost import trace_samples
    from v2xsafety.scenario import load_scenario

    out = []
    for h in (60, 600):
        ov = ["sim.trace_every=1", f"sim.horizon_s={h}"]
        sets = [a for o in ov for a in ("--set", o)]
        rss = rss_bytes(run_cmd(2, 1, *sets, out=f"{tmp}/r{h}"))
        out.append((trace_samples(load_scenario("scenarios/case2.toml", ov)), rss))
    (s1, r1), (s2, r2) = out
    return (r2 - r1) / (s2 - s1) / 2


def measure_sweep_jobs() -> float:
    """Per job of a sweep (job list, statistics, columns), the simulation stubbed out."""
    import v2xsafety.experiments.sweep as sw
    from v2xsafety.scenario import load_scenario

    base = load_scenario("scenarios/case2.toml")
    stub = {s: 0.5 for s in sw.SWEEP_STATS}
    stub["followers"] = [{s: 0.5 for s in sw.FOLLOWER_STATS}]  # the per-follower table
    real = sw._point_stats
    sw._point_stats = lambda *a, **k: dict(stub)
    try:
        def go(num):
            sw.run_sweep(base, [sw.parse_axis(f"danger.lead_decel_mps2=2:8:{num}")],
                         schemes=("V2I",), n_runs=1)  # fmt: skip

        p1, _ = peak_bytes(lambda: go(100))
        p2, _ = peak_bytes(lambda: go(2100))
    finally:
        sw._point_stats = real
    return (p2 - p1) / 2000


def measure_latency() -> dict[str, float]:
    """Peak heap per ``latency`` sample, per scheme (10^6 samples)."""
    out = {}
    for s in ("NC", "V2I", "SV2I"):
        peak_bytes(lambda s=s: cli(["latency", "--scheme", s, "--samples", "1000", "--json"]))
        out[s] = peak_bytes(
            lambda s=s: cli(["latency", "--scheme", s, "--samples", "1000000", "--json"])
        )[0] / 1e6
    return out


def measure_run_time(quick: bool) -> float:
    """CPU seconds per run, vehicle and integration step of the platoon kernel."""
    from v2xsafety.cost import _steps
    from v2xsafety.experiments.platoon import simulate_platoon
    from v2xsafety.scenario import load_scenario

    out = []
    for n in (2, 8):
        ov = [a for a in _vehicles(n) if a != "--set"]
        sc = load_scenario("scenarios/case2.toml", ["comm.scheme=V2I", *ov])
        simulate_platoon(sc, n_runs=2, n_trace=0, warn=False)
        runs = 200 if quick else 1000
        t0 = time.process_time()
        simulate_platoon(sc, n_runs=runs, n_trace=0, warn=False)
        out.append((time.process_time() - t0) / runs / n / _steps(sc))
    return max(out)


def measure_slot_time() -> float:
    from v2xsafety.comm.queueing import sample_slotted

    sample_slotted(80.0, 100.0, 0.001, 1, range(2), warmup=10)
    t0 = time.process_time()
    sample_slotted(80.0, 100.0, 0.001, 1, range(200), warmup=100_000)
    return (time.process_time() - t0) / (200 * 100_000)


def measure_sumo() -> tuple[float, float] | None:
    """(s per step, s per vehicle-step) of the SUMO run, from two flows; None without SUMO."""
    try:
        from v2xsafety.traffic.sumo import _libsumo, cell_load

        _libsumo()
    except Exception:  # noqa: BLE001 - no SUMO here: nothing to measure
        return None
    from v2xsafety.scenario import load_scenario

    pts = []
    for flow in (1000.0, 6000.0):
        ov = [f"traffic.flow_veh_per_h={flow}", "traffic.duration_s=900"]
        tp = load_scenario("scenarios/rush_hour_v2i.toml", ov).traffic
        t0 = time.perf_counter()
        cell_load(tp, seed=int(flow))
        dt = time.perf_counter() - t0
        on_road = flow / 3600.0 * tp.road_length_m / tp.speed_limit_mps
        pts.append((on_road, dt / tp.n_steps))
    (x1, y1), (x2, y2) = pts
    b = (y2 - y1) / (x2 - x1)
    return y1 - b * x1, b


def main() -> None:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (noisier)")
    ap.add_argument("--parts", default="run,trace,sweep,latency,time,slot,sumo",
                    help="comma-separated figures to measure (default: all)")  # fmt: skip
    a = ap.parse_args()
    parts = set(a.parts.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        if "run" in parts:
            for k, v in measure_run(tmp, a.quick).items():
                print(f"run {k:>16}: {v:10.1f} B per run and vehicle", flush=True)
        if "trace" in parts:
            print(f"trace: {measure_trace(tmp):10.1f} B per trace sample and vehicle (heap)",
                  flush=True)  # fmt: skip
            print(f"trace: {measure_trace_rss(tmp):10.1f} B per trace sample and vehicle (RSS)",
                  flush=True)  # fmt: skip
    if "sweep" in parts:
        print(f"sweep: {measure_sweep_jobs():10.1f} B per job", flush=True)
    if "latency" in parts:
        for k, v in measure_latency().items():
            print(f"latency {k:>5}: {v:10.1f} B per sample", flush=True)
    if "time" in parts:
        print(f"run time: {measure_run_time(a.quick):.3g} CPU-s per run, vehicle and step")
    if "slot" in parts:
        print(f"slot time: {measure_slot_time():.3g} CPU-s per warm-up slot")
    if "sumo" in parts:
        s = measure_sumo()
        if s is None:
            print("sumo: not installed")
        else:
            print(f"sumo: {s[0]:.3g} s per step + {s[1]:.3g} s per vehicle on the road and step")


if __name__ == "__main__":
    main()
