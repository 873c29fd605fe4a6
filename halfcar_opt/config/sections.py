"""The config's sections: frozen dataclasses whose fields say their unit and meaning, with
the legal choices of each kind key. Loading and validation: :mod:`halfcar_opt.config.config`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from halfcar_opt.config.schema import meta_field
from halfcar_opt.names import (
    DEFAULT_OBJECTIVES,
    DESIGN_NAMES,
    RATIO_NAMES,
)

MODEL_KINDS = ("rigid", "tyre")
#: Tyre contact laws (docs/model.md, "Where the real car is not linear"); the tyre
#: model's default is the first.
CONTACTS = ("unilateral", "linear")
ROAD_KINDS = ("circular_hump", "cosine_hump", "step", "table", "iso8608")
#: ISO 8608 road classes and their displacement PSD at n0 = 0.1 cycles/m (m^3): the
#: geometric mean of each class, 16e-6 m^3 for A and 4x per class.
ISO8608_CLASSES: dict[str, float] = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}
#: Keys of a random road and their defaults.
ISO8608_DEFAULTS: dict[str, Any] = {"waviness": 2.0, "band": (0.011, 2.83), "seed": 0,
                                    "components": 1000, "statistics": "exact"}
STATISTICS = ("exact", "time")
PARETO_METHODS = ("epsilon", "weighted_sum")
AGGREGATES = ("weighted_sum", "worst_case")
_f = meta_field


@dataclass(frozen=True)
class VehicleConfig:
    """Sprung body, suspension (per corner) and, for the tyre model, wheels and tyres."""

    mass: float = _f(unit="kg", doc="sprung (body) mass", check=">0")
    Iyy: float = _f(unit="kg m^2", doc="body pitch inertia about the CG", check=">0")
    Lf: float = _f(unit="m", doc="CG to front axle, horizontal", check=">0")
    Lr: float = _f(unit="m", doc="CG to rear axle, horizontal", check=">0")
    Kf: float = _f(unit="N/m", doc="front spring rate, per corner", check=">0")
    Kr: float = _f(unit="N/m", doc="rear spring rate, per corner", check=">0")
    Cf: float = _f(unit="N s/m", doc="front damping coefficient, per corner", check=">=0")
    Cr: float = _f(unit="N s/m", doc="rear damping coefficient, per corner", check=">=0")
    muf: float | None = _f(None, unit="kg", doc="front unsprung mass, per corner (tyre model)",
                           check=">0")
    mur: float | None = _f(None, unit="kg", doc="rear unsprung mass, per corner (tyre model)",
                           check=">0")
    kt: float | None = _f(None, unit="N/m", doc="tyre vertical stiffness, per corner", check=">0")
    ct: float = _f(0.0, unit="N s/m", doc="tyre vertical damping, per corner", check=">=0")
    contact: str | None = _f(None, doc="tyre contact (tyre model): unilateral (default; the "
                             "tyre only pushes, the wheel may fly) or linear (the old "
                             "two-sided spring)")
    contact_length: float = _f(0.0, unit="m", doc="tyre footprint length 2a: the tyre sees "
                               "the profile's mean over it (0: point contact)", check=">=0")

    @property
    def design(self) -> dict[str, float]:
        """The vehicle's own suspension design ``{Kf, Kr, Cf, Cr}`` (per corner, SI)."""
        return {k: float(getattr(self, k)) for k in DESIGN_NAMES}


@dataclass(frozen=True)
class DamperConfig:
    """One axle's damper law per corner: the design's ``C`` is its mean low-speed
    coefficient, split into compression ``2C/(1+rho)`` and rebound ``2C rho/(1+rho)``;
    beyond ``|v| = knee`` the slope is ``blowoff`` times the low-speed one."""

    rebound_ratio: float = _f(1.0, doc="rebound / compression coefficient rho (road cars "
                              "2-3)", check=">0")
    knee: float | None = _f(None, unit="m/s", doc="suspension speed where the damper blows "
                            "off (road cars 0.1-0.3; default none: linear)", check=">0")
    blowoff: float | None = _f(None, doc="slope beyond the knee over the low-speed slope "
                               "(road cars 0.3-0.6; needs knee)", check=">0")


