"""Per-test record of numba compilations (a measuring aid, off unless asked for).

``V2X_COMPILE_LOG=DIR pytest ...`` appends one JSON line per compiled (or cache-loaded)
dispatcher to ``DIR/<worker>.jsonl``: the test that triggered it, the function, its CPU
time exclusive of the dispatchers it compiled in turn ("self"), and whether the process
had compiled it before.  ``python tests/_compile_log.py DIR`` summarises: which kernels
cost most, and which were compiled by more than one xdist worker.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest

_current = ["<collection>"]


class _Plugin:
    def __init__(self, out: Path) -> None:
        from numba.core import event as ev

        self.fh = open(out, "a")  # noqa: SIM115 (kept open for the session)
        stack: list[list[float]] = []
        fh = self.fh

        class Compile(ev.Listener):
            def on_start(self, event):
                stack.append([time.process_time(), 0.0])

            def on_end(self, event):
                t0, inner = stack.pop()
                dt = time.process_time() - t0
                if stack:
                    stack[-1][1] += dt
                d = event.data.get("dispatcher")
                f = getattr(d, "py_func", None)
                name = f"{f.__module__}.{f.__qualname__}" if f is not None else repr(d)
                rec = {"test": _current[0], "name": name, "self_s": dt - inner, "incl_s": dt}
                fh.write(json.dumps(rec) + "\n")
                fh.flush()

        ev.register("numba:compile", Compile())

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        _current[0] = item.nodeid
        yield


def register(config: pytest.Config) -> None:
    """Register the recorder when ``V2X_COMPILE_LOG`` names a directory."""
    root = os.environ.get("V2X_COMPILE_LOG")
    if not root:
        return
    worker = getattr(config, "workerinput", {}).get("workerid", "main")
    Path(root).mkdir(parents=True, exist_ok=True)
    config.pluginmanager.register(_Plugin(Path(root) / f"{worker}.jsonl"), "v2x-compile-log")


def _summary(root: Path) -> None:
    by_name: dict[str, dict] = defaultdict(lambda: {"self_s": 0.0, "workers": set(), "n": 0})
    total: dict[str, float] = defaultdict(float)
    for path in sorted(root.glob("*.jsonl")):
        for line in path.read_text().splitlines():
            r = json.loads(line)
            e = by_name[r["name"]]
            e["self_s"] += r["self_s"]
            e["workers"].add(path.stem)
            e["n"] += 1
            total[path.stem] += r["self_s"]
    print("compile CPU-s per worker:", {k: round(v, 1) for k, v in total.items()})
    rows = sorted(by_name.items(), key=lambda kv: -kv[1]["self_s"])
    for name, e in rows[:40]:
        print(f"{e['self_s']:8.1f} s  n={e['n']:3d}  workers={len(e['workers'])}  {name}")


if __name__ == "__main__":
    _summary(Path(sys.argv[1]))
