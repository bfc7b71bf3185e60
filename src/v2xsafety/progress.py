"""Progress bars on stderr (tqdm), drawn only when stderr is a terminal.

Every command that can take more than a couple of seconds shows one bar with the
count, the rate and the time left; in a pipe, a file or with ``--json`` nothing is
written at all, so logs and machine-read output stay clean.

The first call that has to compile the numba kernels (an empty or stale cache) says so
in one line on a terminal, before the silent minute or two (:func:`compile_notice`).
"""

from __future__ import annotations

import glob
import hashlib
import os
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = [
    "progress", "progress_bar", "bar_enabled", "cold_kernels", "compile_notice", "LATE_NOTICE",
    "brake_kernels",
]  # fmt: skip

#: Per command: the kernels (source file under the package, function) whose cache
#: entries it loads, and the CPU seconds a first call spends compiling them when the
#: cache is empty (benchmarks/bench_startup.py --cold on the project's shared 2-core
#: machine, 2026-12-17, load average 5: latency 2.6 s, brake 22.9 s, run 57-79 s; the
#: other simulating commands compile the run's kernels, counted as the run's; run 41 s
#: once the prange index is int64, benchmarks/bench_compile.py, 2026-12-18; with the
#: block kernels of issue 20, bench_compile.py 2026-12-18: brake 15.2, run 25.5 CPU-s;
#: with the lite step of the same issue, 2026-12-18: brake 11.1, run 18.7-20.5 CPU-s;
#: brake of a Bosch, load-dependent or PAC2002 vehicle, whose full drivers compile: 14.6
#: CPU-s, 2026-12-18, against 11.5 for the default vehicle in the same round).
_ENGINE = (("experiments/engine/loop.py", "kernel"),)
COMPILE_KERNELS: dict[str, tuple[tuple[tuple[str, str], ...], float]] = {
    "latency": ((("comm/delivery.py", "_fallback"),), 3.0),
    "traffic": ((("comm/delivery.py", "_fallback"),), 3.0),
    "brake": ((("vehicle/kernels.py", "brake_batch_serial_lite"),), 11.0),  # default rows
    "run": (_ENGINE, 20.0),
    "reproduce": (_ENGINE, 20.0),
    "sweep": (_ENGINE, 20.0),
    "budget": (_ENGINE, 20.0),
    "tune": (_ENGINE, 20.0),
    "ncap": (_ENGINE, 20.0),
}
def brake_kernels(full: bool, trace: bool) -> tuple[tuple[tuple[str, str], ...], float]:
    """The drivers of one ``brake`` stop and their cold compile time [CPU s]: the lite ones
    (the command's entry above), or with ``full`` those of a Bosch, load-dependent or
    PAC2002 vehicle (14.6 CPU-s, see above); with ``trace`` also the trace driver."""
    suffix = "" if full else "_lite"
    names = ("brake_batch_serial", "brake_trace") if trace else ("brake_batch_serial",)
    kernels = tuple(("vehicle/kernels.py", f"{name}{suffix}") for name in names)
    return kernels, 15.0 if full else COMPILE_KERNELS["brake"][1]


#: Commands whose kernels are known only once their input is read (``brake``: the lite or
#: the full drivers, by the vehicle's rows): the CLI does not give their notice up front;
#: they call :func:`compile_notice` with the kernels themselves.
LATE_NOTICE = frozenset({"brake"})


