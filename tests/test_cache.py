"""The kernel cache: keyed by the package's source, outside the install (issue 20, item 4).

numba checks only a cached function's own file; v2xsafety keys its cache directory on a
digest of every source file (v2xsafety._cache), so an edited callee in another file can
never be served stale, and nothing is written next to the installed sources.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from v2xsafety import _cache

SRC = Path(__file__).resolve().parents[1] / "src" / "v2xsafety"


def _tree(tmp_path: Path) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("X = 1\n")
    (pkg / "sub" / "b.py").write_text("Y = 2\n")
    (pkg / "data.txt").write_text("not source\n")
    return pkg


def test_digest_covers_every_source_file(tmp_path):
    pkg = _tree(tmp_path)
    d0 = _cache.source_digest(pkg)
    assert d0 == _cache.source_digest(pkg)  # deterministic
    (pkg / "data.txt").write_text("changed\n")  # not Python: no effect
    assert _cache.source_digest(pkg) == d0
    (pkg / "sub" / "b.py").write_text("Y = 3\n")  # an edit in a nested file
    d1 = _cache.source_digest(pkg)
    assert d1 != d0
    (pkg / "sub" / "b.py").rename(pkg / "sub" / "c.py")  # a rename, same contents
    d2 = _cache.source_digest(pkg)
    assert d2 not in (d0, d1)
    (pkg / "new.py").write_text("")  # an added empty file
    assert _cache.source_digest(pkg) not in (d0, d1, d2)


def test_root_follows_the_environment(tmp_path):
    user = tmp_path / "numba-cache"
    assert _cache.cache_root({"NUMBA_CACHE_DIR": str(user)}) == user
    # a child process inherits the directory configure() set: recognised, not nested again
    ours = user / "v2xsafety-0.1.0-0123456789abcdef"
    assert _cache.cache_root({"NUMBA_CACHE_DIR": str(ours)}) == user
    assert _cache.cache_root({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "v2xsafety"
    # an unusable cache home (a path below a regular file): the temporary directory instead
    blocker = tmp_path / "file"
    blocker.write_text("")
    root = _cache.cache_root({"XDG_CACHE_HOME": str(blocker / "below")})
    assert root.name.startswith("v2xsafety-cache-") and root.is_dir()


_PROBE = """
import json, sys
import numpy as np
import v2xsafety, numba
from v2xsafety.comm.delivery import _fallback
warned = np.array([[np.inf]]); start = np.zeros((1, 1))
# a lognormal reaction time: _fallback (comm/delivery.py) draws it with rng.normal (rng.py)
_fallback(np.uint64(7), np.array([3], dtype=np.int64), 1, 0.7, 0.3, 0.1, 5.0, True, 0.0,
          warned, start)
st = _fallback.stats
print(json.dumps({"start": float(start[0, 0]), "dir": numba.config.CACHE_DIR,
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values()),
                  "pkg": v2xsafety.__file__}))
"""


def _probe(site: Path, env: dict[str, str]) -> dict:
    r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                       text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_installed_copy_caches_outside_and_never_stale(tmp_path):
    """A plain (non-editable) copy of the package: the cache lives in the user's cache
    directory, a second process loads it, and an edit of a callee in another file (rng.py,
    called by comm/delivery.py, whose own file is unchanged) is compiled afresh."""
    site = tmp_path / "site-packages"
    shutil.copytree(SRC, site / "v2xsafety", ignore=shutil.ignore_patterns("__pycache__"))
    home = tmp_path / "home"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(home / ".cache"), HOME=str(home))
    cold = _probe(site, env)
    assert Path(cold["pkg"]).is_relative_to(site)
    assert Path(cold["dir"]).parent == home / ".cache" / "v2xsafety"
    assert cold["misses"] == 1 and cold["hits"] == 0
    warm = _probe(site, env)
    assert warm["dir"] == cold["dir"] and warm["hits"] == 1 and warm["misses"] == 0
    assert warm["start"] == cold["start"]
    # nothing written next to the installed sources
    assert not list(site.rglob("*.nbi")) and not list(site.rglob("*.nbc"))
    # edit the callee's file only: Box-Muller's cosine becomes a sine
    rng = site / "v2xsafety" / "rng.py"
    text = rng.read_text()
    assert "np.cos(2.0 * np.pi * u2)" in text
    rng.write_text(text.replace("np.cos(2.0 * np.pi * u2)", "np.sin(2.0 * np.pi * u2)"))
    edited = _probe(site, env)
    assert edited["dir"] != cold["dir"] and edited["misses"] == 1 and edited["hits"] == 0
    assert edited["start"] != cold["start"]  # the edited normal draw, not a stale kernel


@pytest.mark.parametrize("numba_first", [False, True])
def test_configure_reaches_numba(tmp_path, numba_first):
    pre = "import numba\n" if numba_first else ""
    code = pre + (
        "import v2xsafety, numba, json\n"
        "from v2xsafety._cache import cache_dir\n"
        "print(json.dumps([numba.config.CACHE_DIR, str(cache_dir())]))\n"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    got, want = json.loads(r.stdout)
    assert got == want and Path(got).parent == tmp_path


def test_clear_removes_only_ours(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    cur = _cache.cache_dir()
    old = tmp_path / "v2xsafety-0.0.9-ffffffffffffffff"
    other = tmp_path / "someone-else"
    for d in (cur, old, other):
        d.mkdir(parents=True)
    assert set(_cache.clear(keep_current=True)) == {old}
    assert cur.is_dir() and other.is_dir()
    assert set(_cache.clear()) == {cur}
    assert other.is_dir()
