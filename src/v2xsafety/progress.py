"""A minimal progress bar on stderr, drawn only when stderr is a terminal."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")

__all__ = ["progress"]


def progress(
    items: Iterable[T], total: int | None = None, label: str = "", enabled: bool | None = None
) -> Iterator[T]:
    """Yield ``items``, drawing ``label [#####.....] k/n  elapsed`` on stderr.

    Quiet (no output at all) unless stderr is a terminal, or ``enabled`` forces it.
    """
    show = sys.stderr.isatty() if enabled is None else enabled
    seq = list(items) if total is None else items
    n = len(seq) if total is None else total  # type: ignore[arg-type]
    t0 = time.monotonic()
    for k, item in enumerate(seq, start=1):
        yield item
        if show:
            width = 30
            fill = int(width * k / max(n, 1))
            sys.stderr.write(
                f"\r{label} [{'#' * fill}{'.' * (width - fill)}] {k}/{n}"
                f"  {time.monotonic() - t0:5.1f} s"
            )
            sys.stderr.flush()
    if show:
        sys.stderr.write("\n")
        sys.stderr.flush()