def _cache_dir(source: str) -> str:
    """Where numba keeps the cache of ``source``: ``__pycache__`` beside it, or under
    ``NUMBA_CACHE_DIR`` (numba's ``_UserProvidedCacheLocator`` layout)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if not user:
        return os.path.join(os.path.dirname(source), "__pycache__")
    parent = os.path.dirname(os.path.abspath(source))
    sub = "_".join([os.path.split(parent)[-1], hashlib.sha1(parent.encode()).hexdigest()])
    return os.path.join(os.path.abspath(user), sub)


def cold_kernels(
    command: str, kernels: tuple[tuple[str, str], ...] | None = None, seconds: float | None = None
) -> float | None:
    """The compile time [CPU s] ``command`` is about to spend, or None when cached.

    Cheap (a few ``stat`` calls): a kernel counts as cached when numba's index file of it
    (``<module>.<function>-<line>.py<XY>.nbi``) exists and is not older than its source
    (numba recompiles a kernel whose source changed).  ``kernels`` ((source file under
    the package, function), ...) and ``seconds`` replace the command's entry of
    :data:`COMPILE_KERNELS`.
    """
    entry = COMPILE_KERNELS.get(command)
    if entry is None and kernels is None:
        return None
    kernels = entry[0] if kernels is None else kernels
    if seconds is None:
        seconds = entry[1] if entry is not None else 0.0
    root = os.path.dirname(os.path.abspath(__file__))
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}"
    for rel, func in kernels:
        source = os.path.join(root, *rel.split("/"))
        stem = os.path.splitext(os.path.basename(source))[0]
        pattern = os.path.join(_cache_dir(source), f"{stem}.{func}-*.{tag}.nbi")
        try:
            src_mtime = os.stat(source).st_mtime
            if not any(os.stat(f).st_mtime >= src_mtime for f in glob.glob(pattern)):
                return seconds
        except OSError:
            return seconds
    return None


def compile_notice(
    command: str,
    stream=None,
    kernels: tuple[tuple[str, str], ...] | None = None,
    seconds: float | None = None,
) -> bool:
    """On a terminal, one line when ``command`` will compile kernels first; True if shown
    (``kernels``, ``seconds``: as for :func:`cold_kernels`)."""
    stream = sys.stderr if stream is None else stream
    try:
        if not stream.isatty():
            return False
    except (AttributeError, ValueError):
        return False
    seconds = cold_kernels(command, kernels, seconds)
    if seconds is None:
        return False
    print(
        f"compiling kernels once, about {seconds:.0f} s (cached for later runs)",
        file=stream,
        flush=True,
    )
    return True


def bar_enabled(enabled: bool | None = None, json: bool = False) -> bool:
    """Whether to draw: ``enabled`` if given, else never with ``json``, else iff stderr is a TTY."""
    if enabled is not None:
        return bool(enabled)
    if json:
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


def progress_bar(
    total: int | None,
    label: str = "",
    *,
    unit: str = "it",
    initial: int = 0,
    enabled: bool | None = None,
    json: bool = False,
) -> Any:
    """A tqdm bar on stderr of ``total`` steps; call ``.update(k)`` and close it (or ``with``).

    Parameters
    ----------
    total : int or None
        Number of steps (None: unknown, a counter with a rate).
    label : str
        Shown before the bar.
    unit : str
        What one step is ("run", "point", ...): the rate reads ``unit/s``.
    initial : int
        Steps already done (a resumed sweep starts there).
    enabled : bool, optional
        Force the bar on or off; default: on iff stderr is a terminal and not ``json``.
    json : bool
        The command prints JSON (``--json``): no bar unless ``enabled`` forces it.
    """
    from tqdm import tqdm

    show = bar_enabled(enabled, json)
    sized = _terminal_width() > 0  # a terminal that reports no size gets 80 columns
    return tqdm(
        total=total,
        desc=label or None,
        unit=unit,
        initial=initial,
        file=sys.stderr,
        disable=not show,
        dynamic_ncols=sized,
        ncols=None if sized else 80,
        nrows=None if sized else 24,
        leave=True,
        smoothing=0.1,
        unit_scale=unit == "run" or unit == "sample",
    )


def _terminal_width() -> int:
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return 0


def progress(
    items: Iterable[T],
    total: int | None = None,
    label: str = "",
    enabled: bool | None = None,
    *,
    unit: str = "it",
    initial: int = 0,
    json: bool = False,
) -> Iterator[T]:
    """Yield ``items``, advancing a bar (:func:`progress_bar`) by one per item.

    ``total`` defaults to ``len(items)`` where the iterable has one.
    """
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with progress_bar(
        total, label, unit=unit, initial=initial, enabled=enabled, json=json
    ) as bar:
        for item in items:
            yield item
            bar.update(1)
