"""The manifest of an output directory: every file with its sha256 and size.

``manifest.json`` is written last into the staging directory (no timestamp, so identical
runs give identical directories); :func:`verify_output` checks a directory against it
(``python -m v2xsafety.outdir DIR``).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["MANIFEST", "MANIFEST_FORMAT", "verify_output"]

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "v2xsafety-output/1"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _file_list(root: Path) -> list[dict[str, Any]]:
    files = []
    for path in sorted(root.rglob("*"), key=lambda p: p.relative_to(root).as_posix()):
        if path.is_file() and not (path.parent == root and path.name == MANIFEST):
            files.append(
                {
                    "path": path.relative_to(root).as_posix(),
                    "sha256": _sha256(path),
                    "size": path.stat().st_size,
                }
            )
    return files


def verify_output(out: str | os.PathLike[str]) -> list[str]:
    """Problems of an output directory against its manifest (empty list: complete).

    Every listed file must exist with its size and sha256; a file that is not listed
    is a problem unless it lies in one of the manifest's ``persistent``
    subdirectories.
    """
    root = Path(out)
    try:
        m = json.loads((root / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return [f"{MANIFEST} cannot be read: {exc}"]
    problems = []
    listed = set()
    for f in m.get("files", []):
        listed.add(f["path"])
        p = root / f["path"]
        if not p.is_file():
            problems.append(f"{f['path']}: missing")
        elif p.stat().st_size != f["size"] or _sha256(p) != f["sha256"]:
            problems.append(f"{f['path']}: differs from the manifest")
    keep = set(m.get("persistent", []))
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_file() and rel != MANIFEST and rel not in listed and rel.split("/")[0] not in keep:
            problems.append(f"{rel}: not in the manifest")
    return problems


def _main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m v2xsafety.outdir DIR", file=sys.stderr)
        return 2
    root = Path(argv[0])
    if not (root / MANIFEST).is_file():
        print(f"error: {argv[0]!r} has no {MANIFEST}: not a complete v2xsafety output",
              file=sys.stderr)  # fmt: skip
        return 2
    problems = verify_output(root)
    for p in problems:
        print(f"{argv[0]}: {p}")
    if not problems:
        n = len(json.loads((root / MANIFEST).read_text(encoding="utf-8"))["files"])
        print(f"{argv[0]}: complete ({n} files match {MANIFEST})")
    return 1 if problems else 0
