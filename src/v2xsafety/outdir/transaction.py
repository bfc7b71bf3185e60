"""The output directory as a transaction: check, lock, recover, stage, manifest, swap.

See :mod:`v2xsafety.outdir` for the steps and the window of the swap.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import os
import shutil
import sys
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path

from v2xsafety.errors import InputError
from v2xsafety.io import _os_error_of, atomic_write_text, fault_point
from v2xsafety.outdir.lock import _INVOCATION, OutputLockWarning, _Lock, _lock_info
from v2xsafety.outdir.manifest import MANIFEST, MANIFEST_FORMAT, _file_list
from v2xsafety.outdir.recovery import _fsync_dir, _recover, _rmtree
from v2xsafety.outdir.target import _check_contents, _names, check_output_target

__all__ = ["OutputTransaction", "invocation", "open_output"]

#: Transactions opened and neither committed nor aborted (aborted at the end of a command).
_OPEN: list[OutputTransaction] = []


def _abort_open() -> None:
    """Abort what is still open when the interpreter exits (library use without ``with``)."""
    for txn in list(_OPEN):
        txn.abort()


atexit.register(_abort_open)


@contextlib.contextmanager
def invocation(command: str | None, argv: Iterable[str] | None) -> Iterator[None]:
    """Record the CLI command and argv for the manifests; abort what is left open at the end.

    A command that fails between :func:`open_output` and the ``with`` block (an input
    error found while computing) leaves no lock and no staging directory behind.
    """
    old = dict(_INVOCATION)
    _INVOCATION.update(command=command, argv=None if argv is None else list(argv))
    try:
        yield
    finally:
        _abort_open()
        _INVOCATION.update(old)


class OutputTransaction:
    """An output directory written as one transaction (see the module's description).

    Create it with :func:`open_output` before any computation (it checks the target
    and takes the lock), then write inside ``with txn as stage:`` into ``stage``; a
    normal exit commits, an exception removes the staging directory and leaves the
    previous output as it was.

    Attributes
    ----------
    target : Path
        The real, absolute output directory.
    shown : Path
        The directory as the user gave it (for messages and the paths printed).
    staging : Path
        Where the outputs go until the commit.
    seed : int or None
        Recorded in the manifest; may be set once it is resolved.
    """

    def __init__(
        self,
        out: str | os.PathLike[str],
        option: str = "--out",
        *,
        command: str | None = None,
        argv: Iterable[str] | None = None,
        seed: int | None = None,
        persistent: Iterable[str] = (),
    ):
        self.option = option
        self.target = check_output_target(out, option)
        self.shown = Path(os.fspath(out))
        self._label = f"{option} {os.fspath(out)!r}"
        for other in _OPEN:
            if other.target == self.target:
                raise InputError(
                    f"{self._label} is also the directory of {other.option}: give each its own"
                )
        self.command = command or _INVOCATION["command"]
        self.argv = list(argv) if argv is not None else _INVOCATION["argv"]
        if self.argv is None:
            self.argv = sys.argv[1:]
        self.seed = seed
        self.persistent = tuple(persistent)
        parent = self.target.parent
        lock_name, staging_prefix, _ = _names(self.target)
        self.staging = parent / f"{staging_prefix}{os.getpid()}"
        self._old = parent / f"{_names(self.target)[2]}{os.getpid()}"
        self._lock = _Lock(parent / lock_name, _lock_info(self.command))
        self._done = False
        self._created_target = False
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self._lock.acquire(self._label)
        except OSError as exc:
            raise InputError(f"{self._label} cannot be written: {exc.strerror or exc}") from None
        _OPEN.append(self)
        try:
            for note in _recover(self.target):
                warnings.warn(note, OutputLockWarning, stacklevel=2)
            _check_contents(self.target, self._label, self.persistent, self.command)
            self._created_target = not self.target.exists()
            self.staging.mkdir()
        except OSError as exc:
            self.abort()
            raise InputError(f"{self._label} cannot be written: {exc.strerror or exc}") from None
        except BaseException:
            self.abort()
            raise

    def persistent_dir(self, name: str) -> Path:
        """The persistent subdirectory ``name`` inside the target, created if need be.

        Files there are written in place (each atomically) and survive a kill.
        """
        if name not in self.persistent:
            raise ValueError(f"{name!r} is not a persistent subdirectory of this output")
        path = self.target / name
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{self._label} cannot be written: {exc.strerror or exc}") from None
        return path

    def final(self, path: str | os.PathLike[str]) -> Path:
        """Where a file written under :attr:`staging` ends up, as the user named the target."""
        p = Path(path)
        try:
            return self.shown / p.relative_to(self.staging)
        except ValueError:
            try:
                return self.shown / p.relative_to(self.target)
            except ValueError:
                return p

    def __enter__(self) -> Path:
        if self._done:
            raise RuntimeError("this output transaction is finished")
        return self.staging

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc is None:
            try:
                self.commit()
            except BaseException as err:
                self.abort()
                self._raise_named(err)
            return False
        self.abort()
        if isinstance(exc, Exception):
            self._raise_named(exc)
        return False

    def _raise_named(self, exc: BaseException) -> None:
        """Re-raise an OSError (or an error caused by one) as one line naming the file."""
        oserr = _os_error_of(exc)
        if oserr is None or isinstance(exc, InputError):
            raise exc
        name = oserr.filename
        where = f"output {str(self.final(name))!r}" if name else f"output in {self._label}"
        msg = oserr.strerror or str(oserr) or type(oserr).__name__
        raise InputError(f"{where} cannot be written: {msg}") from exc

    def _carry_persistent(self) -> None:
        for name in self.persistent:
            src = self.target / name
            if not src.is_dir():
                continue
            for path in sorted(src.rglob("*")):
                rel = path.relative_to(self.target)
                dst = self.staging / rel
                if path.is_dir():
                    dst.mkdir(parents=True, exist_ok=True)
                    continue
                if path.name.startswith(".") and path.name.endswith(".tmp"):
                    continue  # a part being written when a writer was killed
                dst.parent.mkdir(parents=True, exist_ok=True)
                try:
                    os.link(path, dst)
                except OSError:
                    shutil.copy2(path, dst)

    def commit(self) -> Path:
        """Write the manifest and swap the staging directory onto the target."""
        self._carry_persistent()
        files = _file_list(self.staging)
        from v2xsafety import __version__

        manifest = {
            "format": MANIFEST_FORMAT,
            "command": self.command,
            "argv": self.argv,
            "seed": self.seed,
            "v2xsafety_version": __version__,
            "persistent": list(self.persistent),
            "files": files,
        }
        atomic_write_text(self.staging / MANIFEST, json.dumps(manifest, indent=2) + "\n")
        _fsync_dir(self.staging)
        fault_point("manifest")
        moved = False
        if self.target.exists():
            os.rename(self.target, self._old)
            moved = True
            fault_point("aside")
        try:
            os.rename(self.staging, self.target)
        except BaseException:
            if moved:
                os.rename(self._old, self.target)
            raise
        fault_point("swap")
        _fsync_dir(self.target.parent)
        if moved:
            _rmtree(self._old)
        self._done = True
        self._lock.release()
        with contextlib.suppress(ValueError):
            _OPEN.remove(self)
        return self.target

    def abort(self) -> None:
        """Remove the staging directory and release the lock; the target stays as it was."""
        if not self._done:
            _rmtree(self.staging)
            if self._created_target:  # leave no empty directories of ours behind
                for name in self.persistent:
                    with contextlib.suppress(OSError):
                        (self.target / name).rmdir()
                with contextlib.suppress(OSError):
                    self.target.rmdir()
            self._done = True
        self._lock.release()
        with contextlib.suppress(ValueError):
            _OPEN.remove(self)


def open_output(
    out: str | os.PathLike[str],
    option: str = "--out",
    *,
    command: str | None = None,
    argv: Iterable[str] | None = None,
    seed: int | None = None,
    persistent: Iterable[str] = (),
) -> OutputTransaction:
    """Check the output directory ``out``, lock it and open its staging directory.

    Parameters
    ----------
    out : path
        The output directory.
    option : str
        The option that named it, for the messages.
    command, argv : optional
        Recorded in the manifest (default: those of the CLI invocation).
    seed : int, optional
        Recorded in the manifest (may also be set later as ``txn.seed``).
    persistent : iterable of str
        Subdirectories written in place in the target and kept across kills
        (the sweep's ``parts``).

    Returns
    -------
    OutputTransaction
        Use as ``with txn as stage:``; write the outputs into ``stage``.

    Raises
    ------
    InputError
        The target is unsafe, cannot be written, or another process writes it.
    """
    return OutputTransaction(
        out, option, command=command, argv=argv, seed=seed, persistent=persistent
    )
