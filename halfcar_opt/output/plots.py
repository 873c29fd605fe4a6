"""The time-series figures; each returns a :class:`matplotlib.figure.Figure` (drawn into
files by :mod:`halfcar_opt.output.drawing`).

Figures are built on matplotlib's object API (``Figure``, no ``pyplot``): no backend is
selected and no global state is touched, so importing this module changes nothing for
its importer (it does not even import matplotlib: :func:`~halfcar_opt.output.drawing.
figure` does, at the first figure), and figures can be drawn from threads. They take
the time-series columns of a run (:attr:`halfcar_opt.study.results.Simulation.columns`,
``{name: (unit, values)}``) or plain arrays, never solver objects, so they can be redrawn
from a bundle's CSV files. The figures of a study's results (fronts, load cases,
sensitivities) are in :mod:`halfcar_opt.output.result_plots`.

Every figure says what it shows without the code: names with units, limits and static
levels drawn and in the legend, and a title naming the study and the design.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from halfcar_opt.names import DESIGN_UNITS, design_names, is_metric, metric_info
from halfcar_opt.output.drawing import figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Columns = dict[str, tuple[str, np.ndarray]]
STYLE = {"baseline": {"color": "0.45", "lw": 1.2}, "optimum": {"color": "C3", "lw": 1.4}}
LIMIT = {"color": "k", "ls": ":", "lw": 1.0}
STATIC = {"color": "C2", "ls": "--", "lw": 1.0}
LIFTOFF = {"color": "C4", "ls": "-.", "lw": 1.0}
STOP = {"color": "C1", "ls": "--", "lw": 1.0}


def zoomed(fn: Callable[..., Figure], t0: float, t1: float, *args) -> Figure:
    """``fn(*args)`` limited to the time window ``[t0, t1]`` s (:func:`zoom`)."""
    return zoom(fn(*args), t0, t1)


def design_label(design: dict[str, float]) -> str:
    """``Kf 36400 N/m, Kr 27300 N/m, Cf 3250 N s/m, Cr 2600 N s/m`` (per corner)."""
    return ", ".join(f"{k} {design[k]:.5g}" + (f" {DESIGN_UNITS[k]}" if DESIGN_UNITS[k] != "-"
                     else "") for k in design_names(design))


def metric_axis(name: str) -> str:
    """Axis label of a metric: description, name and unit."""
    return metric_info(name).axis(name) if is_metric(name) else name


def _figure(rows: int, title: str, subtitle: str = "", height: float = 2.4) -> tuple:
    # fixed margins (inches), not a layout engine: the time histories all share one
    # shape, and constrained layout would double the cost of every figure
    text = title + (f"\n{subtitle}" if subtitle else "")
    top = 0.2 + 0.19 * (text.count("\n") + 1)
    w, h = 8.0, height * rows + top + 0.55
    fig = figure(figsize=(w, h))
    fig.subplots_adjust(left=0.95 / w, right=1 - 0.2 / w, top=1 - top / h, bottom=0.5 / h,
                        hspace=0.12 * rows)
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    fig.suptitle(text, fontsize=10, y=1 - 0.1 / h, va="top")
    return fig, axes


#: A line with more points than this is drawn from the minimum and maximum of each of
#: MAX_POINTS / 2 buckets: a figure cannot show more, and its peaks stay exact.
MAX_POINTS = 6000


def decimate(t: np.ndarray, y: np.ndarray, n: int = MAX_POINTS) -> tuple[np.ndarray, ...]:
    """``(t, y)`` reduced to about ``n`` points, keeping each bucket's extremes in time
    order (so every peak and dip of the line survives)."""
    if len(t) <= n:
        return t, y
    # the buckets are never empty (len(t) > n): each one's first minimum and maximum, as
    # argmin and argmax would give them, found for all buckets at once (a loop over the
    # buckets was a quarter of a time history's drawing)
    edges = np.linspace(0, len(t), n // 2 + 1).astype(int)
    if np.isnan(y).any():
        keep = [0, len(t) - 1]
        for a, b in itertools.pairwise(edges):
            keep += [a + int(np.argmin(y[a:b])), a + int(np.argmax(y[a:b]))]
        idx = np.unique(keep)
        return t[idx], y[idx]
    bucket = np.repeat(np.arange(len(edges) - 1), np.diff(edges))
    first = []
    for extreme in (np.minimum, np.maximum):
        at = np.flatnonzero(y == extreme.reduceat(y, edges[:-1])[bucket])
        first.append(at[np.unique(bucket[at], return_index=True)[1]])
    idx = np.unique(np.concatenate([[0, len(t) - 1], *first]))
    return t[idx], y[idx]


def _series(ax, runs: dict[str, Columns], name: str, scale: float = 1.0,
            offset: float = 0.0, rms: str = "") -> None:
    """Each run's series ``name``; with ``rms`` (its unit), the legend gives each run's
    RMS over the record (trapezoidal in time), which tells apart two traces of a random
    road that look alike."""
    for run, cols in runs.items():
        t0, y0 = cols["t"][1], cols[name][1]
        label = run
        if rms:
            sq = y0**2
            value = np.sqrt(np.sum((sq[1:] + sq[:-1]) * np.diff(t0)) / 2 / (t0[-1] - t0[0]))
            label = f"{run} (RMS {value:.3g} {rms})"
        t, y = decimate(t0, (offset + y0) * scale)
        ax.plot(t, y, label=label, **STYLE.get(run, {}))


def _limit_lines(ax, values: Sequence[float], label: str, style: dict) -> None:
    """Horizontal lines at ``values``, in the legend; a line far outside the data's range
    is not drawn (it would squash a small response) but named in the legend."""
    lo, hi = ax.get_ylim()
    span = hi - lo
    shown = [v for v in values if lo - 2 * span <= v <= hi + 2 * span]
    for i, v in enumerate(shown):
        ax.axhline(v, label=label if i == 0 else None, **style)
    if not shown:
        ax.plot([], [], label=f"{label} (off scale)", **style)


def _finish(axes, ylabels: Sequence[str]) -> None:
    for ax, lab in zip(axes, ylabels, strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("time t [s]")


def inputs(cols: Columns, title: str = "", point: np.ndarray | None = None) -> Figure:
    """Road height under each axle and the pitch moment (paper Figs. 4-5); with a tyre
    footprint, the road as the tyre sees it (its mean over the footprint) beside the
    profile itself (``point``: rows front, rear)."""
    fig, (a1, a2) = _figure(2, "Inputs: road profile under each axle and pitch moment", title)
    t = cols["t"][1]
    seen = " as the tyre sees it" if point is not None else ""
    a1.plot(t, cols["h_f"][1] * 1e3, label=f"front axle h_f{seen}")
    a1.plot(t, cols["h_r"][1] * 1e3, "--", label=f"rear axle h_r{seen}")
    if point is not None:
        a1.plot(t, point[0] * 1e3, color="C0", lw=0.7, alpha=0.5, label="profile (front)")
        a1.plot(t, point[1] * 1e3, "--", color="C1", lw=0.7, alpha=0.5,
                label="profile (rear)")
    a2.plot(t, cols["M"][1], color="C2", label="pitch moment M (+ nose down)")
    _finish((a1, a2), ("road height [mm]", "pitch moment M [N m]"))
    return fig


def _airborne(ax, air: dict[str, dict | None], side: str, T: float) -> None:
    """Shade each run's intervals with no load on the axle (the wheel flies), from its
    exact switching instants (``air``: ``{run: {tyre_f: times, ...}}``; lift-off and
    landing alternate, from contact at rest)."""
    for run, sw in air.items():
        times = list((sw or {}).get(f"tyre_{side}", ()))
        if len(times) % 2:
            times.append(T)  # still flying at the end of the window
        for i, (a, b) in enumerate(zip(times[::2], times[1::2], strict=True)):
            ax.axvspan(a, b, alpha=0.25, lw=0, color=STYLE.get(run, {}).get("color"),
                       label=f"{run} airborne ({sum(times[1::2]) - sum(times[::2]):.3f} s)"
                       if i == 0 else None)


def wheel_forces(runs: dict[str, Columns], static: tuple[float, float], title: str = "",
                 air: dict[str, dict | None] | None = None) -> Figure:
    """Total tyre load of each axle (both tyres): static load plus the dynamic load
    (paper Figs. 7-8 show the dynamic part). A linear tyre's load below zero means the
    axle has left the road; a unilateral tyre's load stays at 0 while the wheel flies,
    and those intervals are shaded."""
    fig, axes = _figure(2, "Tyre load of each axle (both tyres, road on wheels)", title)
    for ax, side, W in zip(axes, ("f", "r"), static, strict=True):
        _series(ax, runs, f"T_{side}", 1e-3, offset=W)
        if air:
            _airborne(ax, air, side, float(next(iter(runs.values()))["t"][1][-1]))
        _limit_lines(ax, [W * 1e-3], f"static load {W * 1e-3:.2f} kN", STATIC)
        _limit_lines(ax, [0.0], "lift-off (load 0)", LIFTOFF)
    _finish(axes, ("front axle load [kN]", "rear axle load [kN]"))
    return fig


def _pair(runs: dict[str, Columns], heading: str, title: str, names: tuple[str, str],
          ylabels: tuple[str, str], rms: tuple[str, str] = ("", "")) -> Figure:
    """Two series of every run, one panel each (with ``rms`` units: RMS in the legend)."""
    fig, axes = _figure(2, heading, title)
    for ax, name, unit in zip(axes, names, rms, strict=True):
        _series(ax, runs, name, rms=unit)
    _finish(axes, ylabels)
    return fig


def body_rates(runs: dict[str, Columns], title: str = "") -> Figure:
    """Bounce rate and pitch rate of the body (paper Figs. 10-11)."""
    return _pair(runs, "Body bounce rate and pitch rate", title, ("zd", "thetad"),
                 ("bounce rate (+ up) [m/s]", "pitch rate (+ nose down) [rad/s]"))


def deflections(runs: dict[str, Columns], limit: float | None = None, title: str = "",
                gaps: tuple[float | None, float | None] = (None, None)) -> Figure:
    """Suspension deflection at each axle, with the deflection limit if any and each
    axle's bump-stop gap (where the stop is touched) if it has one."""
    fig, axes = _figure(2, "Suspension deflection (wheel minus body point, + compression)",
                        title)
    for ax, side, gap in zip(axes, ("f", "r"), gaps, strict=True):
        _series(ax, runs, f"d_{side}", 1e3)
        if limit is not None:
            _limit_lines(ax, [limit * 1e3, -limit * 1e3], f"limit d_max <= {limit * 1e3:g} mm",
                         LIMIT)
        if gap is not None:
            _limit_lines(ax, [gap * 1e3], f"bump stop touched at {gap * 1e3:g} mm", STOP)
    _finish(axes, ("front deflection d_f [mm]", "rear deflection d_r [mm]"))
    return fig


