"""The ``v2xsafety`` command line.

Every command follows the same conventions: exit status 0 on success; on bad
input (a missing, unreadable or malformed file, an invalid value, an unknown
option) exit status 2 with a one-line ``error: ...`` on stderr and no
traceback; ``--json`` prints one JSON object on stdout; long work shows a
progress bar when stderr is a terminal.
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import importlib
import os
import sys
import threading
import warnings

from v2xsafety import __version__
from v2xsafety.cli.common import CliParser
from v2xsafety.errors import InputError
from v2xsafety.plugins import load_plugins

# Each name is a module v2xsafety.cli.<name> with ``register(subparsers)``.
COMMANDS = (
    "scenario",
    "brake",
    "latency",
    "run",
    "reproduce",
    "sweep",
    "bounds",
    "budget",
    "tune",
    "stability",
    "traffic",
    "ncap",
)

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = CliParser(
        prog="v2xsafety",
        description=(
            "Infrastructure-assisted emergency braking of connected and automated vehicles: "
            "braking physics, platoon consensus control with an event-triggered add-on, and "
            "warning delivery without infrastructure (NC), over LTE (V2I) and over 5G slicing "
            "(SV2I)."
        ),
        epilog="Run 'v2xsafety COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"v2xsafety {__version__}")
    parser.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE",
        help="import MODULE (a module name or a .py file) first: it may register control laws "
        "and delivery models (repeatable; also V2XSAFETY_PLUGINS and entry points, "
        "see v2xsafety.plugins)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=CliParser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"v2xsafety.cli.{name}").register(sub)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def interrupted_message(args: argparse.Namespace | None) -> str:
    """The one line printed on Ctrl-C: what was kept and how to go on."""
    if args is not None and args.command == "sweep" and getattr(args, "out", None):
        return (
            f"error: interrupted: rerun the same command to resume; the finished points are "
            f"kept in {os.path.join(args.out, 'parts')} and are not run again"
        )
    if args is not None and args.command == "sweep":
        return (
            "error: interrupted: nothing was kept; rerun with --out DIR to make the sweep "
            "resumable (finished points are kept in DIR/parts)"
        )
    return (
        "error: interrupted: no output was written (every output is written whole at the end, "
        "a previous one is left as it was); rerun the command to start again"
    )


class _Interrupts:
    """What :func:`main` knows of Ctrl-C (SIGINT) while a command runs
    (:func:`_sigint_watch`): true once one came; ``reported`` once its line is printed."""

    def __init__(self) -> None:
        self.seen = False
        self.reported = False
        self._lock = threading.Lock()
        self._open = True

    def __bool__(self) -> bool:
        return self.seen

    def redeliver(self) -> None:
        """Deliver a swallowed interrupt again, 10 ms on (once the C callback it landed in
        has returned); none once the command has ended (:meth:`close`)."""

        def fire():
            with self._lock:
                if self._open:
                    _thread.interrupt_main()  # runs the handler in the main thread

        t = threading.Timer(0.01, fire)
        t.daemon = True
        t.start()

    def close(self) -> None:
        with self._lock:
            self._open = False


@contextlib.contextmanager
def _sigint_watch(state: _Interrupts):
    """Ctrl-C while the command runs, recorded in ``state``.  An interrupt that lands in a
    C callback into Python (LLVM's into numba's object cache, while a kernel is
    generated) is swallowed there ("Exception ignored on calling ctypes callback"): it is
    delivered again once the callback has returned (:meth:`_Interrupts.redeliver`), and
    where numba fails first (a RuntimeError of its own) :func:`_main` reports the
    interrupt it was.  Installed only over Python's own handler, in the main thread (not
    where SIGINT is ignored or handled otherwise); restored at the end."""
    import signal

    prev_hook = sys.unraisablehook

    def on_sigint(signum, frame):
        state.seen = True
        signal.default_int_handler(signum, frame)  # raises KeyboardInterrupt

    def hook(u):
        if state.seen and isinstance(u.exc_value, KeyboardInterrupt):
            state.redeliver()
        else:
            prev_hook(u)

    installed = False
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        with contextlib.suppress(ValueError):  # ValueError: not the main thread
            signal.signal(signal.SIGINT, on_sigint)
            installed = True
    if installed:
        sys.unraisablehook = hook
    try:
        yield state
    finally:
        state.close()
        if installed:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            sys.unraisablehook = prev_hook


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    state = _Interrupts()
    try:
        with _sigint_watch(state):
            return _main(argv, state)
    except KeyboardInterrupt:  # delivered again (_sigint_watch) as the command ended
        if not state.reported:
            print(interrupted_message(None), file=sys.stderr)
        return 130


def _main(argv: list[str] | None, interrupted: _Interrupts) -> int:
    """:func:`main` inside the interrupt's watch (``interrupted``: :func:`_sigint_watch`)."""
    warnings.showwarning = _one_line_warning
    args = None
    try:
        # plugins register parts (laws, delivery models) whose names the parser offers
        pre = argparse.ArgumentParser(add_help=False)
        pre.add_argument("--plugin", action="append", default=[])
        known, _ = pre.parse_known_args(argv)
        load_plugins(known.plugin)
        parser = build_parser()
        args = parser.parse_args(argv)
        from v2xsafety.outdir import invocation
        from v2xsafety.progress import LATE_NOTICE, compile_notice

        if args.command not in LATE_NOTICE:  # those give it once their input is read
            compile_notice(args.command)  # a cold numba cache: one line on a terminal
        # the manifests record command and argv; an output left open is aborted at the end
        with invocation(args.command, sys.argv[1:] if argv is None else argv):
            return int(args.handler(args) or 0)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print("error: not enough memory: ask for fewer runs or samples", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # stdout closed by the reader (e.g. `| head`): not an error; keep Python from
        # reporting the failed flush of stdout at exit
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        where = f"output {str(exc.filename)!r}" if exc.filename else "an output"
        print(f"error: {where} cannot be written: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(interrupted_message(args), file=sys.stderr)
        interrupted.reported = True
        return 130
    except Exception:
        if interrupted:  # swallowed in a callback of LLVM's, and numba failed after it
            print(interrupted_message(args), file=sys.stderr)
            interrupted.reported = True
            return 130
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
