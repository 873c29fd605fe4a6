"""Figures of the car's non-linear parts: each axle's damper law ``F(v)`` of the designs
compared, with its knee; the airborne intervals and the bump-stop gap are drawn on the
time histories (:mod:`halfcar_opt.output.plots`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from halfcar_opt.model.parts import Parts, damper_law
from halfcar_opt.output.plots import LIMIT, STYLE, _figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Suspension speeds the damper curves span (m/s): beyond a hump's peak speeds.
SPEED_RANGE = 1.0


def damper_curves(designs: dict[str, dict[str, float]], parts: Parts, title: str = ""
                  ) -> Figure:
    """``F(v)`` of each axle's dampers (per corner) for each design: compression (v > 0)
    and rebound (v < 0), the knee marked."""
    fig, axes = _figure(2, "Damper force per corner against suspension speed "
                        "(+ compression)", title, height=2.8)
    v = np.linspace(-SPEED_RANGE, SPEED_RANGE, 801)
    for j, (ax, axle, key) in enumerate(zip(axes, ("front", "rear"), ("Cf", "Cr"),
                                            strict=True)):
        knee = parts.knee[j]
        ratios = set()
        for label, d in designs.items():
            rho = d.get("Rf" if j == 0 else "Rr", parts.rho[j])  # a design's own, if free
            ratios.add(rho)
            F = damper_law(d[key], v, rho, knee, parts.blowoff[j])
            ax.plot(v, F * 1e-3, label=f"{label} ({key} {d[key]:.0f} N s/m)",
                    **STYLE.get(label, {}))
        if knee is not None:
            for i, k in enumerate((knee, -knee)):
                ax.axvline(k, label=f"knee +-{knee:g} m/s (blow-off x{parts.blowoff[j]:g})"
                           if i == 0 else None, **LIMIT)
        ax.axhline(0.0, color="0.7", lw=0.6)
        ax.set_ylabel(f"{axle} damper force [kN]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
        ax.text(0.99, 0.04, "rebound / compression = " + ", ".join(f"{r:.3g}" for r in
                                                                 sorted(ratios)),
                transform=ax.transAxes, ha="right", fontsize=8)
    axes[-1].set_xlabel("suspension speed v [m/s] (+ compression, - rebound)")
    return fig
