"""Physics checks of a scenario that need the model: can RK4 take the step, and does the
horizon hold the whole event?

Both are config errors (``scenario.dt``, ``scenario.T``): a step beyond RK4's stability
limit gives numbers that grow without bound (1e74 m/s^2) and a horizon that ends before
the rear axle has crossed the hump optimises half a crossing; neither may look like a
result. Softer limits (a step that resolves the fastest mode coarsely, a horizon too short
for the response to settle) are warnings that the result files keep.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from halfcar_opt.config.config import Config, RoadConfig
from halfcar_opt.config.roads import MAX_STEPS
from halfcar_opt.config.schema import ConfigError
from halfcar_opt.model.modes import modal_analysis
from halfcar_opt.model.road import RoadInput
from halfcar_opt.model.vehicle import HalfCarModel
from halfcar_opt.names import DESIGN_NAMES

#: RK4's amplification factor over one step, ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``.
_RK4 = np.polynomial.Polynomial([1.0, 1.0, 1 / 2, 1 / 6, 1 / 24])
#: A mode is resolved coarsely where ``h |lambda| > 2 pi / N`` (fewer than N steps per
#: period of an oscillation, or per 2 pi time constants of a decay).
MIN_STEPS_PER_PERIOD = 10
#: Settling time of a mode: 4 time constants (the envelope down to e^-4 = 1.8 %).
SETTLE_TIME_CONSTANTS = 4.0
#: The grid's longest step relative to ``dt`` (a node moved onto a kink, see grid_times).
LONGEST_STEP = 4 / 3


@functools.lru_cache(maxsize=4096)  # a study asks for the same modes' directions again
def rk4_stable_radius(direction: complex) -> float:
    """Largest ``r`` with ``|R(r * direction)| <= 1`` on the whole segment ``[0, r]``.

    ``direction`` is a unit complex number in the left half plane (an eigenvalue's
    direction). On the negative real axis the answer is 2.785, on the imaginary axis
    ``2 sqrt(2)``.
    """
    r = np.linspace(1e-6, 4.0, 40001)
    bad = np.abs(_RK4(r * direction)) > 1.0 + 1e-12
    if not bad.any():
        return float(r[-1])
    i = int(np.argmax(bad))
    lo, hi = (float(r[i - 1]) if i else 0.0), float(r[i])
    for _ in range(50):  # bisection on the first crossing
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if abs(_RK4(mid * direction)) <= 1.0 else (lo, mid)
    return float(lo)


def _modes(model: HalfCarModel, designs: Iterable[np.ndarray]) -> list[tuple[complex, np.ndarray]]:
    """The vehicle's modes at each design: the comfort filters' are left out, since the
    filters are integrated exactly (:mod:`~halfcar_opt.numerics.filters`) and nothing of
    the vehicle depends on them (``A`` is block triangular)."""
    out, nm = [], model.n_mech
    for p in designs:
        out += [(complex(lam), p) for lam in np.linalg.eigvals(model.state_matrix(p)[:nm, :nm])
                if abs(lam) > 0]
    return out


def largest_stable_step(model: HalfCarModel, designs: Iterable[np.ndarray]
                        ) -> tuple[float, complex]:
    """The largest RK4 step (s) that is stable for every mode of every design, and the
    eigenvalue (1/s) that sets it."""
    best, which = np.inf, 0j
    for lam, _ in _modes(model, designs):
        d = lam / abs(lam)
        # a mode's conjugate has the same radius, bit for bit (R has real coefficients):
        # one search per pair
        h = rk4_stable_radius(d.conjugate() if d.imag < 0 else d) / abs(lam)
        if h < best:
            best, which = h, lam
    return best, which


def box_corners(bounds: dict[str, tuple[float, float]], names: tuple[str, ...]
                ) -> list[np.ndarray]:
    """The ``2^n`` corners of the design box: the extremes of stiffness and damping, where
    the fastest modes of a linear suspension lie."""
    return [np.array(c) for c in itertools.product(*(bounds[k] for k in names))]


def check_step(model: HalfCarModel, dt: float, longest: float,
               designs: list[np.ndarray], what: str) -> list[str]:
    """Refuse a step RK4 cannot take for any of ``designs``; warn when it is coarse.

    Parameters
    ----------
    dt : float
        The configured step (s).
    longest : float
        The grid's longest step (s), which is what RK4 must survive.
    designs : list of ndarray
        Designs the run will simulate (the vehicle's; with an optimisation, the box).
    what : str
        Those designs in words, for the message.

    Returns
    -------
    list of str
        Warnings.

    Raises
    ------
    ConfigError
        ``scenario.dt`` beyond RK4's stability limit, with the largest usable step.
    """
    h_max, lam = largest_stable_step(model, designs)
    mode = (f"{abs(lam.imag) / (2 * np.pi):.3g} Hz, |lambda| {abs(lam):.4g} 1/s"
            if abs(lam.imag) > 1e-9 * abs(lam) else f"overdamped, decay rate {-lam.real:.4g} 1/s")
    if longest > h_max:
        raise ConfigError("scenario.dt", f"{dt:g} s is beyond RK4's stability limit for "
                          f"{what}: its fastest mode ({mode}) needs steps <= {h_max:.3g} s; "
                          f"use dt <= {h_max / LONGEST_STEP:.3g}")
    hl, coarse = longest * abs(lam), 2 * np.pi / MIN_STEPS_PER_PERIOD
    if hl > coarse:
        return [f"scenario.dt: {dt:g} s is coarse for the fastest mode of {what} ({mode}): "
                f"h |lambda| = {hl:.2f} > {coarse:.2f}; metrics may be inaccurate"]
    return []


def event_end(road: RoadInput) -> float:
    """When the last input event happens (s): the rear axle passing the road's last
    break, or the moment step, whichever is later."""
    k = road.kinks(np.inf)
    return float(k.max()) if len(k) else 0.0


def settling_time(model: HalfCarModel, p: np.ndarray) -> tuple[float, float]:
    """Settling time (s) of the slowest-decaying mode of design ``p``, and its frequency
    (Hz): :data:`SETTLE_TIME_CONSTANTS` over the decay rate ``-Re(lambda)``."""
    lam = [x for x in np.linalg.eigvals(model.state_matrix(p)) if abs(x) > 0]
    slow = max(lam, key=lambda x: x.real)
    return SETTLE_TIME_CONSTANTS / -slow.real, abs(slow.imag) / (2 * np.pi)


def check_horizon(model: HalfCarModel, road: RoadInput, T: float, p: np.ndarray) -> list[str]:
    """Refuse a horizon that ends before the last event; warn when the response to it
    (of the vehicle's design ``p``) has not settled by the end.

    Raises
    ------
    ConfigError
        ``scenario.T`` at or before the last event.
    """
    end = event_end(road)
    settle, f = settling_time(model, p)
    if end >= T:
        raise ConfigError("scenario.T", f"the horizon {T:g} s ends before the last input "
                          f"event at {end:.4g} s (the rear axle leaving the road feature, "
                          f"or the moment step); use T >= {end + settle:.3g} s, which lets "
                          "the response settle")
    if end + settle > T:
        return [f"scenario.T: {T:g} s leaves {T - end:.3g} s after the last input event, "
                f"less than the {settle:.3g} s the slowest mode ({f:.3g} Hz) of the "
                "vehicle's design takes to settle; RMS metrics miss part of the response"]
    return []


#: A random road's fade-in should last this many periods of the slowest body mode.
FADE_PERIODS = 2.0


def recommended_fade(model: HalfCarModel, road: RoadConfig, p: np.ndarray) -> float:
    """The fade-in (m) over which the body can follow a random road onto its long waves:
    :data:`FADE_PERIODS` periods of the slowest damped mode of design ``p`` at the
    road's speed."""
    f = min(m["f_Hz"] for m in modal_analysis(model, p).values() if m["f_Hz"] > 0)
    return FADE_PERIODS * road.speed / f


def with_fade(cfg: Config, model: HalfCarModel) -> Config:
    """``cfg`` with its random road's fade resolved: the config's, or by default the
    :func:`recommended_fade` of the vehicle's own design."""
    if cfg.road.kind != "iso8608" or cfg.road.fade is not None:
        return cfg
    fade = recommended_fade(model, cfg.road, np.array([cfg.vehicle.design[k]
                                                       for k in DESIGN_NAMES]))
    return replace(cfg, road=replace(cfg.road, fade=float(fade)))


def check_fade(model: HalfCarModel, road: RoadConfig, p: np.ndarray) -> list[str]:
    """Warn when a random road fades in faster than the body can follow: the fade is then
    a ramp onto the road's long waves, and its transient biases the run's values (on the
    quarter-car test a 1 m fade at 5 m/s put the RMS 3-6 % high)."""
    if road.kind != "iso8608":
        return []
    need = recommended_fade(model, road, p)
    if road.fade < need:
        f = road.speed * FADE_PERIODS / need
        return [f"road.fade: {road.fade:g} m fades in within {road.fade / road.speed:.2g} s, "
                f"under {FADE_PERIODS:g} periods of the {f:.2g} Hz body mode: its transient "
                f"biases the run's values (the exact statistics are not affected); use fade "
                f">= {need:.3g} m (the default)"]
    return []


#: Most multiply-adds a random road's realisation may cost (components x samples; ~1 s
#: per 1e8 on one core).
MAX_ROAD_WORK = 5e9


def check_run_size(steps: int, road: RoadConfig, at: str = "road") -> None:
    """Refuse, before anything is allocated, a run whose size will not fit: more steps
    than :data:`~halfcar_opt.config.roads.MAX_STEPS` (an automatic step over a long
    horizon), or a random road whose realisation would take more than
    :data:`MAX_ROAD_WORK` multiply-adds over the run's samples.

    Raises
    ------
    ConfigError
        ``scenario.T`` or ``<at>.components``, with the size and what to change.
    """
    if steps > MAX_STEPS:
        raise ConfigError("scenario.T", f"the run takes {steps:.3g} RK4 steps, more than "
                          f"{MAX_STEPS:.0e} (about 5 kB each in memory); shorten the horizon "
                          "or give a longer scenario.dt")
    if road.kind == "iso8608":
        work = float(road.components) * steps * 5  # 5 samples a step
        if work > MAX_ROAD_WORK:
            raise ConfigError(f"{at}.components", f"{road.components} sinusoids over "
                              f"{steps} steps are {work:.2g} multiply-adds (about "
                              f"{work / 1e8 / 60:.0f} min); use fewer components or a "
                              "shorter run")
