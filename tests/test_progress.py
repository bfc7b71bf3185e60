"""Progress bars (tqdm): drawn on a terminal, silent in pipes and with --json."""

from __future__ import annotations

import io
import os
import pty
import re
import subprocess
import sys
import time

from tests.helpers import CLI
from v2xsafety.progress import progress


def test_progress_draws_when_enabled(capsys):
    assert list(progress(range(4), label="work", enabled=True)) == [0, 1, 2, 3]
    err = capsys.readouterr().err
    assert "work" in err and "4/4" in err and "100%" in err


def test_progress_is_silent_when_stderr_is_not_a_terminal(capsys):
    assert list(progress(["a", "b"], label="work")) == ["a", "b"]  # pytest's stderr is no tty
    assert list(progress(["a"], label="work", json=True)) == ["a"]
    assert capsys.readouterr().err == ""


def _stderr_on_a_terminal(*args: str) -> tuple[int, str, str]:
    """Run the CLI with stderr on a pseudo-terminal (stdout a pipe); status, stdout, stderr."""
    master, slave = pty.openpty()
    env = dict(os.environ, COLUMNS="120")
    proc = subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE, stderr=slave, env=env)
    os.close(slave)
    chunks = []
    deadline = time.monotonic() + 900  # a hang guard only (a cold cache compiles)
    while time.monotonic() < deadline:
        try:
            data = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out = proc.stdout.read().decode()
    proc.stdout.close()
    return proc.wait(timeout=1200), out, b"".join(chunks).decode(errors="replace")


def _has_bar(err: str, label: str) -> bool:
    """A tqdm bar of ``label`` that reached 100 % with a rate and the time left."""
    rate = r"[\d.]+\s?(\w+/s|s/\w+)"  # 2.01Msample/s, or 1.97s/point when slow
    return bool(re.search(rf"{re.escape(label)}.*100%\|.*\[\d\d:\d\d<\d\d:\d\d,\s*{rate}\]", err))


def test_bars_appear_on_a_terminal_and_nowhere_else(tmp_path):
    lat = ["latency", "--scheme", "V2I", "--samples", "1500000"]
    rc, out, err = _stderr_on_a_terminal(*lat)
    assert rc == 0 and _has_bar(err, "latency"), err
    assert "%|" not in out  # stdout (a pipe) carries the result only
    rc, out, err = _stderr_on_a_terminal(*lat, "--json")
    assert rc == 0 and "%|" not in err and "%|" not in out
    proc = subprocess.run([*CLI, *lat], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == ""
    run = ["run", "scenarios/case2.toml", "--runs", "12000", "--summary-only"]
    rc, out, err = _stderr_on_a_terminal(*run)
    assert rc == 0 and _has_bar(err, "run"), err
    assert "12.0k/12.0k" in err
    sweep = ["sweep", "scenarios/case2.toml", "--param", "danger.lead_decel_mps2=3,5",
             "--scheme", "NC", "--runs", "5", "--out", str(tmp_path)]  # fmt: skip
    rc, out, err = _stderr_on_a_terminal(*sweep)
    assert rc == 0 and _has_bar(err, "sweep") and "2/2" in err, err
    proc = subprocess.run([*CLI, *sweep, "--json"], capture_output=True, text=True)
    assert proc.returncode == 0 and "%|" not in proc.stderr


# --- issue 24, item 6: say when it compiles -------------------------------------------


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def _fake_index(cache_dir, source_rel: str, func: str, *, newer: bool) -> None:
    """An index file of ``func`` where numba would look under NUMBA_CACHE_DIR."""
    import hashlib

    import v2xsafety.progress as prog

    source = os.path.join(os.path.dirname(prog.__file__), *source_rel.split("/"))
    parent = os.path.dirname(os.path.abspath(source))
    sub = "_".join([os.path.split(parent)[-1], hashlib.sha1(parent.encode()).hexdigest()])
    d = cache_dir / sub
    d.mkdir(parents=True, exist_ok=True)
    stem = os.path.splitext(os.path.basename(source))[0]
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}"
    f = d / f"{stem}.{func}-123.{tag}.nbi"
    f.write_bytes(b"")
    t = os.stat(source).st_mtime + (10 if newer else -10)
    os.utime(f, (t, t))


def test_a_cold_cache_is_detected_from_the_index_files(tmp_path, monkeypatch):
    from v2xsafety.progress import COMPILE_KERNELS, cold_kernels

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    seconds = COMPILE_KERNELS["run"][1]
    assert cold_kernels("run") == seconds  # nothing cached
    _fake_index(tmp_path, "experiments/engine/loop.py", "kernel", newer=False)
    assert cold_kernels("run") == seconds  # stale: older than its source
    _fake_index(tmp_path, "experiments/engine/loop.py", "kernel", newer=True)
    assert cold_kernels("run") is None
    assert cold_kernels("scenario") is None  # compiles nothing


def test_the_notice_is_one_line_on_a_terminal_only(tmp_path, monkeypatch):
    from v2xsafety.progress import compile_notice

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    tty, pipe = _Tty(), io.StringIO()
    assert compile_notice("brake", tty) is True
    lines = tty.getvalue().splitlines()
    assert len(lines) == 1 and re.fullmatch(
        r"compiling kernels once, about \d+ s \(cached for later runs\)", lines[0]
    )
    assert compile_notice("brake", pipe) is False and pipe.getvalue() == ""


def test_the_cli_prints_the_notice_before_the_work(tmp_path, monkeypatch):
    import v2xsafety.progress as prog
    from v2xsafety.cli import main

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setitem(prog.COMPILE_KERNELS, "scenario", (prog._ENGINE, 5.0))
    err, out = _Tty(), io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    monkeypatch.setattr(sys, "stdout", out)
    assert main(["scenario", "scenarios/case2.toml"]) == 0
    assert err.getvalue() == "compiling kernels once, about 5 s (cached for later runs)\n"
    assert 'name = "case2"' in out.getvalue()


def test_brake_notice_follows_the_drivers_the_vehicle_needs(tmp_path, monkeypatch):
    """``brake`` gives its notice once the vehicle is read: a Bosch (or load-dependent,
    PAC2002) vehicle runs the full drivers, so a cache holding only the lite ones is cold
    for it, and the other way round; with --trace the trace driver counts too."""
    from v2xsafety.cli.brake import _notice
    from v2xsafety.progress import LATE_NOTICE, cold_kernels
    from v2xsafety.scenario import load_scenario

    assert "brake" in LATE_NOTICE  # the CLI leaves the up-front notice to the command
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    plain = load_scenario(None, []).vehicle_sections(0)
    bosch = load_scenario(None, ["abs.cycle=bosch"]).vehicle_sections(0)
    _fake_index(tmp_path, "vehicle/kernels.py", "brake_batch_serial_lite", newer=True)

    def shown(secs, trace=False):
        err = _Tty()
        monkeypatch.setattr(sys, "stderr", err)
        _notice(secs, trace)
        return err.getvalue()

    assert shown(plain) == ""  # its lite driver is cached
    assert shown(plain, trace=True).startswith("compiling kernels once, about 11 s")
    assert shown(bosch) == "compiling kernels once, about 15 s (cached for later runs)\n"
    _fake_index(tmp_path, "vehicle/kernels.py", "brake_batch_serial", newer=True)
    assert shown(bosch) == ""
    assert cold_kernels("brake") is None  # the command's default entry: the lite driver
