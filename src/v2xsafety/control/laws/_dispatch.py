"""The built-in laws by their code in ``row[0]``, and a cached dispatch over them.

The engine's one cached kernel calls a law through its C callback
(:func:`v2xsafety.experiments.engine.callback.law_cfunc`).  A batch of one built-in law
(every row the same code: the usual case) calls that law's own callback
(:func:`law_of_rows`), cached in the law's file, so a first run compiles only its law;
a batch that mixes codes calls :func:`builtin_law`, the switch over all of them.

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

__all__ = ["BUILTIN_LAWS", "builtin_law", "law_of_rows"]

#: the built-in laws' kernels by code: consensus 0, acc 1, cacc 2, aeb 3 (builtin_law
#: runs aeb for any other code)
_BY_CODE = (consensus_law, acc_law, cacc_law, aeb_law)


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


def law_of_rows(law_rows) -> object:
    """The kernel the engine calls for a batch of built-in law rows: the law itself when
    every row carries the same code (bit for bit what :func:`builtin_law` computes on
    them), else :func:`builtin_law`."""
    codes = law_rows[:, 0]
    c = codes[0] if codes.size else 0.0
    if not (codes == c).all():
        return builtin_law
    if c in (0.0, 1.0, 2.0):
        return _BY_CODE[int(c)]
    return aeb_law


#: the package's law kernels (their C callbacks are kept in numba's on-disk cache)
BUILTIN_LAWS = (*_BY_CODE, builtin_law)
