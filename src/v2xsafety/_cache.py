"""Where numba keeps the compiled kernels, keyed by the package's own source.

Numba's on-disk cache (``cache=True``) checks only the file of the function it loads: a
kernel that calls or inlines a function from another file is loaded stale after that file
changes (the trap ``make clean-cache`` existed for).  And its default place, the
``__pycache__`` next to the sources, is not writable in a normal (non-editable) install
into a system site-packages.

So v2xsafety points numba's cache at a directory of its own, named by a digest of every
``.py`` file of the package (paths and contents) and of the numba version::

    <root>/v2xsafety-<version>-<digest>/

``<root>`` is ``$NUMBA_CACHE_DIR`` when the user sets it, else the user's cache directory
(``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux and macOS, ``%LOCALAPPDATA%`` on Windows)
under ``v2xsafety``, else the system temporary directory when that is not writable.  Any
edit of any source file of the package gives a new directory: nothing compiled from other
sources is ever loaded, whichever file a kernel's callees live in (docs/model.md,
"Compilation and the kernel cache").  Old directories are left to :func:`clear`
(``make clean-cache``).

This must run before the first ``@njit(cache=True)`` of the package is decorated (numba
reads the directory when a dispatcher is created): :mod:`v2xsafety` calls
:func:`configure` first thing on import.  It does not import numba itself (``--help``
stays fast); it sets ``NUMBA_CACHE_DIR`` for the process (and so its child processes,
where it is recognised and kept), or ``numba.config.CACHE_DIR`` when numba is already
imported.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import shutil
import sys
import tempfile
from pathlib import Path

__all__ = ["cache_dir", "cache_root", "clear", "configure", "source_digest"]

_PACKAGE = Path(__file__).resolve().parent
_PREFIX = "v2xsafety-"
VERSION = "0.1.0"  #: the package's version (``v2xsafety.__version__`` is this)


def source_digest(package: Path = _PACKAGE) -> str:
    """A digest (16 hex digits) of every ``.py`` file under ``package`` and numba's version.

    Paths (relative, sorted) and contents both count, so a renamed, added or deleted file
    changes it as an edit does.
    """
    h = hashlib.sha256()
    try:
        h.update(importlib.metadata.version("numba").encode())
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - numba is required
        pass
    for p in sorted(package.rglob("*.py")):
        h.update(p.relative_to(package).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=d, prefix=".probe-", delete=True)
        probe.close()
    except OSError:
        return False
    return True


def cache_root(environ: dict[str, str] | None = None) -> Path:
    """The directory that holds v2xsafety's cache directories (see the module docstring)."""
    env = os.environ if environ is None else environ
    user = env.get("NUMBA_CACHE_DIR")
    if user:
        p = Path(user)
        return p.parent if p.name.startswith(_PREFIX) else p  # already ours (a child process)
    if sys.platform == "win32":
        base = Path(env.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    else:
        base = Path(env.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    root = base / "v2xsafety"
    if not _writable(root):
        uid = os.getuid() if hasattr(os, "getuid") else "user"
        root = Path(tempfile.gettempdir()) / f"v2xsafety-cache-{uid}"
        _writable(root)  # if even that fails, numba falls back to its own locations
    return root


def cache_dir(environ: dict[str, str] | None = None) -> Path:
    """This source tree's kernel cache directory: ``cache_root() / v2xsafety-<ver>-<digest>``."""
    return cache_root(environ) / f"{_PREFIX}{VERSION}-{source_digest()}"


def configure() -> Path:
    """Point numba's cache at :func:`cache_dir` for this process; returns the directory."""
    d = cache_dir()
    os.environ["NUMBA_CACHE_DIR"] = str(d)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba imported before v2xsafety: its config is already read
        config.CACHE_DIR = str(d)
    return d


def clear(keep_current: bool = False) -> list[Path]:
    """Delete v2xsafety's cache directories under :func:`cache_root` (all, or all but this
    source tree's); returns the deleted directories."""
    root = cache_root()
    current = cache_dir().name
    gone = []
    if root.is_dir():
        for d in root.iterdir():
            ours = d.is_dir() and d.name.startswith(_PREFIX)
            if ours and not (keep_current and d.name == current):
                shutil.rmtree(d, ignore_errors=True)
                gone.append(d)
    return gone
