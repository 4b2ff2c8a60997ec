"""``python -m drill_sim`` = the ``drill-sim`` command."""

import sys

from drill_sim.cli import main

sys.exit(main())
