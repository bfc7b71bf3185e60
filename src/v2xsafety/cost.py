"""Cost model: the memory and time a command's work will take, checked before it starts.

Every command that simulates estimates its peak memory from the sizes it was asked for
(runs, vehicles, trace samples, grid points, queue warm-up slots, SUMO steps) times a
per-unit cost measured on a real run, and compares it with the memory available
(``MemAvailable`` of ``/proc/meminfo``, or the ``V2XSAFETY_MEMORY_LIMIT_BYTES``
environment variable when set).  Work that would not fit is refused before any
computation with :class:`~v2xsafety.errors.InputError` (exit status 2): one line that
names the estimate, the limit and the options or scenario fields to change.  Work that
fits but whose time estimate is above :data:`NOTE_AFTER_S` prints one ``note:`` line on
stderr; the few sizes whose time alone makes a command hang (queue warm-up slots, SUMO
steps) are refused above :func:`time_limit_s`.

The per-unit figures come from ``benchmarks/measure_cost.py`` (numbers below: measured
2026-12-15 on the project's 2-core Linux machine, Python 3.11.7, numpy 2.4.6, numba
0.68.1, pyarrow 26.0.1, while other jobs shared the cores: load average 5-6).  Memory is
the growth of the Python + numpy heap (tracemalloc) above the state before the work, or
the peak RSS of a fresh process where that is larger (the trace); the estimates multiply
it by :data:`SAFETY` to cover what tracemalloc does not see (pyarrow's pool, allocator
slack).  tests/test_cost.py checks the unscaled model against tracemalloc within a factor
of 2.  Times are CPU seconds on that machine, so they are indications, not promises.

>>> from v2xsafety.cost import run_memory, format_bytes
>>> format_bytes(run_memory(1_000_000, 8).total)  # doctest: +SKIP
'1.3 GB'
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

from v2xsafety.constants import MAX_VEHICLES as _MAX_VEHICLES
from v2xsafety.errors import InputError

__all__ = [
    "SAFETY",
    "MemoryEstimate",
    "available_memory_bytes",
    "memory_limit",
    "time_limit_s",
    "format_bytes",
    "format_seconds",
    "check_memory",
    "check_time",
    "note_time",
    "run_memory",
    "run_seconds",
    "trace_samples",
    "sweep_memory",
    "check_vehicles",
    "check_run",
    "check_sweep_jobs",
    "check_slot_warmup",
    "check_warmup_draws",
    "check_traffic_steps",
    "MAX_VEHICLES",
    "MAX_STABILITY_VEHICLES",
    "MAX_SWEEP_JOBS",
    "traffic_seconds",
    "check_latency_samples",
    "check_reproduce",
]

#: Factor on every measured memory figure (allocator slack, pyarrow's pool, copies
#: tracemalloc does not see); the model is checked against tracemalloc in tests/test_cost.py.
SAFETY = 1.5

# --- measured per-unit costs -------------------------------------------------------
# benchmarks/measure_cost.py, 2026-12-15, the 2-core development machine (load average
# 5-6 from parallel work: times are pessimistic); rounded up.
#: [B] working memory of a simulated chunk per run and vehicle: kernel state and output,
#: the chunk's follower table and its conversion for the writers (measured 388 B on the
#: heap + 54 B in pyarrow's pool with --out).
RUN_CHUNK_BYTES_PER_VEHICLE = 450.0
#: [B] memory ``run`` keeps per run and vehicle for the summary: 7 float64 columns and,
#: at the end, their concatenation (measured 99 B).
RUN_KEPT_BYTES_PER_VEHICLE = 100.0
#: [B] memory ``run --json`` keeps per run and vehicle (every per-run array of every
#: chunk, until its rows are printed; measured 176 B).
RUN_JSON_BYTES_PER_VEHICLE = 180.0
#: [B] per trace sample and vehicle: the (N, S, 17) trace, its long table and the Parquet
#: writer's buffers, with --out. With 14 channels: 124 B on the heap, 210 and 284 B of peak
#: RSS (which also sees pyarrow and the writer) in two measurements, 290 B used; with the
#: 17 channels since the axle loads and pitch joined the trace: 157 B heap, 253 B RSS
#: (one measurement), so 290 B x 17 / 14, rounded.
TRACE_BYTES_PER_SAMPLE = 350.0
#: [B] per vehicle squared: the neighbour graph (float64) and its copies.
BYTES_PER_VEHICLE2 = 24.0
#: [B] per sweep job (grid point x scheme): the job with its resolved scenario text, its
#: statistics row and its columns (measured 4,983 B with case 2; 5,868 B once the resolved
#: scenario carries its [consensus] section, benchmarks/measure_cost.py, 2026-12-18).
SWEEP_BYTES_PER_JOB = 6_000.0
#: [B] per ``latency`` sample: the run indices, the drawn delivery (times, attempts), the
#: first delays and the percentiles' sorted copy (measured 48 B for NC, 56 B for V2I and
#: SV2I with 10^6 samples, benchmarks/measure_cost.py --parts latency).
LATENCY_BYTES_PER_SAMPLE = 60.0
#: [s] CPU time per run, vehicle and integration step of the platoon kernel (measured
#: 4.3e-8 with 8 vehicles, the larger of 2 and 8; 3.39e-8 with the block kernels of
#: issue 20; 2.9e-8 with the engine's work array and the exact fast lags,
#: benchmarks/measure_cost.py --quick, 2026-12-18).
RUN_SECONDS_PER_VEHICLE_STEP = 2.9e-8
#: [s] CPU time per slot of the slotted queue's warm-up (``comm.slot_warmup``), per draw
#: (measured 3.2e-9).
SECONDS_PER_WARMUP_SLOT = 3.2e-9
#: [s] per SUMO step: a fixed part (below the noise of the two-flow fit, so 0) and a
#: part per vehicle on the road (measured 7.6e-6 at 1000 and 6000 veh/h on 4 lanes).
SUMO_SECONDS_PER_STEP = 0.0
SUMO_SECONDS_PER_VEHICLE_STEP = 7.6e-6

# --- bounds that follow from the model (docs/assumptions.md, "Resources") ---
#: Platoon length a scenario may have (:data:`v2xsafety.constants.MAX_VEHICLES`, re-exported
#: here: the scenario layer reads it from the constants, not from this module).
MAX_VEHICLES = _MAX_VEHICLES
#: The string-stability analysis (``--vehicles`` has the same bound): its dense
#: (2N x 2N) eigen-problems and frequency sweeps grow as N^3.
MAX_STABILITY_VEHICLES = 200
#: Grid points x schemes of one sweep: 10^6 jobs take about 7.5 GB for the job list alone.
MAX_SWEEP_JOBS = 1_000_000

#: Seconds above which a command prints its time estimate on stderr.
NOTE_AFTER_S = 60.0
#: Default time limit [s] of the sizes refused for their time alone (override with
#: ``V2XSAFETY_TIME_LIMIT_S``).
DEFAULT_TIME_LIMIT_S = 900.0

MEMORY_ENV = "V2XSAFETY_MEMORY_LIMIT_BYTES"
TIME_ENV = "V2XSAFETY_TIME_LIMIT_S"


def _env_number(name: str) -> float | None:
    text = os.environ.get(name, "").strip()
    if not text:
        return None
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{name} = {text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} = {text!r} is out of range: allowed (0, inf)")
    return v


def available_memory_bytes() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` [B]; None where it cannot be read (non-Linux)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def memory_limit() -> tuple[int | None, str]:
    """The memory work may take [B] and how it was found.

    ``V2XSAFETY_MEMORY_LIMIT_BYTES`` when set; else ``MemAvailable``; else (None, "")
    and no check is made.
    """
    env = _env_number(MEMORY_ENV)
    if env is not None:
        return int(env), f"limit {MEMORY_ENV}"
    avail = available_memory_bytes()
    return (avail, "available") if avail is not None else (None, "")


def time_limit_s() -> float:
    """The time limit [s] of the sizes refused for their time (``V2XSAFETY_TIME_LIMIT_S``)."""
    env = _env_number(TIME_ENV)
    return DEFAULT_TIME_LIMIT_S if env is None else env


def format_bytes(n: float) -> str:
    """``9.3 GB``, ``120 MB``, ``9.2 kB`` (decimal units)."""
    for unit, k in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= k:
            return f"{n / k:.2g} {unit}" if n < 10 * k else f"{n / k:.0f} {unit}"
    return f"{n:.0f} B"


def format_seconds(s: float) -> str:
    """``45 s``, ``12 min``, ``3.5 h``."""
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.2g} h"


@dataclass(frozen=True)
class MemoryEstimate:
    """Peak memory of a piece of work [B]: ``total`` and the part per unit of its size."""

    total: float
    per_unit: float = 0.0
    unit: str = ""

    def detail(self) -> str:
        return f" ({format_bytes(self.per_unit)} per {self.unit})" if self.unit else ""


def check_memory(what: str, est: MemoryEstimate, fix: str) -> None:
    """Refuse ``what`` when ``est`` exceeds the memory limit.

    Raises
    ------
    InputError
        ``{what} needs about X (Y per unit), more than the Z available: {fix}``.
    """
    limit, how = memory_limit()
    if limit is not None and est.total > limit:
        raise InputError(
            f"{what} needs about {format_bytes(est.total)}{est.detail()}, more than the "
            f"{format_bytes(limit)} {how}: {fix}"
        )


def check_time(what: str, seconds: float, fix: str) -> None:
    """Refuse ``what`` when its time estimate exceeds :func:`time_limit_s`."""
    limit = time_limit_s()
    if seconds > limit:
        raise InputError(
            f"{what} takes about {format_seconds(seconds)}, more than the "
            f"{format_seconds(limit)} limit ({TIME_ENV}): {fix}"
        )


def note_time(what: str, seconds: float, threads: int | None = None) -> None:
    """One ``note:`` line on stderr when ``seconds`` (CPU time) is above :data:`NOTE_AFTER_S`.

    ``threads`` (default: the CPUs of this process) divides the CPU time into wall time.
    """
    if threads is None:
        try:
            threads = len(os.sched_getaffinity(0))
        except (AttributeError, OSError):  # pragma: no cover - non-Linux
            threads = os.cpu_count() or 1
        threads = min(threads, int(os.environ.get("NUMBA_NUM_THREADS", threads) or threads))
    wall = seconds / max(int(threads), 1)
    if wall > NOTE_AFTER_S:
        print(f"note: {what} takes about {format_seconds(wall)} on {threads} thread(s)",
              file=sys.stderr)  # fmt: skip


# --- the platoon simulation (run, sweep) --------------------------------------------
def trace_samples(sc) -> int:
    """Trace samples of one traced run of scenario ``sc``, as the engine allocates them."""
    n_ctrl = int(math.ceil(sc.sim.horizon_s / sc.controller.sample_time_s - 1e-9))
    return (n_ctrl * sc.control_substeps) // sc.sim.trace_every + 1


def _steps(sc) -> int:
    n_ctrl = int(math.ceil(sc.sim.horizon_s / sc.controller.sample_time_s - 1e-9))
    return n_ctrl * sc.control_substeps


def run_memory(
    n_runs: int,
    n_vehicles: int,
    *,
    chunk: int = 10_000,
    samples: int = 0,
    rows: bool = False,
    streamed: bool = True,
) -> MemoryEstimate:
    """Peak memory [B] of ``run``: chunk working set, kept summary arrays, trace.

    Parameters
    ----------
    n_runs, n_vehicles : int
        Runs and vehicles (lead included).
    chunk : int
        Runs simulated per kernel call.
    samples : int
        Trace samples of the one traced run (0: no trace).
    rows : bool
        ``--json`` with the per-run rows: every run's arrays are kept until printed.
    streamed : bool
        False for the importance estimator, which simulates every run in one batch.
    """
    n, b = int(n_vehicles), int(n_runs)
    # streamed: one chunk in flight, the compact summary arrays of every run kept;
    # in one batch: every run in flight at once
    in_flight = min(b, int(chunk)) if streamed else b
    per_run = n * (RUN_KEPT_BYTES_PER_VEHICLE + (RUN_JSON_BYTES_PER_VEHICLE if rows else 0.0))
    if not streamed:
        per_run += n * RUN_CHUNK_BYTES_PER_VEHICLE
    total = (
        (in_flight * n * RUN_CHUNK_BYTES_PER_VEHICLE if streamed else 0.0)
        + b * per_run
        + samples * n * TRACE_BYTES_PER_SAMPLE
        + n * n * BYTES_PER_VEHICLE2
    )
    return MemoryEstimate(SAFETY * total, SAFETY * per_run, "run")


def run_seconds(sc, n_runs: int) -> float:
    """CPU time [s] of ``n_runs`` runs of scenario ``sc`` at the measured kernel rate."""
    return n_runs * sc.platoon.n_vehicles * _steps(sc) * RUN_SECONDS_PER_VEHICLE_STEP


def check_vehicles(n: int, field: str = "platoon.initial_speeds_kph", bound: int = MAX_VEHICLES,
                   fix: str = "") -> None:  # fmt: skip
    """Refuse a platoon of more than ``bound`` vehicles, naming ``field``."""
    if n > bound:
        raise InputError(
            f"{field} has {n} entries: at most {bound} vehicles"
            + (f" ({fix})" if fix else " (docs/assumptions.md, 'Resources')")
        )


def check_run(sc, n_runs: int, *, rows: bool, chunk: int = 10_000, streamed: bool = True,
              trace: bool = True) -> MemoryEstimate:  # fmt: skip
    """Check ``run`` of ``n_runs`` runs of ``sc`` (vehicles, trace, memory) before any work."""
    n = sc.platoon.n_vehicles
    check_vehicles(n)
    samples = trace_samples(sc) if trace else 0
    tr = MemoryEstimate(SAFETY * samples * n * TRACE_BYTES_PER_SAMPLE, SAFETY * n *
                        TRACE_BYTES_PER_SAMPLE, "trace sample")  # fmt: skip
    check_memory(
        f"the trace of sim.horizon_s = {sc.sim.horizon_s:g} s with sim.trace_every = "
        f"{sc.sim.trace_every} ({samples} samples x {n} vehicles)",
        tr,
        "raise sim.trace_every or shorten sim.horizon_s",
    )
    est = run_memory(n_runs, n, chunk=chunk, samples=samples, rows=rows, streamed=streamed)
    opts = "lower --runs" + (" or add --summary-only" if rows else "")
    check_memory(
        f"--runs {n_runs} with {n} vehicles" + (" and --json rows" if rows else ""),
        est,
        f"{opts}, or fewer vehicles (platoon.initial_speeds_kph); sim.trace_every sets the "
        "trace's share",
    )
    check_warmup_draws(sc, n_runs, "--runs")
    if sc.traffic.source == "sumo":
        check_traffic_steps(sc.traffic)
    return est


# --- sweep --------------------------------------------------------------------------
def sweep_memory(n_jobs: int) -> MemoryEstimate:
    """Memory [B] of a sweep's job list and results (``n_jobs`` = points x schemes)."""
    return MemoryEstimate(SAFETY * n_jobs * SWEEP_BYTES_PER_JOB, SAFETY * SWEEP_BYTES_PER_JOB,
                          "grid point and scheme")  # fmt: skip


