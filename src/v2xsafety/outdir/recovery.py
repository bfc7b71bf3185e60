"""Recovery after a writer that was killed: finish or undo its swap, remove its staging.

A staging directory that holds its ``manifest.json`` was complete, so an interrupted swap
is finished; otherwise the previous directory is put back; then the remaining ``.old-``
and ``.staging-`` directories are deleted.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

from v2xsafety.outdir.lock import _Lock, _lock_info
from v2xsafety.outdir.manifest import MANIFEST
from v2xsafety.outdir.target import _names, check_output_target

__all__ = ["recover"]


def _rmtree(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True)


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _recover(target: Path) -> list[str]:
    """Finish or undo an interrupted commit of ``target``; delete stale staging dirs.

    Call with the lock held.  Returns one note per action taken.
    """
    parent = target.parent
    _, staging_prefix, old_prefix = _names(target)
    notes = []
    try:
        entries = sorted(os.listdir(parent))
    except FileNotFoundError:
        return notes
    for name in entries:
        if not name.startswith(old_prefix):
            continue
        old = parent / name
        staging = parent / (staging_prefix + name[len(old_prefix) :])
        if not target.exists():
            if (staging / MANIFEST).is_file():
                os.rename(staging, target)
                notes.append(f"finished the interrupted commit of {str(target)!r}")
            else:
                os.rename(old, target)
                notes.append(f"restored the previous {str(target)!r} after an interrupted commit")
        _rmtree(old)
    for name in entries:
        staging = parent / name
        if not name.startswith(staging_prefix) or not staging.exists():
            continue
        if not target.exists() and (staging / MANIFEST).is_file():
            os.rename(staging, target)  # complete, only the final rename was missing
            notes.append(f"finished the interrupted commit of {str(target)!r}")
            continue
        _rmtree(staging)
        notes.append(f"removed the staging directory {name!r} of an interrupted write")
    return notes


def recover(out: str | os.PathLike[str], option: str = "--out") -> list[str]:
    """Clean up after a writer of ``out`` that was killed; returns what was done.

    Takes the lock (refused while a writer runs), finishes or undoes a half-done
    swap and removes stale staging directories.  Every writer does this itself
    before it starts.
    """
    target = check_output_target(out, option)
    lock = _Lock(target.parent / _names(target)[0], _lock_info(None))
    lock.acquire(f"{option} {os.fspath(out)!r}")
    try:
        return _recover(target)
    finally:
        lock.release()
