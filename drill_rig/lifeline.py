"""No orphans: a child of ``drill-rig up``, ``experiment`` or the demo dies with its parent.

:func:`drill_rig.processes.node_env` puts the parent's PID into the child's environment
(``DRILL_RIG_PARENT_PID``); the child's entry point (:func:`drill_rig.cli.main`) calls
:func:`die_with_parent`, which

1. asks Linux for SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG, SIGTERM)``,
   through ctypes: it holds even when the parent is SIGKILLed), and
2. as a fallback (another OS, or a parent that died before the prctl), starts a daemon
   thread watching the parent PID: once ``os.getppid()`` is no longer it, SIGTERM to
   itself, and SIGKILL after ``KILL_AFTER_S`` if the clean stop hangs.

SIGTERM is the clean stop of every node (:mod:`drill_rig.runner`): a recorder closes its
bag, so a bring-up killed with SIGKILL still leaves complete splits.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

PARENT_ENV = "DRILL_RIG_PARENT_PID"
PR_SET_PDEATHSIG = 1
WATCH_PERIOD_S = 0.5
KILL_AFTER_S = 15.0


def _pdeathsig(sig: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_PERIOD_S)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(KILL_AFTER_S)
    os.kill(os.getpid(), signal.SIGKILL)


def die_with_parent(env=None) -> int | None:
    """If started by a drill_rig parent (``DRILL_RIG_PARENT_PID`` set), end this process
    when that parent ends, however it ends; the parent's PID (None: no parent named)."""
    text = (os.environ if env is None else env).get(PARENT_ENV, "")
    if not text.isdigit():
        return None
    parent = int(text)
    _pdeathsig(signal.SIGTERM)
    if os.getppid() != parent:         # it died before the prctl took hold
        os.kill(os.getpid(), signal.SIGTERM)
    threading.Thread(target=_watch, args=(parent,), name="parent-watch", daemon=True).start()
    return parent


__all__ = ["PARENT_ENV", "die_with_parent"]
