"""``python -m v2xsafety.outdir DIR``: check DIR against its manifest (exit 0, 1 or 2)."""

import sys

from v2xsafety.outdir.manifest import _main

sys.exit(_main(sys.argv[1:]))
