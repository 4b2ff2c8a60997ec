"""Whether the simulator runs on the compiled kernel, and where its compiled code is cached.

The kernel (:mod:`drill_sim.simulate.kernel`) is compiled by numba on first use and
cached on disk, so later processes load it in a fraction of a second. The environment
variable ``DRILL_SIM_KERNEL`` chooses:

* ``auto`` (default): use the kernel when its cache is warm; otherwise run this
  process on the Python step loop (as fast as before the kernel existed) and compile the
  cache in a background process, so that the next process finds it warm. A process
  whose whole job is one short run (``drill-sim simulate``: :func:`python_is_quicker`)
  makes it on the Python loop when that takes less than loading the kernel (LOAD_S:
  numba's import and its target set-up, which no cache saves);
* ``on``: use the kernel, compiling it now if needed (a few seconds, once);
* ``off``: never (the Python step loop only).

The cache folder is ``$NUMBA_CACHE_DIR`` if set, else the user cache folder
(``$XDG_CACHE_HOME`` or ``~/.cache``)``/drill-sim/numba``, else a folder in the system's
temporary directory when neither is writable; inside it, a sub-folder named by a hash of
the kernel's sources and the numba version, so that a changed equation never meets a
stale cache (numba itself only checks the timestamp of the file a function is defined
in). This works the same for a pip, editable or colcon install and a fresh clone, none
of which needs a writable package folder. ``scripts/setup`` warms it (``python -m
drill_sim.simulate.warm``).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MODE_VARIABLE = "DRILL_SIM_KERNEL"
MODES = ("auto", "on", "off")
_SOURCES = ("model/equations.py", "simulate/kernel.py", "simulate/rk.py",
            "simulate/dop853_coefficients.py", "simulate/roots.py")
_WARM_MARKER = "warm"
_WARMING = "warming"

#: wall s a process spends importing numba and loading the cached kernel before the first
#: phase (0.28 s import, 0.39-0.48 s first call on a quiet machine: bench_kernel.py
#: --only process)
LOAD_S = 0.6
#: wall s of the Python step loop per simulated s at a few volts (stick-slip), by model
#: (bench_kernel.py --only simulate: 1000 s at 3 V)
PYTHON_S_PER_SIMULATED_S = {"torsional": 2e-4, "full": 1.2e-3}

_state: dict = {}


def mode() -> str:
    value = os.environ.get(MODE_VARIABLE, "auto").strip().lower() or "auto"
    if value not in MODES:
        raise ValueError(f"{MODE_VARIABLE}={value!r}: choose one of {', '.join(MODES)}")
    return value


def _numba_version() -> str | None:
    try:
        from importlib.metadata import version
        return version("numba")
    except Exception:  # noqa: BLE001 - not installed (or no metadata): no kernel
        return None


def source_hash() -> str:
    """Hash of the kernel's source files, the numba and the Python version."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for rel in _SOURCES:
        h.update((root / rel).read_bytes())
    h.update(f"{_numba_version()} {sys.version_info[:2]}".encode())
    return h.hexdigest()[:16]


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        return True
    except OSError:
        return False


def cache_dir() -> Path:
    """The folder of this kernel version's compiled code (created)."""
    if "cache_dir" in _state:
        return _state["cache_dir"]
    candidates = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        candidates.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    xdg = os.environ.get("XDG_CACHE_HOME")
    candidates.append((Path(xdg) if xdg else Path.home() / ".cache") / "drill-sim" / "numba")
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    candidates.append(Path(tempfile.gettempdir()) / f"drill-sim-numba-{uid}")
    sub = source_hash()
    for base in candidates:
        path = base / sub
        if _writable(path):
            _state["cache_dir"] = path
            return path
    raise OSError(f"no writable folder for the compiled kernel among "
                  f"{', '.join(str(c) for c in candidates)}")


def is_warm() -> bool:
    """Whether a process has compiled and cached this kernel version already."""
    try:
        return (cache_dir() / _WARM_MARKER).exists()
    except OSError:
        return False


def _import_kernel():
    """Import drill_sim.simulate.kernel with numba caching into cache_dir()."""
    import numba

    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(cache_dir())
    try:
        from drill_sim.simulate import kernel
    finally:
        numba.config.CACHE_DIR = saved
    return kernel


def _start_background_warm() -> None:
    """Compile the cache in a detached process (at most one at a time)."""
    try:
        flag = cache_dir() / _WARMING
        if flag.exists() and time.time() - flag.stat().st_mtime < 600:
            return
        flag.write_text(str(os.getpid()))
        env = dict(os.environ, **{MODE_VARIABLE: "on"})
        subprocess.Popen([sys.executable, "-m", "drill_sim.simulate.warm"],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True, env=env)
    except OSError:
        pass


def kernel():
    """The kernel module, or None with the reason in :func:`reason` (per process)."""
    if "kernel" in _state:
        return _state["kernel"]
    k, why = None, None
    m = mode()
    if m == "off":
        why = f"{MODE_VARIABLE}=off"
    elif _numba_version() is None:
        why = "numba is not installed"
    elif m == "auto" and not is_warm():
        why = "the kernel's cache is not warm yet; compiling it in the background"
        _start_background_warm()
    else:
        try:
            k = _import_kernel()
        except Exception as exc:  # noqa: BLE001 - any import/compile problem: Python path
            why = f"the kernel could not be loaded: {exc}"
    _state["kernel"], _state["reason"] = k, why
    return k


def python_is_quicker(model: str, duration: float) -> bool:
    """In ``auto`` mode with the kernel not yet loaded by this process: whether one run of
    ``duration`` simulated s of ``model`` (``torsional``/``full``) ends sooner on the
    Python step loop than the kernel loads (LOAD_S). A process whose whole job is that
    run (``drill-sim simulate``) then runs it on
    :class:`~drill_sim.simulate.simulator.PythonLoopSimulator` and never imports numba;
    nothing is decided for the process's other runs."""
    if mode() != "auto" or _state.get("kernel") is not None:
        return False
    python_s = PYTHON_S_PER_SIMULATED_S.get(model, max(PYTHON_S_PER_SIMULATED_S.values()))
    return python_s * duration < LOAD_S


def reason() -> str | None:
    """Why the kernel is not used in this process (None if it is, or not asked yet)."""
    return _state.get("reason")
