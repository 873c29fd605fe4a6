"""The figures of a study's results: Pareto fronts and the designs along them, the
metrics per load case, the sensitivities of the optimum. Object API only, as
:mod:`halfcar_opt.output.plots`, whose helpers and styles they share."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from halfcar_opt.names import DESIGN_UNITS, design_names, metric_info
from halfcar_opt.output.drawing import figure
from halfcar_opt.output.plots import LIMIT, STATIC, STYLE, _limit_lines, metric_axis

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _one_legend(fig: Figure, axes: Sequence, below: float | None = None) -> None:
    """One legend below the panels for every entry of any of them (each once): outside
    the constrained layout's panels, or with ``below`` (fixed margins) its bottom edge at
    that fraction of the figure's height."""
    handles = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    where = ({"loc": "outside lower center"} if below is None else
             {"loc": "lower center", "bbox_to_anchor": (0.5, below)})
    fig.legend(list(handles.values()), list(handles), ncol=len(handles), fontsize=8, **where)


def _labels(names: Sequence[str], labels: Sequence[str] | None) -> list[str]:
    return list(labels) if labels is not None else [metric_axis(n) for n in names]


def aggregate_axis(name: str, aggregate: str) -> str:
    """Axis label of a metric's aggregate over load cases (dimensionless)."""
    how = "worst case" if aggregate == "worst_case" else "weighted mean"
    return f"{name}, {how} over load cases\n[relative to the vehicle's own]"


def pareto_pair(F_all: np.ndarray, F_front: np.ndarray, names: Sequence[str], i: int, j: int,
                baseline: np.ndarray, knee: int, title: str = "",
                labels: Sequence[str] | None = None) -> Figure:
    """One pair of objectives: the front (coloured by the third objective, if any), the
    solved points off the front, the vehicle's design and the knee. ``labels`` replace
    the metrics' axis labels (aggregates over load cases)."""
    axis = _labels(names, labels)
    fig = figure(figsize=(6.4, 5.0), layout="constrained")
    ax = fig.subplots()
    third = [k for k in range(len(names)) if k not in (i, j)]
    on = np.any(np.all(np.isclose(F_all[:, None, :], F_front[None, :, :], rtol=1e-9), axis=2),
                axis=1)
    if np.any(~on):
        ax.plot(F_all[~on, i], F_all[~on, j], "o", mfc="none", color="0.55", ms=6,
                label="solved, not on the front")
    if third:
        k = third[0]
        sc = ax.scatter(F_front[:, i], F_front[:, j], c=F_front[:, k], cmap="viridis", s=30,
                        zorder=3, label="Pareto front")
        fig.colorbar(sc, ax=ax, label=axis[k])
        note = (f"colour: {names[k]}; a point that looks beaten here is better in {names[k]}")
    else:
        order = np.argsort(F_front[:, i])
        ax.plot(F_front[order, i], F_front[order, j], "o-", color="C0", ms=5, lw=1,
                label="Pareto front")
        note = ""
    ax.plot(baseline[i], baseline[j], "s", color="k", ms=8, label="vehicle's own design")
    if knee >= 0:
        ax.plot(F_front[knee, i], F_front[knee, j], "*", color="C3", ms=16, zorder=4,
                label="knee (balanced design)")
    ax.set_xlabel(axis[i])
    ax.set_ylabel(axis[j])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Trade-off {names[i]} vs {names[j]}" + (f" ({title})" if title else "")
                 + (f"\n{note}" if note else ""), fontsize=9)
    return fig


