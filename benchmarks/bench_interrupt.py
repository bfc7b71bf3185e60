"""How fast Ctrl-C stops a cold first run (a script, not a test).

Runs ``v2xsafety run scenarios/case2.toml`` (aeb, 2,000 runs) in a child process on an
empty numba cache (a new ``NUMBA_CACHE_DIR`` per try), sends it SIGINT ``--at`` seconds
after its start, while it is compiling, and prints per try the wall time from the signal
to the child's exit, its exit status and the last line of its stderr (README, "Ctrl-C").

Usage::

    python benchmarks/bench_interrupt.py [--at 11 13 16] [--threads 2] [--root DIR]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time


def one(root: str, at: float, threads: int) -> tuple[float, int, str]:
    """(seconds from the signal to the exit, exit status, last stderr line) of one try."""
    env = dict(os.environ, PYTHONPATH=os.path.join(root, "src"),
               NUMBA_CACHE_DIR=tempfile.mkdtemp(), NUMBA_NUM_THREADS=str(threads))  # fmt: skip
    argv = [sys.executable, "-m", "v2xsafety.cli", "run", "scenarios/case2.toml",
            "--set", "controller.law=aeb", "--runs", "2000"]  # fmt: skip

    def default_sigint():  # a child of a background shell would inherit SIG_IGN
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(argv, cwd=root, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)  # fmt: skip
    time.sleep(at)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate()
    lines = err.strip().splitlines()
    return time.perf_counter() - t0, proc.returncode, lines[-1][:80] if lines else ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--at", type=float, nargs="+", default=[11.0, 13.0, 16.0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--root", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    args = ap.parse_args()
    for at in args.at:
        dt, rc, last = one(args.root, at, args.threads)
        print(f"SIGINT at {at:5.1f} s: stopped {dt:5.2f} s later, exit {rc}: {last}")


if __name__ == "__main__":
    main()
