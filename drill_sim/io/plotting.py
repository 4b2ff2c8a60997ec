"""Time-series plots in the style of the thesis (figures 4.16, 5.20, 5.5/5.8).

matplotlib is imported lazily with the Agg backend so the core stays usable
on a machine without a display.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_time_series(cols: dict[str, np.ndarray], path: str | Path, title: str = "") -> None:
    """omega_l and omega_u against t, the brake force and the voltage, plus r and the
    lateral orbit (fixed and co-rotating frame, figures 5.5, 5.8) for the full model."""
    plt = _pyplot()
    lateral = "r" in cols
    nrows = 3 if lateral else 2
    fig = plt.figure(figsize=(9, 2.6 * nrows + (2.8 if lateral else 0)))
    grid = fig.add_gridspec(nrows + (1 if lateral else 0), 2 if lateral else 1)
    t = cols["t"]
    ax = fig.add_subplot(grid[0, :])
    ax.plot(t, cols["omega_l"], color="k", lw=0.9, label=r"$\omega_l$")
    ax.plot(t, cols["omega_u"], color="0.55", lw=0.9, ls="--", label=r"$\omega_u$")
    ax.set_ylabel("angular velocity [rad/s]")
    ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    ax2 = fig.add_subplot(grid[1, :], sharex=ax)
    ax2.plot(t, cols["brake_force"], color="k", lw=0.8)
    ax2.set_ylabel("brake force [N]")
    ax2u = ax2.twinx()
    ax2u.plot(t, cols["u"], color="0.55", lw=0.9, ls="--")
    ax2u.set_ylabel("u [V] (dashed)", color="0.4")
    if lateral:
        ax3 = fig.add_subplot(grid[2, :], sharex=ax)
        ax3.plot(t, cols["r"] * 1e3, color="k", lw=0.8)
        ax3.set_ylabel("r [mm]")
        ax3.set_xlabel("t [s]")
        tail = t >= t[0] + 0.5 * (t[-1] - t[0])
        for k, (xa, ya, name) in enumerate((("x0", "y0", "fixed frame"),
                                            ("x", "y", "co-rotating frame"))):
            axo = fig.add_subplot(grid[3, k])
            axo.plot(cols[xa][tail] * 1e3, cols[ya][tail] * 1e3, color="k", lw=0.5)
            axo.set_aspect("equal", adjustable="datalim")
            axo.set_xlabel(f"{xa} [mm]")
            axo.set_ylabel(f"{ya} [mm]")
            axo.set_title(f"{name}, second half", fontsize=9)
    else:
        ax2.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
