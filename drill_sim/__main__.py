"""``python -m drill_sim`` = the ``drill-sim`` command."""

import sys

from .cli import main

sys.exit(main())
