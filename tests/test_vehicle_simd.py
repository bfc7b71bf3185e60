"""The vector width setting of the kernels (v2xsafety/_simd.py, issue 20).

On an AVX-512 CPU ``import v2xsafety`` sets numba's CPU features to the host's plus
``-prefer-256-bit``; never over a user's own ``NUMBA_CPU_FEATURES`` / ``NUMBA_CPU_NAME``,
never with ``V2XSAFETY_SIMD=256``, never once numba has created its code generator.  That
the width changes no bit of any result is checked by the oracle and reproduction tests
(tests/test_vehicle_block.py, tests/test_reproduction_unchanged.py), run under both.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from v2xsafety import _simd as simd

PROBE = (
    "import os, v2xsafety, numba; "
    "print(os.environ.get('NUMBA_CPU_FEATURES', '') + '|' + str(numba.config.CPU_FEATURES))"
)


def _probe(**env: str) -> tuple[str, str]:
    e = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", simd.ENV)}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         env=e, check=True, timeout=120).stdout.strip()  # fmt: skip
    env_feats, cfg_feats = out.rsplit("|", 1)
    return env_feats, cfg_feats


def test_import_prefers_512_bit_vectors_exactly_on_avx512_cpus():
    env_feats, cfg_feats = _probe()
    if simd._has_avx512():
        assert env_feats.endswith(",-prefer-256-bit") and cfg_feats == env_feats
        assert "+avx512f" in env_feats.split(",")
    else:
        assert env_feats == "" and cfg_feats == "None"


def test_the_user_and_the_opt_out_win():
    assert _probe(**{simd.ENV: "256"}) == ("", "None")
    mine = "+sse2,+avx"
    assert _probe(NUMBA_CPU_FEATURES=mine) == (mine, mine)


def test_no_change_once_numba_has_its_code_generator(monkeypatch):
    import numba

    numba.njit(lambda x: x + 1)(1)  # the code generator exists in this process
    monkeypatch.setattr(numba.config, "CPU_FEATURES", None)
    monkeypatch.delenv("NUMBA_CPU_FEATURES", raising=False)
    assert simd.configure() is False
    assert "NUMBA_CPU_FEATURES" not in os.environ


@pytest.mark.skipif(not simd._has_avx512(), reason="needs an AVX-512 CPU")
def test_wide_features_are_the_hosts_plus_the_width(monkeypatch):
    from llvmlite import binding

    for var in ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME", simd.ENV, "NUMBA_ENABLE_AVX"):
        monkeypatch.delenv(var, raising=False)  # as set by this process's own import

    assert simd.wide_features() == binding.get_host_cpu_features().flatten() + ",-prefer-256-bit"
