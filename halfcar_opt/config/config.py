"""YAML config -> frozen, validated dataclasses.

Validation happens once, here, at load: every error names the key path and the reason
(``vehicle.mass: must be > 0, got -5``), unknown keys are rejected with the legal ones
listed, and nothing downstream re-checks. All numbers are SI (m, s, kg, N, rad).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields, is_dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from halfcar_opt.config.schema import ConfigError, as_number, build, meta_field
from halfcar_opt.names import (
    COMFORT_METRICS,
    DEFAULT_OBJECTIVES,
    DESIGN_NAMES,
    METRICS,
    metric_info,
    seat_metric_names,
)

MODEL_KINDS = ("rigid", "tyre")
ROAD_KINDS = ("circular_hump", "cosine_hump", "step", "table", "iso8608")
#: ISO 8608 road classes and their displacement PSD at n0 = 0.1 cycles/m (m^3): the
#: geometric mean of each class, 16e-6 m^3 for A and 4x per class.
ISO8608_CLASSES: dict[str, float] = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}
#: Keys of a random road and their defaults.
ISO8608_DEFAULTS: dict[str, Any] = {"waviness": 2.0, "band": (0.011, 2.83), "seed": 0,
                                    "components": 1000, "fade": 10.0, "statistics": "exact"}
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

    @property
    def design(self) -> dict[str, float]:
        """The vehicle's own suspension design ``{Kf, Kr, Cf, Cr}`` (per corner, SI)."""
        return {k: float(getattr(self, k)) for k in DESIGN_NAMES}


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
                            "car starts at rest (iso8608; 10)", check=">0")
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


def _default_bounds() -> dict[str, tuple[float, float]]:
    return {"Kf": (15000.0, 80000.0), "Kr": (15000.0, 80000.0),
            "Cf": (500.0, 8000.0), "Cr": (500.0, 8000.0)}


def _default_constraints() -> dict[str, Limit]:
    return {"d_max": Limit(max=0.10), "static_defl_f": Limit(max=0.15),
            "static_defl_r": Limit(max=0.15)}


@dataclass(frozen=True)
class OptimizeConfig:
    """The design problem: objective weights, design box, metric limits, IPOPT options."""

    weights: dict[str, float] = _f(factory=lambda: dict.fromkeys(DEFAULT_OBJECTIVES, 1 / 3),
                                   doc="objective weights by metric name (>= 0); each "
                                   "metric is divided by its value for the vehicle's design")
    bounds: dict[str, tuple[float, float]] = _f(factory=_default_bounds, unit="N/m, N s/m",
                                                doc="[lower, upper] per design variable")
    constraints: dict[str, Limit | None] = _f(factory=_default_constraints,
                                       doc="metric limits, merged onto the defaults; "
                                       "null removes one")
    start: dict[str, float] | None = _f(None, doc="initial design (default: the vehicle's)")
    ipopt: dict[str, Any] = _f(factory=dict, doc="IPOPT options, merged onto ours")
    aggregate: str = _f("weighted_sum", doc="with scenarios: weighted_sum (each metric "
                        "normalised by the vehicle's own value in each scenario, weighted "
                        "by the scenarios' weights) or worst_case (the worst scenario's J)")
    shooting_steps: int = _f(10, doc="RK4 steps of the simulation grid per shooting "
                             "interval (the discretisation is the same for any value; "
                             "more steps, fewer NLP variables)", check=">0")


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
    optimize: OptimizeConfig = _f(factory=OptimizeConfig, doc="design problem")
    pareto: ParetoConfig | None = _f(None, doc="Pareto sweep (optional)")
    payloads: dict[str, tuple[PayloadItem, ...]] = _f(factory=dict, doc="named payloads, "
                                                      "each a list of point masses")
    scenarios: tuple[ScenarioSpec, ...] | None = _f(None, doc="load cases (optional): one "
                                                    "design for all of them")
    seats: tuple[SeatConfig, ...] | None = _f(None, doc="seats for the ISO 2631-1 comfort "
                                              "metrics (optional; without it a comfort "
                                              "metric in use is measured at the CG)")

    @property
    def wheelbase(self) -> float:
        """Wheelbase ``L = Lf + Lr`` in m."""
        return self.vehicle.Lf + self.vehicle.Lr


# --------------------------------------------------------------------------- semantics


def _choice(value: str, legal: tuple[str, ...], path: str) -> None:
    if value not in legal:
        raise ConfigError(path, f"unknown {value!r}, expected one of {', '.join(legal)}")


