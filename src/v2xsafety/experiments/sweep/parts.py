"""Resuming a sweep: each finished (point, scheme) as a one-row Parquet part, written
atomically, and read back only when it is the same job's."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from v2xsafety.experiments.sweep.grid import _Job
from v2xsafety.experiments.sweep.stats import FOLLOWER_STATS, SWEEP_STATS

__all__: list[str] = []


def _finished_parts(
    parts: Path | None, jobs: list[_Job]
) -> tuple[list[dict[str, Any] | None], list[Path]]:
    """Each job's statistics read from its finished part (None: to run), and the parts of
    other configurations (left alone)."""
    stats: list[dict[str, Any] | None] = [None] * len(jobs)
    if parts is None:
        return stats, []
    parts.mkdir(parents=True, exist_ok=True)
    wanted = {j.key for j in jobs}
    stale = sorted(p for p in parts.glob("*.parquet") if p.stem not in wanted)
    for i, job in enumerate(jobs):
        stats[i] = _read_part(parts / f"{job.key}.parquet", job)
    return stats, stale


def _write_part(path: Path, keys: list[str], job: _Job, st: dict[str, Any]) -> None:
    """One (point, scheme) as a one-row Parquet part, written atomically."""
    from v2xsafety.io import write_table

    cols: dict[str, list[Any]] = {k: [v] for k, v in zip(keys, job.values, strict=True)}
    cols["scheme"] = [job.scheme]
    for s in SWEEP_STATS:
        cols[s] = [st[s]]
    meta = {"scenario": job.scenario_toml, "part_key": job.key, "overrides": json.dumps(
        job.overrides), "followers": json.dumps(_nan_free(st["followers"]))}  # fmt: skip
    write_table(path, cols, meta)


def _nan_free(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with NaN as None (strict JSON)."""
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
        for r in rows
    ]


def _read_part(path: Path, job: _Job) -> dict[str, Any] | None:
    """The statistics of a finished part, or None when it is missing or not this job's."""
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError):  # unreadable (e.g. damaged by hand): run the point again
        return None
    meta = table.schema.metadata or {}
    if (
        meta.get(b"part_key", b"").decode() != job.key
        or meta.get(b"scenario", b"").decode() != job.scenario_toml
        or table.num_rows != 1
        or not set(SWEEP_STATS) <= set(table.column_names)
        or b"followers" not in meta
    ):
        return None
    row = table.to_pylist()[0]
    out: dict[str, Any] = {s: row[s] for s in SWEEP_STATS}
    try:
        fol = json.loads(meta[b"followers"].decode())
        out["followers"] = [
            {k: float("nan") if r[k] is None else r[k] for k in FOLLOWER_STATS} for r in fol
        ]
    except (ValueError, KeyError, TypeError):
        return None
    return out
