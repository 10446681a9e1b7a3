"""`python -m diffproxy`: the same command line as the `diffproxy` script."""

import sys

from .cli import main

sys.exit(main())
