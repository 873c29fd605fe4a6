"""Figures of the linearised car: the frequency responses to the road (transmissibility)
with the modes' frequencies marked, and the mode shapes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from halfcar_opt.output.drawing import figure
from halfcar_opt.output.plots import STYLE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The panels of the frequency-response figure: (title, axis label).
_PANELS = (
    ("body acceleration", "acceleration per m of road [1/s^2]"),
    ("pitch acceleration", "[rad/s^2 per m]"),
    ("dynamic tyre load / static", "[1/m]"),
    ("suspension travel", "[m per m of road]"),
)
_MODE_STYLE = {"bounce": "C0", "pitch": "C1", "wheel_hop_front": "C2", "wheel_hop_rear": "C4"}


def _panel_of(name: str) -> int:
    if name == "zdd" or name.startswith(("a_z@", "a_wz@")):
        return 0
    return {"thetadd": 1, "T_f/W_f": 2, "T_r/W_r": 2, "d_f": 3, "d_r": 3}[name]


def _label(name: str) -> str:
    return {"zdd": "at the CG", "T_f/W_f": "front", "T_r/W_r": "rear", "d_f": "front",
            "d_r": "rear", "thetadd": "pitch"}.get(
        name, name.replace("a_wz@", "Wk-weighted at ").replace("a_z@", "at seat "))


def frequency_responses(data: dict[str, dict], modes: dict[str, dict], title: str = ""
                        ) -> Figure:
    """Magnitude of each response per unit road displacement (log-log) for each design
    (``data``: ``{label: frequency_data}``), the modes' frequencies of each design marked
    (``modes``: ``{label: modal_analysis}``)."""
    from matplotlib.ticker import LogLocator

    first = next(iter(data.values()))
    fig = figure(figsize=(11, 7.8))  # fixed margins: a layout engine doubles the cost
    fig.subplots_adjust(left=0.07, right=0.99, top=0.86, bottom=0.07, wspace=0.18,
                        hspace=0.14)
    axes = fig.subplots(2, 2, sharex=True).ravel()
    dashes = ["-", "--", ":", "-."]
    for label, d in data.items():
        style = STYLE.get(label, {})
        count = [0, 0, 0, 0]
        for name, (_, mag) in d["responses"].items():
            k = _panel_of(name)
            axes[k].loglog(d["f"], mag, ls=dashes[count[k] % 4], label=f"{label}, "
                           f"{_label(name)}", **style)
            count[k] += 1
    for label, ms in modes.items():
        for name, m in ms.items():
            if m["f_Hz"] > 0:
                for ax in axes:
                    ax.axvline(m["f_Hz"], color=_MODE_STYLE.get(name, "k"), lw=0.8,
                               ls="-" if label == "optimum" else ":", alpha=0.7,
                               label=(f"{name} {m['f_Hz']:.3g} Hz, zeta {m['zeta']:.2f} "
                                      f"({label})") if ax is axes[0] else None)
    for ax, (name, unit) in zip(axes, _PANELS, strict=True):
        ax.set_title(name, fontsize=9, y=1.0)  # placed: not fitted above the tick labels
        ax.set_ylabel(unit, fontsize=8)
        ax.grid(alpha=0.3, which="both")
        for axis in (ax.xaxis, ax.yaxis):  # minor ticks at 2 and 5 of each decade, not
            axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))  # all 8: 0.75 -> 0.42 s
        # fixed corners: "best" searches every line's points for the emptiest one
        ax.legend(fontsize=6, loc="upper left" if name != "suspension travel" else
                  "lower right")
    for ax in axes[2:]:
        ax.set_xlabel("frequency f [Hz]")
    how = ("the car linearised about its static state (no wheel off the road, no stop "
           "touched, each damper at its mean coefficient)" if first["linearised"]
           else "the linear car")
    foot = (f", footprint {first['contact_length']:g} m" if first["contact_length"] else "")
    fig.suptitle(f"Frequency response per unit road displacement at the front wheel; the "
                 f"rear wheel {first['tau']:.3f} s later ({first['speed'] * 3.6:.3g} km/h"
                 f"{foot})\n{how}" + (f"\n{title}" if title else ""), fontsize=9)
    return fig


def mode_shapes(modes: dict[str, dict], Lf: float, Lr: float, title: str = "") -> Figure:
    """Each mode's shape: the body (a line from the rear axle to the front) at rest and
    displaced, the wheels' motion at the axles, the node (pitch centre) marked; with its
    frequency and damping ratio."""
    names = list(modes)
    fig = figure(figsize=(11, 2.4 * ((len(names) + 1) // 2) + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots((len(names) + 1) // 2, 2)).ravel()
    x = np.array([-Lr, Lf])
    for ax, name in zip(axes, names, strict=False):
        m = modes[name]
        sh = m["shape"]
        scale = 0.25 / max(max(abs(sh["z"] - xi * sh["theta"]) for xi in x),
                           abs(sh.get("z_uf", 0.0)), abs(sh.get("z_ur", 0.0)), 1e-12)
        body = scale * (sh["z"] - x * sh["theta"])  # a point at x moves z - x theta
        ax.plot(x, [0, 0], color="0.7", lw=3, label="body at rest")
        ax.plot(x, body, color="C3", lw=3, label="body in the mode")
        if "z_uf" in sh:
            ax.plot(x, [scale * sh["z_ur"] - 0.5, scale * sh["z_uf"] - 0.5], "o", color="k",
                    ms=9, label="wheels (their motion, below the body)")
            ax.plot(x, [-0.5, -0.5], "o", color="0.7", ms=9, mfc="none")
        node = m.get("node_x")
        if node is not None and -2 * Lr <= node <= 2 * Lf:
            ax.plot([node], [0], "x", color="C0", ms=10, mew=2,
                    label=f"node (pitch centre) {node:+.2f} m from the CG")
        elif node is not None:
            ax.text(0.02, 0.9, f"node {node:+.1f} m from the CG (off the view)",
                    transform=ax.transAxes, fontsize=7)
        ax.axvline(0, color="0.8", lw=0.6)
        ax.set_title(f"{name}: {m['f_Hz']:.3g} Hz, damping ratio {m['zeta']:.3f}",
                     fontsize=9)
        ax.set_xlim(-2 * Lr, 2 * Lf)
        ax.set_ylim(-0.9, 0.45)
        ax.set_xlabel("position ahead of the CG [m] (rear axle -Lr, front axle +Lf)",
                      fontsize=8)
        ax.set_yticks([])
        ax.legend(fontsize=6, loc="lower right")
    for ax in axes[len(names):]:
        ax.set_visible(False)
    fig.suptitle("Mode shapes (real parts, dominant degree of freedom 1; up positive)"
                 + (f"\n{title}" if title else ""), fontsize=9)
    return fig
