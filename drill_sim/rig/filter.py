"""The rig's signal filter without ROS: samples in, filtered samples out.

As on the rig (section 3.1): the encoder angles are differentiated numerically and
low-passed causally at ``velocity_cutoff`` (200 rad/s) into the disc speeds; the LVDT
readings x0, y0 are low-passed at ``lvdt_cutoff`` (5 Hz) and give the radial
displacement r = hypot(x0, y0). The filters are
:class:`drill_sim.measure.signals.Differentiator` and
:class:`drill_sim.measure.signals.LowPass` (2nd-order Butterworth).

Samples carry header stamps (sec, nanosec), which the outputs keep, so the filter works
the same in real time, in simulated time and on a played-back bag. The sample rate comes
from the stamps (or ``rate``): each stream places its stamps on a uniform grid
(:class:`Sampling`); a duplicate or out-of-order stamp is skipped, a gap of whole samples
restarts the filters, stamps that jump backwards by more than a second (a new run, a bag
played again) or leave the grid start a new stream; each kind is warned about once.

    f = RigFilter(FilterSettings(velocity_cutoff=200.0), warn=print)
    f.add_joints(stamps, angles)          # (N, 2) int sec/nanosec, (N, 2) rad
    out = f.take_joints()                 # FilteredJoints: stamps, position, velocity
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from drill_sim.io.topics import JOINT_STATES, LATERAL_DISPLACEMENT
from drill_sim.measure.sensors import LVDT_CUTOFF_HZ, VELOCITY_CUTOFF_RAD_S
from drill_sim.measure.signals import Differentiator, LowPass
from drill_sim.model.parameters import ParameterError

RESTART_BACKWARDS_S = 1.0  # stamps this far back start a new stream
GRID_TOLERANCE = 0.25      # of a sample interval: further off the grid is a new stream


@dataclass(frozen=True)
class FilterSettings:
    """``rate`` Hz (0: from the stamps), ``velocity_cutoff`` rad/s, ``lvdt_cutoff`` Hz."""

    rate: float = 0.0
    velocity_cutoff: float = VELOCITY_CUTOFF_RAD_S
    lvdt_cutoff: float = LVDT_CUTOFF_HZ

    def check(self, source: str = "filter parameters") -> FilterSettings:
        """ParameterError naming the value if a cut-off is not below the Nyquist
        frequency of a fixed ``rate``; else self."""
        if self.rate:
            for key, hz in (("velocity_cutoff", self.velocity_cutoff / (2 * math.pi)),
                            ("lvdt_cutoff", self.lvdt_cutoff)):
                if hz >= self.rate / 2:
                    raise ParameterError(f"{source}: parameter {key!r} = "
                                         f"{getattr(self, key)!r} must be below the Nyquist "
                                         f"frequency {self.rate / 2:g} Hz of rate = "
                                         f"{self.rate!r}")
        return self


@dataclass
class FilteredJoints:
    """Filtered encoder samples: ``stamps`` (N, 2) int64 sec/nanosec, ``position`` (N, 2)
    the encoder angles (rad), ``velocity`` (N, 2) the filtered speeds (rad/s)."""

    stamps: np.ndarray
    position: np.ndarray
    velocity: np.ndarray


@dataclass
class FilteredLateral:
    """Filtered LVDT samples: ``stamps`` (N, 2) int64, ``position`` (N, 3) x0, y0, r (m)."""

    stamps: np.ndarray
    position: np.ndarray


def seconds(stamp) -> float:
    """A (sec, nanosec) stamp in seconds."""
    return stamp[0] + stamp[1] * 1e-9


class Sampling:
    """Places the stamps of one stream on a uniform sample grid.

    ``place(t)`` returns ("ok", index), ("gap", index) (samples were lost: restart the
    filters), ("new", 0) (a new stream starts at this sample), ("first", 1) (second
    sample, the rate now known), ("skip", None) (duplicate or out of order) or
    ("pending", None) (first sample, the rate is not known yet).
    """

    def __init__(self, rate_hz: float = 0.0):
        self.fixed_rate = float(rate_hz) or None
        self.fs: float | None = self.fixed_rate
        self.t0: float | None = None     # stamp of grid index 0
        self.index: int | None = None

    def restart(self) -> None:
        self.fs, self.t0, self.index = self.fixed_rate, None, None

    def place(self, t: float) -> tuple[str, int | None]:
        if self.t0 is None:
            return self._start(t)
        if self.fs is None:                    # second sample: the rate
            if t <= self.t0:
                return self._start(t) if self.t0 - t > RESTART_BACKWARDS_S else ("skip", None)
            self.fs = round(1.0 / (t - self.t0), 3)
            self.index = 1
            return "first", 1
        k = (t - self.t0) * self.fs
        n = int(round(k))
        if n <= self.index:                    # not after the last sample
            if (self.index - k) / self.fs > RESTART_BACKWARDS_S:
                return self._start(t)
            return "skip", None
        if abs(k - n) > GRID_TOLERANCE:
            return self._start(t)
        gap = n - self.index > 1
        self.index = n
        return ("gap" if gap else "ok"), n

    def place_block(self, t: np.ndarray) -> np.ndarray | None:
        """Grid indices of the stamps ``t`` (s) if every one is the next sample of the
        grid (what :meth:`place` would call "ok" one by one), else None and nothing
        changed (then place them one by one)."""
        if self.fs is None or self.t0 is None or self.index is None or not t.size:
            return None
        k = (t - self.t0) * self.fs
        n = np.rint(k)
        expected = np.arange(self.index + 1, self.index + 1 + t.size)
        if not (np.array_equal(n, expected) and np.all(np.abs(k - n) <= GRID_TOLERANCE)):
            return None
        self.index = int(expected[-1])
        return expected

    def _start(self, t: float) -> tuple[str, int | None]:
        """A new stream starts at ``t``."""
        self.restart()
        self.t0, self.index = t, 0
        return ("new", 0) if self.fs else ("pending", None)


class _Stream:
    """Buffered samples of one input and their places on its sample grid."""

    def __init__(self, name: str, width: int, rate_hz: float, warn: Callable[[str], None]):
        self.name = name
        self.width = width
        self.sampling = Sampling(rate_hz)
        self.warn = warn
        self.stamps: list = []        # header stamps (sec, nanosec) to publish with
        self.index: list[int] = []
        self.values: list = []
        self.breaks: list[int] = []   # positions in the buffer where filters restart
        self.pending = None           # (stamp, values) of a first sample, rate unknown
        self.warned: set[str] = set()
        # the grid is placed on seconds after this whole second (the first stamp's): a
        # real-time stamp (~1.8e9 s) as one float keeps only 0.24 us, too coarse to
        # tell a 1 kHz sample interval
        self._base: int | None = None

    def _t(self, sec, nanosec):
        """Stamp(s) in seconds after the stream's base second."""
        if self._base is None:
            self._base = int(np.min(sec))
        return (sec - self._base) + nanosec * 1e-9

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self.warned:
            self.warned.add(key)
            self.warn(text + " (warned once)")

    def add(self, stamp, values) -> None:
        """One sample: stamp (sec, nanosec), values (width,)."""
        action, idx = self.sampling.place(self._t(int(stamp[0]), int(stamp[1])))
        t = seconds(stamp)
        if action == "pending":
            self.pending = (stamp, values)
            return
        if action == "skip":
            self._warn_once("skip", f"{self.name}: duplicate or out-of-order stamp {t:.9f} s "
                            "skipped")
            return
        if action == "gap":
            self._warn_once("gap", f"{self.name}: samples missing before {t:.6f} s; filters "
                            "restarted")
        if action == "new" and self.stamps + self.index:
            self._warn_once("new", f"{self.name}: stamps jumped to {t:.6f} s; a new stream "
                            "starts there")
        if action in ("new", "gap", "first"):
            self.breaks.append(len(self.stamps))
        if action == "first" and self.pending is not None:
            self.stamps.append(self.pending[0])
            self.index.append(0)
            self.values.append(self.pending[1])
            self.pending = None
        self.stamps.append(stamp)
        self.index.append(idx)
        self.values.append(values)

    def add_block(self, stamps: np.ndarray, values: np.ndarray) -> bool:
        """Samples (stamps (N, 2) sec/nanosec, values (N, width)) that continue the
        grid without a gap, in one go; False (nothing added) if they do not."""
        idx = self.sampling.place_block(self._t(stamps[:, 0], stamps[:, 1]))
        if idx is None:
            return False
        self.stamps.extend(stamps.tolist())
        self.index.extend(idx.tolist())
        self.values.extend(values.tolist())
        return True

    def __len__(self) -> int:
        return len(self.stamps)

    def take(self):
        """(stamps (N, 2) sec/nanosec, index array, values (N, width), runs); runs are
        (start, stop, restart) slices of the buffer between filter restarts. The buffer
        is emptied."""
        n = len(self.stamps)
        edges = sorted({0, n, *[b for b in self.breaks if 0 <= b < n]})
        runs = [(a, b, a in self.breaks) for a, b in zip(edges[:-1], edges[1:])]
        out = (np.asarray(self.stamps, dtype=np.int64).reshape(-1, 2),
               np.asarray(self.index, dtype=float),
               np.asarray(self.values, dtype=float).reshape(-1, self.width), runs)
        self.stamps, self.index, self.values, self.breaks = [], [], [], []
        return out