def body_acceleration(runs: dict[str, Columns], title: str = "") -> Figure:
    """Body heave and pitch acceleration at the CG."""
    return _pair(runs, "Body accelerations at the CG", title, ("zdd", "thetadd"),
                 ("heave acceleration [m/s^2]", "pitch acceleration [rad/s^2]"),
                 ("m/s^2", "rad/s^2"))


def seat_acceleration(runs: dict[str, Columns], seat: str, title: str = "") -> Figure:
    """Vertical acceleration at a seat: as the body moves there, and ISO 2631-1's
    Wk-weighted value (what the comfort metrics a_wz and vdv integrate)."""
    fig, axes = _figure(2, f"Vertical acceleration at the {seat} seat (ISO 2631-1)", title)
    _series(axes[0], runs, f"a_z@{seat}", rms="m/s^2")
    _series(axes[1], runs, f"a_wz@{seat}", rms="m/s^2")
    _finish(axes, (f"vertical acceleration at {seat} [m/s^2]",
                   f"Wk-weighted, at {seat} [m/s^2]"))
    return fig


def zoom(fig: Figure, t0: float, t1: float) -> Figure:
    """Limit every axis of a time-history figure to ``[t0, t1]`` s, rescaling y to the
    data in view (the limit lines keep their place)."""
    for ax in fig.axes:
        ax.set_xlim(t0, t1)
        ys = [ln.get_ydata()[(ln.get_xdata() >= t0) & (ln.get_xdata() <= t1)]
              for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
        ys = [y for y in ys if len(y)]
        if ys:
            lo, hi = min(map(np.min, ys)), max(map(np.max, ys))
            pad = 0.08 * (hi - lo or 1.0)
            ax.set_ylim(lo - pad, hi + pad)
    fig.suptitle(fig.get_suptitle() + f" (zoom {t0:g}-{t1:g} s)", fontsize=10)
    return fig


def convergence(history: dict[str, Sequence[float]], title: str = "") -> Figure:
    """Objective and constraint violation per IPOPT iteration."""
    fig, (a1, a2) = _figure(2, "IPOPT convergence", title, height=2.2)
    it = np.arange(len(history["obj"]))
    a1.plot(it, history["obj"], "o-", ms=3, label="objective J")
    a2.semilogy(it, np.maximum(history["inf_pr"], 1e-16), "o-", ms=3,
                label="primal infeasibility")
    a2.semilogy(it, np.maximum(history["inf_du"], 1e-16), "s-", ms=3, label="dual infeasibility")
    _finish((a1, a2), ("objective J [-]", "infeasibility [-]"))
    a2.set_xlabel("IPOPT iteration")
    return fig
