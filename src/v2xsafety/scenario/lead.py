"""The lead's behaviour as a part: what vehicle 0 requests over time ([lead] section).

The lead is the vehicle that faces the danger (Sec. 2.2).  ``lead.behaviour`` chooses

``constant_decel`` (default, the paper's setting)
    cruise until the danger, then brake at ``danger.lead_decel_mps2`` to standstill and
    hold the brakes;
``phases``
    piecewise-constant acceleration: ``phase_durations_s[k]`` seconds at
    ``phase_accels_mps2[k]`` each (0 cruises or holds, a negative value brakes at that
    rate); after the last phase the lead holds its speed.  A stationary target is a lead
    with initial speed 0; a constant-speed target one phase of 0;
``accel_table`` / ``speed_table``
    a measured or designed profile from ``table_file`` (CSV or Parquet; columns
    ``time_column`` and ``value_column``), linearly interpolated and held at its ends.
    A speed profile is tracked by feed-forward of its slope plus
    ``speed_gain_per_s * (v_ref - v)``.

Time runs from the danger (``time_origin = "danger"``: the lead cruises before it) or
from the start of the simulation (``"start"``).  Once the lead stands still and the
profile asks for nothing but braking or holding from then on, it holds its brakes (as
the paper's lead does).  The requested acceleration goes through the same actuator
limits as every vehicle's (:func:`v2xsafety.experiments.engine.limit_request`).
"""

from __future__ import annotations

import stat
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from numba import njit

from v2xsafety.errors import InputError
from v2xsafety.params import Params, param

__all__ = [
    "LeadParams",
    "LeadProgram",
    "lead_program",
    "lead_program_of",
    "lead_request",
    "LEAD_STEP",
    "LEAD_LINEAR",
    "LEAD_SPEED",
    "BEHAVIOURS",
]

BEHAVIOURS = ("constant_decel", "phases", "accel_table", "speed_table")
LEAD_STEP, LEAD_LINEAR, LEAD_SPEED = 0, 1, 2  #: kinds of program the kernel evaluates
_MAX_TABLE_BYTES = 200 * 2**20  # [B] a lead profile larger than this is refused


@dataclass(frozen=True)
class LeadParams(Params):
    """What the lead vehicle (vehicle 0) requests over time."""

    section: ClassVar[str] = "lead"

    behaviour: str = param(
        "constant_decel",
        "",
        "constant_decel (danger.lead_decel_mps2 from the danger), phases, accel_table or "
        "speed_table",
        choices=BEHAVIOURS,
    )
    phase_durations_s: tuple[float, ...] = param(
        (), "s", "phases: duration of each phase", gt=0.0, le=36000.0
    )
    phase_accels_mps2: tuple[float, ...] = param(
        (), "m/s^2", "phases: acceleration requested in each phase (< 0 brakes)", ge=-15.0,
        le=10.0,
    )  # fmt: skip
    table_file: str = param(
        "", "", "accel_table/speed_table: CSV or Parquet file (relative to the scenario file)"
    )
    time_column: str = param("time_s", "", "tables: the time column [s]")
    value_column: str = param(
        "", "", "tables: the value column (default accel_mps2 or speed_mps)"
    )
    speed_gain_per_s: float = param(
        2.0, "1/s", "speed_table: gain of the speed tracking", gt=0.0, le=100.0
    )
    time_origin: str = param(
        "danger", "", "the profile's time 0: the danger or the start", choices=("danger", "start")
    )

    def _check(self) -> None:
        if self.behaviour == "phases":
            if not self.phase_durations_s:
                raise InputError(
                    "phase_durations_s has 0 entries: lead.behaviour = 'phases' needs at "
                    "least 1"
                )
            if len(self.phase_accels_mps2) != len(self.phase_durations_s):
                raise InputError(
                    f"phase_accels_mps2 has {len(self.phase_accels_mps2)} entries: exactly "
                    f"{len(self.phase_durations_s)} needed (one per phase_durations_s)"
                )
        if self.behaviour in ("accel_table", "speed_table") and not self.table_file:
            raise InputError(
                f"table_file is empty: lead.behaviour = {self.behaviour!r} needs a CSV or "
                "Parquet file"
            )

    @property
    def column(self) -> str:
        """The value column read from the table."""
        if self.value_column:
            return self.value_column
        return "speed_mps" if self.behaviour == "speed_table" else "accel_mps2"


@dataclass(frozen=True)
class LeadProgram:
    """The lead's program as arrays for the kernel.

    ``kind`` (LEAD_STEP, LEAD_LINEAR, LEAD_SPEED), knots ``t_s`` [s] and ``values``
    (accelerations [m/s^2] or speeds [m/s]), ``gain`` [1/s] of speed tracking,
    ``hold_after_s`` [s]: from this profile time on the lead may hold its brakes once it
    stands still; ``from_start``: times count from the start, not from the danger.
    """

    kind: int
    t_s: np.ndarray
    values: np.ndarray
    gain: float
    hold_after_s: float
    from_start: bool


