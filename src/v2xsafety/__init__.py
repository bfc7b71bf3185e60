"""v2xsafety: infrastructure-assisted emergency braking of connected and automated vehicles.

Implements Mamduhi, Hashemi, Baras & Johansson, *Event-triggered Add-on Safety
for Connected and Automated Vehicles Using Road-side Network Infrastructure*:
a platoon under second-order consensus control with an event-triggered add-on
(``v2xsafety.control``), warning delivery without infrastructure, over LTE and
over 5G slicing (``v2xsafety.comm``), a braking vehicle model with Magic
Formula tyres and ABS (``v2xsafety.vehicle``), the paper's analytic bounds
(``v2xsafety.analysis``) and its experiments (``v2xsafety.experiments``).
"""

# numba's kernel cache, keyed by this package's source (before any kernel is decorated)
from v2xsafety import _cache

_cache.configure()

# 512-bit vectors where the CPU has AVX-512 (bit-identical results; v2xsafety/_simd.py)
from v2xsafety import _simd  # noqa: E402

_simd.configure()

from v2xsafety import _lazy  # noqa: E402
from v2xsafety.errors import InputError  # noqa: E402

__version__ = _cache.VERSION

# Scenario and load_scenario load on first use (PEP 562): the scenario schema imports
# numba, which ``--version``, ``--help`` and a plugin's import do not need (issue 24).
__getattr__, _lazy_dir, _lazy_names = _lazy.attach(
    "v2xsafety", {"scenario": ["Scenario", "load_scenario"]}
)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_lazy_names))


__all__ = ["InputError", "Scenario", "load_scenario", "__version__"]
