"""Plots of a study folder (``drill-sim study-plot DIR``).

* one varied parameter, bifurcation points (``bifurcation``/``equilibria``) or
  ``quantity``: the voltage of each located point (B, C, D, E, ...) and of the markers
  against the parameter (how figures 4.10-4.15 compare their diagrams);
* a parameter against the voltage (``steady_state`` or ``quantity`` at several
  voltages): the region map (figure 5.15): the class at each (u, parameter) point, and
  where the rotating equilibrium is unstable;
* random samples: a histogram of each located point / quantity with its mean, 2.5 and
  97.5 percentiles (:func:`intervals`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drill_sim.io.plotting import _pyplot
from drill_sim.study import store
from drill_sim.study.checks import VOLTAGE

CLASS_COLOURS = {"stuck": "0.35", "stick_slip": "tab:red", "torsional_vibration": "tab:orange",
                 "whirl": "tab:purple", "steady_rotation": "tab:green",
                 "stable": "tab:green", "unstable": "tab:red", "none": "white"}


def _numeric(table, name) -> np.ndarray:
    return np.array([math.nan if v is None else v for v in table.column(name).to_pylist()],
                    float)


def result_columns(info: dict) -> list[str]:
    """The numeric result columns a histogram or trend plot shows."""
    if info["kind"] in ("bifurcation", "equilibria"):
        return [f"u_{lab}" for lab in info["labels"]] + list(info["markers"])
    if info["kind"] == "quantity":
        return list(info["markers"])
    return ["omega_l_mean", "amplitude"]


def intervals(folder: str | Path) -> list[tuple[str, int, float, float, float, float]]:
    """(column, n, mean, std, 2.5 %, 97.5 %) of each numeric result over the points
    that have it (a Monte-Carlo study's spread)."""
    info = store.about(folder)
    table = store.load(Path(folder))
    out = []
    for c in result_columns(info):
        x = _numeric(table, c)
        x = x[np.isfinite(x)]
        if x.size:
            lo, hi = np.percentile(x, [2.5, 97.5])
            out.append((c, int(x.size), float(x.mean()), float(x.std(ddof=1)) if x.size > 1
                        else 0.0, float(lo), float(hi)))
    return out


def _trend(ax, table, info, x_name) -> None:
    x = _numeric(table, x_name)
    order = np.argsort(x)
    labels = {f"u_{lab}" for lab in info.get("labels", [])}
    for c in result_columns(info):
        y = _numeric(table, c)
        if not np.isfinite(y).any():
            continue
        if c in labels:   # a located point: solid; a marker (u_Ep, u_g2, ...): dashed
            ax.plot(x[order], y[order], "-o", ms=4, label=c[2:])
        else:
            ax.plot(x[order], y[order], "--x", ms=4, lw=0.9, label=c)
    ax.set_xlabel(x_name)
    ax.set_ylabel("u [V]" if info["kind"] != "quantity" else "value")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)


def _region(ax, table, info, other) -> None:
    u, p = _numeric(table, VOLTAGE), _numeric(table, other)
    key = "class" if info["kind"] == "steady_state" else "equilibrium"
    cls = table.column(key).to_pylist()
    us, ps = np.unique(u), np.unique(p)
    du = 0.5 * (us[1] - us[0]) if us.size > 1 else 0.5
    dp = 0.5 * (ps[1] - ps[0]) if ps.size > 1 else 0.5
    seen = set()
    for ui, pi, ci in zip(u, p, cls, strict=True):
        colour = CLASS_COLOURS.get(ci or "", "black")
        ax.add_patch(_rect(ui - du, pi - dp, 2 * du, 2 * dp, colour,
                           None if ci in seen else (ci or "failed")))
        seen.add(ci)
    if info["kind"] == "steady_state":
        eq = np.array([e == "unstable" for e in table.column("equilibrium").to_pylist()])
        ax.scatter(u[eq], p[eq], marker=".", s=12, color="k",
                   label="equilibrium unstable")
    ax.set_xlim(us[0] - du, us[-1] + du)
    ax.set_ylim(ps[0] - dp, ps[-1] + dp)
    ax.set_xlabel("u [V]")
    ax.set_ylabel(other)
    ax.legend(fontsize=8, loc="upper right")


def _rect(x, y, w, h, colour, label):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, facecolor=colour, edgecolor="none", label=label)


def _histograms(fig, table, info) -> None:
    cols = [c for c in result_columns(info) if np.isfinite(_numeric(table, c)).any()]
    n = max(1, len(cols))
    for k, c in enumerate(cols):
        ax = fig.add_subplot((n + 1) // 2, 2 if n > 1 else 1, k + 1)
        x = _numeric(table, c)
        x = x[np.isfinite(x)]
        ax.hist(x, bins=max(5, min(30, x.size // 3)), color="0.6", edgecolor="k", lw=0.5)
        lo, hi = np.percentile(x, [2.5, 97.5])
        ax.axvline(x.mean(), color="k", lw=1.2, label=f"mean {x.mean():.7g}")
        for v in (lo, hi):
            ax.axvline(v, color="tab:red", ls="--", lw=1)
        ax.set_title(f"{c}: 95 % in [{lo:.7g}, {hi:.7g}] (n = {x.size})", fontsize=9)
        ax.legend(fontsize=7)


def plot_study(folder: str | Path, output: str | Path | None = None) -> list[Path]:
    """Write the study's plot (module doc) to ``output`` (default DIR/study.png)."""
    folder = Path(folder)
    info = store.about(folder)
    table = store.load(folder)
    if table.num_rows == 0:
        raise store.StoreError(f"{folder}: no points computed yet")
    path = Path(output) if output else folder / "study.png"
    plt = _pyplot()
    varied = [v for v in info["varied"] if v != "initial"]
    n_failed = sum(1 for e in table.column("error").to_pylist() if e)
    title = f"{info.get('name', folder.name)}: {table.num_rows} points" + \
        (f", {n_failed} failed" if n_failed else "")
    if info["mode"] == "samples":
        fig = plt.figure(figsize=(10, 7))
        _histograms(fig, table, info)
    elif VOLTAGE in varied and len(varied) == 2:
        fig, ax = plt.subplots(figsize=(8, 5.5))
        _region(ax, table, info, next(v for v in varied if v != VOLTAGE))
    else:
        fig, ax = plt.subplots(figsize=(8, 5.5))
        _trend(ax, table, info, varied[0])
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


__all__ = ["plot_study", "intervals", "result_columns"]
