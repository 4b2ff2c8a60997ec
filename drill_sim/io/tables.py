"""Tables of a run: the true state or what the rig's sensors read, as CSV columns.

Column names and units (s, V, rad, rad/s, m, N m, N) are the CSV contract of
``drill-sim simulate``: ``t, u, theta_u, theta_l, omega_u, omega_l, alpha``,
for the full model ``x, y`` (co-rotating) ``x0, y0`` (fixed frame, what the
LVDTs see) and ``r``, then ``T_fu, T_fl, brake_force`` and the stick flags.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np

from drill_sim.measure.sensors import SensorConfig, Sensors, brake_force, co_rotating, fixed_frame
from drill_sim.simulate.simulator import Trajectory


def truth_table(tr: Trajectory, has_lateral: bool, r_brake: float) -> dict[str, np.ndarray]:
    """The true state and derived quantities of a sampled run."""
    cols = {
        "t": tr.t, "u": tr.u, "theta_u": tr["theta_u"], "theta_l": tr.theta_l,
        "omega_u": tr["omega_u"], "omega_l": tr["omega_l"], "alpha": tr["alpha"],
    }
    if has_lateral:
        x, y = tr["x"], tr["y"]
        x0, y0 = fixed_frame(x, y, tr["theta_u"])
        cols.update(x=x, y=y, x0=x0, y0=y0, r=np.hypot(x, y))
    cols.update(T_fu=tr.T_fu, T_fl=tr.T_fl, brake_force=brake_force(tr.T_flb, r_brake),
                stick_upper=tr.stick_upper.astype(int), stick_lower=tr.stick_lower.astype(int))
    if has_lateral:
        cols["lateral_fixed"] = tr.lateral_fixed.astype(int)
    return cols


def sensor_table(tr: Trajectory, has_lateral: bool, config: SensorConfig) -> dict[str, np.ndarray]:
    """What the rig's sensors read (section 3.1), plus the truth as ``*_true``.

    Angles are the quantised encoder readings; speeds are the rig's estimate
    (numerical differentiation, then the causal 200 rad/s low-pass); x0, y0
    are the noisy LVDTs, x, y and r are computed from them and the measured
    theta_u; brake_force is the force sensor.
    """
    from drill_sim.measure.signals import (
        velocity_from_angle,  # scipy.signal: only when sensors are asked
    )

    truth = truth_table(tr, has_lateral, config.r_brake)
    read = Sensors(config).read(tr.t, truth["theta_u"], truth["theta_l"], tr.T_flb,
                                truth.get("x"), truth.get("y"))
    cols = {"t": tr.t, "u": tr.u, "theta_u": read.theta_u, "theta_l": read.theta_l}
    if tr.t.size >= 2:
        cols["omega_u"] = velocity_from_angle(tr.t, read.theta_u)
        cols["omega_l"] = velocity_from_angle(tr.t, read.theta_l)
    else:
        cols["omega_u"] = cols["omega_l"] = np.zeros(tr.t.size)
    cols["alpha"] = read.theta_l - read.theta_u
    if has_lateral:
        x, y = co_rotating(read.x0, read.y0, read.theta_u)
        cols.update(x=x, y=y, x0=read.x0, y0=read.y0, r=np.hypot(read.x0, read.y0))
    cols["brake_force"] = read.brake_force
    cols["stick_upper"] = truth["stick_upper"]
    cols["stick_lower"] = truth["stick_lower"]
    for name, values in truth.items():
        if name not in ("t", "u", "stick_upper", "stick_lower", "lateral_fixed"):
            cols[f"{name}_true"] = values
    if has_lateral:
        cols["lateral_fixed"] = truth["lateral_fixed"]
    return cols


_INT_COLUMNS = {"stick_upper", "stick_lower", "lateral_fixed"}
_CSV_BLOCK_ROWS = 10_000


def write_csv(path: str | Path, cols: dict[str, np.ndarray]) -> None:
    """Write columns with a header row; floats with 12 significant digits."""
    path = Path(path)
    names = list(cols)
    data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
    line = ",".join("%d" if n in _INT_COLUMNS else "%.12g" for n in names) + "\n"
    with path.open("w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        # what np.savetxt writes, formatted a block of rows per % (savetxt formats row by
        # row: 1.0 s against 0.6 s for 10^5 rows of 12 columns)
        for start in range(0, data.shape[0], _CSV_BLOCK_ROWS):
            block = data[start:start + _CSV_BLOCK_ROWS]
            fh.write((line * block.shape[0]) % tuple(block.ravel().tolist()))


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a table written by :func:`write_csv` (or any numeric CSV with a header)."""
    path = Path(path)
    with path.open(newline="") as fh:
        header = next(csv.reader(fh))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "input contained no data": header only
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = data.reshape(0, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}