def _read_table(p: LeadParams) -> tuple[np.ndarray, np.ndarray]:
    path = Path(p.table_file)
    where = f"lead.table_file {str(path)!r}"
    try:
        st = path.stat()
    except FileNotFoundError:
        raise InputError(f"{where} does not exist") from None
    except OSError as exc:
        raise InputError(f"{where} cannot be read: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):  # a directory, device or pipe: no size to bound
        raise InputError(f"{where} is not a regular file: give a .csv or .parquet table")
    size = st.st_size
    if size > _MAX_TABLE_BYTES:
        raise InputError(f"{where} has {size} bytes: allowed at most {_MAX_TABLE_BYTES}")
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            table = pq.read_table(path)
        else:
            import pyarrow.csv as pcsv

            table = pcsv.read_csv(path)
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad file
        raise InputError(f"{where} is not a readable table: {exc}") from None
    cols = {}
    fields_of = {p.time_column: "lead.time_column", p.column: "lead.value_column"}
    for name in (p.time_column, p.column):
        if name not in table.column_names:
            raise InputError(
                f"{where} has no column {name!r} ({fields_of[name]}): columns are "
                f"{', '.join(table.column_names)}"
            )
        try:
            cols[name] = np.asarray(table.column(name).to_numpy(), dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{where}: column {name!r} is not numeric") from None
    t, y = cols[p.time_column], cols[p.column]
    if t.size < 1:
        raise InputError(f"{where} is empty")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise InputError(f"{where}: columns {p.time_column!r}, {p.column!r} must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise InputError(f"{where}: column {p.time_column!r} must increase strictly")
    if t[0] < 0:
        raise InputError(f"{where}: column {p.time_column!r} starts at {t[0]!r}: allowed >= 0")
    if p.behaviour == "speed_table" and np.any(y < 0):
        raise InputError(f"{where}: column {p.column!r} has negative speeds")
    return t, y


def lead_program(scenario) -> LeadProgram:
    """The program of the scenario's lead (validated; tables are read here).

    The scenario's side of :func:`lead_program_of`: the ``[lead]`` section and the
    danger's ``lead_decel_mps2``, nothing else.
    """
    return lead_program_of(scenario.lead, scenario.danger.lead_decel_mps2)


def lead_program_of(p: LeadParams, lead_decel_mps2: float) -> LeadProgram:
    """The program of a lead from its own section (validated; tables are read here).

    Parameters
    ----------
    p : LeadParams
        The ``[lead]`` section.
    lead_decel_mps2 : float
        Deceleration of ``behaviour = "constant_decel"`` [m/s^2] (``danger.lead_decel_mps2``,
        what the lead's ADAS requests after the detection).
    """
    start = p.time_origin == "start"
    if p.behaviour == "constant_decel":
        a = -lead_decel_mps2
        return LeadProgram(LEAD_STEP, np.array([0.0]), np.array([a]), 0.0, 0.0, start)
    if p.behaviour == "phases":
        d = np.asarray(p.phase_durations_s, dtype=float)
        t = np.concatenate([[0.0], np.cumsum(d)])
        a = np.concatenate([np.asarray(p.phase_accels_mps2, dtype=float), [0.0]])
        pos = np.nonzero(a > 0.0)[0]
        hold = float(t[pos[-1] + 1]) if pos.size else 0.0
        return LeadProgram(LEAD_STEP, t, a, 0.0, hold, start)
    t, y = _read_table(p)
    if p.behaviour == "accel_table":
        pos = np.nonzero(y > 0.0)[0]
        hold = float(t[min(pos[-1] + 1, t.size - 1)]) if pos.size else 0.0
        if pos.size and pos[-1] == t.size - 1:
            hold = np.inf  # it accelerates for ever: never hold the brakes
        return LeadProgram(LEAD_LINEAR, t, y, 0.0, hold, start)
    rising = np.nonzero(np.diff(y) > 0.0)[0] if y.size > 1 else np.array([], dtype=int)
    hold = float(t[rising[-1] + 1]) if rising.size else 0.0
    if y[-1] > 0.0:
        hold = np.inf  # it keeps moving: it never stands still for good
    return LeadProgram(LEAD_SPEED, t, y, float(p.speed_gain_per_s), hold, start)


@njit(cache=True, inline="always")
def lead_request(kind, t_s, values, gain, t, v):
    """Acceleration the lead requests at profile time ``t`` [s] and speed ``v`` [m/s].

    LEAD_STEP: the value of the last knot at or before t (piecewise constant);
    LEAD_LINEAR: linear interpolation, held at the ends; LEAD_SPEED: slope of the
    interpolated speed plus ``gain (v_ref - v)``.
    """
    n = t_s.shape[0]
    if kind == LEAD_STEP:
        a = values[0]
        for k in range(1, n):
            if t >= t_s[k]:
                a = values[k]
            else:
                break
        return a
    if t <= t_s[0] or n == 1:
        y, slope = values[0], 0.0
    elif t >= t_s[n - 1]:
        y, slope = values[n - 1], 0.0
    else:
        k = 0
        while t_s[k + 1] < t:
            k += 1
        slope = (values[k + 1] - values[k]) / (t_s[k + 1] - t_s[k])
        y = values[k] + slope * (t - t_s[k])
    if kind == LEAD_LINEAR:
        return y
    return slope + gain * (y - v)