@dataclass(frozen=True)
class DampersConfig:
    """Front and rear damper laws (each defaults to linear, symmetric)."""

    front: DamperConfig = _f(factory=DamperConfig, doc="front axle's dampers")
    rear: DamperConfig = _f(factory=DamperConfig, doc="rear axle's dampers")


@dataclass(frozen=True)
class BumpStopConfig:
    """A bump stop per corner, in parallel with the spring: beyond ``gap`` of compression
    the force ``k1 e + k3 e^3``, ``e = d - gap``."""

    gap: float = _f(unit="m", doc="compression travel before the stop is touched (from "
                    "static equilibrium)", check=">=0")
    k1: float = _f(unit="N/m", doc="linear rate of the stop", check=">=0")
    k3: float = _f(0.0, unit="N/m^3", doc="cubic rate of the stop", check=">=0")


@dataclass(frozen=True)
class BumpStopsConfig:
    """Front and rear bump stops (an axle left out has none)."""

    front: BumpStopConfig | None = _f(None, doc="front axle's stops")
    rear: BumpStopConfig | None = _f(None, doc="rear axle's stops")


@dataclass(frozen=True)
class RoadConfig:
    """Road profile under the front wheel; the rear wheel meets it a wheelbase later."""

    kind: str = _f(doc="one of " + ", ".join(ROAD_KINDS))
    speed: float = _f(unit="m/s", doc="forward speed (15 km/h = 4.1667 m/s)", check=">0")
    t_start: float = _f(0.0, unit="s", doc="time the front wheel reaches s = 0", check=">=0")
    length: float | None = _f(None, unit="m", doc="hump chord length (humps)", check=">0")
    height: float | None = _f(None, unit="m", doc="hump or step height (humps, step)")
    ramp: float | None = _f(None, unit="m", doc="length over which a step rises (step; "
                            "default 0.05)", check=">0")
    file: str | None = _f(None, doc="CSV with columns s, h in m (table); relative to the config")
    iso_class: str | None = _f(None, doc="ISO 8608 class A-H (iso8608; or give Gd0)")
    Gd0: float | None = _f(None, unit="m^3", doc="displacement PSD at n0 = 0.1 cycles/m "
                           "(iso8608; instead of iso_class)", check=">0")
    waviness: float | None = _f(None, doc="PSD exponent w, Gd(n) = Gd0 (n/n0)^-w "
                                "(iso8608; 2)", check=">0")
    band: tuple[float, float] | None = _f(None, unit="cycles/m", doc="spatial-frequency "
                                          "band of the realisation (iso8608; 0.011-2.83)",
                                          check=">0")
    seed: int | None = _f(None, doc="random phases' seed (iso8608; 0)", check=">=0")
    components: int | None = _f(None, doc="sinusoids of the realisation, evenly spaced "
                                "over the band (iso8608; 1000)", check=">0")
    fade: float | None = _f(None, unit="m", doc="fade-in length from a flat start, so the "
                            "car starts at rest (iso8608; default: two periods of the "
                            "slowest body mode of the vehicle's design at the speed, which "
                            "its transient needs to die out)", check=">0")
    statistics: str | None = _f(None, doc="iso8608: how the RMS metrics are computed: "
                                "exact (default; the stationary values from the frequency "
                                "response over the band, no sampling noise) or time (the "
                                "RK4 run over the realisation); peaks and VDV are always "
                                "from the run")


@dataclass(frozen=True)
class MomentConfig:
    """Pitch moment on the body, a step ``M0`` from ``t_on`` (positive nose down)."""

    M0: float = _f(0.0, unit="N m", doc="step height, positive nose down")
    t_on: float = _f(0.0, unit="s", doc="time the moment steps on", check=">=0")


@dataclass(frozen=True)
class ScenarioConfig:
    """Simulation window ``[0, T]`` and the RK4 step."""

    T: float = _f(unit="s", doc="horizon", check=">0")
    dt: Any = _f("auto", unit="s", doc="RK4 step, or 'auto': the coarsest step on which "
                 "every metric in use is estimated within tol (the grid also lands on every "
                 "kink of the inputs)")
    tol: float = _f(1e-4, doc="relative discretisation error allowed on every metric in "
                    "use (dt: auto chooses the step for it; the optimum is checked against "
                    "it)", check=">0")


