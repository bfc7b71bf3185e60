"""Which output directories are safe to write, and the names beside each one.

A target is refused when it is empty, the filesystem root, the home directory, the
current directory (or one that contains it), a path inside the installed package, an
existing non-directory, or a directory holding files v2xsafety did not write.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

from v2xsafety.errors import InputError
from v2xsafety.outdir.manifest import MANIFEST

__all__ = ["check_output_target"]


def _names(target: Path) -> tuple[str, str, str]:
    """Prefixes of the lock, staging and old directories of ``target``."""
    return f".{target.name}.lock", f".{target.name}.staging-", f".{target.name}.old-"


def check_output_target(out: str | os.PathLike[str] | None, option: str = "--out") -> Path:
    """The absolute, symlink-free path of an output directory, if it is a safe one.

    Parameters
    ----------
    out : path
        The directory as the user gave it.
    option : str
        The option that named it, for the messages (``"--out"``, ``"--figure"``).

    Returns
    -------
    Path
        ``out`` made absolute with symbolic links resolved (the swap renames the real
        directory, not a link to it).

    Raises
    ------
    InputError
        ``out`` is empty, the filesystem root, the home directory, the current
        directory or one of its ancestors, inside the installed package, or an
        existing file that is not a directory.
    """
    text = "" if out is None else os.fspath(out)
    if not text.strip():
        raise InputError(f"{option} is empty: give an output directory, e.g. {option} results/run")
    target = Path(os.path.realpath(text))
    shown = f"{option} {text!r}"
    if target.parent == target:
        raise InputError(f"{shown} is the filesystem root: give a directory of its own")
    with contextlib.suppress(RuntimeError, KeyError):
        if target == Path(os.path.realpath(Path.home())):
            raise InputError(f"{shown} is the home directory: give a directory of its own")
    cwd = Path(os.path.realpath(os.getcwd()))
    if target == cwd or target in cwd.parents:
        raise InputError(
            f"{shown} is the current directory or contains it: give a directory of its own"
        )
    package = Path(os.path.realpath(Path(__file__).parents[1]))
    if target == package or package in target.parents:
        raise InputError(f"{shown} is inside the installed v2xsafety package ({package})")
    if target.exists() and not target.is_dir():
        raise InputError(f"{shown} exists and is not a directory")
    return target


def _check_contents(
    target: Path, shown: str, persistent: tuple[str, ...], command: str | None
) -> None:
    """Refuse to replace a directory that holds files v2xsafety did not write, or the
    output of another command."""
    if not target.is_dir():
        return
    listed: set[str] = {MANIFEST}
    keep = set(persistent)
    manifest = target / MANIFEST
    if manifest.is_file():
        m: dict[str, Any] = {}
        with contextlib.suppress(OSError, ValueError, TypeError, KeyError):
            m = json.loads(manifest.read_text(encoding="utf-8"))
            listed |= {f["path"] for f in m["files"]}
            keep |= set(m.get("persistent", ()))
        other = m.get("command") if isinstance(m, dict) else None
        if command and other and other != command:
            raise InputError(
                f"{shown} holds the output of another command ({other!r}, see its "
                f"{MANIFEST}); it would be replaced: choose another directory, or remove it"
            )
    elif not any(target.iterdir()):
        return
    for path in sorted(target.rglob("*")):
        if path.is_dir():
            continue
        rel = path.relative_to(target).as_posix()
        if rel in listed or rel.split("/", 1)[0] in keep:
            continue
        what = (
            "holds files"
            if manifest.is_file()
            else "is not empty, has no manifest.json and holds files"
        )
        raise InputError(
            f"{shown} {what} v2xsafety did not write (e.g. {rel!r}); it would be replaced: "
            "choose a new or empty directory, or remove them"
        )
