"""Plots of the closed-loop analysis (:mod:`drill_sim.control.analysis`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drill_sim.control.analysis import MAP_CLASSES, LoopMap, LoopScan

_MAP_COLOURS = {"stable": "#9ecae1", "both": "#fdd0a2", "stick_slip": "#fc9272",
                "unstable": "#bcbddc"}


def _figure(rows: int):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt, plt.subplots(rows, 1, figsize=(7, 2.6 * rows + 0.6), sharex=True,
                             squeeze=False)


def plot_scan(scan: LoopScan, path: str | Path, voltage_limit: float | None = None) -> None:
    """Three panels over the scanned tunable: omega_l of the equilibrium (solid where
    stable, dashed where not) with the simulated runs' omega_l range over their last
    window (blue: stick-slip suppressed, red: not) and the Hopf points; the critical
    real part; the voltage the equilibrium needs against the limit."""
    plt, (fig, axes) = _figure(3)
    ax_w, ax_re, ax_u = axes[:, 0]
    v = scan.values
    for stable, style in ((True, "-"), (False, "--")):
        w = np.where(scan.stable == stable, scan.omega, np.nan)
        ax_w.plot(v, w, style, color="k", lw=1.4,
                  label=f"equilibrium, {'stable' if stable else 'unstable'}")
    for value, a in scan.runs:
        c = "tab:blue" if a.suppressed else "tab:red"
        ax_w.plot([value, value], [a.omega_min, a.omega_max], "-", color=c, lw=2.5,
                  alpha=0.7)
        ax_w.plot([value], [a.omega_mean], "o", color=c, ms=3)
    if scan.runs:
        ax_w.plot([], [], "-", color="tab:blue", lw=2.5, label="run from rest: suppressed")
        ax_w.plot([], [], "-", color="tab:red", lw=2.5, label="run from rest: stick-slip")
    for h in scan.hopf:
        ax_w.plot([h.value], [h.omega], "s", color="tab:purple", ms=5)
        ax_re.axvline(h.value, color="tab:purple", lw=0.8, ls=":")
    ax_w.set_ylabel("omega_l [rad/s]")
    ax_w.legend(fontsize=7, loc="best")
    ax_w.set_title(f"{scan.law}: closed-loop equilibria and runs from rest", fontsize=9)
    ax_re.plot(v, scan.max_real, color="tab:green", lw=1.2)
    ax_re.axhline(0.0, color="0.5", lw=0.8)
    ax_re.set_ylabel("max Re(eig) [1/s]")
    ax_u.plot(v, scan.voltage, color="tab:orange", lw=1.2)
    if voltage_limit is not None:
        ax_u.axhline(voltage_limit, color="tab:red", lw=0.8, ls="--", label="voltage_limit")
        ax_u.legend(fontsize=7)
    ax_u.set_ylabel("u_eq [V]")
    ax_u.set_xlabel(scan.parameter)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_map(lmap: LoopMap, path: str | Path) -> None:
    """The two-parameter map (figure 5.15's layout): the classes of
    :data:`~drill_sim.control.analysis.MAP_CLASSES` where simulated, else the
    equilibrium's stability (stable light, unstable grey)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    X, Y = np.meshgrid(lmap.x, lmap.y)
    if (lmap.classes != "").any():
        code = np.vectorize(lambda c: MAP_CLASSES.index(c) if c in MAP_CLASSES else -1)(
            lmap.classes)
        cmap = ListedColormap([_MAP_COLOURS[c] for c in MAP_CLASSES])
        ax.pcolormesh(X, Y, np.ma.masked_less(code, 0), cmap=cmap, vmin=-0.5,
                      vmax=len(MAP_CLASSES) - 0.5, shading="nearest")
        for c in MAP_CLASSES:
            ax.plot([], [], "s", color=_MAP_COLOURS[c], ms=9, label=c.replace("_", "-"))
    else:
        ax.pcolormesh(X, Y, lmap.stable.astype(float), cmap=ListedColormap(["0.75", "white"]),
                      vmin=0, vmax=1, shading="nearest")
        ax.plot([], [], "s", color="0.75", ms=9, label="equilibrium unstable")
    if lmap.stable.any() and not lmap.stable.all() and min(lmap.stable.shape) > 1:
        ax.contour(X, Y, lmap.stable.astype(float), levels=[0.5], colors="k",
                   linewidths=1.0)
        ax.plot([], [], "-", color="k", label="Hopf curve (stability boundary)")
    ax.set_xlabel(lmap.x_name)
    ax.set_ylabel(lmap.y_name)
    ax.set_title(f"{lmap.law}: closed-loop stability map", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


__all__ = ["plot_map", "plot_scan"]
