"""Bad input never passes silently and never ends in a traceback (part of the reliability
issue): flags do not hide --set values, files are read with a bound, deep TOML is refused."""

from __future__ import annotations

from tests.helpers import assert_input_error, run_cli, run_main


def test_a_flag_does_not_hide_an_invalid_set_value():
    proc = run_main("latency", "--scheme", "V2I", "--set", "comm.scheme=1")
    assert_input_error(proc, "comm.scheme = 1", "wrong type")


def test_describe_of_a_missing_file_is_an_error():
    assert_input_error(run_main("scenario", "--describe", "missing.toml"), "missing.toml")


def test_device_and_huge_files_are_refused_before_reading(tmp_path):
    assert_input_error(run_main("run", "/dev/zero"), "/dev/zero", "larger than")
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (10 * 2**20 + 10))
    assert_input_error(run_main("run", str(big)), "big.toml", "larger than")


def test_deeply_nested_toml_is_an_input_error(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert_input_error(run_main("run", str(deep)), "deep.toml", "nested too deeply")


UNSTABLE = ("--set", "consensus.cp=100", "--set", "consensus.cp0=100", "--set",
            "consensus.cv=0", "--set", "consensus.cv0=0")  # fmt: skip


def test_unstable_gains_are_refused_unless_allowed():
    """cp = cp0 = 100 per g without damping: the sampled loop's spectral radius is above 1.
    run, bounds, tune and sweep refuse it naming the gain fields; --allow-unstable runs."""
    for cmd in (("run",), ("bounds",), ("tune", "--max-slip", "0.1"),
                ("sweep", "--param", "danger.lead_decel_mps2=3,5", "--runs", "1")):  # fmt: skip
        proc = run_main(cmd[0], "scenarios/case2.toml", *cmd[1:], *UNSTABLE)
        assert_input_error(proc, "consensus.cp", "unstable closed loop",
                           "controller.allow_unstable")  # fmt: skip
    ok = run_cli("run", "scenarios/case2.toml", *UNSTABLE, "--allow-unstable")
    assert ok.returncode == 0, ok.stderr
    assert "unstable closed loop" in ok.stderr  # still said, as a warning
