"""The tyre's road curves: the surface presets of the Magic Formula (1.6), the checks of a
curve given explicitly, and the filling of a curve given in part.

Data and checks of ``[tyre]`` (:class:`v2xsafety.vehicle.params.TyreParams`), which asks
for them; every name is also importable from :mod:`v2xsafety.vehicle.params`, where it
was first written.  Equation numbers refer to docs/model.md, section 1.
"""

from __future__ import annotations

import math
from typing import Any

from v2xsafety.vehicle.tir import read_tir

__all__ = [
    "SURFACES", "MAGIC_FORMULA", "MU_LOCK_MIN", "magic_formula_checks", "CURVE_FIELDS",
    "fill_tyre_curve",
]  # fmt: skip

#: ``tyre.surface``: the road surface presets of :data:`MAGIC_FORMULA`
SURFACES = ("dry", "wet", "snow", "ice", "dry_pac")

#: Magic Formula coefficients (B, C, D, E) of the simple longitudinal form
#: mu = D sin(C atan(B k - E (B k - atan(B k)))), eq. (1.6).  Source: the table on
#: MathWorks' "Tire-Road Interaction (Magic Formula)" documentation page
#: (Simscape Driveline), typical values for dry tarmac, wet tarmac, snow and ice.
MAGIC_FORMULA: dict[str, tuple[float, float, float, float]] = {
    "dry": (10.0, 1.9, 1.0, 0.97),
    "wet": (12.0, 2.3, 0.82, 1.0),
    "snow": (5.0, 2.0, 0.3, 1.0),
    "ice": (4.0, 2.0, 0.1, 1.0),
    # Not from the MathWorks table: dry asphalt with the shape factor C = 1.65 of
    # Pacejka's longitudinal curves (PCX1 of the MF 5.2 / PAC2002 example tyre: 1.6411),
    # B and D of "dry", E = 0.5 chosen so that the locked wheel keeps 0.74 of the peak
    # (passenger-car tyres: 0.7-0.8; the "dry" preset keeps 0.91); peak slip 0.176.
    "dry_pac": (10.0, 1.65, 1.0, 0.5),
}

#: Allowed ranges of the Magic Formula coefficients given explicitly, eq. (1.6)
MU_LOCK_MIN = 0.1  #: smallest accepted mu(1) / D, the locked wheel's share of the peak


def magic_formula_checks(b: float, c: float, d: float, e: float) -> str | None:
    """Why the curve (1.6) with these coefficients is not physical, or None if it is.

    Conditions, derived from mu = D sin(C phi), phi = atan(x - E (x - atan x)), x = B kappa:

    * B > 0, C > 0, D > 0: the slip stiffness B C D at kappa = 0 is positive;
    * E <= 1: d(x - E (x - atan x))/dx = 1 - E x^2 / (1 + x^2) > 0 for every x only if
      E <= 1, so phi rises monotonically with slip; E > 1 folds the curve back;
    * C atan(x_1 - E (x_1 - atan x_1)) < pi, x_1 = B: the force keeps its sign up to lock
      (with phi < pi/2 this always holds for C <= 2, and for larger C only if B is small);
    * mu(1) >= 0.1 D: a locked wheel still transmits a tenth of the peak.

    C <= 1 (or a peak beyond kappa = 1) is accepted: the curve then rises monotonically
    to lock, kappa* = 1 (eq. 1.7), and the ABS thresholds never trigger.
    """
    if not b > 0.0:
        return f"b = {b!r}: the slip stiffness B C D must be positive (b > 0)"
    if not c > 0.0:
        return f"c = {c!r}: the slip stiffness B C D must be positive (c > 0)"
    if not d > 0.0:
        return f"d = {d!r}: the peak friction D must be positive (d > 0)"
    if not e <= 1.0:
        return f"e = {e!r}: e > 1 folds the curve (its argument falls with slip); allowed e <= 1"
    phi1 = math.atan(b - e * (b - math.atan(b)))
    if not c * phi1 < math.pi:
        return (
            f"c = {c!r}: with b = {b!r}, e = {e!r} the force changes sign before lock "
            f"(C phi(1) = {c * phi1:.3g} >= pi); make c or b smaller"
        )
    ratio = math.sin(c * phi1)
    if not ratio >= MU_LOCK_MIN:
        return (
            f"c = {c!r}: with b = {b!r}, e = {e!r} the locked wheel keeps {ratio:.3g} of the "
            f"peak friction; allowed >= {MU_LOCK_MIN} (make c or b smaller)"
        )
    return None


#: The Magic Formula coefficients of [tyre] that describe one curve together
CURVE_FIELDS = ("b", "c", "d", "e")


def fill_tyre_curve(tyre: dict[str, Any]) -> dict[str, Any]:
    """``tyre`` (a [tyre] table) with the curve coefficients not given filled in.

    Setting some of ``b``, ``c``, ``d``, ``e`` describes one curve: the ones not given take
    the values of the curve they modify, ``tir_file``'s if given, else the ``surface``
    preset's (one per vehicle when the surface is a list), so the resolved scenario states
    all four (docs/assumptions.md, "Tyre").  A table that gives none, or all four, is
    returned unchanged; values the section's own validation will refuse (an unknown
    surface, a missing file) are left for it.
    """
    given = [f for f in CURVE_FIELDS if f in tyre]
    if not given or len(given) == len(CURVE_FIELDS):
        return tyre
    tir = tyre.get("tir_file", "")
    surf = tyre.get("surface", "dry")
    if isinstance(tir, str) and tir:
        t = read_tir(tir)
        bases: Any = (t["b"], t["c"], t["d"], t["e"])
    elif isinstance(surf, str) and surf in MAGIC_FORMULA:
        bases = MAGIC_FORMULA[surf]
    elif (
        isinstance(surf, list)
        and surf
        and all(isinstance(x, str) and x in MAGIC_FORMULA for x in surf)
    ):
        bases = [MAGIC_FORMULA[x] for x in surf]
    else:
        return tyre
    out = dict(tyre)
    for j, f in enumerate(CURVE_FIELDS):
        if f in out:
            continue
        if isinstance(bases, list):
            vals = [bb[j] for bb in bases]
            out[f] = vals[0] if all(v == vals[0] for v in vals) else vals
        else:
            out[f] = bases[j]
    return out