def _as_block(stamps, values, width: int) -> tuple[np.ndarray, np.ndarray]:
    stamps = np.asarray(stamps, dtype=np.int64).reshape(-1, 2)
    values = np.asarray(values, dtype=float).reshape(-1, width)
    if len(stamps) != len(values):
        raise ValueError(f"{len(stamps)} stamps for {len(values)} samples")
    return stamps, values


class RigFilter:
    """Both of the rig's filters over their sample grids (see the module docstring).

    ``add_joints``/``add_lateral`` buffer samples, ``take_joints``/``take_lateral``
    filter what is buffered and return it; ``warn(text)`` gets each kind of input
    trouble once per stream.
    """

    def __init__(self, settings: FilterSettings | None = None,
                 warn: Callable[[str], None] = lambda text: None):
        self.settings = (settings or FilterSettings()).check()
        self.warn = warn
        self._reset()

    def _reset(self) -> None:
        rate = self.settings.rate
        self.joint = _Stream(JOINT_STATES, 2, rate, self.warn)
        self.lateral = _Stream(LATERAL_DISPLACEMENT, 2, rate, self.warn)
        self._diff: list[Differentiator] | None = None
        self._lowpass: list[LowPass] | None = None
        self._fs_joint = self._fs_lateral = None

    def configure(self, **changes) -> set[str]:
        """New settings (FilterSettings fields); a changed rate or cut-off starts new
        streams (what is buffered is dropped: take it first). The names changed."""
        new = replace(self.settings, **changes).check()
        changed = {k for k in changes if getattr(new, k) != getattr(self.settings, k)}
        self.settings = new
        if changed:
            self._reset()
        return changed

    # ------------------------------------------------------------------ samples in
    @property
    def buffered(self) -> int:
        """Samples waiting in the larger of the two buffers."""
        return max(len(self.joint), len(self.lateral))

    def add_joints(self, stamps, angles) -> None:
        """Encoder samples: stamps (N, 2) sec/nanosec, angles (N, 2) upper, lower (rad)."""
        self._add(self.joint, stamps, angles, "joint_states with non-finite angles")

    def add_lateral(self, stamps, xy) -> None:
        """LVDT samples: stamps (N, 2), xy (N, 2) the readings x0, y0 (m)."""
        self._add(self.lateral, stamps, xy, "lateral_displacement with non-finite values")

    def add_joint_block(self, stamps, angles) -> bool:
        """Encoder samples, all finite and continuing the grid without a gap: added at
        once (True); else nothing is added (False: add them with add_joints)."""
        return self._add_block(self.joint, *_as_block(stamps, angles, 2))

    def add_lateral_block(self, stamps, xy) -> bool:
        """LVDT samples at once, as :meth:`add_joint_block`."""
        return self._add_block(self.lateral, *_as_block(stamps, xy, 2))

    @staticmethod
    def _add_block(stream: _Stream, stamps: np.ndarray, values: np.ndarray) -> bool:
        return bool(np.isfinite(values).all()) and stream.add_block(stamps, values)

    def _add(self, stream: _Stream, stamps, values, nan_text: str) -> None:
        stamps, values = _as_block(stamps, values, stream.width)
        if len(stamps) > 1 and self._add_block(stream, stamps, values):
            return
        finite = np.isfinite(values).all(axis=1)
        for stamp, row, ok in zip(stamps.tolist(), values.tolist(), finite):
            if not ok:
                stream._warn_once("nan", f"{nan_text} {tuple(row)} skipped")
                continue
            stream.add(tuple(stamp), tuple(row))

    # ------------------------------------------------------------------ filtered out
    def take_joints(self) -> FilteredJoints:
        """The buffered encoder samples with their filtered speeds (buffer emptied)."""
        fs = self.joint.sampling.fs
        stamps, index, values, runs = self.joint.take()
        if len(stamps) and (fs != self._fs_joint or self._diff is None):
            cutoff = self.settings.velocity_cutoff
            self._diff = [Differentiator(cutoff, fs) for _ in range(2)]
            self._fs_joint = fs
        velocity = np.empty_like(values)
        for a, b, restart in runs:
            t = index[a:b] / fs
            for j, d in enumerate(self._diff):
                if restart:
                    d.reset()
                velocity[a:b, j] = d.process(t, values[a:b, j])
        return FilteredJoints(stamps, values, velocity)

    def take_lateral(self) -> FilteredLateral:
        """The buffered LVDT samples low-passed, with r (buffer emptied)."""
        fs = self.lateral.sampling.fs
        stamps, _, values, runs = self.lateral.take()
        if len(stamps) and (fs != self._fs_lateral or self._lowpass is None):
            cutoff = 2 * math.pi * self.settings.lvdt_cutoff
            self._lowpass = [LowPass(cutoff, fs) for _ in range(2)]
            self._fs_lateral = fs
            runs = [(a, b, restart or a == 0) for a, b, restart in runs]
        out = np.empty_like(values)
        for a, b, restart in runs:
            for j, lp in enumerate(self._lowpass):
                if restart:
                    lp.reset(values[a, j])   # start in steady state at the first reading
                out[a:b, j] = lp.process(values[a:b, j])
        return FilteredLateral(stamps, np.column_stack((out, np.hypot(out[:, 0], out[:, 1]))))


__all__ = ["RigFilter", "FilterSettings", "FilteredJoints", "FilteredLateral", "Sampling",
           "LVDT_CUTOFF_HZ", "seconds"]