def _validate_road(r: RoadConfig, base: Path | None, at: str = "road") -> RoadConfig:
    _choice(r.kind, ROAD_KINDS, f"{at}.kind")
    iso = ("iso_class", "Gd0", *ISO8608_DEFAULTS)
    needs = {"circular_hump": ("length", "height"), "cosine_hump": ("length", "height"),
             "step": ("height",), "table": ("file",), "iso8608": ()}[r.kind]
    allowed = {"circular_hump": needs, "cosine_hump": needs, "step": ("height", "ramp"),
               "table": ("file",), "iso8608": iso}[r.kind]
    for key in ("length", "height", "ramp", "file", *iso):
        val = getattr(r, key)
        if key in needs and val is None:
            raise ConfigError(f"{at}.{key}", f"missing required key for kind {r.kind}")
        if key not in allowed and val is not None:
            raise ConfigError(f"{at}.{key}", f"not used by kind {r.kind} "
                              f"(it takes {', '.join(allowed)})")
    if r.kind.endswith("hump"):
        if not r.height > 0:
            raise ConfigError(f"{at}.height", f"must be > 0 for a hump, got {r.height:g}")
        if r.kind == "circular_hump" and r.height > r.length / 2:
            raise ConfigError(f"{at}.height", f"a circular hump is at most a half circle: "
                              f"height <= length/2 = {r.length / 2:g}, got {r.height:g}")
    if r.kind == "step":
        if r.height == 0:
            raise ConfigError(f"{at}.height", "must be non-zero for a step")
        if r.ramp is None:
            r = replace(r, ramp=0.05)
    if r.kind == "table":
        p = Path(r.file)
        if not p.is_absolute() and base is not None:
            p = base / p
        if not p.is_file():
            raise ConfigError(f"{at}.file", f"no such file {str(p)!r}")
        r = replace(r, file=str(p.resolve()))
    if r.kind == "iso8608":
        r = _validate_iso8608(r, at)
    return r


def _validate_iso8608(r: RoadConfig, at: str) -> RoadConfig:
    if (r.iso_class is None) == (r.Gd0 is None):
        raise ConfigError(f"{at}.iso_class", "give the class (A-H) or Gd0, one of them")
    if r.iso_class is not None and r.iso_class not in ISO8608_CLASSES:
        raise ConfigError(f"{at}.iso_class", f"unknown {r.iso_class!r}, expected one of "
                          f"{', '.join(ISO8608_CLASSES)}")
    r = replace(r, **{k: v for k, v in ISO8608_DEFAULTS.items() if getattr(r, k) is None})
    _choice(r.statistics, STATISTICS, f"{at}.statistics")
    lo, hi = r.band
    if not lo < hi:
        raise ConfigError(f"{at}.band", f"need lower < upper, got [{lo:g}, {hi:g}]")
    return r


def road_repeat_length(r: RoadConfig) -> float:
    """Distance (m) after which a random road's sum of sinusoids, spaced ``dn`` apart,
    recurs (``1/dn``: every component's phase has moved on by the same angle)."""
    lo, hi = r.band
    return r.components / (hi - lo)


def _step(dt: Any, T: float, at: str) -> Any:
    """A step key (``<at>.dt``): ``auto`` or a step in s, no longer than the horizon."""
    if dt == "auto":
        return dt
    if isinstance(dt, str):  # PyYAML reads 1e-3 as a string: the loader's number rule
        try:
            dt = as_number(dt, f"{at}.dt")
        except ConfigError:
            raise ConfigError(f"{at}.dt", f"expected a step in s or 'auto', got "
                              f"{dt!r}") from None
    if isinstance(dt, bool) or not isinstance(dt, int | float):
        raise ConfigError(f"{at}.dt", f"expected a step in s or 'auto', got {dt!r}")
    dt = float(dt)
    if not dt > 0:
        raise ConfigError(f"{at}.dt", f"must be > 0, got {dt:g}")
    if dt > T:
        raise ConfigError(f"{at}.dt", f"step {dt:g} s exceeds the horizon T = {T:g} s")
    return dt


