"""The rig's signal processing (thesis section 3.1, figure 4.20).

* Velocities are estimated from the encoder angles by numerical differentiation
  followed by a causal low-pass with cut-off 200 rad/s (31.8 Hz):
  :func:`velocity_from_angle` (batch) and :class:`Differentiator` (streaming, for the
  ROS plant). The thesis does not give the filter type or order; we use a 2nd-order
  Butterworth (:class:`LowPass`).
* The LVDT signals are filtered off-line at 5 Hz "and compensated for the resulting
  phase lag": :func:`zero_phase_lowpass` (forward-backward filtering).
* Power spectral densities of steady-state velocities (figure 4.20):
  :func:`power_spectral_density`.

Times in s, sample rates in Hz, angles in rad, velocities in rad/s.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from drill_sim.measure.sensors import VELOCITY_CUTOFF_RAD_S

UNIFORM_RTOL = 1e-6   # allowed relative spread of the sample interval


def _as_1d(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {x.shape}")
    return x


def _check_increasing(t: np.ndarray, name: str = "t") -> np.ndarray:
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0))
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(f"{name} must be strictly increasing: {name}[{k}] = {t[k]!r} "
                         f"after {name}[{k - 1}] = {t[k - 1]!r}")
    return dt


def _uniform_rate(t: np.ndarray) -> float:
    """Sample rate (Hz) of uniformly sampled times ``t``; ValueError if not uniform."""
    dt = _check_increasing(t)
    mean_dt = (t[-1] - t[0]) / (t.size - 1)
    spread = np.max(np.abs(dt - mean_dt))
    if spread > UNIFORM_RTOL * mean_dt:
        k = int(np.argmax(np.abs(dt - mean_dt)))
        raise ValueError(f"t is not uniformly sampled: t[{k + 1}] - t[{k}] = {dt[k]!r} s "
                         f"differs from the mean interval {mean_dt!r} s by more than "
                         f"{UNIFORM_RTOL:g} relative")
    return 1.0 / mean_dt


def differentiate(t, x) -> np.ndarray:
    """Causal backward difference dx/dt, same length as the input (section 3.1).

    v[k] = (x[k] - x[k-1]) / (t[k] - t[k-1]) for k >= 1. Sample 0 has no predecessor;
    it repeats sample 1 (v[0] = v[1]) so that a filter started in steady state at v[1]
    sees no step. Needs at least 2 samples and strictly increasing ``t`` (s).
    """
    t = _as_1d("t", t)
    x = _as_1d("x", x)
    if t.shape != x.shape:
        raise ValueError(f"t and x must have the same length, got {t.size} and {x.size}")
    if t.size < 2:
        raise ValueError(f"differentiate needs at least 2 samples, got {t.size}")
    dt = _check_increasing(t)
    v = np.empty_like(x)
    v[1:] = np.diff(x) / dt
    v[0] = v[1]
    return v


class LowPass:
    """Causal digital Butterworth low-pass with persistent state.

    ``cutoff_rad_s``: -3 dB frequency in rad/s (the rig: 200 rad/s = 31.8 Hz);
    ``fs_hz``: sample rate in Hz; ``order``: filter order (2 by default; the thesis
    gives only the cut-off). Designed with ``scipy.signal.butter(..., fs=fs_hz,
    output='sos')`` (bilinear transform, pre-warped so the cut-off is exact).

    The filter state is kept between calls, so :meth:`process` on consecutive chunks
    gives the same output as one call on their concatenation. The state starts at
    rest (zero); :meth:`reset` sets it to the steady state of a constant input.
    """

    def __init__(self, cutoff_rad_s: float, fs_hz: float, order: int = 2) -> None:
        fs_hz = float(fs_hz)
        cutoff_rad_s = float(cutoff_rad_s)
        if not np.isfinite(fs_hz) or fs_hz <= 0:
            raise ValueError(f"fs_hz = {fs_hz!r}: sample rate must be finite and > 0")
        if isinstance(order, bool) or int(order) != order or order < 1:
            raise ValueError(f"order = {order!r}: must be an integer >= 1")
        cutoff_hz = cutoff_rad_s / (2.0 * np.pi)
        nyquist = fs_hz / 2.0
        if not np.isfinite(cutoff_hz) or cutoff_hz <= 0:
            raise ValueError(f"cutoff_rad_s = {cutoff_rad_s!r}: must be finite and > 0")
        if cutoff_hz >= nyquist:
            raise ValueError(f"cutoff_rad_s = {cutoff_rad_s!r} ({cutoff_hz:.4g} Hz) must be "
                             f"below the Nyquist frequency {nyquist:.4g} Hz of fs_hz = "
                             f"{fs_hz!r}")
        self.cutoff_rad_s = cutoff_rad_s
        self.fs_hz = fs_hz
        self.order = int(order)
        self.sos = signal.butter(self.order, cutoff_hz, btype="low", fs=fs_hz, output="sos")
        self._zi_unit = signal.sosfilt_zi(self.sos)
        self.zi = np.zeros_like(self._zi_unit)

    def reset(self, value: float = 0.0) -> None:
        """Set the state to the steady state of a constant input ``value``."""
        self.zi = self._zi_unit * float(value)

    def process(self, chunk) -> np.ndarray:
        """Filter a chunk of samples (1-D), continuing from the stored state."""
        chunk = _as_1d("chunk", chunk)
        if chunk.size == 0:
            return chunk.copy()
        y, self.zi = signal.sosfilt(self.sos, chunk, zi=self.zi)
        return y

    def step(self, value: float) -> float:
        """Filter one sample."""
        return float(self.process(np.array([float(value)]))[0])


def velocity_from_angle(t, theta, cutoff_rad_s: float = VELOCITY_CUTOFF_RAD_S,
                        order: int = 2) -> np.ndarray:
    """The rig's velocity estimate from an encoder angle (section 3.1), rad/s.

    Backward difference (:func:`differentiate`), then the causal :class:`LowPass` with
    cut-off ``cutoff_rad_s`` at the sample rate of ``t``. The filter is started in
    steady state at the first difference, so a constant velocity gives no start-up
    transient. ``t`` must be uniformly sampled (interval spread below 1e-6 relative).
    """
    t = _as_1d("t", t)
    theta = _as_1d("theta", theta)
    if t.shape != theta.shape:
        raise ValueError(f"t and theta must have the same length, got {t.size} and "
                         f"{theta.size}")
    if t.size < 2:
        raise ValueError(f"velocity_from_angle needs at least 2 samples, got {t.size}")
    fs = _uniform_rate(t)
    v = differentiate(t, theta)
    lp = LowPass(cutoff_rad_s, fs, order)
    lp.reset(v[0])
    return lp.process(v)


class Differentiator:
    """Streaming :func:`velocity_from_angle`: feed (t, theta) chunks, get velocity chunks.

    ``fs_hz``: sample rate in Hz; if None it is inferred from the first chunk that
    completes at least 2 samples. Every later sample must continue the uniform sampling
    (interval within 1e-6 relative of 1/fs_hz) and increasing time, else ValueError.

    The output equals :func:`velocity_from_angle` on the concatenated input (up to
    rounding). One exception: if the first chunk holds a single sample, there is no
    difference yet and its velocity is reported as 0.0; from the second sample on the
    output is again identical to the batch result.
    """

    def __init__(self, cutoff_rad_s: float = VELOCITY_CUTOFF_RAD_S,
                 fs_hz: float | None = None, order: int = 2) -> None:
        self.cutoff_rad_s = float(cutoff_rad_s)
        self.order = order
        self.fs_hz = None if fs_hz is None else float(fs_hz)
        self._filter: LowPass | None = None
        if self.fs_hz is not None:
            self._filter = LowPass(self.cutoff_rad_s, self.fs_hz, order)  # validates
        self._last: tuple[float, float] | None = None   # last (t, theta)
        self._started = False                            # filter state initialised

    def reset(self) -> None:
        """Forget all samples (the sample rate, if given or inferred, is kept)."""
        self._last = None
        self._started = False

    def process(self, t, theta) -> np.ndarray:
        """Velocity (rad/s) for a chunk of times (s) and angles (rad)."""
        t = _as_1d("t", t)
        theta = _as_1d("theta", theta)
        if t.shape != theta.shape:
            raise ValueError(f"t and theta must have the same length, got {t.size} and "
                             f"{theta.size}")
        if t.size == 0:
            return np.empty(0)
        if self._last is not None:
            t_all = np.concatenate(([self._last[0]], t))
            th_all = np.concatenate(([self._last[1]], theta))
        else:
            t_all, th_all = t, theta
        self._check_sampling(t_all)

        out = np.empty(t.size)
        if t_all.size < 2:           # a lone first sample: nothing to difference yet
            out[0] = 0.0
            self._last = (float(t[-1]), float(theta[-1]))
            return out
        dv = np.diff(th_all) / np.diff(t_all)
        if self._last is None:       # first chunk: v[0] repeats v[1], as in the batch
            dv = np.concatenate(([dv[0]], dv))
        if not self._started:        # start in steady state at the first difference
            self._filter.reset(dv[0])
            self._started = True
        out[:] = self._filter.process(dv)
        self._last = (float(t[-1]), float(theta[-1]))
        return out

    def _check_sampling(self, t_all: np.ndarray) -> None:
        if t_all.size < 2:
            return
        if self.fs_hz is None:
            self.fs_hz = _uniform_rate(t_all)
            self._filter = LowPass(self.cutoff_rad_s, self.fs_hz, self.order)
            return
        dt = _check_increasing(t_all)
        nominal = 1.0 / self.fs_hz
        dev = np.abs(dt - nominal)
        if np.max(dev) > UNIFORM_RTOL * nominal:
            k = int(np.argmax(dev))
            raise ValueError(f"t is not uniformly sampled at fs_hz = {self.fs_hz!r}: "
                             f"interval {dt[k]!r} s, expected {nominal!r} s")


def zero_phase_lowpass(x, fs_hz: float, cutoff_hz: float = 5.0, order: int = 2) -> np.ndarray:
    """Off-line low-pass without phase lag, as for the LVDT signals (section 3.1).

    The thesis filters the LVDT signals at 5 Hz and compensates the phase lag; here a
    Butterworth of ``order`` is run forwards and backwards (``scipy.signal.sosfiltfilt``),
    which gives zero phase and the squared magnitude response (-6 dB at ``cutoff_hz``,
    effective order 2*order). Non-causal: for recorded data only. ``x`` is 1-D and
    long enough for the edge padding (more than about 6*order samples).
    """
    x = _as_1d("x", x)
    fs_hz = float(fs_hz)
    if not np.isfinite(fs_hz) or fs_hz <= 0:
        raise ValueError(f"fs_hz = {fs_hz!r}: sample rate must be finite and > 0")
    if not np.isfinite(cutoff_hz) or not 0 < cutoff_hz < fs_hz / 2:
        raise ValueError(f"cutoff_hz = {cutoff_hz!r}: must lie in (0, {fs_hz / 2!r}) Hz, "
                         f"the Nyquist band of fs_hz = {fs_hz!r}")
    sos = signal.butter(order, cutoff_hz, btype="low", fs=fs_hz, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    if x.size <= padlen:
        raise ValueError(f"zero_phase_lowpass needs more than {padlen} samples, got {x.size}")
    return signal.sosfiltfilt(sos, x)


def power_spectral_density(x, fs_hz: float, nperseg: int | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density by Welch's method (figure 4.20).

    Returns (f_hz, S) with S in (units of x)^2 / Hz. Each segment has its mean removed
    (so the DC value of a velocity does not swamp the spectrum) and a Hann window;
    segments overlap by half. ``nperseg`` defaults to a quarter of the record (at least
    16 samples, at most all of it): 7 averaged segments with a frequency resolution of
    4 / record length, e.g. 0.08 Hz for the thesis's 50 s records.
    """
    x = _as_1d("x", x)
    fs_hz = float(fs_hz)
    if not np.isfinite(fs_hz) or fs_hz <= 0:
        raise ValueError(f"fs_hz = {fs_hz!r}: sample rate must be finite and > 0")
    if x.size < 2:
        raise ValueError(f"power_spectral_density needs at least 2 samples, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"x contains non-finite values (first at index "
                         f"{int(np.flatnonzero(~np.isfinite(x))[0])})")
    if nperseg is None:
        nperseg = min(x.size, max(16, x.size // 4))
    elif isinstance(nperseg, bool) or int(nperseg) != nperseg or not 2 <= nperseg <= x.size:
        raise ValueError(f"nperseg = {nperseg!r}: must be an integer in [2, {x.size}]")
    f, S = signal.welch(x, fs=fs_hz, window="hann", nperseg=int(nperseg),
                        detrend="constant", scaling="density")
    return f, S


__all__ = ["differentiate", "LowPass", "velocity_from_angle", "Differentiator",
           "zero_phase_lowpass", "power_spectral_density"]
