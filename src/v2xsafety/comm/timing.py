"""From a delay in seconds to the discrete reception step (paper Sec. 4).

A warning detected at step k and received after ``delay`` seconds acts at
step ``k + r`` with ``r = ceil(delay / T_s)`` (Sec. 4): the first controller
sample at or after its arrival.  (Sec. 3.2 writes r T_s <= delay < (r+1) T_s,
a floor; we follow Sec. 4, since the controller cannot use a warning before
it has arrived.  See docs/assumptions.md.)

Floating point: ``0.3 / 0.1`` is ``2.9999999999999996`` and ``0.7 / 0.1`` is
``6.999999999999999``, while other exact multiples land just above k.  A
quotient within a relative ``REL_TOL`` of a whole number k is taken as k, so a
delay that is k T_s in decimal gives exactly k.
"""

from __future__ import annotations

import numpy as np

from v2xsafety.errors import InputError

__all__ = ["REL_TOL", "reception_step", "reception_steps"]

REL_TOL = 1e-9  # relative snap of delay / T_s to a whole number


def reception_steps(delay_s, sample_time_s: float) -> np.ndarray:
    """Reception steps r = ceil(delay / T_s), vectorised.

    Parameters
    ----------
    delay_s : array_like of float
        Delays >= 0 [s], finite.
    sample_time_s : float
        Controller sampling time T_s > 0 [s].

    Returns
    -------
    numpy.ndarray of int64
        r >= 0, same shape as ``delay_s``; r = k exactly when delay = k T_s up
        to a relative 1e-9.
    """
    ts = float(sample_time_s)
    if not (np.isfinite(ts) and ts > 0.0):
        raise InputError(f"sample_time_s = {sample_time_s!r} is out of range: allowed (0, inf) s")
    d = np.asarray(delay_s, dtype=float)
    if d.size and not (np.all(np.isfinite(d)) and np.all(d >= 0.0)):
        raise InputError("delay_s is out of range: allowed finite delays in [0, inf) s")
    q = d / ts
    k = np.rint(q)
    snap = np.abs(q - k) <= REL_TOL * k
    return np.where(snap, k, np.ceil(q)).astype(np.int64)


def reception_step(delay_s: float, sample_time_s: float) -> int:
    """Reception step r = ceil(delay / T_s) of one delay [s]; see :func:`reception_steps`."""
    return int(reception_steps(np.asarray([delay_s]), sample_time_s)[0])