def check_sweep_jobs(sizes: list[int], n_schemes: int, n_runs: int, sc) -> int:
    """Refuse a grid too large for :data:`MAX_SWEEP_JOBS` or the memory, before building it.

    Returns the number of jobs (points x schemes).
    """
    n_jobs = math.prod(sizes) * n_schemes
    dims = " x ".join(str(s) for s in sizes)
    what = f"the sweep grid ({dims} points x {n_schemes} scheme(s) = {n_jobs} jobs)"
    if n_jobs > MAX_SWEEP_JOBS:
        raise InputError(
            f"{what} is larger than {MAX_SWEEP_JOBS} jobs: use fewer values per --param "
            "(start:stop:num) or fewer --scheme"
        )
    check_vehicles(sc.platoon.n_vehicles)
    # a point runs its n_runs in one batch (each --dask local worker holds one point)
    per_job = run_memory(n_runs, sc.platoon.n_vehicles, streamed=False).total
    est = sweep_memory(n_jobs)
    est = MemoryEstimate(est.total + per_job, est.per_unit, est.unit)
    check_memory(what, est, "use fewer values per --param or fewer --scheme, or lower --runs")
    check_warmup_draws(sc, n_runs * n_jobs, "--runs x grid points")
    if sc.traffic.source == "sumo":
        check_traffic_steps(sc.traffic)
    return n_jobs


