"""Cached dispatch over the built-in laws (one compiled engine serves all of them).

A user law runs in an engine kernel compiled for it; the built-ins share this switch
on the law code in ``row[0]`` so the package's engine stays in numba's on-disk cache.

numba keys a cached kernel on its own file only, but v2xsafety's cache directory is keyed
by a digest of every source file (:mod:`v2xsafety._cache`): a change in an inlined law
(acc.py, cacc.py, ...) is a new cache, so this file needs no revision mark.
"""

from __future__ import annotations

from numba import njit

from v2xsafety.control.laws.acc import acc_law
from v2xsafety.control.laws.aeb import aeb_law
from v2xsafety.control.laws.cacc import cacc_law
from v2xsafety.control.laws.consensus import consensus_law

__all__ = ["builtin_law"]


@njit(cache=True)
def builtin_law(i, obs, W, theta_i, row):
    """Requested acceleration of follower i under the built-in law coded in ``row[0]``."""
    code = row[0]
    if code == 0.0:
        return consensus_law(i, obs, W, theta_i, row)
    if code == 1.0:
        return acc_law(i, obs, W, theta_i, row)
    if code == 2.0:
        return cacc_law(i, obs, W, theta_i, row)
    return aeb_law(i, obs, W, theta_i, row)
