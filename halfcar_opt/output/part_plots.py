"""Figures of the car's non-linear parts: each axle's damper law ``F(v)`` of the designs
compared, with its knee; the airborne intervals and the bump-stop gap are drawn on the
time histories (:mod:`halfcar_opt.output.plots`)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from halfcar_opt.model.parts import Parts
from halfcar_opt.output.plots import LIMIT, STYLE, _figure

#: Suspension speeds the damper curves span (m/s): beyond a hump's peak speeds.
SPEED_RANGE = 1.0


def damper_force(C: float, v: np.ndarray, rho: float, knee: float | None,
                 blowoff: float) -> np.ndarray:
    """One corner's damper force (N) at suspension speed ``v`` (m/s, + compression):
    docs/model.md's law, compression ``2C/(1+rho)`` and rebound ``2C rho/(1+rho)``, the
    slope ``blowoff`` times that beyond ``|v| = knee``."""
    c = np.where(v > 0, 2 * C / (1 + rho), 2 * C * rho / (1 + rho))
    g = v if knee is None else np.where(
        np.abs(v) <= knee, v, np.sign(v) * knee + blowoff * (v - np.sign(v) * knee))
    return c * g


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
        for label, d in designs.items():
            F = damper_force(d[key], v, parts.rho[j], knee, parts.blowoff[j])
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
        ax.text(0.99, 0.04, f"rebound / compression = {parts.rho[j]:g}",
                transform=ax.transAxes, ha="right", fontsize=8)
    axes[-1].set_xlabel("suspension speed v [m/s] (+ compression, - rebound)")
    return fig