# --- the queue's warm-up (latency, run, sweep) and SUMO (traffic) ----------------------
def check_warmup_draws(sc, draws: int, option: str) -> None:
    """Refuse a slotted-queue warm-up whose slots alone exceed the time limit."""
    comm = sc.comm
    if comm.queue_model != "slotted" or comm.slot_warmup == 0:
        return
    from v2xsafety.comm.models import delivery_model

    if not delivery_model(comm.scheme).meets_traffic_load:
        return  # the LTE queue is not drawn
    check_slot_warmup(comm.slot_warmup, draws, option)


def check_slot_warmup(warmup: int, draws: int, option: str = "--samples") -> float:
    """Refuse ``draws`` queue draws of ``warmup`` slots each above the time limit.

    Returns the time estimate [s].
    """
    slots = float(warmup) * float(draws)
    t = slots * SECONDS_PER_WARMUP_SLOT
    check_time(
        f"comm.slot_warmup = {warmup} with {option} {draws} ({slots:.3g} queue slots)",
        t,
        f"lower comm.slot_warmup or {option}, or set comm.slot_warmup = 0 (the exact "
        "stationary start)",
    )
    return t


def traffic_seconds(tp) -> float:
    """Time [s] of the SUMO run of ``tp``: per step, a fixed part and one per vehicle."""
    on_road = tp.flow_veh_per_h / 3600.0 * tp.road_length_m / tp.speed_limit_mps
    return tp.n_steps * (SUMO_SECONDS_PER_STEP + on_road * SUMO_SECONDS_PER_VEHICLE_STEP)


