#!/usr/bin/env bash
# The tests marked slow (pytest.ini): checks of over 40 s each that ./scripts/test leaves
# out to stay under 15 minutes (the closed loop's Hopf gain against simulated runs, two
# simulated-time rigs side by side, the pi_speed law over ROS in lock-step, the demo's
# closed loop). Runs them with the suite's setup and environment:
#
#     bench/slow_checks.sh [pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
exec ./scripts/test -m slow "$@"