def _check_repeat(r: RoadConfig, T: float, wheelbase: float, at: str) -> None:
    """A random road must not repeat within the distance a run covers."""
    if r.kind != "iso8608":
        return
    covered = r.speed * max(T - r.t_start, 0.0) + wheelbase
    if road_repeat_length(r) < covered:
        need = int(np.ceil(covered * (r.band[1] - r.band[0])))
        raise ConfigError(f"{at}.components", f"the realisation recurs after "
                          f"{road_repeat_length(r):.0f} m but the run covers {covered:.0f} m; "
                          f"use components >= {need}")


def _validate_vehicle(v: VehicleConfig, model: str) -> None:
    if model == "tyre":
        for key in ("muf", "mur", "kt"):
            if getattr(v, key) is None:
                raise ConfigError(f"vehicle.{key}", "missing required key for model tyre")


def legal_metrics(seats: tuple[SeatConfig, ...] | None) -> tuple[str, ...]:
    """Every metric name a config with these seats may use: the registry's (the comfort
    metrics at the first seat, or at the CG without seats) and the seat variants
    ``<metric>@<seat>``."""
    return (*METRICS, *seat_metric_names(tuple(s.name for s in seats or ())))


def comfort_seats(cfg: Config) -> tuple[tuple[str, float], ...]:
    """The seats ``(name, x)`` the model carries ISO 2631-1 filters for: the config's
    seats, or one at the CG (named ``cg``) when a comfort metric is in use without them,
    else none (no filter states: a study without comfort metrics pays nothing)."""
    if cfg.seats:
        return tuple((s.name, s.x) for s in cfg.seats)
    o = cfg.optimize
    used = [k for k, w in o.weights.items() if w > 0] + list(o.constraints)
    used += list(cfg.pareto.objectives) if cfg.pareto is not None else []
    for sc in cfg.scenarios or ():
        used += [k for k, v in sc.constraints.items() if v is not None]
    return (("cg", 0.0),) if any(k in COMFORT_METRICS for k in used) else ()


def _merge_limits(base: dict[str, Limit], given: dict[str, Limit | None], at: str,
                  legal: tuple[str, ...] = tuple(METRICS)) -> dict[str, Limit]:
    """``given`` merged onto ``base`` (``None`` removes a limit), each one checked;
    ``legal`` the metric names the config offers."""
    cons = dict(base)
    for k, lim in given.items():
        _choice(k, legal, at)
        if metric_info(k).kind == "ratio":
            raise ConfigError(f"{at}.{k}", "a ratio of two metrics is reported, not limited; "
                              f"limit {' or '.join(metric_info(k).of)}")
        if lim is None:
            cons.pop(k, None)
            continue
        if lim.min is None and lim.max is None:
            raise ConfigError(f"{at}.{k}", "give min, max or both")
        if lim.min is not None and lim.max is not None and lim.min > lim.max:
            raise ConfigError(f"{at}.{k}", f"min {lim.min:g} > max {lim.max:g}")
        if metric_info(k).kind == "peak" and lim.min is not None:
            raise ConfigError(f"{at}.{k}.min", "a peak can only be limited from above (max)")
        if metric_info(k).kind == "floor" and lim.max is not None:
            raise ConfigError(f"{at}.{k}.max", "the smallest tyre load can only be limited "
                              "from below (min)")
        cons[k] = lim
    return cons


def laden(v: VehicleConfig, items: tuple[PayloadItem, ...]) -> VehicleConfig:
    """The vehicle with point masses aboard: body mass, CG and pitch inertia.

    The CG moves to ``x_c = sum m_i x_i / (m + sum m_i)`` ahead of the unladen one, so
    ``Lf' = Lf - x_c`` and ``Lr' = Lr + x_c``; the pitch inertia about the new CG is the
    body's own moved by the parallel-axis theorem plus each point mass's ``m_i (x_i -
    x_c)^2``. The design, the wheels and the tyres are unchanged.
    """
    if not items:
        return v
    m_add = sum(it.mass for it in items)
    M = v.mass + m_add
    xc = sum(it.mass * it.x for it in items) / M
    Iyy = v.Iyy + v.mass * xc**2 + sum(it.mass * (it.x - xc) ** 2 for it in items)
    return replace(v, mass=M, Iyy=Iyy, Lf=v.Lf - xc, Lr=v.Lr + xc)


