"""File output: atomic writes and tables as Parquet or CSV.

Every file is written to a temporary file in the target directory and then
renamed over the target, so an interrupted run never leaves a half-written
output.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from v2xsafety.errors import InputError

__all__ = ["atomic_path", "atomic_write_text", "write_table", "table_format", "write_json"]

TABLE_SUFFIXES = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def table_format(path: str | Path) -> str:
    """``"parquet"`` or ``"csv"`` from the file's extension; InputError otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise InputError(
            f"output file {str(path)!r} has an unknown extension {suffix or '(none)'!r}: "
            "use .parquet or .csv"
        )
    return TABLE_SUFFIXES[suffix]


def write_table(
    path: str | Path,
    columns: Mapping[str, Any],
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Write columns (name -> 1-D array or list) as Parquet or CSV, by extension, atomically.

    Parquet files carry ``metadata`` (e.g. the resolved scenario) in the schema.
    """
    import pyarrow as pa

    fmt = table_format(path)
    table = pa.table({k: _to_arrow(v) for k, v in columns.items()})
    if metadata and fmt == "parquet":
        table = table.replace_schema_metadata({k.encode(): v.encode() for k, v in metadata.items()})
    with atomic_path(path) as tmp:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            pq.write_table(table, tmp)
        else:
            import pyarrow.csv as pcsv

            pcsv.write_csv(table, tmp)
    return Path(path)


def _to_arrow(v: Any) -> Any:
    import pyarrow as pa

    if isinstance(v, np.ndarray):
        return pa.array(v)
    return pa.array(list(v))


def open_text_atomic(path: str | Path) -> contextlib.AbstractContextManager[IO[str]]:
    """Context manager giving a text file that replaces ``path`` when closed without error."""

    @contextlib.contextmanager
    def _cm() -> Iterator[IO[str]]:
        with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
            yield fh

    return _cm()
