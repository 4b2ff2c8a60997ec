"""The rig's sensors (thesis section 3.1): encoders, LVDTs, brake force sensor.

What the computer of the rig records, given the true motion:

* incremental encoders on both discs (angles in counts, see :func:`quantize_angle`);
  the upper one sits on the motor shaft before the gearbox n = 3969/289, so it sees
  4 * 1000 * n = 54934.256... counts per revolution of the upper disc; the lower one
  4 * 10000 = 40000;
* two LVDTs measuring the lateral position (x0, y0) of the lower disc in the FIXED
  frame, with white measurement noise;
* a force sensor on the brake at 4.2 cm from the disc axis, F = T_flb / r_brake.

Velocities are not measured: the rig differentiates and filters the encoder angles;
that is :mod:`drill_sim.measure.signals`.

Units: rad, m, N, N m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from drill_sim.model.parameters import RigParameters

TWO_PI = 2.0 * np.pi
GEAR_RATIO = 3969.0 / 289.0          # n, motor shaft to upper disc (section 3.1)
# counts per upper-disc revolution: 4 * 1000 * n exactly (54934.256055...). The rig counts
# whole pulses of the 1000-line encoder on the motor shaft (x4 quadrature), so one count is
# 2 pi / (4000 n) of upper-disc angle exactly; the thesis prints the value rounded to
# 54934.26, which would put the grid off by 0.0039 counts per revolution (a whole count
# after 254 revolutions, 160 s at 10 rad/s), so the exact ratio is the default
# (RigParameters.encoder_counts_upper and the shipped configs)
COUNTS_UPPER = 4 * 1000 * GEAR_RATIO
COUNTS_LOWER = 4 * 10000.0            # 40000 counts per lower-disc revolution
R_BRAKE = 0.042                       # m, lever arm of the brake force sensor
VELOCITY_CUTOFF_RAD_S = 200.0         # low-pass on the differentiated encoder angles (31.8 Hz)
LVDT_CUTOFF_HZ = 5.0                  # low-pass on the LVDT readings x0, y0 before r


def quantize_angle(theta, counts_per_rev: float) -> np.ndarray:
    """Incremental-encoder reading of the angle ``theta`` (rad), section 3.1.

    The encoder counts whole increments of 2*pi/counts_per_rev from where it started
    (theta = 0), so the reading is ``floor(theta * counts / (2 pi)) * 2 pi / counts``:
    the quantisation error reading - theta lies in (-step, 0]. ``counts_per_rev`` need
    not be an integer: the upper disc sees 4 * 1000 * 3969/289 = 54934.256... counts per
    revolution because the encoder is on the motor shaft before the gearbox.
    """
    counts = float(counts_per_rev)
    if not np.isfinite(counts) or counts <= 0:
        raise ValueError(f"counts_per_rev = {counts_per_rev!r}: must be finite and > 0")
    return _quantize(np.asarray(theta, dtype=float), counts)


def _quantize(theta: np.ndarray, counts: float) -> np.ndarray:
    return np.floor(theta * counts / TWO_PI) * (TWO_PI / counts)


def fixed_frame(x, y, theta_u) -> tuple[np.ndarray, np.ndarray]:
    """Lateral position in the fixed frame (x0, y0) from the co-rotating (x, y), m.

    The model (5.1) writes the lateral motion of the lower disc in a frame that turns
    with the UPPER disc (appendix A, (A.2)), so::

        x0 = x cos(theta_u) - y sin(theta_u)
        y0 = x sin(theta_u) + y cos(theta_u)

    Correction to the thesis: (3.36) prints this rotation with alpha = theta_l - theta_u
    instead of theta_u. (A.2) shows the frame rotates by theta_u, and only with theta_u
    is a constant-velocity equilibrium (constant x, y) a circular whirl in the fixed
    frame at the rotation speed (figure 5.5). The radius r = sqrt(x^2 + y^2) is the
    same either way.
    """
    x, y, theta_u = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, theta_u)))
    return _rotate(x, y, theta_u)


def _rotate(x: np.ndarray, y: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) turned by theta (arrays of one shape)."""
    c, s = np.cos(theta), np.sin(theta)
    return x * c - y * s, x * s + y * c