def _class_alias(data: dict) -> dict:
    """docs/model.md names the ISO 8608 class ``road.class``; ``class`` is a Python
    keyword, so the field is ``iso_class``: accept either spelling (not both)."""

    def fix(road: Any, at: str) -> Any:
        if not isinstance(road, dict) or "class" not in road:
            return road
        if "iso_class" in road:
            raise ConfigError(f"{at}.class", "give class or iso_class, not both")
        road = dict(road)
        road["iso_class"] = road.pop("class")
        return road

    out = {**data, "road": fix(data.get("road"), "road")} if "road" in data else dict(data)
    if isinstance(data.get("scenarios"), list):
        out["scenarios"] = [{**sc, "road": fix(sc["road"], f"scenarios[{i}].road")}
                            if isinstance(sc, dict) and "road" in sc else sc
                            for i, sc in enumerate(data["scenarios"])]
    return out


def _resolve_scenarios(data: dict) -> dict:
    """Merge each scenario's road and moment onto the top-level ones and default its
    horizon, on the raw document (so the typed loader sees whole sections)."""
    scs = data.get("scenarios")
    if not isinstance(scs, list):
        return data
    top_road = data.get("road") if isinstance(data.get("road"), dict) else {}
    top_moment = data.get("moment") if isinstance(data.get("moment"), dict) else {}
    top_T = (data.get("scenario") or {}).get("T") if isinstance(data.get("scenario"),
                                                                dict) else None
    out = []
    for sc in scs:
        if isinstance(sc, dict):
            sc = dict(sc)
            road = sc.get("road", {})
            if isinstance(road, dict) and "kind" not in road:
                road = {**top_road, **road}
            sc["road"] = road
            moment = sc.get("moment", {})
            sc["moment"] = {**top_moment, **moment} if isinstance(moment, dict) else moment
            if "T" not in sc and top_T is not None:
                sc["T"] = top_T
        out.append(sc)
    return {**data, "scenarios": out}


def _validate_scenarios(cfg: Config, base: Path | None, cons: dict[str, Limit]
                        ) -> tuple[ScenarioSpec, ...] | None:
    for name, items in cfg.payloads.items():
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
            raise ConfigError(f"payloads.{name}", "use letters, digits, '_', '-', '.' only")
        if not items:
            raise ConfigError(f"payloads.{name}", "an empty payload; give at least one mass")
        lv = laden(cfg.vehicle, items)
        if not (lv.Lf > 0 and lv.Lr > 0):
            raise ConfigError(f"payloads.{name}", f"moves the CG outside the wheelbase "
                              f"(Lf = {lv.Lf:g} m, Lr = {lv.Lr:g} m)")
    if cfg.scenarios is None:
        return None
    if not cfg.scenarios:
        raise ConfigError("scenarios", "an empty list; give at least one scenario or "
                          "leave the key out")
    _check_names([sc.name for sc in cfg.scenarios], "scenarios")
    out = []
    for i, sc in enumerate(cfg.scenarios):
        at = f"scenarios[{i}]"
        if sc.payload is not None and sc.payload not in cfg.payloads:
            raise ConfigError(f"{at}.payload", f"unknown {sc.payload!r}, expected one of "
                              f"{', '.join(cfg.payloads) or '(no payloads defined)'}")
        road = _validate_road(sc.road, base, f"{at}.road")
        _check_repeat(road, sc.T, cfg.wheelbase, f"{at}.road")
        if sc.dt is None and cfg.scenario.dt != "auto" and cfg.scenario.dt > sc.T:
            raise ConfigError(f"{at}.T", f"horizon {sc.T:g} s is shorter than the step "
                              f"scenario.dt = {cfg.scenario.dt:g} s")
        sc = replace(sc, dt=None if sc.dt is None else _step(sc.dt, sc.T, at))
        # checked as merged; kept as given (a change to optimize.constraints, null a
        # removal), so a resolved config validates to itself
        _merge_limits(cons, sc.constraints, f"{at}.constraints", legal_metrics(cfg.seats))
        out.append(replace(sc, road=road))
    if not sum(sc.weight for sc in out) > 0:
        raise ConfigError("scenarios", "at least one scenario weight must be > 0")
    return tuple(out)


