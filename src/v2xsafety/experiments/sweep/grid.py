"""The sweep's grid: its axes (``section.key=start:stop:num``, tied axes), and one job per
(grid point, scheme) with the key that names its part."""

from __future__ import annotations

import hashlib
import itertools
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from v2xsafety.control.params import DeprecatedKeyWarning, deprecated_key_note
from v2xsafety.errors import InputError
from v2xsafety.experiments.sweep.start import _far_reason
from v2xsafety.scenario import scenario_from_dict
from v2xsafety.scenario.loader import canonical_key

__all__ = ["Axis", "parse_axis", "parse_tie", "part_key"]


@dataclass(frozen=True)
class Axis:
    """One swept key (``section.key``) and its values.

    ``tied`` axes move with this one, value for value (the same number of values): the
    grid has one dimension for all of them (``sweep --tie``), e.g. ACC's time gap with the
    consensus law's headway, or a gap with the speed it belongs to.
    """

    key: str
    values: tuple[float, ...]
    tied: tuple[Axis, ...] = ()

    def tie(self, other: Axis) -> Axis:
        """This axis with ``other`` tied to it (checked: same length, a new key)."""
        if len(other.values) != len(self.values):
            raise InputError(
                f"sweep axis {other.key!r} has {len(other.values)} values: tied to "
                f"{self.key!r} it needs {len(self.values)} (one per value of it)"
            )
        if other.key in self.keys:
            raise InputError(f"sweep axis {other.key!r} is tied to itself")
        return Axis(self.key, self.values, self.tied + (other,))

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept key and those tied to it."""
        return (self.key,) + tuple(t.key for t in self.tied)

    def overrides(self, index: int, base: dict[str, Any]) -> list[str]:
        """The overrides of value number ``index`` of this axis and of its tied axes."""
        return [a.override(a.values[index], base) for a in (self, *self.tied)]

    def values_at(self, index: int) -> tuple[float, ...]:
        """Value number ``index`` of this axis and of each tied axis."""
        return tuple(a.values[index] for a in (self, *self.tied))

    def override(self, value: float, base: dict[str, Any]) -> str:
        """The ``section.key=value`` override of this axis at ``value``.

        ``section.key[i]`` sets element i of a list (``platoon.initial_speeds_kph[1]``: the
        first follower's speed); ``platoon.initial_gaps_m`` without an index sets every gap.
        """
        path, idx = self.key, None
        if path.endswith("]") and "[" in path:
            path, _, rest = path.partition("[")
            try:
                idx = int(rest[:-1])
            except ValueError:
                raise InputError(
                    f"sweep axis {self.key!r} has a bad index: expected key[i]"
                ) from None
        path = canonical_key(path)  # a deprecated alias (controller.delta_cp): its key now
        sec, name = path.split(".")
        current = base.get(sec, {}).get(name)
        if idx is not None:
            if not isinstance(current, list) or not 0 <= idx < len(current):
                n = len(current) if isinstance(current, list) else 0
                raise InputError(
                    f"sweep axis {self.key!r}: index {idx} is out of range: allowed [0, {n - 1}]"
                )
            lst = list(current)
            lst[idx] = float(value)
            return f"{path}=[{', '.join(repr(float(v)) for v in lst)}]"
        if isinstance(current, list):
            return f"{path}=[{', '.join([repr(float(value))] * len(current))}]"
        return f"{path}={value!r}"


def parse_tie(text: str, axis: Axis) -> Axis:
    """``axis`` with the axis of ``text`` tied to it (``sweep --tie``).

    ``text`` is an axis (``section.key=start:stop:num`` or ``=v1,v2,...``, as many values as
    ``axis``) or a bare ``section.key``, which takes the values of ``axis``.
    """
    if "=" not in text:
        key = text.strip()
        parse_axis(f"{key}=0")  # the key's form
        return axis.tie(Axis(key, axis.values))
    return axis.tie(parse_axis(text))


def parse_axis(text: str) -> Axis:
    """``section.key=start:stop:num`` (inclusive linspace) or ``section.key=v1,v2,...``."""
    if "=" not in text:
        raise InputError(f"sweep axis {text!r} is malformed: expected section.key=start:stop:num")
    key, spec = (t.strip() for t in text.split("=", 1))
    if key.split("[")[0].count(".") != 1:
        raise InputError(f"sweep axis {text!r} is malformed: expected section.key=start:stop:num")
    if canonical_key(key) != key:  # the column keeps the key as given
        warnings.warn(deprecated_key_note(key), DeprecatedKeyWarning, stacklevel=2)
    malformed = InputError(
        f"sweep axis {text!r} is malformed: expected section.key=start:stop:num or v1,v2,..."
    )
    if ":" in spec:
        try:
            a, b, n = spec.split(":")
            lo, hi, num = float(a), float(b), int(n)
        except ValueError:
            raise malformed from None
        if not 1 <= num <= 10000:
            raise InputError(f"sweep axis {key}: num = {num} is out of range: allowed [1, 10000]")
        values = tuple(float(v) for v in np.linspace(lo, hi, num))
    else:
        try:
            values = tuple(float(v) for v in spec.split(","))
        except ValueError:
            raise malformed from None
    if not all(np.isfinite(values)):
        raise malformed
    return Axis(key, values)


def part_key(point_toml: str, scheme: str, n_runs: int, seed: int) -> str:
    """Name of a point's part: the first 16 hex digits of a SHA-256 of what decides it.

    Hashed: the resolved point scenario (its TOML dump, scheme applied), the scheme, the
    number of runs, the seed and the package version, so a changed parameter, run count,
    seed or release never reuses an old result.
    """
    from v2xsafety import __version__

    text = json.dumps(
        {"scenario": point_toml, "scheme": scheme, "n_runs": int(n_runs), "seed": int(seed),
         "version": __version__},
        sort_keys=True,
    )  # fmt: skip
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class _Job:
    values: tuple[float, ...]
    overrides: list[str]
    scheme: str
    key: str
    scenario_toml: str


def _grid_jobs(
    base_dict: dict[str, Any],
    axes: Sequence[Axis],
    keys: list[str],
    schemes: list[str],
    n_runs: int,
) -> tuple[list[_Job], list[tuple[str, str]], int]:
    """One job per (grid point, scheme), every point validated before any work; the
    points far from their law's equilibrium (overrides, reason) and the point count."""
    from v2xsafety.scenario import dump_scenario

    jobs: list[_Job] = []
    far: list[tuple[str, str]] = []
    n_points = 0
    for idx in itertools.product(*(range(len(a.values)) for a in axes)):
        ov = [o for a, i in zip(axes, idx, strict=True) for o in a.overrides(i, base_dict)]
        values = tuple(v for a, i in zip(axes, idx, strict=True) for v in a.values_at(i))
        sc = scenario_from_dict(base_dict, ov)  # validate every point before any work
        if sc.platoon.start == "equilibrium" and "platoon.initial_gaps_m" in (
            k.split("[")[0] for k in keys
        ):
            raise InputError(
                "sweep axis platoon.initial_gaps_m has no effect with platoon.start = "
                "'equilibrium' (the gaps follow the law's spacing policy): sweep "
                "platoon.gap_factor instead"
            )
        n_points += 1
        why = _far_reason(sc)
        if why is not None:
            far.append((", ".join(ov), why))
        for s in schemes:
            text = dump_scenario(sc.replace(comm=sc.comm.replace(scheme=s)))
            jobs.append(_Job(values, ov, s, part_key(text, s, n_runs, sc.sim.seed), text))
    return jobs, far, n_points
