"""The parts that make the car not linear (docs/model.md, "Where the real car is not
linear"): the unilateral tyre, asymmetric dampers with a knee, bump stops.

Each part is a switch: a function that is smooth on either side of a surface
``sigma(x, u) = 0`` of the state and input (the tyre's load argument, the suspension
speed, the deflection beyond the stop's gap). Two uses, one definition:

* the exact simulator (:mod:`halfcar_opt.numerics.events`) evaluates the parts at width
  0, which is the non-smooth law itself, and locates every switch on the grid;
* the NLP evaluates them at a width ``delta`` > 0 (dimensionless, :data:`WIDTH_SCALES`
  turn it into a force, a speed and a length), on which they are C1; outside a band of
  that width about each switch they are the exact law, so the car's static equilibrium
  stays exact.

The numbers of the parts are symbolic parameters of the model (:data:`PART_PARAMS`): a
load case with other dampers, or another width, needs no rebuild.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass

import casadi as ca
import numpy as np

from halfcar_opt.config.config import Config, scenario_configs

#: The parts' numbers in the parameter vector, after the vehicle's (SI). ``unil`` is 1
#: for the unilateral tyre (0: linear), ``delta`` the smoothing width (0: exact).
PART_PARAMS: tuple[str, ...] = (
    "rho_f", "rho_r", "knee_f", "knee_r", "blow_f", "blow_r",
    "gap_f", "gap_r", "k1_f", "k1_r", "k3_f", "k3_r", "unil", "delta")
#: What one unit of ``delta`` is in each part's own variable: the tyre's load (a
#: fraction of the axle's static tyre load, N/N), the suspension speed (m/s) and the
#: deflection beyond a stop's gap (m). At ``delta = 1e-3``: a few newtons of force in
#: each part.
WIDTH_SCALES: dict[str, tuple[float, str]] = {
    "tyre": (1.0, "x static tyre load"), "damper": (1.0, "m/s"), "stop": (0.1, "m")}
_TINY = 1e-300


@dataclass(frozen=True)
class Parts:
    """The parts of one scenario's car, as numbers (per axle ``(front, rear)``).

    Attributes
    ----------
    unilateral : bool
        The tyre can only push (tyre model; the rigid model has no tyre to lift).
    rho : tuple of float
        Rebound over compression coefficient of each axle's dampers (1: symmetric).
    knee, blowoff : tuple
        The damper's knee speed (m/s, ``None``: none) and slope ratio beyond it.
    stops : tuple
        Each axle's bump stop ``(gap, k1, k3)`` (m, N/m, N/m^3) or ``None``.
    contact_length : float
        The tyre's footprint ``2a`` (m), applied to the road (:mod:`halfcar_opt.model.road`).
    free_ratios : bool
        The rebound ratios are design variables (``Rf, Rr``; ``rho`` is the baseline's):
        the dampers are asymmetric whatever ``rho`` is.
    """

    unilateral: bool = False
    rho: tuple[float, float] = (1.0, 1.0)
    knee: tuple[float | None, float | None] = (None, None)
    blowoff: tuple[float, float] = (1.0, 1.0)
    stops: tuple[tuple[float, float, float] | None, ...] = (None, None)
    contact_length: float = 0.0
    free_ratios: bool = False

    @property
    def structure(self) -> Structure:
        """Which parts are there (the model's symbolic structure)."""
        return Structure(self.unilateral, self.free_ratios or any(r != 1.0 for r in self.rho),
                         any(k is not None and b != 1.0
                             for k, b in zip(self.knee, self.blowoff, strict=True)),
                         any(s is not None for s in self.stops))

    @property
    def linear(self) -> bool:
        """No part at all: the linear model."""
        return not self.structure.any

    def numbers(self, delta: float = 0.0) -> np.ndarray:
        """:data:`PART_PARAMS` (a part that is not there takes its neutral numbers)."""
        knee = [k if k is not None else 1.0 for k in self.knee]
        blow = [b if k is not None else 1.0 for k, b in zip(self.knee, self.blowoff,
                                                             strict=True)]
        stop = [s if s is not None else (1.0, 0.0, 0.0) for s in self.stops]
        return np.array([*self.rho, *knee, *blow, stop[0][0], stop[1][0], stop[0][1],
                         stop[1][1], stop[0][2], stop[1][2], float(self.unilateral),
                         float(delta)])


@dataclass(frozen=True)
class Structure:
    """Which parts a model carries symbolically (the union over a study's scenarios)."""

    unilateral: bool = False
    asymmetric: bool = False
    knee: bool = False
    stops: bool = False

    def __or__(self, other: Structure) -> Structure:
        return Structure(*(a or b for a, b in zip(astuple(self), astuple(other),
                                                   strict=True)))

    @property
    def any(self) -> bool:
        """Any part at all."""
        return any(astuple(self))


def parts_of(cfg: Config) -> Parts:
    """The :class:`Parts` of a single-scenario config."""
    d, b = cfg.dampers, cfg.bump_stops
    axles = ("front", "rear")
    dm = [getattr(d, a) if d is not None else None for a in axles]
    st = [getattr(b, a) if b is not None else None for a in axles]
    return Parts(
        unilateral=cfg.model == "tyre" and cfg.vehicle.contact != "linear",
        rho=tuple(x.rebound_ratio if x is not None else 1.0 for x in dm),
        knee=tuple(x.knee if x is not None else None for x in dm),
        blowoff=tuple(x.blowoff if x is not None and x.blowoff is not None else 1.0
                      for x in dm),
        stops=tuple((s.gap, s.k1, s.k3) if s is not None else None for s in st),
        contact_length=float(cfg.vehicle.contact_length or 0.0),
        free_ratios=cfg.free_ratios)


def switches(cfg: Config) -> bool:
    """Whether the car of any of the config's scenarios has a part that switches (its NLP
    is smoothed, and its optimum usually refines the step)."""
    subs = [sub for _, sub in scenario_configs(cfg)] if cfg.scenarios else [cfg]
    return any(not parts_of(sub).linear for sub in subs)


# ----------------------------------------------------------------- smooth switches
def smax(x: ca.SX, w: ca.SX) -> ca.SX:
    """``max(0, x)``, C1 on ``|x| < w`` and exact outside; exactly ``max(0, x)`` at
    ``w = 0``.

    On the band it is the quadratic ``w t^2`` (``t = (x + w) / (2w)``) less the bump
    ``2.5 w t^2 (1-t)^2``, which cancels the quadratic's excess area ``w^2/6``: the
    smoothing moves an integral over a crossing by O(w^3), not O(w^2), so a metric's
    error falls with the square of the width.
    """
    xm = ca.fmin(ca.fmax(x, -w), w)
    t = (xm + w) / (2 * ca.fmax(w, _TINY))
    return ca.if_else(x >= w, x, w * t**2 * (1 - 2.5 * (1 - t) ** 2))


def sabs(x: ca.SX, w: ca.SX) -> ca.SX:
    """``|x|``, C1 and 0 at 0 on ``|x| < w`` and exact outside: ``w (u^2 (2 - |u|) +
    (105/96) u^2 (1 - u^2)^2)``, ``u = x / w``; the second term (0 at 0 and at the band's
    ends, with its slope) restores the first's missing area ``w^2/6``."""
    xm = ca.fmin(ca.fmax(x, -w), w)
    u = xm / ca.fmax(w, _TINY)
    au = ca.fabs(u)
    return ca.if_else(ca.fabs(x) >= w, ca.fabs(x),
                      w * (u**2 * (2 - au) + 105 / 96 * u**2 * (1 - u**2) ** 2))


def airborne(x: ca.SX, w: ca.SX) -> ca.SX:
    """The indicator of ``x < 0`` (the tyre's load argument: the wheel flies), a C1
    cubic step over ``|x| < w`` (odd about 0: no bias); exactly the indicator at
    ``w = 0``."""
    xm = ca.fmin(ca.fmax(x, -w), w)
    t = (xm + w) / (2 * ca.fmax(w, _TINY))
    return ca.if_else(x >= w, 0.0, 1 - t**2 * (3 - 2 * t))


# ----------------------------------------------------------------- the laws
def damper_force(C: ca.SX, v: ca.SX, rho: ca.SX, knee: ca.SX, blow: ca.SX, w: ca.SX,
                 s: Structure) -> ca.SX:
    """An axle's damper force (N, on the body, up) at suspension speed ``v`` (m/s,
    positive in compression), ``C`` the per-corner mean low-speed coefficient.

    ``f = c g(v)``, ``c = 2 c_c = 4C/(1+rho)`` for ``v > 0`` and ``2 c_r = 4C rho/(1+rho)``
    for ``v < 0``; ``g(v) = v`` up to the knee, then the slope ``blowoff``:
    ``g = v - (1 - blowoff) sign(v) max(0, |v| - knee)``, odd in ``v``. With the mean and
    the half-difference of the two coefficients, ``f = 2C (g + (1-rho)/(1+rho) |g|)``.
    """
    g = v
    if s.knee:  # the band stays clear of v = 0, so the damper is exact at rest
        wk = ca.fmin(w, knee / 2)
        g = v - (1 - blow) * (smax(v - knee, wk) - smax(-v - knee, wk))
    if s.asymmetric:
        return 2 * C * (g + (1 - rho) / (1 + rho) * sabs(g, w))
    return 2 * C * g


def damper_law(C: float, v: np.ndarray | float, rho: float, knee: float | None,
               blowoff: float) -> np.ndarray:
    """One corner's damper force (N) at suspension speed ``v`` (m/s, + compression), in
    numbers (the exact law :func:`damper_force` is at width 0, for tables and figures):
    docs/model.md's law, compression ``2C/(1+rho)`` and rebound ``2C rho/(1+rho)``, the
    slope ``blowoff`` times that beyond ``|v| = knee``."""
    v = np.asarray(v, dtype=float)
    c = np.where(v > 0, 2 * C / (1 + rho), 2 * C * rho / (1 + rho))
    g = v if knee is None else np.where(
        np.abs(v) <= knee, v, np.sign(v) * knee + blowoff * (v - np.sign(v) * knee))
    return c * g


def stop_force(d: ca.SX, gap: ca.SX, k1: ca.SX, k3: ca.SX, w: ca.SX) -> ca.SX:
    """An axle's bump-stop force (N, on the body, up) at deflection ``d`` (m,
    compression positive): ``2 (k1 e + k3 e^3)``, ``e = max(0, d - gap)``; the band is at
    most the gap, so a stop clear of the wheel at rest exerts no force there (a gap of 0:
    the exact kink)."""
    e = smax(d - gap, ca.fmin(w, gap))
    return 2 * (k1 * e + k3 * e**3)