def pareto_parallel(F_front: np.ndarray, names: Sequence[str], baseline: np.ndarray, knee: int,
                    title: str = "", labels: Sequence[str] | None = None) -> Figure:
    """Parallel coordinates of the front: each objective scaled to [0, 1] over the front
    (0 best), one line per design; the vehicle's design and the knee stand out."""
    fig = figure(figsize=(7, 4.6), layout="constrained")
    ax = fig.subplots()
    lo, hi = F_front.min(axis=0), F_front.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    x = np.arange(len(names))
    for n, f in enumerate((F_front - lo) / span):
        ax.plot(x, f, color="C0", alpha=0.45, lw=1, label="front points" if n == 0 else None)
    ax.plot(x, (baseline - lo) / span, "s-", color="k", lw=1.6, label="vehicle's own design")
    if knee >= 0:
        ax.plot(x, (F_front[knee] - lo) / span, "*-", color="C3", ms=12, lw=2,
                label="knee (balanced design)")
    axis = _labels(names, labels)
    ax.set_xticks(x, [f"{axis[k]}\n{lo[k]:.4g} .. {hi[k]:.4g}"
                      for k in range(len(names))], fontsize=8)
    ax.set_ylabel("scaled over the front: 0 best, 1 worst [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Pareto front, parallel coordinates" + (f" ({title})" if title else ""),
                 fontsize=10)
    return fig


def pareto_designs(X: np.ndarray, F: np.ndarray, name: str, knee: int,
                   bounds: dict[str, tuple[float, float]], title: str = "",
                   label: str | None = None, floors: dict[str, float] | None = None
                   ) -> Figure:
    """How each design variable moves along the front (against the first objective): the
    design box's bounds where they are in view, and ``floors`` (per spring, the stiffness
    below which a static-deflection limit is broken), which is what holds the springs."""
    names = design_names(X.shape[1])  # Kf, Kr, Cf, Cr (and Rf, Rr where free)
    rows = len(names) // 2  # a row per kind (springs, dampers, ratios): front, rear
    fig = figure(figsize=(8, 3.2 * rows), layout="constrained")
    axes = fig.subplots(rows, 2, sharex=True)
    order = np.argsort(F[:, 0])
    for k, (ax, n) in enumerate(zip(axes.ravel(), names, strict=True)):
        ax.plot(F[order, 0], X[order, k], "o-", ms=4, label="front designs")
        if knee >= 0:
            ax.plot(F[knee, 0], X[knee, k], "*", color="C3", ms=14, label="knee")
        # a variable held on a limit should read as constant, not as solver noise
        lo, hi = X[:, k].min(), X[:, k].max()
        pad = max(0.02 * abs(hi + lo) / 2, 0.05 * (hi - lo))
        ax.set_ylim(lo - pad, hi + pad)
        seen = [b for b in bounds[n] if lo - pad <= b <= hi + pad]  # off-scale: not drawn
        if seen:
            _limit_lines(ax, seen, "design bound", LIMIT)
        floor = (floors or {}).get(n)
        if floor is not None and lo - pad <= floor <= hi + pad:
            _limit_lines(ax, [floor], "static-deflection limit", STATIC)
        ax.set_ylabel(f"{n} [{DESIGN_UNITS[n]}]")
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    for ax in axes[-1]:
        ax.set_xlabel(label or metric_axis(name))
    _one_legend(fig, axes.ravel())  # one legend for the four panels
    fig.suptitle("Design along the front (per corner)" + (f"\n{title}" if title else ""),
                 fontsize=10)
    return fig


