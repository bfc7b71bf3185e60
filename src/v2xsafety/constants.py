"""Physical constants and unit conversions shared by the whole package (one place).

Every module that needs gravity or a km/h conversion imports it from here, so the
vehicle kernels, the gains given per g and the analytic bounds use the same numbers.
"""

from __future__ import annotations

__all__ = ["G", "KPH", "MAX_VEHICLES", "MPH", "MPS_TO_KPH"]

G = 9.81  #: standard gravity used throughout [m/s^2] (kernels, gains per g, bounds)
KPH = 1.0 / 3.6  #: one km/h in m/s [m/s per km/h]
MPS_TO_KPH = 3.6  #: one m/s in km/h [km/h per m/s]
MPH = 0.44704  #: one mile per hour in m/s, exact [m/s per mph] (injury risk curves)

#: Platoon length a scenario may have (docs/assumptions.md, "Resources"): the per-vehicle
#: checks and the neighbour graph grow as N^2, the consensus law's stability check as N^3;
#: one run of 1000 vehicles over case 2's 12 s horizon takes about 0.5 CPU-s at the measured
#: rate (:mod:`v2xsafety.cost`, which re-exports it).
MAX_VEHICLES = 1000
