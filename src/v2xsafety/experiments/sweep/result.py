"""The sweep's result: its two tables (per point, per point and follower) in a fixed
order, whatever order the points finished in."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from v2xsafety.experiments.sweep.grid import Axis, _Job
from v2xsafety.experiments.sweep.stats import FOLLOWER_STATS, SWEEP_STATS

__all__ = ["SweepResult"]


@dataclass
class SweepResult:
    """Statistics per (grid point, scheme) as columns: the axis keys, ``scheme``, then
    :data:`SWEEP_STATS` (``n_runs``; ``collision_probability``, the share of runs with a
    collision anywhere in the platoon, and its Clopper-Pearson 95 % interval
    ``collision_probability_ci95_low/high``; means and percentiles of the rest)."""

    axes: tuple[Axis, ...]
    columns: dict[str, list[Any]]
    #: (point, scheme) pairs read from finished parts, and run now
    reused: int = 0
    computed: int = 0
    #: parts in the parts directory that belong to other configurations (left alone)
    stale_parts: list[Path] = field(default_factory=list)
    #: one row per (point, scheme, follower): the axis keys, ``scheme``, ``vehicle``, then
    #: :data:`FOLLOWER_STATS` (the rows of :attr:`columns` are of the worst follower)
    followers: dict[str, list[Any]] = field(default_factory=dict)
    #: one line when some points start far from their law's equilibrium, else None
    #: (:func:`equilibrium_note`)
    equilibrium_warning: str | None = None

    def grid(self, stat: str, scheme: str) -> np.ndarray:
        """``stat`` of ``scheme`` as an array shaped like the grid (axis order)."""
        shape = tuple(len(a.values) for a in self.axes)
        sel = [k for k, s in enumerate(self.columns["scheme"]) if s == scheme]
        return np.asarray([self.columns[stat][k] for k in sel], dtype=float).reshape(shape)


def _tables(
    keys: list[str], schemes: list[str], jobs: list[_Job], stats: list[dict[str, Any] | None]
) -> tuple[dict[str, list[Any]], dict[str, list[Any]]]:
    """The sweep's two tables, rows by scheme then grid order: per point (its worst
    follower) and per (point, follower); NaN as None."""
    columns: dict[str, list[Any]] = {k: [] for k in keys}
    columns["scheme"] = []
    for st in SWEEP_STATS:
        columns[st] = []
    followers: dict[str, list[Any]] = {k: [] for k in keys}
    followers["scheme"], followers["vehicle"] = [], []
    for st in FOLLOWER_STATS:
        followers[st] = []
    order = sorted(range(len(jobs)), key=lambda j: (schemes.index(jobs[j].scheme), j))
    for j in order:
        for k, v in zip(keys, jobs[j].values, strict=True):
            columns[k].append(v)
        columns["scheme"].append(jobs[j].scheme)
        row = stats[j]
        assert row is not None
        for st in SWEEP_STATS:
            columns[st].append(row[st])
        for veh, frow in enumerate(row["followers"], start=1):
            for k, v in zip(keys, jobs[j].values, strict=True):
                followers[k].append(v)
            followers["scheme"].append(jobs[j].scheme)
            followers["vehicle"].append(veh)
            for st in FOLLOWER_STATS:
                followers[st].append(frow[st])
    for table, names in ((columns, SWEEP_STATS), (followers, FOLLOWER_STATS)):
        for st in names[1:]:  # None where not applicable: null in the files, and rows
            table[st] = [None if v is None or math.isnan(v) else v for v in table[st]]
    return columns, followers
