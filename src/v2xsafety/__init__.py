"""v2xsafety: infrastructure-assisted emergency braking of connected and automated vehicles.

Implements Mamduhi, Hashemi, Baras & Johansson, *Event-triggered Add-on Safety
for Connected and Automated Vehicles Using Road-side Network Infrastructure*:
a platoon under second-order consensus control with an event-triggered add-on
(``v2xsafety.control``), warning delivery without infrastructure, over LTE and
over 5G slicing (``v2xsafety.comm``), a braking vehicle model with Magic
Formula tyres and ABS (``v2xsafety.vehicle``), the paper's analytic bounds
(``v2xsafety.analysis``) and its experiments (``v2xsafety.experiments``).
"""

from v2xsafety.errors import InputError
from v2xsafety.scenario import Scenario, load_scenario

__version__ = "0.1.0"

__all__ = ["InputError", "Scenario", "load_scenario", "__version__"]
