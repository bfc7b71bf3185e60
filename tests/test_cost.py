"""Cost before work (issue 16, "Resources"): refusals, the model against a measurement,
streamed output against the unstreamed values, and a Dask scheduler that is not there."""

from __future__ import annotations

import contextlib
import io
import json
import time
import tracemalloc

import numpy as np
import pytest

import v2xsafety.cli.run as run_mod
from v2xsafety import cost
from v2xsafety.cli import main
from v2xsafety.errors import InputError

EIGHT = [
    "--set", "platoon.initial_speeds_kph=[85,110,110,110,110,110,110,110]",
    "--set", "platoon.initial_gaps_m=[20,30,30,30,30,30,30]",
]  # fmt: skip
GB = 10**9


@pytest.fixture(autouse=True)
def _memory_pinned(monkeypatch):
    """Every test here sees 8 GB, not the machine's MemAvailable, which other jobs move;
    ``limits`` lowers it where a refusal is the point."""
    monkeypatch.setenv(cost.MEMORY_ENV, str(8 * GB))


@pytest.fixture
def limits(monkeypatch):
    """1 GB of memory and a 10 min time limit, whatever the machine has; and a refusal
    that fails to come fails the test at once instead of starting the work."""
    import v2xsafety.comm.models.v2i as v2i
    import v2xsafety.comm.queueing as queueing
    import v2xsafety.experiments.platoon as platoon
    import v2xsafety.traffic.sumo as sumo

    monkeypatch.setenv(cost.MEMORY_ENV, str(GB))
    monkeypatch.setenv(cost.TIME_ENV, "600")

    def work(*a, **k):
        raise AssertionError("the work started: it should have been refused")

    # every name the work is reached by: the module's, the modules that import it, and the
    # package's lazy attribute (monkeypatch resolves it first, so the real function is what
    # it restores: a lazy attribute first resolved under the patch would keep ``work``)
    import v2xsafety.experiments as experiments
    import v2xsafety.experiments.paper as paper
    import v2xsafety.experiments.rare as rare

    for mod in (experiments, paper, rare, platoon):  # the lazy one first, before its source
        monkeypatch.setattr(mod, "simulate_platoon", work)
    monkeypatch.setattr(sumo, "cell_load", work)
    monkeypatch.setattr(queueing, "_slotted_batch", work)
    monkeypatch.setattr(v2i, "_queue_warned", work)


#: Wall-clock guard against a hang only: a busy, shared 2-core machine (CI) may stretch wall
#: time many-fold, so no assertion below depends on it beyond this margin (issue 24).
HANG_GUARD_S = 300.0


