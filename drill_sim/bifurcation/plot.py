"""Plots of bifurcation diagrams in the style of figures 4.9, 4.17, 5.6/5.7, 5.13, 5.15.

:func:`plot_diagram` draws max and min omega_l of every branch against the parameter
(an equilibrium has max = min), r likewise for the full model, and the period of the
periodic branches (figure 4.17(b)); stable solid, unstable dashed; bifurcation points
marked and labelled (B, C, D, E, ... as in figure 4.9). Optional overlays: parameter
variants (figures 4.10-4.14, 5.13) in other colours, experimental points (figure
4.17/5.21: 'o' the mean maxima and minima of limit cycles, 'x' the mean of equilibria),
and a two-parameter stability map (figure 5.15) as an extra panel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drill_sim.continuation.bifurcation_types import marker_of
from drill_sim.io.plotting import _pyplot

VARIANT_COLORS = ("0.55", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:cyan")


def _get(row, key):
    """A field of an experiment row: a dict (CSV layout, 'class') or an object ('cls')."""
    if isinstance(row, dict):
        if key == "class":
            return row.get("class", row.get("cls"))
        return row.get(key, np.nan)
    if key == "class":
        return getattr(row, "cls", getattr(row, "class", None))
    return getattr(row, key, np.nan)


def _styled(ax, x, y, stable, color, lw=1.4, label=None):
    stable = np.asarray(stable, bool)
    # each point's style is that of the segment it starts, so the line stays unbroken
    for mask, ls in ((stable, "-"), (~stable, "--")):
        ext = mask | np.concatenate([[False], mask[:-1]])
        ax.plot(x, np.where(ext, y, np.nan), color=color, ls=ls, lw=lw,
                label=label if ls == "-" or not stable.any() else None)
        label = None if ls == "-" and stable.any() else label


def _draw(diagram, axes, color, lateral, label_points=True, name=None):
    ax_w, ax_r, ax_T = axes
    first = True
    for b in diagram.branches:
        if not b.points:
            continue
        p = b.array("p")
        st = np.array([pt.stable for pt in b.points])
        lab = name if first else None
        first = False
        lw = 1.6 if b.kind == "equilibrium" else 1.2
        keys = ("omega_l_max", "omega_l_min") if b.kind == "periodic" else ("omega_l_max",)
        for k in keys:
            _styled(ax_w, p, b.array(k), st, color, lw, lab)
            lab = None
        if ax_r is not None:
            for k in (("r_max", "r_min") if b.kind == "periodic" else ("r_max",)):
                _styled(ax_r, p, b.array(k), st, color, lw)
        if b.kind == "periodic" and ax_T is not None:
            _styled(ax_T, p, b.array("period"), st, color, lw)
    if not label_points:
        return
    for bf in diagram.bifurcations:
        y, r = _point_y(diagram, bf)
        mk, c = marker_of(bf.type)          # as its type registers it
        ax_w.plot([bf.p], [y], mk, color=c, ms=5, mfc="none", mew=1.4)
        if bf.label:
            ax_w.annotate(bf.label, (bf.p, y), xytext=(3, 4), textcoords="offset points",
                          fontsize=8, color=c)
        if ax_r is not None and r is not None:
            ax_r.plot([bf.p], [r], mk, color=c, ms=5, mfc="none", mew=1.4)


def _point_y(diagram, bf):
    """Where to draw a bifurcation point: on its branch at the nearest parameter value."""
    if bf.branch is not None and 0 <= bf.branch < len(diagram.branches):
        b = diagram.branches[bf.branch]
        if b.points:
            p = b.array("p")
            i = int(np.argmin(np.abs(p - bf.p)))
            return b.points[i].omega_l_max, b.points[i].r_max
    w = bf.data.get("omega_eq")
    if w is not None:
        return w, None
    return 0.0, None


def plot_diagram(diagram, path: str | Path, experiment_rows=None, variants=None,
                 stability=None, title: str | None = None) -> None:
    """Write the bifurcation diagram of ``diagram`` (a :class:`.diagram.Diagram`)
    to ``path`` (PNG).

    ``experiment_rows``: measured steps, objects or dicts with voltage, class
    ("stuck"|"equilibrium"|"limit_cycle"), omega_l_mean, omega_l_max_mean,
    omega_l_min_mean, period and optionally r_mean, r_max_mean, r_min_mean (the rows of
    :mod:`drill_sim.experiment.sweep`), drawn as 'o' (limit cycles) and 'x' (equilibria).
    ``variants``: list of (name, Diagram) overlaid in other colours (figures 4.10-4.14,
    5.13). ``stability``: a :class:`drill_sim.bifurcation.stability_map.StabilityMap` (figure 5.15),
    drawn as an extra panel.
    """
    plt = _pyplot()
    lateral = diagram.model == "full" and any(
        pt.r_max > 0 for b in diagram.branches for pt in b.points)
    has_periodic = any(b.kind == "periodic" for b in diagram.branches) or any(
        b.kind == "periodic" for _, d in (variants or []) for b in d.branches) or bool(
        experiment_rows)
    rows = ["w"] + (["r"] if lateral else []) + (["T"] if has_periodic else [])
    ratios = [2.2] + ([1.5] if lateral else []) + ([1.0] if has_periodic else [])
    if stability is not None:
        rows.append("map")
        ratios.append(1.6)
    fig, axs = plt.subplots(len(rows), 1, figsize=(8, 2.4 * sum(ratios) + 0.6),
                            gridspec_kw={"height_ratios": ratios}, squeeze=False)
    ax = dict(zip(rows, axs[:, 0], strict=True))
    axes = (ax["w"], ax.get("r"), ax.get("T"))
    unit = "V" if diagram.parameter == "u" else ""
    for i, (name, d) in enumerate(variants or []):
        _draw(d, axes, VARIANT_COLORS[(i + 1) % len(VARIANT_COLORS)], lateral,
              label_points=True, name=name)
    _draw(diagram, axes, "k", lateral, name="nominal" if variants else None)
    if experiment_rows:
        _experiment(ax, experiment_rows, lateral)
    ax["w"].set_ylabel(r"$\omega_l$ [rad/s]")
    if lateral:
        ax["r"].set_ylabel("r [m]")
    if has_periodic:
        ax["T"].set_ylabel("period [s]")
    for k in rows:
        if k != "map":
            ax[k].set_xlim(*diagram.p_range)
            ax[k].grid(alpha=0.3)
    xlab = f"{diagram.parameter} [{unit}]" if unit else diagram.parameter
    ax[rows[-2] if stability is not None else rows[-1]].set_xlabel(xlab)
    if variants or experiment_rows:
        ax["w"].legend(fontsize=7, loc="best")
    if stability is not None:
        _map(ax["map"], stability)
    _zoom(ax["w"], diagram, lateral)
    head = title or (f"{diagram.model} model: bifurcation diagram over {diagram.parameter}"
                     + (f" at u = {diagram.u:g} V" if diagram.u is not None else ""))
    fig.suptitle(head, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _zoom(ax, diagram, lateral):
    """An inset on the tightest cluster of labelled points (figures 4.9(b), 5.7: D and B
    are 2.5e-4 V apart), if two of them are closer than 2 % of the range."""
    pts = sorted(b.p for b in diagram.bifurcations if b.label)
    span = diagram.p_range[1] - diagram.p_range[0]
    pairs = [(q1, q2) for q1, q2 in zip(pts[:-1], pts[1:], strict=True) if q2 - q1 < 0.02 * span]
    if not pairs:
        return
    lo, hi = min(pairs, key=lambda q: q[1] - q[0])
    pad = max(1.5 * (hi - lo), 1e-5 * span)
    x0, x1 = lo - pad, hi + pad
    ins = ax.inset_axes([0.06, 0.55, 0.36, 0.4])
    _draw(_Window(diagram, x0, x1), (ins, None, None), "k", lateral)
    ys = [pt.omega_l_max for b in diagram.branches for pt in b.points if x0 <= pt.p <= x1]
    ys += [pt.omega_l_min for b in diagram.branches for pt in b.points if x0 <= pt.p <= x1]
    if ys:
        y0, y1 = min(ys), max(ys)
        ins.set_ylim(y0 - 0.1 * (y1 - y0 + 1e-3), y1 + 0.1 * (y1 - y0 + 1e-3))
    ins.set_xlim(x0, x1)
    ins.tick_params(labelsize=6)
    ins.ticklabel_format(useOffset=False, style="plain", axis="x")
    ins.grid(alpha=0.3)


class _Window:
    """The part of a diagram inside x0 <= p <= x1 (for the inset)."""

    def __init__(self, diagram, x0, x1):
        from drill_sim.continuation.results import Branch

        self.branches = []
        for b in diagram.branches:
            keep = [pt for pt in b.points if x0 <= pt.p <= x1]
            self.branches.append(Branch(b.kind, b.parameter, keep, label=b.label))
        self.bifurcations = [bf for bf in diagram.bifurcations if x0 <= bf.p <= x1]


def _experiment(ax, rows, lateral):
    lc = [r for r in rows if _get(r, "class") == "limit_cycle"]
    eq = [r for r in rows if _get(r, "class") in ("equilibrium", "stuck")]
    v = np.array([_get(r, "voltage") for r in lc], float)
    if lc:
        ax["w"].plot(v, [_get(r, "omega_l_max_mean") for r in lc], "o", color="tab:red",
                     ms=4, mfc="none", label="experiment: limit cycle")
        ax["w"].plot(v, [_get(r, "omega_l_min_mean") for r in lc], "o", color="tab:red",
                     ms=4, mfc="none")
        if "T" in ax:
            ax["T"].plot(v, [_get(r, "period") for r in lc], "o", color="tab:red", ms=4,
                         mfc="none")
        if lateral and "r" in ax:
            ax["r"].plot(v, [_get(r, "r_max_mean") for r in lc], "o", color="tab:red",
                         ms=4, mfc="none")
            ax["r"].plot(v, [_get(r, "r_min_mean") for r in lc], "o", color="tab:red",
                         ms=4, mfc="none")
    if eq:
        ve = [_get(r, "voltage") for r in eq]
        ax["w"].plot(ve, [_get(r, "omega_l_mean") for r in eq], "x", color="tab:blue",
                     ms=5, label="experiment: equilibrium")
        if lateral and "r" in ax:
            ax["r"].plot(ve, [_get(r, "r_mean") for r in eq], "x", color="tab:blue", ms=5)


def _map(ax, smap):
    """Figure 5.15: the unstable region (grey) and the Hopf points bounding it."""
    U, V = np.meshgrid(smap.u, smap.values)
    ax.contourf(U, V, smap.unstable.astype(float), levels=[0.5, 1.5], colors=["0.8"])
    if smap.hopf:
        h = np.array([(v, u) for v, u, _ in smap.hopf])
        sub = np.array([s == "subcritical" for _, _, s in smap.hopf])
        ax.plot(h[sub, 1], h[sub, 0], ".", color="tab:red", ms=4, label="Hopf, subcritical")
        ax.plot(h[~sub, 1], h[~sub, 0], ".", color="tab:blue", ms=4,
                label="Hopf, supercritical")
    if smap.folds:
        f = np.array(smap.folds)
        ax.plot(f[:, 1], f[:, 0], "+", color="tab:purple", ms=4, label="fold")
    ax.set_xlabel("u [V]")
    ax.set_ylabel(smap.name)
    ax.set_xlim(smap.u[0], smap.u[-1])
    ax.set_title("equilibria unstable in the grey region (figure 5.15)", fontsize=8)
    ax.legend(fontsize=7, loc="best")