def co_rotating(x0, y0, theta_u) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`fixed_frame`: fixed (x0, y0) to co-rotating (x, y), m (A.2)."""
    x0, y0, theta_u = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (x0, y0, theta_u)))
    c, s = np.cos(theta_u), np.sin(theta_u)
    return x0 * c + y0 * s, -x0 * s + y0 * c


def brake_force(T_flb, r_brake: float = R_BRAKE) -> np.ndarray:
    """Force on the brake force sensor, F = T_flb / r_brake (N), sections 3.1, 4.3.1.

    ``T_flb`` is the brake part of the lower friction torque (N m, T_fl - T_fla with
    T_fla the bearing part (3.31)); the sensor sits at ``r_brake`` = 4.2 cm.
    """
    r = float(r_brake)
    if not np.isfinite(r) or r <= 0:
        raise ValueError(f"r_brake = {r_brake!r} m: must be finite and > 0")
    return np.asarray(T_flb, dtype=float) / r


@dataclass(frozen=True)
class SensorConfig:
    """Sensor resolution and noise (section 3.1).

    counts_upper, counts_lower: encoder counts per disc revolution.
    lvdt_noise_std: std of the white noise on each of x0, y0, m.
    brake_force_noise_std: std of the white noise on the brake force, N.
    seed: seed of the noise generator (same seed, same noise).
    r_brake: lever arm of the brake force sensor, m.
    """

    counts_upper: float = COUNTS_UPPER
    counts_lower: float = COUNTS_LOWER
    lvdt_noise_std: float = 2.0e-5
    brake_force_noise_std: float = 0.0
    seed: int = 0
    r_brake: float = R_BRAKE

    def __post_init__(self) -> None:
        for name in ("counts_upper", "counts_lower", "r_brake"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"SensorConfig.{name} = {value!r}: must be finite and > 0")
        for name in ("lvdt_noise_std", "brake_force_noise_std"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"SensorConfig.{name} = {value!r}: must be finite and >= 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ValueError(f"SensorConfig.seed = {self.seed!r}: must be an integer")
        if self.seed < 0:
            raise ValueError(f"SensorConfig.seed = {self.seed!r}: must be >= 0")

    @classmethod
    def from_parameters(cls, params: RigParameters) -> SensorConfig:
        """The sensor part of a :class:`drill_sim.model.parameters.RigParameters`."""
        return cls(counts_upper=params.encoder_counts_upper,
                   counts_lower=params.encoder_counts_lower,
                   lvdt_noise_std=params.lvdt_noise_std,
                   brake_force_noise_std=params.brake_force_noise_std,
                   seed=params.sensor_seed,
                   r_brake=params.r_brake)


@dataclass
class SensorReadings:
    """What the rig records for a batch of samples.

    t: time, s. theta_u, theta_l: quantised encoder angles, rad (counted from 0).
    x0, y0: noisy LVDT positions of the lower disc in the fixed frame, m (None for the
    torsional model, where the disc is laterally fixed). brake_force: force sensor, N.
    """

    t: np.ndarray
    theta_u: np.ndarray
    theta_l: np.ndarray
    x0: np.ndarray | None
    y0: np.ndarray | None
    brake_force: np.ndarray


class Sensors:
    """The sensor chain of section 3.1 with a persistent noise stream.

    The noise generator (``numpy.random.default_rng(seed)``) lives in the object, so
    consecutive :meth:`read` calls continue one noise sequence: reading 1000 samples
    and then 1000 more gives exactly the same readings as one read of 2000 samples.
    Each sample draws three standard normals (x0, y0, force) whether or not the LVDTs
    are in use or a std is zero, so the stream does not depend on the model.
    """

    def __init__(self, config: SensorConfig | None = None) -> None:
        self.config = config if config is not None else SensorConfig()
        self._rng = np.random.default_rng(self.config.seed)

    def reset(self) -> None:
        """Restart the noise stream from the configured seed."""
        self._rng = np.random.default_rng(self.config.seed)

    def reconfigure(self, config: SensorConfig) -> None:
        """Take new resolutions, noise levels and lever arm, continuing the noise stream:
        the readings after the change draw the same normals as they would have without
        it (a changed seed takes effect at the next :meth:`reset`)."""
        if not isinstance(config, SensorConfig):
            raise ValueError(f"config = {config!r}: must be a SensorConfig")
        self.config = config

    def read(self, t, theta_u, theta_l, brake_torque, x=None, y=None) -> SensorReadings:
        """Sensor readings for true samples of the motion.

        t: time, s; theta_u, theta_l: true disc angles, rad, with 0 where the encoders
        started counting; brake_torque: brake friction torque T_flb, N m; x, y: true
        lateral position of the lower disc in the frame co-rotating with the upper disc,
        m (both None for the torsional model). All arrays of one shape.
        """
        cfg = self.config
        t = np.asarray(t, dtype=float)
        if t.shape == (1,) and x is not None:
            try:
                return self._read_one(t, theta_u, theta_l, brake_torque, x, y)
            except (TypeError, ValueError):
                pass                          # not one number each: the checks below say
        if (x is None) != (y is None):
            raise ValueError(f"x and y must both be given or both be None, got x={x!r}, "
                             f"y={y!r}")
        names = _READ_NAMES if x is None else _READ_NAMES + ("x", "y")
        given = (theta_u, theta_l, brake_torque) if x is None else (
            theta_u, theta_l, brake_torque, x, y)
        arrays = [np.asarray(v, dtype=float) for v in given]
        for name, value in zip(names, arrays):
            if value.shape != t.shape:
                raise ValueError(f"{name} has shape {value.shape}, t has shape {t.shape}")
        noise = self._rng.standard_normal((t.size, 3))
        if x is not None:
            x0, y0 = _rotate(arrays[3], arrays[4], arrays[0])
            x0 = x0 + cfg.lvdt_noise_std * noise[:, 0].reshape(t.shape)
            y0 = y0 + cfg.lvdt_noise_std * noise[:, 1].reshape(t.shape)
        else:
            x0 = y0 = None
        force = (brake_force(arrays[2], cfg.r_brake)
                 + cfg.brake_force_noise_std * noise[:, 2].reshape(t.shape))
        return SensorReadings(t=t.copy(), theta_u=_quantize(arrays[0], cfg.counts_upper),
                              theta_l=_quantize(arrays[1], cfg.counts_lower),
                              x0=x0, y0=y0, brake_force=force)


    def _read_one(self, t, theta_u, theta_l, brake_torque, x, y) -> SensorReadings:
        """read() of one sample (a plant's tick), in float arithmetic: the same numbers
        (floor and the products are exact in both; the rotation is numpy's), the same
        noise draws, a fraction of the array passes' overhead."""
        cfg = self.config
        (tu,), (tl,), (tb,), (xs,), (ys,) = (np.asarray(v, dtype=float).tolist() for v in (
            theta_u, theta_l, brake_torque, x, y))
        n0, n1, n2 = self._rng.standard_normal(3).tolist()
        c, s = float(np.cos(tu)), float(np.sin(tu))
        x0 = (xs * c - ys * s) + cfg.lvdt_noise_std * n0
        y0 = (xs * s + ys * c) + cfg.lvdt_noise_std * n1
        force = tb / cfg.r_brake + cfg.brake_force_noise_std * n2
        step_u, step_l = TWO_PI / cfg.counts_upper, TWO_PI / cfg.counts_lower
        return SensorReadings(
            t=t.copy(), theta_u=np.array([math.floor(tu * cfg.counts_upper / TWO_PI) * step_u]),
            theta_l=np.array([math.floor(tl * cfg.counts_lower / TWO_PI) * step_l]),
            x0=np.array([x0]), y0=np.array([y0]), brake_force=np.array([force]))


_READ_NAMES = ("theta_u", "theta_l", "brake_torque")


__all__ = ["quantize_angle", "fixed_frame", "co_rotating", "brake_force", "SensorConfig",
           "SensorReadings", "Sensors", "COUNTS_UPPER", "COUNTS_LOWER", "GEAR_RATIO",
           "R_BRAKE", "VELOCITY_CUTOFF_RAD_S", "LVDT_CUTOFF_HZ"]