def refused(capsys, args, *needles, within_s: float = 20.0) -> str:
    """Run ``main(args)``: exit 2 within ``within_s`` CPU seconds of this process, one
    ``error:`` line naming ``needles``.

    CPU time, not wall time: other jobs on the machine slow the wall clock, not the CPU a
    refusal costs (the 200000-vehicle file parses in about 1.3 CPU-s, so 20 CPU-s is a
    15x margin).  That the work never starts is checked by the ``limits`` fixture, which
    makes the work itself fail the test.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    rc = main(list(args))
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert cpu < within_s, cpu
    assert wall < HANG_GUARD_S, wall
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ") and "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)
    return err


def test_a_million_runs_of_eight_vehicles_are_refused_up_front(capsys, limits):
    err = refused(capsys, ["run", "scenarios/case2.toml", "--runs", "1000000", *EIGHT],
                  "--runs 1000000 with 8 vehicles", "per run", "GB", "lower --runs")  # fmt: skip
    assert "limit V2XSAFETY_MEMORY_LIMIT_BYTES" in err
    # --json with rows keeps more per run than the streamed text mode
    err_json = refused(capsys, ["run", "scenarios/case2.toml", "--runs", "1000000", "--json",
                                *EIGHT], "--json rows", "--summary-only")  # fmt: skip
    per_run = [float(e.split("(")[1].split(" kB")[0]) for e in (err, err_json)]
    assert per_run[1] > per_run[0]


def test_a_huge_trace_is_refused(capsys, limits):
    refused(capsys, ["run", "scenarios/case2.toml", "--set", "sim.horizon_s=36000",
                     "--set", "sim.trace_every=1"],
            "sim.trace_every", "sim.horizon_s", "36000001 samples")  # fmt: skip


def test_a_huge_sweep_grid_is_refused_before_its_job_list(capsys, limits):
    tracemalloc.start()
    try:
        refused(capsys, ["sweep", "scenarios/case2.toml",
                         "--param", "danger.lead_decel_mps2=2:8:10000",
                         "--param", "platoon.initial_gaps_m=10:40:10000"],
                "10000 x 10000 points", "--param")  # fmt: skip
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 200e6  # not the 4 GB of a job list


def test_a_sweep_that_does_not_fit_names_its_options(capsys, limits, monkeypatch):
    monkeypatch.setenv(cost.MEMORY_ENV, str(10**7))
    args = ["sweep", "scenarios/case2.toml", "--param", "danger.lead_decel_mps2=2:8:9000",
            "--scheme", "V2I"]  # fmt: skip
    refused(capsys, args, "9000 points", "--param", "limit V2XSAFETY_MEMORY_LIMIT_BYTES")


@pytest.fixture
def long_platoon(tmp_path):
    n = 200_000
    p = tmp_path / "long.toml"
    p.write_text(
        "[platoon]\n"
        f"initial_speeds_kph = [{', '.join(['80.0'] * n)}]\n"
        f"initial_gaps_m = [{', '.join(['20.0'] * (n - 1))}]\n"
    )
    return str(p)


@pytest.mark.parametrize("command", ["run", "stability"])
def test_a_200000_vehicle_platoon_is_refused(capsys, limits, long_platoon, command):
    refused(capsys, [command, long_platoon], "platoon.initial_speeds_kph has 200000 entries",
            "at most")  # fmt: skip


def test_a_long_queue_warmup_is_refused(capsys, limits):
    refused(capsys, ["latency", "--scheme", "V2I", "--set", "comm.queue_model=slotted",
                     "--set", "comm.slot_warmup=10000000"],
            "comm.slot_warmup = 10000000", "--samples 100000", "limit")  # fmt: skip


def test_a_day_of_sumo_at_ten_ms_is_refused(capsys, limits):
    refused(capsys, ["traffic", "scenarios/rush_hour_v2i.toml", "--set", "traffic.duration_s=86400",
                     "--set", "traffic.step_s=0.01"],
            "traffic.duration_s", "traffic.step_s", "8640000 SUMO steps")  # fmt: skip


def test_memory_limit_sources(monkeypatch):
    monkeypatch.delenv(cost.MEMORY_ENV, raising=False)
    avail = cost.available_memory_bytes()
    limit, how = cost.memory_limit()
    if avail is None:  # not Linux: no check
        assert limit is None
    else:
        assert limit == avail > 0 and how == "available"
    monkeypatch.setenv(cost.MEMORY_ENV, "12345")
    assert cost.memory_limit() == (12345, f"limit {cost.MEMORY_ENV}")
    monkeypatch.setenv(cost.MEMORY_ENV, "lots")
    with pytest.raises(InputError, match=cost.MEMORY_ENV):
        cost.memory_limit()


def _quiet(args):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(args) == 0
    return buf.getvalue()


def test_the_estimate_is_within_2x_of_the_measured_peak(tmp_path):
    """The model against tracemalloc: a moderate run (1000 runs of 8 vehicles, --out)."""
    from v2xsafety.scenario import load_scenario

    args = ["run", "scenarios/case2.toml", "--scheme", "V2I", *EIGHT]
    _quiet([*args, "--runs", "2", "--out", str(tmp_path / "w")])  # compile, import: not measured
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        _quiet([*args, "--runs", "1000", "--out", str(tmp_path / "o")])
        measured = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    sc = load_scenario("scenarios/case2.toml", [a for a in EIGHT if a != "--set"])
    est = cost.run_memory(1000, 8, samples=cost.trace_samples(sc)).total
    # the model (the measured per-unit figures, before the safety factor) within 2x of
    # the heap's peak; the check itself uses est, SAFETY (1.5) times more
    model = est / cost.SAFETY
    assert 0.5 * measured <= model <= 2.0 * measured, (model, measured)
    assert est >= measured


def _run_out(tmp_path, name, chunk, monkeypatch):
    monkeypatch.setattr(run_mod, "CHUNK_RUNS", chunk)
    out = tmp_path / name
    text = _quiet(["run", "scenarios/platoon5.toml", "--scheme", "V2I", "--runs", "23",
                   "--out", str(out)])  # fmt: skip
    js = _quiet(["run", "scenarios/platoon5.toml", "--scheme", "V2I", "--runs", "23", "--json"])
    return out, text, js


def test_streamed_output_equals_the_unstreamed_values(tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    from v2xsafety.experiments.platoon import simulate_platoon
    from v2xsafety.scenario import load_scenario

    one, text1, js1 = _run_out(tmp_path, "one", 10_000, monkeypatch)
    many, text5, js5 = _run_out(tmp_path, "many", 5, monkeypatch)  # 5 chunks
    assert text1 == text5 and js1 == js5
    assert (one / "metrics.csv").read_bytes() == (many / "metrics.csv").read_bytes()
    assert pq.ParquetFile(many / "metrics.parquet").num_row_groups == 5
    # against one unchunked simulation: every value and type, the metadata
    sc = load_scenario("scenarios/platoon5.toml", ["comm.scheme=V2I"])
    ref = simulate_platoon(sc, n_runs=23).follower_table()
    table = pq.read_table(many / "metrics.parquet")
    assert table.column_names == list(ref)
    for k, v in ref.items():
        got = table.column(k).to_numpy(zero_copy_only=False)
        np.testing.assert_array_equal(got, np.asarray(v), err_msg=k)
        assert got.dtype == np.asarray(v).dtype or k == "scheme"
    assert table.schema.metadata == pq.read_table(one / "metrics.parquet").schema.metadata
    rows = json.loads(js5)["followers"]
    assert len(rows) == 23 * 4
    assert [r["min_gap_m"] for r in rows] == ref["min_gap_m"].tolist()


def test_text_mode_builds_only_the_rows_it_prints(capsys, monkeypatch):
    calls = []
    real = run_mod._rows

    def spy(table, limit=None):
        calls.append(limit)
        return real(table, limit)

    monkeypatch.setattr(run_mod, "_rows", spy)
    monkeypatch.setattr(run_mod, "CHUNK_RUNS", 4)
    assert main(["run", "scenarios/platoon5.toml", "--runs", "12"]) == 0
    out = capsys.readouterr().out
    assert calls == [20, 4]  # chunk 1: 16 rows, chunk 2: the 4 still missing of 20
    assert "... 28 more rows" in out


def test_dask_scheduler_not_there_fails_fast(capsys):
    pytest.importorskip("distributed")
    refused(capsys, ["sweep", "scenarios/case2.toml", "--param", "danger.lead_decel_mps2=2,3",
                     "--runs", "2", "--dask", "tcp://127.0.0.1:1"],
            "the Dask scheduler at tcp://127.0.0.1:1 cannot be reached", within_s=10.0)  # fmt: skip


@pytest.mark.parametrize("address", ["not an address", "tcp://host", "foo://1.2.3.4:5"])
def test_malformed_dask_address_is_an_input_error(capsys, address):
    pytest.importorskip("distributed")
    args = ["sweep", "scenarios/case2.toml", "--param", "danger.lead_decel_mps2=2,3",
            "--dask", address]  # fmt: skip
    refused(capsys, args, "--dask", "not a scheduler address", within_s=10.0)


@pytest.mark.parametrize(
    ("field", "extra", "name"),
    [
        ("comm.trace_file", ["comm.scheme=TRACE"], "zero.csv"),
        ("lead.table_file", ["lead.behaviour=speed_table"], "zero.csv"),
        ("tyre.tir_file", [], "zero.tir"),
    ],
)
def test_readers_refuse_devices(tmp_path, capsys, field, extra, name):
    dev = tmp_path / name
    dev.symlink_to("/dev/zero")  # a device under a table's name: never read
    sets = [a for e in [*extra, f"{field}={dev}"] for a in ("--set", e)]
    refused(capsys, ["run", "scenarios/case2.toml", *sets], field, "not a regular file",
            within_s=10.0)  # fmt: skip


def test_a_large_tir_file_is_refused(tmp_path, capsys, monkeypatch):
    import v2xsafety.vehicle.tir as vp  # the .tir reader (vehicle/tir.py)

    big = tmp_path / "big.tir"
    big.write_text("[LONGITUDINAL_COEFFICIENTS]\n" + "PCX1 = 1.6\n" * 2000)
    monkeypatch.setattr(vp, "MAX_TIR_BYTES", 1000)
    monkeypatch.setattr(vp, "_TIR_CACHE", {})
    refused(capsys, ["scenario", "--set", f"tyre.tir_file={big}"], "tyre.tir_file", "larger than")


def test_notes_only_long_work(capsys):
    cost.note_time("short work", 10.0, threads=1)
    cost.note_time("long work", 7200.0, threads=2)
    assert capsys.readouterr().err == "note: long work takes about 60 min on 2 thread(s)\n"


def test_latency_samples_that_do_not_fit_are_refused(capsys, limits):
    # 5e7 samples x 60 B x 1.5 = 4.5 GB against the fixture's 1 GB
    refused(capsys, ["latency", "--scheme", "V2I", "--samples", "50000000"],
            "--samples 50000000", "per sample", "lower --samples")  # fmt: skip


def test_reproduce_that_does_not_fit_is_refused_before_writing(capsys, limits, tmp_path):
    out = tmp_path / "paper"
    refused(capsys, ["reproduce", "--runs", "1000000", "--out", str(out)],
            "--runs 1000000 of 2 cases x 3 schemes", "lower --runs")  # fmt: skip
    assert not out.exists()


def test_reproduce_estimate_counts_every_case_and_scheme(monkeypatch):
    from v2xsafety.experiments.paper import CASES, case_scenario

    scs = [case_scenario(c, []) for c in CASES]
    one = cost.run_memory(1000, 2, samples=cost.trace_samples(scs[0]), streamed=False).total
    monkeypatch.setenv(cost.MEMORY_ENV, str(int(6.5 * one)))  # 6 results of about `one` each
    cost.check_reproduce(scs, 1000)
    monkeypatch.setenv(cost.MEMORY_ENV, str(int(5.5 * one)))
    with pytest.raises(InputError, match="2 cases x 3 schemes"):
        cost.check_reproduce(scs, 1000)