@dataclass(frozen=True)
class PayloadItem:
    """A point mass carried by the body: an occupant, luggage, a tank of fuel."""

    mass: float = _f(unit="kg", doc="mass", check=">0")
    x: float = _f(unit="m", doc="position ahead of the unladen CG (behind: negative; the "
                  "rear axle is at -Lr)")
    name: str = _f("", doc="what it is (for tables)")


@dataclass(frozen=True)
class SeatConfig:
    """A seat whose ISO 2631-1 comfort the study measures."""

    name: str = _f(doc="seat name (letters, digits, '_', '-', '.'); the first seat's metrics "
                   "are a_wz, vdv, ..., the others' a_wz@<name>, ...")
    x: float = _f(unit="m", doc="position ahead of the unladen CG (behind: negative); the "
                  "seat moves as z - x theta")


@dataclass(frozen=True)
class Limit:
    """Lower and/or upper limit on a metric, in the metric's unit."""

    min: float | None = _f(None, doc="lower limit")
    max: float | None = _f(None, doc="upper limit")


def default_bounds() -> dict[str, tuple[float, float]]:
    return {"Kf": (15000.0, 80000.0), "Kr": (15000.0, 80000.0),
            "Cf": (500.0, 8000.0), "Cr": (500.0, 8000.0)}


def default_constraints() -> dict[str, Limit]:
    return {"d_max": Limit(max=0.10), "static_defl_f": Limit(max=0.15),
            "static_defl_r": Limit(max=0.15)}


@dataclass(frozen=True)
class OptimizeConfig:
    """The design problem: objective weights, design box, metric limits, IPOPT options."""

    weights: dict[str, float] = _f(factory=lambda: dict.fromkeys(DEFAULT_OBJECTIVES, 1 / 3),
                                   doc="objective weights by metric name (>= 0); each "
                                   "metric is divided by its value for the vehicle's design")
    bounds: dict[str, tuple[float, float]] = _f(factory=default_bounds, unit="N/m, N s/m, -",
                                                doc="[lower, upper] per design variable; "
                                                "Rf and Rr (both) make the dampers' "
                                                "rebound ratios design variables")
    constraints: dict[str, Limit | None] = _f(factory=default_constraints,
                                       doc="metric limits, merged onto the defaults; "
                                       "null removes one")
    start: dict[str, float] | None = _f(None, doc="initial design (default: the vehicle's)")
    ipopt: dict[str, Any] = _f(factory=dict, doc="IPOPT options, merged onto ours")
    aggregate: str = _f("weighted_sum", doc="with scenarios: weighted_sum (each metric "
                        "normalised by the vehicle's own value in each scenario, weighted "
                        "by the scenarios' weights) or worst_case (the worst scenario's J)")
    shooting_steps: Any = _f("auto", doc="RK4 steps of the simulation grid per shooting "
                             "interval (the discretisation is the same for any value; "
                             "more steps, fewer NLP variables but larger derivative "
                             "kernels), or 'auto': the most, up to 10, whose kernels "
                             "are small enough to compile")


@dataclass(frozen=True)
class ParetoConfig:
    """A Pareto-front sweep over two or three metrics."""

    objectives: tuple[str, ...] = _f(DEFAULT_OBJECTIVES, doc="2 or 3 metric names")
    method: str = _f("epsilon", doc="epsilon (default) or weighted_sum")
    points: int = _f(25, doc="points besides the anchors (>= 2; for 3 objectives rounded "
                     "up to a full grid)", check=">0")
    reference: dict[str, float] | None = _f(None, doc="hypervolume reference point by "
                                            "objective (default: nadir + 10 % of the range)")