def check_traffic_steps(tp) -> float:
    """Refuse a SUMO run whose steps (duration_s / step_s) exceed the time limit."""
    t = traffic_seconds(tp)
    check_time(
        f"traffic.duration_s = {tp.duration_s:g} s at traffic.step_s = {tp.step_s:g} s "
        f"({tp.n_steps} SUMO steps, flow {tp.flow_veh_per_h:g} veh/h)",
        t,
        "shorten traffic.duration_s or raise traffic.step_s",
    )
    return t


# --- latency, reproduce ---------------------------------------------------------------
def check_latency_samples(n_samples: int) -> None:
    """Refuse ``latency --samples n_samples`` when its draws do not fit in memory."""
    est = MemoryEstimate(SAFETY * n_samples * LATENCY_BYTES_PER_SAMPLE,
                         SAFETY * LATENCY_BYTES_PER_SAMPLE, "sample")  # fmt: skip
    check_memory(f"--samples {n_samples}", est, "lower --samples")


def check_reproduce(scenarios, n_runs: int, n_schemes: int = 3) -> None:
    """Refuse ``reproduce --runs n_runs`` when the kept results of every case and scheme
    (one batch each, with its traced run) do not fit in memory.

    ``scenarios`` are the resolved case scenarios.
    """
    total = 0.0
    per_run = 0.0
    for sc in scenarios:
        n = sc.platoon.n_vehicles
        check_vehicles(n)
        est = run_memory(n_runs, n, samples=trace_samples(sc), streamed=False)
        total += n_schemes * est.total
        per_run += n_schemes * est.per_unit
    check_memory(f"--runs {n_runs} of {len(scenarios)} cases x {n_schemes} schemes",
                 MemoryEstimate(total, per_run, "run"), "lower --runs")  # fmt: skip

