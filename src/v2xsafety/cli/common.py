"""Shared pieces of the CLI commands: parser conventions, scenario options, output."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NoReturn

from v2xsafety.errors import InputError
from v2xsafety.io import _json_default

__all__ = [
    "CliParser",
    "add_scenario_args",
    "add_json_arg",
    "emit",
    "load_from_args",
    "positive_int",
    "nonneg_int",
    "positive_float",
    "scheme_arg",
]


class CliParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr with exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {self.prog}: {message}\n")


def add_scenario_args(p: argparse.ArgumentParser, positional: bool = True) -> None:
    """The scenario file and its ``--set section.key=value`` overrides."""
    if positional:
        p.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file (TOML)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one scenario value (repeatable), e.g. --set tyre.surface=wet",
    )


def add_json_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def load_from_args(args: argparse.Namespace, extra: list[str] | None = None):
    """The validated scenario named by ``args`` (file and overrides, then ``extra``)."""
    from v2xsafety.scenario import load_scenario

    path = getattr(args, "scenario", None)
    return load_scenario(path, list(args.overrides) + list(extra or []))


def emit(
    args: argparse.Namespace,
    result: Mapping[str, Any],
    text: Callable[[Mapping[str, Any]], str] | None = None,
) -> None:
    """Print ``result`` as one JSON object (``--json``) or as readable text."""
    if getattr(args, "json", False):
        print(json.dumps(result, default=_json_default))
    elif text is not None:
        print(text(result))
    else:
        width = max((len(k) for k in result), default=0)
        for k, v in result.items():
            vv = f"{v:.6g}" if isinstance(v, float) else v
            print(f"{k:<{width}}  {vv}")


def _typed(kind: type, check: Callable[[Any], bool], allowed: str) -> Callable[[str], Any]:
    def conv(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {allowed}") from None
        if not check(v):
            raise argparse.ArgumentTypeError(f"{text!r} is out of range: allowed {allowed}")
        return v

    return conv


positive_int = _typed(int, lambda v: v >= 1, "an integer >= 1")
nonneg_int = _typed(int, lambda v: 0 <= v <= 2**63 - 1, "an integer in [0, 2^63)")
positive_float = _typed(float, lambda v: v > 0 and v < float("inf"), "a number > 0")


def scheme_arg(text: str) -> str:
    """A scheme name in any letter case -> NC, V2I or SV2I."""
    from v2xsafety.comm.params import SCHEMES

    up = text.upper()
    if up not in SCHEMES:
        raise argparse.ArgumentTypeError(f"{text!r} is not a scheme: choose one of NC, V2I, SV2I")
    return up


def output_path(text: str | None) -> Path | None:
    return None if text is None else Path(text)


def fail(message: str) -> NoReturn:
    raise InputError(message)


def is_tty() -> bool:
    return sys.stderr.isatty()
