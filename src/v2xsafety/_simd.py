"""The vector width LLVM uses for the kernels: 512 bits where the CPU has AVX-512.

LLVM's tuning for recent Intel cores (Ice Lake, Rocket Lake, Sapphire Rapids) prefers
256-bit vectors even where 512-bit ones exist (``prefer-256-bit``). The block kernels
(:mod:`.block`) are element-wise over their lanes, without floating-point reductions and
without fastmath, so the vector width does not change a single bit of their results; on
AVX-512 hardware it cuts their instructions (docs/model.md, "Which loops vectorize").

:func:`configure` runs first thing on ``import v2xsafety`` (after the cache directory,
before any kernel is decorated: numba fixes the target machine when its first dispatcher
is created). On a CPU with AVX-512 it sets ``NUMBA_CPU_FEATURES`` to the host's features
plus ``-prefer-256-bit`` (``numba.config.CPU_FEATURES`` when numba is already imported and
has not created its code generator yet), for the whole process and its children: numba has
no per-function vector width, and one setting per process keeps one cache entry per kernel
(the features are part of numba's cache key). It does nothing without AVX-512, when the
user set ``NUMBA_CPU_FEATURES`` or ``NUMBA_CPU_NAME`` or ``NUMBA_ENABLE_AVX=0``, or with
``V2XSAFETY_SIMD=256``. It imports llvmlite (not numba) only on an AVX-512 CPU.
"""

from __future__ import annotations

import os
import sys

ENV = "V2XSAFETY_SIMD"  #: "256" keeps LLVM's default width
_USER = ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME")


def _has_avx512() -> bool:
    """Whether the CPU reports AVX-512F (Linux: /proc/cpuinfo; elsewhere: llvmlite)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return "avx512f" in line.split()
    except OSError:
        pass
    if not sys.platform.startswith("linux"):
        from llvmlite import binding

        return bool(binding.get_host_cpu_features().get("avx512f", False))
    return False


def wide_features() -> str | None:
    """The host's features with ``-prefer-256-bit``, or None where it does not apply."""
    env = os.environ
    if any(env.get(v) for v in _USER) or env.get(ENV, "").strip() == "256":
        return None
    if env.get("NUMBA_ENABLE_AVX", "").strip() == "0" or not _has_avx512():
        return None
    from llvmlite import binding

    return binding.get_host_cpu_features().flatten() + ",-prefer-256-bit"


def configure() -> bool:
    """Prefer 512-bit vectors on an AVX-512 CPU (see the module docstring).

    Returns
    -------
    bool
        Whether the setting was made.
    """
    numba = sys.modules.get("numba")
    if numba is not None:
        from numba.core import registry

        cfg = numba.config
        made = "_toplevel_target_context" in vars(registry.cpu_target)
        if made or cfg.CPU_FEATURES is not None or cfg.CPU_NAME is not None:
            return False
    feats = wide_features()
    if feats is None:
        return False
    os.environ["NUMBA_CPU_FEATURES"] = feats
    if numba is not None:
        numba.config.CPU_FEATURES = feats
    return True