def scenario_bars(values: dict[str, dict[str, dict[str, float]]], names: Sequence[str],
                  limits: dict[str, dict[str, tuple[float | None, float | None]]],
                  title: str = "") -> Figure:
    """Each metric in each load case, at the baseline and at the optimum, in the
    metric's unit; each scenario's own limits drawn on its bars, and where another case
    limits a metric that this one does not, that limit dashed over its bars.

    ``values[design][scenario][metric]`` with ``design`` in ``baseline, optimum``;
    ``limits[scenario][metric] = (min, max)``.
    """
    scen = list(values["baseline"])
    # fixed margins (inches), not a layout engine: constrained layout was a third of this
    # figure's drawing; the labels it places are of known sizes (two title lines, one
    # panel title each, rotated case names, one legend row)
    lines = 1 + bool(title) + title.count("\n")
    w, h = 8.0, 2.1 * len(names) + 1.2
    top, bottom, gap = 0.25 + 0.19 * lines + 0.22, 0.9, 0.42
    fig = figure(figsize=(w, h))
    fig.subplots_adjust(left=0.95 / w, right=1 - 0.2 / w, top=1 - top / h, bottom=bottom / h,
                        hspace=gap / ((h - top - bottom - gap * (len(names) - 1))
                                      / len(names)))
    axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    x = np.arange(len(scen))
    for ax, n in zip(axes, names, strict=True):
        for off, design in ((-0.2, "baseline"), (0.2, "optimum")):
            ax.bar(x + off, [values[design][s][n] for s in scen], 0.38,
                   color=STYLE[design]["color"], label=design)
        others = {b for s in scen for b in limits.get(s, {}).get(n, (None, None))
                  if b is not None}
        for i, s in enumerate(scen):
            own = [b for b in limits.get(s, {}).get(n, (None, None)) if b is not None]
            for b in own:
                ax.hlines(b, i - 0.45, i + 0.45, label="limit of the case", **LIMIT)
            if not own:
                for b in others:
                    ax.hlines(b, i - 0.45, i + 0.45, label="another case's limit (none "
                              "here)", color="C3", ls="--", lw=0.9)
        ax.set_ylabel(f"{n} [{metric_info(n).unit}]")
        ax.set_title(metric_info(n).description, fontsize=8, loc="left")
        ax.grid(alpha=0.3, axis="y")
    axes[-1].set_xticks(x, scen, rotation=15, fontsize=8)
    _one_legend(fig, axes, below=0.08 / h)
    fig.suptitle("Metrics per load case, baseline vs optimum" + (f"\n{title}" if title else ""),
                 fontsize=10, y=1 - 0.1 / h, va="top")
    return fig


#: A sensitivity row is drawn if it moves some design variable by this fraction of its
#: value, or J by this fraction of J (smaller changes are no more than the solve's noise).
SHOWN = 1e-4


def sensitivity_bars(entries: Sequence[dict], design: dict[str, float], J: float,
                     title: str = "") -> Figure:
    """How far each number (and each active limit) moves the optimal design and ``J``:
    one panel per design variable and one for ``J``, one bar per number that moves
    anything (:data:`SHOWN`), for the change stated in its label (``per +100 kg``)."""
    names = design_names(design)
    rows = [e for e in entries
            if max(abs(e["design"][k]) / max(abs(design[k]), 1e-300) for k in names)
            >= SHOWN or abs(e["J"]) >= SHOWN * abs(J)]
    rows = rows or list(entries)
    fig = figure(figsize=(15, 1.7 + 0.24 * len(rows)), layout="constrained")
    axes = fig.subplots(1, len(names) + 1, sharey=True)
    y = np.arange(len(rows))
    labels = [f"{e['name']} {e['per_label']}" for e in rows]
    colours = ["C0" if e.get("metric") is None else "C1" for e in rows]
    panels = [(k, [e["design"][k] for e in rows], f"change of optimal {k}\n[{DESIGN_UNITS[k]}]")
              for k in names] + [("J", [e["J"] for e in rows], "change of J\n[-]")]
    for ax, (_, vals, xlabel) in zip(axes, panels, strict=True):
        ax.barh(y, vals, color=colours)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(alpha=0.3, axis="x")
    axes[0].set_yticks(y, labels, fontsize=7)
    axes[0].invert_yaxis()
    left = len(entries) - len(rows)
    if left:
        title += (f"\n({left} more numbers move nothing by {SHOWN:.0e} of its value; "
                  "sensitivity.csv lists all)")
    fig.suptitle("Sensitivity of the optimum (KKT system; blue: vehicle and road numbers, "
                 "orange: active limits)" + (f"\n{title}" if title else ""), fontsize=9)
    return fig
