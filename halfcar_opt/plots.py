"""Every figure of the package. Agg backend; each function returns its figure.

Figures take the time-series columns of :meth:`halfcar_opt.study.Study.timeseries`
(``{name: (unit, values)}``) or plain arrays, never solver objects, so they can also be
redrawn from a bundle's CSV files. Library code never calls ``plt.show()``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

Columns = dict[str, tuple[str, np.ndarray]]
STYLE = {"baseline": {"color": "0.45", "lw": 1.2}, "optimum": {"color": "C3", "lw": 1.4}}


def save(fig: Figure, path: Path) -> Path:
    """Save a figure as PNG (120 dpi) and close it."""
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _panel(ax, runs: dict[str, Columns], name: str, label: str, scale: float = 1.0,
           unit: str | None = None) -> None:
    for run, cols in runs.items():
        style = STYLE.get(run, {})
        ax.plot(cols["t"][1], cols[name][1] * scale, label=run if len(runs) > 1 else None,
                **style)
    ax.set_ylabel(f"{label} [{unit or next(iter(runs.values()))[name][0]}]")
    ax.grid(alpha=0.3)
    if len(runs) > 1:
        ax.legend(loc="upper left", fontsize=8)


def _figure(runs: dict[str, Columns], panels: Sequence[tuple], title: str) -> Figure:
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.4 * len(panels) + 0.6),
                             sharex=True, layout="constrained")
    for ax, panel in zip(np.atleast_1d(axes), panels, strict=True):
        _panel(ax, runs, *panel)
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def inputs(cols: Columns) -> Figure:
    """Road height under each wheel and the pitch moment (paper Figs. 4-5)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.4), sharex=True, layout="constrained")
    t = cols["t"][1]
    a1.plot(t, cols["h_f"][1] * 1e3, label="front wheel")
    a1.plot(t, cols["h_r"][1] * 1e3, "--", label="rear wheel")
    a1.set_ylabel("road height [mm]")
    a1.legend(fontsize=8)
    a2.plot(t, cols["M"][1], color="C2")
    a2.set_ylabel("pitch moment [N m]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle("Inputs: road profile and pitch moment")
    return fig


def wheel_forces(runs: dict[str, Columns]) -> Figure:
    """Dynamic wheel reaction forces, front and rear (paper Figs. 7-8)."""
    return _figure(runs, [("T_f", "front wheel force", 1e-3, "kN"),
                          ("T_r", "rear wheel force", 1e-3, "kN")],
                   "Dynamic wheel reaction force (road on wheel, from static)")


def body_rates(runs: dict[str, Columns]) -> Figure:
    """Bounce rate and pitch rate of the body (paper Figs. 10-11)."""
    return _figure(runs, [("zd", "bounce rate"), ("thetad", "pitch rate")],
                   "Body bounce rate and pitch rate (pitch positive nose down)")


def deflections(runs: dict[str, Columns], limit: float | None = None) -> Figure:
    """Suspension deflection at each axle, with the deflection limit if any."""
    fig = _figure(runs, [("d_f", "front deflection", 1e3, "mm"),
                         ("d_r", "rear deflection", 1e3, "mm")],
                  "Suspension deflection (wheel minus body point, + = compression)")
    if limit is not None:
        for ax in fig.axes:
            for s in (1, -1):
                ax.axhline(s * limit * 1e3, color="k", ls=":", lw=0.8)
    return fig


def body_acceleration(runs: dict[str, Columns]) -> Figure:
    """Body heave and pitch acceleration."""
    return _figure(runs, [("zdd", "heave acceleration"), ("thetadd", "pitch acceleration")],
                   "Body accelerations")


def zoom(fig: Figure, t0: float, t1: float) -> Figure:
    """Limit every axis of a time-history figure to ``[t0, t1]`` s."""
    for ax in fig.axes:
        ax.set_xlim(t0, t1)
        ax.relim(visible_only=True)
    return fig


def convergence(history: dict[str, Sequence[float]]) -> Figure:
    """Objective and constraint violation per IPOPT iteration."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
    it = np.arange(len(history["obj"]))
    a1.plot(it, history["obj"], "o-", ms=3)
    a1.set_ylabel("objective J")
    a2.semilogy(it, np.maximum(history["inf_pr"], 1e-16), "o-", ms=3, label="primal inf.")
    a2.semilogy(it, np.maximum(history["inf_du"], 1e-16), "s-", ms=3, label="dual inf.")
    a2.set_ylabel("infeasibility")
    a2.set_xlabel("IPOPT iteration")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.suptitle("IPOPT convergence")
    return fig


def _label(name: str, units: dict[str, str]) -> str:
    return f"{name} [{units.get(name, '-')}]"


def pareto_pair(F_all: np.ndarray, F_front: np.ndarray, names: Sequence[str], i: int, j: int,
                baseline: np.ndarray, knee: int, units: dict[str, str]) -> Figure:
    """One pair of objectives: every solved point, the front, the baseline and the knee."""
    fig, ax = plt.subplots(figsize=(6, 4.6), layout="constrained")
    ax.plot(F_all[:, i], F_all[:, j], "o", color="0.75", ms=4, label="solved points")
    order = np.argsort(F_front[:, i])
    ax.plot(F_front[order, i], F_front[order, j], "o-" if F_front.shape[1] == 2 else "o",
            color="C0", ms=5, lw=1, label="Pareto front")
    ax.plot(baseline[i], baseline[j], "s", color="k", ms=8, label="vehicle's design")
    if knee >= 0:
        ax.plot(F_front[knee, i], F_front[knee, j], "*", color="C3", ms=16, label="knee")
    ax.set_xlabel(_label(names[i], units))
    ax.set_ylabel(_label(names[j], units))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Trade-off: {names[i]} vs {names[j]}")
    return fig


def pareto_3d(F_front: np.ndarray, names: Sequence[str], baseline: np.ndarray, knee: int,
              units: dict[str, str]) -> Figure:
    """A 3-D view of a three-objective front, coloured by the third objective."""
    fig = plt.figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    sc = ax.scatter(*F_front.T, c=F_front[:, 2], cmap="viridis", s=30, label="Pareto front")
    ax.scatter(*baseline, color="k", marker="s", s=60, label="vehicle's design")
    if knee >= 0:
        ax.scatter(*F_front[knee], color="C3", marker="*", s=250, label="knee")
    for setter, n in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), names, strict=True):
        setter(_label(n, units))
    fig.colorbar(sc, ax=ax, shrink=0.6, label=_label(names[2], units))
    ax.legend(fontsize=8)
    ax.set_title("Pareto front")
    return fig


def pareto_designs(X: np.ndarray, F: np.ndarray, name: str, knee: int,
                   units: dict[str, str]) -> Figure:
    """How each design variable moves along the front (against the first objective)."""
    labels = (("Kf", "N/m"), ("Kr", "N/m"), ("Cf", "N s/m"), ("Cr", "N s/m"))
    fig, axes = plt.subplots(2, 2, figsize=(8, 6), sharex=True, layout="constrained")
    order = np.argsort(F[:, 0])
    for k, (ax, (n, u)) in enumerate(zip(axes.ravel(), labels, strict=True)):
        ax.plot(F[order, 0], X[order, k], "o-", ms=4)
        if knee >= 0:
            ax.plot(F[knee, 0], X[knee, k], "*", color="C3", ms=14)
        ax.set_ylabel(f"{n} [{u}]")
        ax.grid(alpha=0.3)
        # a variable held on a limit should read as constant, not as solver noise
        lo, hi = X[:, k].min(), X[:, k].max()
        pad = max(0.02 * abs(hi + lo) / 2, 0.05 * (hi - lo))
        ax.set_ylim(lo - pad, hi + pad)
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    for ax in axes[-1]:
        ax.set_xlabel(_label(name, units))
    fig.suptitle("Design along the front (per corner; * knee)")
    return fig
