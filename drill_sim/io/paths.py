"""Check early: an output path is tried before a command starts working.

Every command that writes (``drill-sim simulate --output``, ``drill-rig experiment
--output/--plot/--bag``, the recorder's bag, ...) calls :func:`check_output_file` or
:func:`check_output_dir` on its paths first, so a path it cannot write ends the
command at once with one line naming the option, the path and the reason, instead of
a traceback after the work is done. The checks *try* (a probe file or folder created
and removed, a device written one byte): ``os.access`` says yes to root for anything,
and /proc or a full device accept an open but refuse the write.

    check_output_file("out/run.csv", "--output")     # OutputPathError or the Path
    check_output_dir("bags/run1", "--bag")            # a new folder: must not exist

:func:`describe_os_error` makes the one line for an OSError met while writing later
("--output /dev/full: No space left on device").
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

#: file systems that are not storage: writing there is never what the user meant
_PSEUDO = ("/proc", "/sys")


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names option, path, reason."""


def describe_os_error(exc: OSError, what: str, path) -> str:
    """'WHAT PATH: reason' for an OSError met while writing ``path``."""
    reason = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    return f"{what} {str(path)!r}: {reason}"


def _pseudo(path: Path) -> bool:
    text = str(path.resolve(strict=False))
    return any(text == p or text.startswith(p + "/") for p in _PSEUDO)


def _parent(path: Path, what: str) -> Path:
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise OutputPathError(f"{what} {str(path)!r}: parent folder {str(parent)!r} does "
                              "not exist")
    if not parent.is_dir():
        raise OutputPathError(f"{what} {str(path)!r}: {str(parent)!r} is not a folder")
    return parent


def _storage(path, what: str) -> Path:
    """``path`` as a Path; OutputPathError if it lies in /proc or /sys (not storage)."""
    path = Path(path)
    if _pseudo(path):
        raise OutputPathError(f"{what} {str(path)!r}: {str(path.resolve())!r} is in a "
                              "kernel pseudo file system (/proc, /sys), not storage")
    return path


def check_output_file(path, what: str = "--output") -> Path:
    """``path`` as a Path if a file can be written there (created and removed again if
    new; a device is written one newline, e.g. /dev/full fails here); OutputPathError
    naming ``what``, the path and the reason otherwise."""
    if path is None or str(path) == "":
        raise OutputPathError(f"{what} {str(path or '')!r}: an empty file name")
    path = _storage(path, what)
    if path.is_dir():
        raise OutputPathError(f"{what} {str(path)!r}: is a folder, expected a file name")
    _parent(path, what)
    try:
        if path.exists():
            mode = path.stat().st_mode
            if stat.S_ISREG(mode):
                with path.open("ab"):
                    pass
            elif stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
                if stat.S_ISFIFO(mode):
                    raise OutputPathError(f"{what} {str(path)!r}: is a pipe, expected a file")
                with path.open("wb", buffering=0) as fh:   # /dev/null takes it, /dev/full not
                    fh.write(b"\n")
            else:
                raise OutputPathError(f"{what} {str(path)!r}: not a regular file")
        else:
            with path.open("xb"):
                pass
            path.unlink()
    except OSError as exc:
        if exc.errno == errno.EEXIST:   # created by someone else meanwhile: fine
            return path
        raise OutputPathError(describe_os_error(exc, what, path)) from None
    return path


def check_output_dir(path, what: str = "--bag", new: bool = True) -> Path:
    """``path`` as a Path if a folder can be made there (``new``: it must not exist;
    else an existing folder must be writable); OutputPathError naming ``what``."""
    if path is None or str(path) == "":
        raise OutputPathError(f"{what} {str(path or '')!r}: an empty folder name")
    path = _storage(path, what)
    if new and (path.exists() or path.is_symlink()):
        raise OutputPathError(f"{what} {str(path)!r} exists already; refusing to "
                              "overwrite it (choose a new name)")
    if not new and path.exists():
        if not path.is_dir():
            raise OutputPathError(f"{what} {str(path)!r}: is a file, expected a folder")
        probe = path / f".drill-probe-{os.getpid()}"
    else:
        _parent(path, what)
        probe = path
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise OutputPathError(describe_os_error(exc, what, path)) from None
    return path


__all__ = ["OutputPathError", "check_output_dir", "check_output_file", "describe_os_error"]
