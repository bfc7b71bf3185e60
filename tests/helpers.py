"""Shared test helpers: run the CLI as a new user would, in a subprocess (or, for the
many input-error checks of one command, in this process: :func:`run_main`)."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Callable

import pytest

CLI = [sys.executable, "-m", "v2xsafety.cli"]


def run_cli(*args: str, cwd=None, timeout: float = 1200.0) -> subprocess.CompletedProcess:
    """Run ``v2xsafety ARGS`` in a subprocess; stdout/stderr captured as text.

    ``timeout`` is a guard against a hang only: a first call with a cold numba cache
    compiles for 80 CPU-s, measured at 341 s of wall time on the shared 2-core machine.
    """
    env = dict(os.environ)
    env.pop("COLUMNS", None)
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env
    )


def run_main(*args: str, cwd=None) -> subprocess.CompletedProcess:
    """``v2xsafety ARGS`` in this process, through :func:`v2xsafety.cli.main`: what
    :func:`run_cli` returns (exit status, stdout, stderr), without a new interpreter.

    For the parametrised input-error checks (exit status 2, one ``error:`` line): a new
    interpreter costs about 1 CPU-s each (importing numba and the package, loading the
    kernels), the check itself milliseconds.  An exception that escapes ``main`` (which
    a process would print as a traceback) fails the test here.  Warnings are shown as the
    command shows them (under a new interpreter's filters), and the warn-once-per-process
    registry of the platoon runs starts empty, as in a new process, and is restored
    afterwards, so no test's warning is silenced by another's.  The checks that need a
    real process (signals, pipes, plugins loaded by ``--plugin``, kills) keep
    :func:`run_cli`."""
    from v2xsafety.cli import main
    from v2xsafety.control.params import DeprecatedInterfaceWarning, DeprecatedKeyWarning
    from v2xsafety.experiments import platoon

    out, err = io.StringIO(), io.StringIO()
    warned = set(platoon._WARNED)
    platoon._WARNED.clear()  # warn once per process: this "process" has warned nothing yet
    columns = os.environ.pop("COLUMNS", None)
    try:
        with contextlib.ExitStack() as stack:
            if cwd is not None:
                stack.enter_context(contextlib.chdir(cwd))
            stack.enter_context(contextlib.redirect_stdout(out))
            stack.enter_context(contextlib.redirect_stderr(err))
            stack.enter_context(warnings.catch_warnings())
            # the filters of a new interpreter started without -W (pytest's are stricter)
            warnings.resetwarnings()
            warnings.simplefilter("default")
            for cat in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                        ResourceWarning):  # fmt: skip
                warnings.filterwarnings("ignore", category=cat)
            warnings.filterwarnings("default", category=DeprecationWarning, module="__main__")
            for cat in (DeprecatedKeyWarning, DeprecatedInterfaceWarning):  # as on import
                warnings.filterwarnings("default", category=cat)
            try:
                rc = main(list(args))
            except SystemExit as exc:  # argparse's --help/--version and usage errors
                if isinstance(exc.code, str):
                    print(exc.code, file=err)
                rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        platoon._WARNED.clear()
        platoon._WARNED.update(warned)
        if columns is not None:
            os.environ["COLUMNS"] = columns
    return subprocess.CompletedProcess([*CLI, *args], rc, out.getvalue(), err.getvalue())


def assert_input_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit status 2, one line on stderr starting with 'error:', no traceback, mentions needles."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


def kill_when(
    args: list[str], env: dict[str, str], count: Callable[[int], int], at_least: int
) -> None:
    """Start ``v2xsafety ARGS`` and SIGKILL it once ``count(pid)`` reaches ``at_least``.

    ``count`` gets the child's pid (e.g. to find its staging directory) and returns how
    far it got (files written); the test fails if the child ends first or nothing shows
    within 1200 s (a hang guard: a cold numba compile took 341 s of wall time on the
    shared 2-core machine).
    """
    proc = subprocess.Popen([*CLI, *args], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)  # fmt: skip
    deadline = time.monotonic() + 1200
    try:
        while time.monotonic() < deadline:
            try:
                n = count(proc.pid)
            except OSError:
                n = 0
            if n >= at_least:
                break
            if proc.poll() is not None:
                pytest.fail(f"ended before it could be killed: {proc.stderr.read()}")
            time.sleep(0.005)
        else:
            pytest.fail("no output appeared")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


#: True when the run leaves the slow tier out (``pytest -m "not slow"``, ``make test``);
#: set by tests/conftest.py before any test module is imported.
DEFAULT_TIER = False


def examples(every_tier: int, default_tier: int) -> int:
    """A Hypothesis ``max_examples`` by tier: ``default_tier`` examples in ``make test``
    (``-m "not slow"``), ``every_tier`` in ``make test-all``, CI and any other run.

    For the long property tests whose every example is the same check on a new draw
    (test_fuzz.py's per-field suites): the default tier still runs each of them, each
    parametrisation (every field, every option) included, on fewer draws."""
    return default_tier if DEFAULT_TIER else every_tier
