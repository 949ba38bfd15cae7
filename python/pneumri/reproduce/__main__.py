"""``python -m pneumri.reproduce [--out DIR] [--quick]``."""

import sys

from .cli import main

sys.exit(main())
