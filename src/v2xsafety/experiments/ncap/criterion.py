"""The road side's danger criterion, when it is met, and the true TTC on a traced run.

The V2X warning is sent when the road side detects the danger by an explicit rule
(:class:`DangerRule`), plus a detection latency:

* CCRb: the target's brake onset;
* CCRs, CCRm: the true TTC falls to a threshold (``ttc``), or the bumper gap to a
  distance (``gap``).

The send time is found on the run without the warning (which is the same run up to
that time), interpolated between trace samples, so it is not tied to the controller's
or the sensor's grid (:func:`danger_time`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from v2xsafety.constants import KPH
from v2xsafety.errors import InputError

__all__ = [
    "DETECTION_LATENCY_S",
    "MIN_CLOSING_KPH",
    "DangerRule",
    "onboard_rule",
    "parse_thresholds",
    "danger_time",
    "ttc_at",
]

#: default detection latency of the road side [s] (our assumption, docs/assumptions.md)
DETECTION_LATENCY_S = 0.1

#: least closing speed at which a TTC is reported [km/h] (docs/assumptions.md): half the
#: smallest closing speed of any CCRs/CCRm cell (10 km/h); at the protocols' gaps (>= 12 m)
#: a slower closing gives TTCs above 8.6 s, beyond any threshold a function acts on
MIN_CLOSING_KPH = 5.0


@dataclass(frozen=True)
class DangerRule:
    """The road side's danger criterion for CCRs/CCRm (CCRb: always the brake onset).

    ``kind = "ttc"``: the true TTC (bumper gap / closing speed) falls to ``threshold``
    [s]; ``"gap"``: the bumper gap falls to ``threshold`` [m].  The warning is sent
    ``latency_s`` after the criterion is met.
    """

    kind: str
    threshold: float
    latency_s: float = DETECTION_LATENCY_S

    def label(self, test: str) -> str:
        """The rule as printed and in the rows' ``danger_rule``."""
        lat = f" +{self.latency_s:g}s"
        if test == "CCRb":
            return "brake onset" + lat
        unit = "s" if self.kind == "ttc" else "m"
        return f"{self.kind.upper()}<={self.threshold:g}{unit}" + lat


def onboard_rule(aeb) -> DangerRule:
    """The default rule: the TTC falls to the on-board FCW threshold ``aeb.fcw_ttc_s``
    (2.6 s for a system without an FCW)."""
    return DangerRule("ttc", aeb.fcw_ttc_s if aeb.fcw_ttc_s > 0 else 2.6)


def parse_thresholds(text: str | None, where: str = "--v2x-sweep") -> list[float]:
    """``"1.6,2.0,3"`` -> sorted distinct positive thresholds.

    Raises
    ------
    InputError
        A value that is not a number in (0, 30] (names ``where``).
    """
    if text is None or not str(text).strip():
        return []
    out = []
    for item in str(text).split(","):
        try:
            x = float(item)
        except ValueError:
            raise InputError(f"{where} entry {item.strip()!r} is not a number") from None
        if not 0.0 < x <= 30.0 or not math.isfinite(x):
            raise InputError(f"{where} entry {item.strip()!r} is out of range: allowed (0, 30]")
        out.append(x)
    return sorted(set(out))


def ttc_at(res, run: int, t: float, half: float) -> float:
    """True TTC [s] of the VUT at time ``t`` [s] of a traced run.

    ``half`` is half the two vehicles' summed lengths [m] (CG distance to bumper gap).
    NaN (a null column) where none exists: no event, a gap already closed, or a closing
    speed below :data:`MIN_CLOSING_KPH` (the target has not begun to close: in CCRb the
    warned VUT acts 0.17 s after the target's brake onset, at closing speeds of at most
    2.3 km/h and "TTCs" of 17-250 s).
    """
    if t is None or not np.isfinite(t):
        return float("nan")
    dt = res.time_s[1] - res.time_s[0]
    tr = res.traces[run]
    j = min(int(math.floor(t / dt + 1e-9)), tr.shape[1] - 2)
    w = t / dt - j
    gap = (1 - w) * (tr[0, j, 0] - tr[1, j, 0]) + w * (tr[0, j + 1, 0] - tr[1, j + 1, 0]) - half
    dv = (1 - w) * (tr[1, j, 1] - tr[0, j, 1]) + w * (tr[1, j + 1, 1] - tr[0, j + 1, 1])
    return float(gap / dv) if dv >= MIN_CLOSING_KPH * KPH and gap >= 0 else float("nan")


def danger_time(res, half: float, rule: DangerRule, test: str) -> float | None:
    """When the rule is met on a traced run without the warning [s] (None: never).

    CCRb: 0 (the brake onset).  Else the first time ``gap <= threshold * dv`` (TTC) or
    ``gap <= threshold`` (distance), linearly interpolated between trace samples.
    """
    if test == "CCRb":
        return 0.0
    tr = res.traces[0]
    gap = tr[0, :, 0] - tr[1, :, 0] - half
    dv = tr[1, :, 1] - tr[0, :, 1]
    f = gap - rule.threshold * dv if rule.kind == "ttc" else gap - rule.threshold
    idx = np.nonzero(f <= 0.0)[0]
    if idx.size == 0:
        return None
    j = int(idx[0])
    if j == 0:
        return 0.0
    t = res.time_s
    return float(t[j - 1] + f[j - 1] / (f[j - 1] - f[j]) * (t[j] - t[j - 1]))