def scenario_configs(cfg: Config) -> list[tuple[ScenarioSpec, Config]]:
    """Each load case as a single-scenario config: the laden vehicle, the scenario's road,
    moment and horizon, and its own constraints (no sweep, no scenario list)."""
    out = []
    for sc in cfg.scenarios or ():
        v = laden(cfg.vehicle, cfg.payloads[sc.payload] if sc.payload else ())
        own = _merge_limits(cfg.optimize.constraints, sc.constraints, "",
                            legal_metrics(cfg.seats))
        # the seats stay where they are on the body; measured from the laden CG
        seats = comfort_seats(cfg)
        seats = tuple(SeatConfig(n, x + v.Lf - cfg.vehicle.Lf) for n, x in seats) or None
        opt = replace(cfg.optimize, constraints=own, start=cfg.optimize.start
                      or cfg.vehicle.design)
        out.append((sc, replace(cfg, name=f"{cfg.name}-{sc.name}", vehicle=v, road=sc.road,
                                moment=sc.moment, scenario=replace(
                                    cfg.scenario, T=sc.T,
                                    dt=cfg.scenario.dt if sc.dt is None else sc.dt),
                                optimize=opt, pareto=None, scenarios=None, payloads={},
                                seats=seats)))
    return out


def _objectives(legal: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(k for k in legal if metric_info(k).objective)


def _check_names(names: list[str], at: str) -> None:
    """Names of a list (``at[i].name``): legal characters, each used once."""
    seen: set[str] = set()
    for i, name in enumerate(names):
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
            raise ConfigError(f"{at}[{i}].name", f"use letters, digits, '_', '-', '.' only, "
                              f"got {name!r}")
        if name in seen:
            raise ConfigError(f"{at}[{i}].name", f"{name!r} is used twice")
        seen.add(name)


def _validate_seats(cfg: Config) -> None:
    if cfg.seats is None:
        return
    if not cfg.seats:
        raise ConfigError("seats", "an empty list; give at least one seat or leave the key out")
    _check_names([st.name for st in cfg.seats], "seats")
    v = cfg.vehicle
    for i, st in enumerate(cfg.seats):
        if not -(v.Lr + 1.5) <= st.x <= v.Lf + 1.5:
            raise ConfigError(f"seats[{i}].x", f"{st.x:g} m is off the body (the axles are "
                              f"at {v.Lf:g} and {-v.Lr:g} m; overhangs up to 1.5 m)")


def _validate_optimize(o: OptimizeConfig, v: VehicleConfig, merge: bool,
                       legal: tuple[str, ...]) -> OptimizeConfig:
    for k, w in o.weights.items():
        _choice(k, _objectives(legal), "optimize.weights")
        if w < 0:
            raise ConfigError(f"optimize.weights.{k}", f"must be >= 0, got {w:g}")
    if not sum(o.weights.values()) > 0:
        raise ConfigError("optimize.weights", "at least one weight must be > 0")
    bounds = _default_bounds()
    for k, (lo, hi) in o.bounds.items():
        _choice(k, DESIGN_NAMES, "optimize.bounds")
        if not 0 < lo < hi:
            raise ConfigError(f"optimize.bounds.{k}", f"need 0 < lower < upper, got [{lo:g}, "
                              f"{hi:g}]")
        bounds[k] = (lo, hi)
    cons = _merge_limits(_default_constraints() if merge else {}, o.constraints,
                         "optimize.constraints", legal)
    start = o.start
    if start is not None:
        for k, val in start.items():
            _choice(k, DESIGN_NAMES, "optimize.start")
            lo, hi = bounds[k]
            if not lo <= val <= hi:
                raise ConfigError(f"optimize.start.{k}", f"{val:g} outside bounds [{lo:g}, {hi:g}]")
        start = {**v.design, **start}
    return replace(o, bounds=bounds, constraints=cons, start=start)


def _validate_pareto(p: ParetoConfig, legal: tuple[str, ...]) -> None:
    _choice(p.method, PARETO_METHODS, "pareto.method")
    if len(p.objectives) not in (2, 3) or len(set(p.objectives)) != len(p.objectives):
        raise ConfigError("pareto.objectives", f"need 2 or 3 distinct metrics, got "
                          f"{list(p.objectives)}")
    for k in p.objectives:
        _choice(k, _objectives(legal), "pareto.objectives")
    if p.points < 2:
        raise ConfigError("pareto.points", f"must be >= 2, got {p.points}")
    if p.reference is not None and set(p.reference) != set(p.objectives):
        raise ConfigError("pareto.reference", f"give a value for each objective "
                          f"{', '.join(p.objectives)}, got {', '.join(p.reference) or 'none'}")


def config_from_dict(data: Any, base: Path | None = None, name: str = "study",
                     resolved: bool = False) -> Config:
    """Validate a parsed YAML document and return the resolved :class:`Config`.

    Parameters
    ----------
    data : Any
        The document as ``yaml.safe_load`` returns it.
    base : Path, optional
        Folder that relative file paths (``road.file``) are taken from.
    name : str
        Study name used when the document has no ``name`` key.
    resolved : bool
        The document is an already resolved config (:func:`config_to_dict`): its
        constraints are the whole set, not merged onto the defaults.

    Raises
    ------
    ConfigError
        On the first bad value, naming its key path.
    """
    if data is None:
        raise ConfigError("<top>", "the config is empty; it needs at least vehicle, road "
                          "and scenario")
    if isinstance(data, dict) and "name" not in data:
        data = {**data, "name": name}
    if isinstance(data, dict):
        data = _resolve_scenarios(_class_alias(data))
    cfg: Config = build(Config, data, "")
    _choice(cfg.model, MODEL_KINDS, "model")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", cfg.name):
        raise ConfigError("name", f"use letters, digits, '_', '-', '.' only, got {cfg.name!r}")
    _validate_vehicle(cfg.vehicle, cfg.model)
    road = _validate_road(cfg.road, base)
    cfg = replace(cfg, scenario=replace(cfg.scenario, dt=_step(cfg.scenario.dt,
                                                               cfg.scenario.T, "scenario")))
    _check_repeat(road, cfg.scenario.T, cfg.wheelbase, "road")
    if not cfg.scenario.tol < 0.1:
        raise ConfigError("scenario.tol", f"a relative error, expected < 0.1, got "
                          f"{cfg.scenario.tol:g}")
    _validate_seats(cfg)
    legal = legal_metrics(cfg.seats)
    opt = _validate_optimize(cfg.optimize, cfg.vehicle, merge=not resolved, legal=legal)
    for k, val in cfg.vehicle.design.items():
        lo, hi = opt.bounds[k]
        if not lo <= val <= hi and cfg.optimize.start is None:
            # the default start is the vehicle's design, and it must lie in the box
            raise ConfigError(f"vehicle.{k}", f"{val:g} outside optimize.bounds.{k} "
                              f"[{lo:g}, {hi:g}]; widen the bounds or give optimize.start")
    if cfg.pareto is not None:
        _validate_pareto(cfg.pareto, legal)
    _choice(opt.aggregate, AGGREGATES, "optimize.aggregate")
    if (cfg.scenarios and cfg.pareto is not None and cfg.pareto.method == "weighted_sum"
            and opt.aggregate == "worst_case"):
        # a weighted sum of worst cases is not the worst case of the weighted sum the NLP
        # minimises: such points would not lie on the front of the aggregates
        raise ConfigError("pareto.method", "weighted_sum does not combine with "
                          "optimize.aggregate: worst_case; use epsilon")
    scenarios = _validate_scenarios(cfg, base, opt.constraints)
    return replace(cfg, road=road, optimize=opt, scenarios=scenarios)


def load_config(path: str | Path) -> Config:
    """Read and validate a YAML config file.

    Parameters
    ----------
    path : str or Path
        The YAML file. The study name defaults to the file's stem.

    Raises
    ------
    ConfigError
        If the file is missing or not YAML, or any value is bad.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(path), f"cannot read config: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        raise ConfigError(str(path), f"invalid YAML{line}: "
                          f"{getattr(exc, 'problem', None) or exc}") from None
    if data is None:
        raise ConfigError(str(path), "the file is empty (or only comments); a config needs "
                          "at least vehicle, road and scenario")
    return config_from_dict(data, base=path.parent, name=path.stem)


def validate(cfg: Config) -> Config:
    """Check a :class:`Config` made in Python (say by ``dataclasses.replace``) exactly as
    a loaded file is checked, and return it resolved.

    Raises
    ------
    ConfigError
        On the first bad value, naming its key path (``vehicle.mass: must be > 0``).
    """
    if not isinstance(cfg, Config):
        raise ConfigError("<top>", f"expected a Config, got {type(cfg).__name__}")
    return config_from_dict(config_to_dict(cfg), name=cfg.name, resolved=True)


def config_to_dict(cfg: Any) -> Any:
    """The resolved config as plain JSON/YAML-ready data (tuples become lists)."""
    if is_dataclass(cfg):
        return {f.name: config_to_dict(getattr(cfg, f.name)) for f in fields(cfg)}
    if isinstance(cfg, dict):
        return {k: config_to_dict(v) for k, v in cfg.items()}
    if isinstance(cfg, tuple | list):
        return [config_to_dict(v) for v in cfg]
    return cfg
