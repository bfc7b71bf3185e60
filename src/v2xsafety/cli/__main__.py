import sys

from v2xsafety.cli import main

sys.exit(main())
