"""Cold compile time of the numba kernels and the CLI commands (a script, not a test).

Every measurement is one fresh subprocess whose ``NUMBA_CACHE_DIR`` is a new empty
directory, so numba compiles everything that process needs; the figure is the CPU time
of that subprocess (user + system, ``resource.getrusage(RUSAGE_CHILDREN)``), which moves
far less than wall time on a shared machine.  Each measurement is then run a second time
on the cache the first one left: that is the warm per-call fixed cost a user pays for
every invocation (interpreter, imports, cache loading, the work itself), and cold minus
warm is the compile time.

Inside the subprocess a listener on numba's ``numba:compile`` event records the CPU time
of every dispatcher's compilation (inclusive of the dispatchers it compiles in turn, and
exclusive of them: "self"); ``--top N`` prints the N largest by self time, and ``--json``
writes everything.  The time held under numba's LLVM lock (``numba:llvm_lock``) is the
share spent in LLVM (optimisation and code generation).

Usage::

    python benchmarks/bench_compile.py [--only NAME ...] [--list] [--no-warm] [--top N]
                                       [--json FILE] [--root CHECKOUT]

``--root`` measures another checkout with this script (e.g. a worktree of an older
commit), so two versions can be measured alternately on the same machine.

Names: ``import``, ``kernel:brake_batch``, ``kernel:platoon``, ``brake``,
``run:consensus``, ``run:acc``, ``run:cacc``, ``run:aeb``, ``run:plugin``,
``reproduce``, ``run:plugin-on-cache`` (the plugin law on a cache that already holds the
package's kernels: what a user's law adds), ``run:all-laws`` (the four built-in laws in
one process), ``brake-after-run`` (the brake command on the cache ``run:consensus``
left: what it adds) (``--only run`` selects every name that starts with ``run``).
The whole set takes about 9 minutes of CPU on main at 30e71ea (each cold compile 20-80
CPU-s, run twice): select a subset on a busy machine.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# A user's plugin law, as tests/test_laws.py writes one (compiled once per process,
# uncached, as a C callback the engine's one cached kernel calls).
PLUGIN = textwrap.dedent(
    """
    from numba import njit
    from v2xsafety.control.laws import register_law
    from v2xsafety.control.laws.base import O_GAP, O_V

    @njit
    def gap_law(i, obs, W, theta_i, row):
        return row[0] * (obs[i, O_GAP] - 5.0) + row[1] * (obs[i - 1, O_V] - obs[i, O_V])

    register_law("bench_plugin_law", gap_law, pack=lambda sc: [0.5, 1.2], replace=True)
    """
)

CASE2 = "scenarios/case2.toml"  # relative to the measured checkout (--root)

# name -> ("cli", argv) or ("code", python source run in the child)
MEASUREMENTS: dict[str, tuple[str, object]] = {
    "import": ("code", "import v2xsafety.cli, v2xsafety.experiments"),
    "kernel:brake_batch": (
        "code",
        "import numpy as np\n"
        "from v2xsafety.vehicle import pack_vehicle_params\n"
        "from v2xsafety.vehicle.braking import run_braking_batch\n"
        "vp = pack_vehicle_params()[None, :]\n"
        "run_braking_batch(vp, np.full(64, 27.0), np.full(64, -np.inf), 0.001)\n",
    ),
    "kernel:platoon": (
        "code",
        "from v2xsafety.experiments import simulate_platoon\n"
        "from v2xsafety.experiments.paper import case_scenario\n"
        "sc = case_scenario('case2', [])\n"
        "simulate_platoon(sc, scheme='SV2I', n_runs=2, n_trace=0, warn=False)\n",
    ),
    "brake": ("cli", ["brake", "--json"]),
    "run:consensus": ("cli", ["run", CASE2, "--set", "controller.law=consensus", "--json"]),
    "run:acc": ("cli", ["run", CASE2, "--set", "controller.law=acc", "--json"]),
    "run:cacc": ("cli", ["run", CASE2, "--set", "controller.law=cacc", "--json"]),
    "run:aeb": ("cli", ["run", CASE2, "--set", "controller.law=aeb", "--json"]),
    "run:plugin": (
        "cli",
        [
            "--plugin",
            "{plugin}",
            "run",
            CASE2,
            "--set",
            "controller.law=bench_plugin_law",
            "--json",
        ],
    ),  # fmt: skip
    "reproduce": ("cli", ["reproduce", "--runs", "20", "--no-figures", "--out", "{tmp}/rep"]),
}
# the plugin law on a cache that already holds the package's kernels (run:consensus first,
# not counted): what a user's law adds, the engine's loop compiled around it
MEASUREMENTS["run:plugin-on-cache"] = MEASUREMENTS["run:plugin"]
# the four built-in laws one after the other in one process
MEASUREMENTS["run:all-laws"] = (
    "code",
    "from v2xsafety.experiments import simulate_platoon\n"
    "from v2xsafety.experiments.paper import case_scenario\n"
    "for law in ('consensus', 'acc', 'cacc', 'aeb'):\n"
    "    sc = case_scenario('case2', [f'controller.law={law}'])\n"
    "    simulate_platoon(sc, scheme='SV2I', n_runs=2, n_trace=0, warn=False)\n",
)
# the brake command on a cache that already holds run:consensus's kernels: the vehicle's
# block step is one compilation for the engine and the brake drivers, so what is left is
# the drivers themselves (tests/test_compile_once.py)
MEASUREMENTS["brake-after-run"] = MEASUREMENTS["brake"]
#: measurement -> the one run first on the same cache (not counted)
PREPARE = {"run:plugin-on-cache": "run:consensus", "brake-after-run": "run:consensus"}

# Run in the child: a listener on numba's compile events, then the measurement, then the
# record of the events as JSON on the file named by argv[1].
CHILD = textwrap.dedent(
    """
    import json, sys, time
    from numba.core import event as ev

    stack, rec, llvm = [], {}, [0.0, None]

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
            r = rec.setdefault(name, {"n": 0, "incl_s": 0.0, "self_s": 0.0})
            r["n"] += 1
            r["incl_s"] += dt
            r["self_s"] += dt - inner

    class Llvm(ev.Listener):
        def on_start(self, event):
            llvm[1] = time.process_time()

        def on_end(self, event):
            llvm[0] += time.process_time() - llvm[1]

    ev.register("numba:compile", Compile())
    ev.register("numba:llvm_lock", Llvm())
    kind, payload, out = sys.argv[2], json.loads(sys.argv[3]), sys.argv[1]
    status = 0
    try:
        if kind == "cli":
            import contextlib, io
            from v2xsafety.cli import main
            with contextlib.redirect_stdout(io.StringIO()):
                status = main(payload)
        else:
            exec(compile(payload, "<bench>", "exec"), {})
    finally:
        with open(out, "w") as fh:
            json.dump({"status": status, "functions": rec, "llvm_s": llvm[0]}, fh)
    sys.exit(status)
    """
)


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_one(name: str, cache_dir: str, tmp: str, root: Path = ROOT) -> dict:
    """One measurement in a fresh subprocess on ``cache_dir``: CPU-s, wall-s, events.

    ``root`` is the checkout measured: the child imports ``root/src`` and runs there.
    """
    kind, payload = MEASUREMENTS[name]
    if kind == "cli":
        plugin = Path(tmp) / "bench_plugin.py"
        plugin.write_text(PLUGIN)
        payload = [a.format(plugin=plugin, tmp=tmp) for a in payload]  # type: ignore[union-attr]
    rec = Path(tmp) / "events.json"
    # the checkout's own sources; no bytecode written into it (it may be another's tree)
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=str(root / "src"),
               PYTHONDONTWRITEBYTECODE="1")  # fmt: skip
    c0, w0 = _cpu_children(), time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(rec), kind, json.dumps(payload)],
        env=env,
        cwd=str(root),
        capture_output=True,
        text=True,
    )
    cpu, wall = _cpu_children() - c0, time.perf_counter() - w0
    events = json.loads(rec.read_text()) if rec.exists() else {"functions": {}, "llvm_s": 0.0}
    res = {
        "cpu_s": cpu,
        "wall_s": wall,
        "returncode": proc.returncode,
        "llvm_s": events["llvm_s"],
        "compile_events_s": sum(r["self_s"] for r in events["functions"].values()),
        "functions": events["functions"],
    }
    if proc.returncode != 0:
        res["stderr_tail"] = proc.stderr.strip().splitlines()[-3:]
    return res


def select(only: list[str]) -> list[str]:
    """The measurement names matching the ``--only`` prefixes (all if none)."""
    if not only:
        return list(MEASUREMENTS)
    names = [n for n in MEASUREMENTS if any(n == o or n.startswith(o) for o in only)]
    if not names:
        print(
            f"error: --only: no measurement matches {' '.join(only)}; choose from "
            f"{', '.join(MEASUREMENTS)}",
            file=sys.stderr,
        )
        sys.exit(2)
    return names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", default=[], metavar="NAME",
                    help="measure only these names (or name prefixes)")  # fmt: skip
    ap.add_argument("--list", action="store_true", help="list the measurement names")
    ap.add_argument("--no-warm", action="store_true", help="skip the warm second run")
    ap.add_argument("--top", type=int, default=0, metavar="N",
                    help="print the N dispatchers with the largest compile self time")  # fmt: skip
    ap.add_argument("--json", metavar="FILE", help="write every figure to FILE ('-': stdout)")
    ap.add_argument(
        "--root", type=Path, default=ROOT, help="checkout to measure (default: this one)"
    )
    args = ap.parse_args()
    if args.list:
        print("\n".join(MEASUREMENTS))
        return
    names = select(args.only)
    results = {}
    hdr = f"{'measurement':<20} {'cold CPU-s':>10} {'warm CPU-s':>10} {'compile':>8} "
    hdr += f"{'LLVM':>7} {'cold wall':>9}  status"
    if args.json != "-":
        print(hdr)
    for name in names:
        with tempfile.TemporaryDirectory(prefix="v2x-bench-compile-") as tmp:
            cache = os.path.join(tmp, "numba-cache")
            os.mkdir(cache)
            if name in PREPARE:
                run_one(PREPARE[name], cache, tmp, args.root.resolve())
            cold = run_one(name, cache, tmp, args.root.resolve())
            warm = None if args.no_warm else run_one(name, cache, tmp, args.root.resolve())
        results[name] = {"cold": cold, "warm": warm}
        if args.json == "-":
            continue
        w = f"{warm['cpu_s']:10.1f}" if warm else f"{'-':>10}"
        comp = f"{cold['cpu_s'] - warm['cpu_s']:8.1f}" if warm else f"{'-':>8}"
        st = "ok" if cold["returncode"] == 0 else f"exit {cold['returncode']}"
        print(f"{name:<20} {cold['cpu_s']:10.1f} {w} {comp} {cold['llvm_s']:7.1f} "
              f"{cold['wall_s']:9.1f}  {st}", flush=True)  # fmt: skip
        if cold["returncode"] != 0:
            for line in cold.get("stderr_tail", []):
                print(f"    {line}")
        if args.top:
            fns = sorted(cold["functions"].items(), key=lambda kv: -kv[1]["self_s"])
            for fname, r in fns[: args.top]:
                print(f"    {r['self_s']:7.1f} self {r['incl_s']:7.1f} incl  x{r['n']:<3} {fname}")
    if args.json:
        text = json.dumps(results, indent=1)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text)


if __name__ == "__main__":
    main()
