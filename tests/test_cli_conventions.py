"""CLI conventions, run as a subprocess the way a user runs them."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.helpers import CLI, assert_input_error, run_cli, run_main
from v2xsafety.scenario import Scenario, load_scenario


def test_help_explains():
    proc = run_cli("--help")
    assert proc.returncode == 0
    assert "scenario" in proc.stdout and "COMMAND" in proc.stdout


def test_scenario_json_is_one_object():
    proc = run_cli("scenario", "--json", "--set", "tyre.surface=wet")
    assert proc.returncode == 0, proc.stderr
    obj = json.loads(proc.stdout)
    assert obj["tyre"]["surface"] == "wet"


def test_scenario_out_round_trips(tmp_path):
    out = tmp_path / "resolved.toml"
    proc = run_cli("scenario", "--set", "vehicle.mass_kg=1700", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    sc = load_scenario(out)
    assert sc.vehicle.mass_kg == 1700.0
    assert sc.replace(vehicle=Scenario().vehicle) == Scenario()
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("scenario", "--set", "vehicle.mass_kg=0"), ("vehicle.mass_kg", "[100, 60000] kg")),
        (("scenario", "--set", "vehicle.mas_kg=0"), ("did you mean 'mass_kg'",)),
        (("scenario", "--set", "tyre.friction_scale=2"), ("tyre.friction_scale", "[0.05, 1.5]")),
        (("scenario", "--set", "sim.dt_s=0.2"), ("sim.dt_s",)),
        (("scenario", "--set", "comm.arrival_rate_hz=120"), ("comm.arrival_rate_hz", "unstable")),
        (("scenario", "--set", "comm.tau_dl_s=-1"), ("comm.tau_dl_s",)),
        (("scenario", "--set", "garbage"), ("malformed",)),
        (("scenario", "missing.toml"), ("missing.toml", "does not exist")),
        (("scenario", "--no-such-option"), ("unrecognized arguments",)),
        (("no-such-command",), ("invalid choice",)),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needles):
    assert_input_error(run_main(*args), *needles)


def test_malformed_and_unreadable_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass_kg = = 3\n")
    assert_input_error(run_main("scenario", str(bad)), "not valid TOML")
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[tyre]\nsurfce = 'wet'\n")
    assert_input_error(run_main("scenario", str(unknown)), "tyre.surfce", "did you mean 'surface'")
    assert_input_error(run_main("scenario", str(tmp_path)), "is a directory")


def _strict_json(text: str):
    def bad(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=bad)


UNWRITABLE = "/proc/v2xsafety-no/such"


@pytest.mark.parametrize(
    "args",
    [
        ("scenario", "--out", f"{UNWRITABLE}/s.toml"),
        ("brake", "--trace", f"{UNWRITABLE}/t.csv"),
        ("latency", "--scheme", "nc", "--out", f"{UNWRITABLE}/d.csv"),
        ("run", "scenarios/case1.toml", "--out", UNWRITABLE),
        ("reproduce", "--out", UNWRITABLE, "--runs", "1"),
        (
            "sweep",
            "scenarios/case1.toml",
            "--param",
            "danger.lead_decel_mps2=3,4",
            "--out",
            UNWRITABLE,
        ),
        ("bounds", "scenarios/case1.toml", "--figure", UNWRITABLE),
    ],  # fmt: skip
)
def test_unwritable_outputs_fail_fast_with_one_line(args):
    assert_input_error(run_main(*args), "cannot be written")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("run", "scenarios/case1.toml", "--runs", "100000000000"), "--runs"),
        (("latency", "--scheme", "v2i", "--samples", "10000000000000"), "--samples"),
        (("tune", "scenarios/case2.toml", "--max-slip", "0.1", "--grid", "3000"), "--grid"),
        (("bounds", "scenarios/case2.toml", "--random", "1000000"), "--random"),
        (("brake", "--dt", "1e-9"), "--dt"),
        (("scenario", "--set", "sim.dt_s=1e-7"), "sim.dt_s"),
        (("scenario", "--set", "platoon.initial_speeds_kph=[80]"), "at least 2"),
        (("scenario", "--out", "resolved.txt"), ".toml"),
    ],
)
def test_huge_or_degenerate_requests_are_rejected(args, needle):
    assert_input_error(run_main(*args), needle)


def test_json_is_strict_even_with_missing_values(tmp_path):
    proc = run_cli("run", "scenarios/case1.toml", "--scheme", "sv2i", "--json")
    assert proc.returncode == 0, proc.stderr
    row = _strict_json(proc.stdout)["followers"][0]
    assert row["collision"] is False and row["collision_time_s"] is None


def test_warnings_are_one_line():
    # zero position gains: a marginally stable loop, refused unless allowed; then it warns
    proc = run_cli("run", "scenarios/case1.toml", "--set", "consensus.cp=0",
                   "--set", "consensus.cp0=0", "--set", "consensus.delta_cp=0",
                   "--allow-unstable")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("warning: ") for ln in lines), proc.stderr


def test_outputs_get_the_usual_file_mode(tmp_path):
    import os
    import stat

    out = tmp_path / "s.toml"
    assert run_cli("scenario", "--out", str(out)).returncode == 0
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask


def test_a_closed_pipe_is_not_an_error():
    """`v2xsafety run ... --json | head -c 100`: the reader stops early; exit 0, stderr quiet."""
    proc = subprocess.Popen(
        [*CLI, "run", "scenarios/case2.toml", "--runs", "3000", "--json"],
        cwd=Path(__file__).resolve().parents[1], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    assert proc.stdout.read(100)
    proc.stdout.close()  # more than a pipe buffer of rows is still to come
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=1200) == 0, err
    assert "error" not in err and "Traceback" not in err, err


# --- issue 24, item 9: the smaller things ---------------------------------------------


def test_ctrl_c_says_what_was_kept_and_how_to_resume(monkeypatch, capsys):
    import v2xsafety.cli.sweep as sweep_cli
    from v2xsafety.cli import main

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_cli, "run", interrupted)
    argv = ["sweep", "scenarios/case2.toml", "--param", "danger.lead_decel_mps2=3,5"]
    assert main([*argv, "--out", "somewhere"]) == 130
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: interrupted")
    assert "rerun the same command to resume" in err and "somewhere/parts" in err
    assert main(argv) == 130
    assert "--out DIR" in capsys.readouterr().err
    import v2xsafety.cli.run as run_cli_mod

    monkeypatch.setattr(run_cli_mod, "run", interrupted)
    assert main(["run", "scenarios/case2.toml"]) == 130
    err = capsys.readouterr().err
    assert "no output was written" in err and "rerun" in err


def test_an_interrupt_swallowed_in_a_c_callback_is_reported(monkeypatch, capsys):
    """Ctrl-C while LLVM calls back into Python (numba's object cache, as a kernel is
    generated): the KeyboardInterrupt is swallowed in the callback.  If numba then fails
    (a RuntimeError of its own), or if it goes on, the command reports the interrupt: one
    line, exit 130, no traceback and no "Exception ignored" report.  Any other error is
    raised.  (SIGINT is given Python's handler here: a runner may start with it ignored.)"""
    import ctypes
    import os
    import signal
    import time

    import v2xsafety.cli.sweep as sweep_cli
    from v2xsafety.cli import main

    @ctypes.CFUNCTYPE(None)
    def callback():  # as llvmlite's: an exception raised in it is only reported
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs between two bytecodes, here
            pass

    def compile_like_numba(args):  # numba fails after the swallowed interrupt
        callback()
        raise RuntimeError("no compiled object yet for <Library 'kernel'>")

    def compile_on(args):  # numba goes on: the interrupt is delivered again
        callback()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5.0:
            pass
        return 0

    prev = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        argv = ["sweep", "scenarios/case2.toml", "--param", "danger.lead_decel_mps2=3,5"]
        for handler in (compile_like_numba, compile_on):
            monkeypatch.setattr(sweep_cli, "run", handler)
            t0 = time.monotonic()
            assert main([*argv, "--out", "somewhere"]) == 130
            assert time.monotonic() - t0 < 2.0  # not the 5 s of work
            err = capsys.readouterr().err.strip()
            assert err.startswith("error: interrupted") and "somewhere/parts" in err
            assert len(err.splitlines()) == 1, err  # nor the swallowed interrupt's report
            assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored

        def failing(args):
            raise RuntimeError("a bug")

        monkeypatch.setattr(sweep_cli, "run", failing)
        with pytest.raises(RuntimeError, match="a bug"):
            main(argv)
    finally:
        signal.signal(signal.SIGINT, prev)


def test_run_help_names_the_scenarios_law_not_always_consensus(capsys):
    from v2xsafety.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "controller.law" in text
    assert "brake under the consensus law" not in text


def test_latency_takes_the_scenario_as_positional_and_as_option(capsys):
    from v2xsafety.cli import main

    base = ["--scheme", "V2I", "--samples", "500", "--json"]
    assert main(["latency", "scenarios/platoon5.toml", *base]) == 0
    pos = json.loads(capsys.readouterr().out)
    assert main(["latency", "--scenario", "scenarios/platoon5.toml", *base]) == 0
    assert json.loads(capsys.readouterr().out) == pos
    assert main(["latency", "scenarios/case2.toml", "--scenario", "scenarios/platoon5.toml",
                 *base]) == 2  # fmt: skip
    assert "give the scenario file once" in capsys.readouterr().err


def test_latency_text_is_readable_not_python_dicts(capsys):
    from v2xsafety.cli import main

    assert main(["latency", "--scheme", "V2I", "--samples", "500"]) == 0
    out = capsys.readouterr().out
    assert "{" not in out and "'mean'" not in out
    assert "tau_q_s" in out and " ms" in out and "received by 100 %" in out


def test_outputs_doc_names_only_options_that_exist():
    text = (Path(__file__).resolve().parents[1] / "docs" / "outputs.md").read_text()
    assert "--parts" not in text


def test_run_text_line_prints_no_negative_zero_gap():
    """A contact leaves a min gap of a few mm below 0: printed 0.00 m, not -0.00 m."""
    from v2xsafety.cli.run import _row_line

    row = dict(run=0, vehicle=1, scheme="NC", warning_delay_s=0.7, collision=True,
               collision_time_s=1.96, crossing_time_s=float("nan"), min_gap_m=-0.004,
               max_slip_front=0.25, max_slip_rear=0.24, lateral_reserve_front=0.44,
               lateral_reserve_rear=0.46, max_decel_mps2=10.1,
               max_requested_decel_mps2=23.3)  # fmt: skip
    assert "min gap 0.00 m" in _row_line(row, weighted=False)
    row["min_gap_m"] = -0.006  # a real overlap of 6 mm keeps its sign
    assert "min gap -0.01 m" in _row_line(row, weighted=False)