@dataclass(frozen=True)
class ScenarioSpec:
    """One load case: a payload on a road at a speed, with a pitch moment, for a horizon.

    In a file, ``road`` and ``moment`` are merged onto the top-level ones (a ``road``
    that names its ``kind`` replaces the top-level road instead), and ``T`` defaults to
    ``scenario.T``; the resolved config holds them whole.
    """

    name: str = _f(doc="scenario name (letters, digits, '_', '-', '.')")
    road: RoadConfig = _f(doc="road profile and speed (merged onto the top-level road)")
    T: float = _f(unit="s", doc="horizon (default scenario.T)", check=">0")
    moment: MomentConfig = _f(factory=MomentConfig, doc="pitch-moment input (merged onto "
                              "the top-level moment)")
    dt: Any = _f(None, unit="s", doc="RK4 step of this case, or 'auto' (default "
                 "scenario.dt)")
    payload: str | None = _f(None, doc="a name in payloads (default: none, the vehicle as "
                             "configured)")
    weight: float = _f(1.0, doc="weight in the weighted-sum aggregate (scaled to sum 1 "
                       "over the scenarios)", check=">=0")
    constraints: dict[str, Limit | None] = _f(factory=dict, doc="limits on this scenario "
                                              "alone, merged onto optimize.constraints; null "
                                              "removes one here")
    dampers: DampersConfig | None = _f(None, doc="this case's damper laws (merged axle by "
                                       "axle onto the top-level dampers)")
    bump_stops: BumpStopsConfig | None = _f(None, doc="this case's bump stops (merged "
                                            "axle by axle onto the top-level ones)")
    contact_length: float | None = _f(None, unit="m", doc="this case's tyre footprint "
                                      "(default vehicle.contact_length)", check=">=0")


@dataclass(frozen=True)
class Config:
    """A whole study: vehicle, model, scenario inputs, design problem, sweep."""

    vehicle: VehicleConfig = _f(doc="vehicle data")
    road: RoadConfig = _f(doc="road profile and speed")
    scenario: ScenarioConfig = _f(doc="time window and step")
    name: str = _f("study", doc="study name; results go to <output>/<name>/")
    model: str = _f("rigid", doc="rigid (2 DOF) or tyre (4 DOF)")
    moment: MomentConfig = _f(factory=MomentConfig, doc="pitch-moment input")
    output: str = _f("results", doc="results root, relative to the working directory")
    series_interval: float | None = _f(None, unit="s", doc="time step of the rows of "
                                       "timeseries.csv (the road's kinks and each column's "
                                       "extremes always kept); default null: every sample",
                                       check=">0")
    optimize: OptimizeConfig = _f(factory=OptimizeConfig, doc="design problem")
    pareto: ParetoConfig | None = _f(None, doc="Pareto sweep (optional)")
    payloads: dict[str, tuple[PayloadItem, ...]] = _f(factory=dict, doc="named payloads, "
                                                      "each a list of point masses")
    scenarios: tuple[ScenarioSpec, ...] | None = _f(None, doc="load cases (optional): one "
                                                    "design for all of them")
    dampers: DampersConfig | None = _f(None, doc="asymmetric dampers with a knee "
                                       "(optional; default linear and symmetric)")
    bump_stops: BumpStopsConfig | None = _f(None, doc="bump stops (optional; default none)")
    seats: tuple[SeatConfig, ...] | None = _f(None, doc="seats for the ISO 2631-1 comfort "
                                              "metrics (optional; without it a comfort "
                                              "metric in use is measured at the CG)")

    @property
    def wheelbase(self) -> float:
        """Wheelbase ``L = Lf + Lr`` in m."""
        return self.vehicle.Lf + self.vehicle.Lr

    @property
    def free_ratios(self) -> bool:
        """The dampers' rebound ratios are design variables (``optimize.bounds`` lists
        ``Rf``, ``Rr``)."""
        return any(k in self.optimize.bounds for k in RATIO_NAMES)

    @property
    def design(self) -> dict[str, float]:
        """The vehicle's own design in the study's design space (the baseline):
        ``Kf, Kr, Cf, Cr`` (per corner, SI), plus its dampers' rebound ratios ``Rf, Rr``
        where those are design variables."""
        d = self.vehicle.design
        if self.free_ratios:
            for k, axle in zip(RATIO_NAMES, ("front", "rear"), strict=True):
                dm = getattr(self.dampers, axle) if self.dampers is not None else None
                d[k] = float(dm.rebound_ratio) if dm is not None else 1.0
        return d


