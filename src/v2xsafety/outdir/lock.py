"""The exclusive lock ``.<name>.lock`` beside a target: who writes it, since when.

``fcntl.flock`` where there is one (the kernel drops the lock of a killed process; a lock
file left behind is taken over with a one-line warning), else a file made with
``O_EXCL``.  The file holds pid, host, command, argv and start time.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import socket
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from v2xsafety.errors import InputError

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows: lock files made with O_EXCL
    fcntl = None  # type: ignore[assignment]

__all__ = ["OutputLockWarning"]

#: The command and argv of the CLI invocation (set by :func:`invocation`).
_INVOCATION: dict[str, Any] = {"command": None, "argv": None}


class OutputLockWarning(UserWarning):
    """A stale lock was taken over, or an interrupted write was recovered."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True
    return True


class _Lock:
    """An exclusive lock file ``path`` holding the writer's pid, host, command and start."""

    def __init__(self, path: Path, info: dict[str, Any]):
        self.path = path
        self.info = info
        self.fd: int | None = None

    def acquire(self, shown: str) -> None:
        for _ in range(20):
            if fcntl is None:  # pragma: no cover
                if self._acquire_excl(shown):
                    return
                continue
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_lock(fd)
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise InputError(self._busy(shown, holder)) from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:  # released and unlinked by its holder meanwhile: take the new file
                os.close(fd)
                continue
            previous = _read_lock(fd)
            if previous:
                self._stale_warning(previous)
            self._write(fd)
            self.fd = fd
            return
        raise InputError(f"{shown}: could not take the lock {str(self.path)!r}")  # pragma: no cover

    def _acquire_excl(self, shown: str) -> bool:  # pragma: no cover - no fcntl
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            try:
                fd = os.open(self.path, os.O_RDONLY)
            except FileNotFoundError:
                return False
            holder = _read_lock(fd)
            os.close(fd)
            if holder.get("host") == socket.gethostname() and not _pid_alive(int(holder["pid"])):
                self._stale_warning(holder)
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.path)
                return False
            raise InputError(self._busy(shown, holder)) from None
        self._write(fd)
        self.fd = fd
        return True

    def _busy(self, shown: str, holder: dict[str, Any]) -> str:
        who = f"pid {holder.get('pid', '?')}"
        if holder.get("host") and holder.get("host") != socket.gethostname():
            who += f" on {holder['host']}"
        cmd = holder.get("command") or "?"
        since = f", since {holder['started']}" if holder.get("started") else ""
        return (
            f"{shown} is being written by another v2xsafety process ({who}, command "
            f"{cmd!r}{since}; lock {str(self.path)!r}): wait for it or choose another directory"
        )

    def _stale_warning(self, holder: dict[str, Any]) -> None:
        warnings.warn(
            f"took over the stale lock {str(self.path)!r} of pid {holder.get('pid', '?')} "
            f"(command {holder.get('command') or '?'!r}), which ended without releasing it",
            OutputLockWarning,
            stacklevel=4,
        )

    def _write(self, fd: int) -> None:
        data = (json.dumps(self.info, sort_keys=True) + "\n").encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            if os.path.samestat(os.fstat(self.fd), os.stat(self.path)):
                os.unlink(self.path)  # still ours: nobody can be waiting on another inode
        with contextlib.suppress(OSError):
            os.close(self.fd)
        self.fd = None


def _read_lock(fd: int) -> dict[str, Any]:
    try:
        raw = os.pread(fd, 4096, 0)
    except OSError:
        return {}
    if not raw.strip():
        return {}
    try:
        info = json.loads(raw)
    except ValueError:
        return {"pid": "?"}
    return info if isinstance(info, dict) else {"pid": "?"}


def _lock_info(command: str | None) -> dict[str, Any]:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": command or _INVOCATION["command"] or Path(sys.argv[0]).name,
        "argv": _INVOCATION["argv"] if _INVOCATION["argv"] is not None else sys.argv[1:],
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
