"""Output directories as transactions: a lock, a staging directory, a manifest, one swap.

Every command that writes a directory (``run``, ``reproduce``, ``sweep``, ``ncap``,
``traffic`` and the ``--figure DIR`` options) writes it through
:func:`open_output`:

1. The target is checked: an empty name, the filesystem root, the home directory,
   the current directory (or one that contains it), a path inside the installed
   package, an existing non-directory, and a directory holding files v2xsafety did
   not write are refused with :class:`~v2xsafety.errors.InputError` naming the option.
2. An exclusive lock ``.<name>.lock`` beside the target is taken (``fcntl.flock``; the
   file holds pid, host, command and start time).  A second writer is refused with
   the holder's pid and command.  The kernel drops the lock of a killed process; a
   lock file left behind by one is taken over with a one-line warning.
3. Leftovers of an interrupted writer are recovered (see below).
4. Every output is written into ``.<name>.staging-<pid>`` beside the target.
5. On success, ``manifest.json`` is written last into the staging directory (every
   file with its sha256 and size, the command, argv, seed and version; no
   timestamp, so identical runs give identical directories), then the previous
   directory is renamed to ``.<name>.old-<pid>``, the staging directory is renamed
   onto the target and the old one is deleted.

The window: between the two renames the target name is absent for an instant
(both the previous complete directory, ``.<name>.old-<pid>``, and the new one,
``.<name>.staging-<pid>`` with its manifest, are on disk).  A crash there, or at any
other moment, is recovered by the next writer of the same target (or by
:func:`recover`): a staging directory that holds its ``manifest.json`` was complete,
so the interrupted swap is finished; otherwise the previous directory is put back;
then the remaining ``.old-`` and ``.staging-`` directories are deleted.  So a kill
at any moment leaves the previous complete directory or the new complete one, plus
at most a staging directory that the next run removes.

*Persistent* subdirectories (the sweep's ``parts/``) are the exception: they live in
the target itself, are written in place file by file (each atomically) so that a
killed sweep can resume from them, and are carried over (hard links, or copies) into
the staged directory at commit.  The manifest lists them as ``persistent``: files
there that the manifest does not list are finished parts of a later, unfinished run.

Test hooks (documented, for the fault tests): ``V2XSAFETY_FAULT_AFTER_FILES=N`` ends
the process with ``os._exit(99)`` right after the N-th output file has been renamed
into place (:func:`v2xsafety.io.atomic_path`); ``V2XSAFETY_FAULT_AT=manifest|aside|
swap`` ends it after that step of the commit.

``python -m v2xsafety.outdir DIR`` checks DIR against its manifest (exit status 0:
complete, 1: damaged or incomplete, 2: no such output).

The steps live in one module each: ``target`` (step 1), ``lock`` (step 2),
``recovery`` (step 3 and :func:`recover`), ``manifest`` (step 5's manifest and
:func:`verify_output`) and ``transaction`` (:class:`OutputTransaction`, which runs them
in order, and :func:`open_output`).  Every name is importable from here.
"""

from v2xsafety.outdir.lock import OutputLockWarning
from v2xsafety.outdir.manifest import MANIFEST, MANIFEST_FORMAT, verify_output
from v2xsafety.outdir.manifest import _main as _main  # python -m v2xsafety.outdir
from v2xsafety.outdir.recovery import recover
from v2xsafety.outdir.target import check_output_target
from v2xsafety.outdir.transaction import OutputTransaction, invocation, open_output

__all__ = [
    "MANIFEST",
    "MANIFEST_FORMAT",
    "OutputLockWarning",
    "OutputTransaction",
    "check_output_target",
    "invocation",
    "open_output",
    "recover",
    "verify_output",
]
