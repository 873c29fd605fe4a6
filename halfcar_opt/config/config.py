"""YAML config -> frozen, validated dataclasses.

Validation happens once, here, at load: every error names the key path and the reason
(``vehicle.mass: must be > 0, got -5``), unknown keys are rejected with the legal ones
listed, and nothing downstream re-checks. All numbers are SI (m, s, kg, N, rad).
"""

from __future__ import annotations

import re
from dataclasses import fields, is_dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from halfcar_opt.config.schema import ConfigError, build, choice
from halfcar_opt.config.sections import (
    AGGREGATES,
    CONTACTS,
    ISO8608_CLASSES,
    ISO8608_DEFAULTS,
    MODEL_KINDS,
    PARETO_METHODS,
    ROAD_KINDS,
    STATISTICS,
    Config,
    Limit,
    MomentConfig,
    OptimizeConfig,
    ParetoConfig,
    PayloadItem,
    RoadConfig,
    ScenarioConfig,
    ScenarioSpec,
    SeatConfig,
    VehicleConfig,
    default_bounds,
    default_constraints,
)
from halfcar_opt.names import (
    COMFORT_METRICS,
    DESIGN_NAMES,
    RATIO_NAMES,
    metric_info,
)

__all__ = [
    "AGGREGATES",
    "ISO8608_CLASSES",
    "ISO8608_DEFAULTS",
    "MODEL_KINDS",
    "PARETO_METHODS",
    "ROAD_KINDS",
    "STATISTICS",
    "Config",
    "ConfigError",
    "Limit",
    "MomentConfig",
    "OptimizeConfig",
    "ParetoConfig",
    "PayloadItem",
    "RoadConfig",
    "ScenarioConfig",
    "ScenarioSpec",
    "SeatConfig",
    "VehicleConfig",
    "comfort_seats",
    "config_from_dict",
    "config_to_dict",
    "laden",
    "load_config",
    "scenario_configs",
    "validate",
]

from halfcar_opt.config.loadcases import (
    class_alias,
    comfort_seats,
    laden,
    legal_metrics,
    merge_limits,
    resolve_scenarios,
    scenario_configs,
)
from halfcar_opt.config.parts import metrics_need_their_parts, validate_parts
from halfcar_opt.config.roads import check_repeat, check_step_key, validate_road

#: Most points of one Pareto sweep.
MAX_POINTS = 1000

# --------------------------------------------------------------------------- semantics


def _validate_vehicle(v: VehicleConfig, model: str) -> VehicleConfig:
    """The vehicle checked for ``model``, with the tyre model's default contact."""
    if model == "tyre":
        for key in ("muf", "mur", "kt"):
            if getattr(v, key) is None:
                raise ConfigError(f"vehicle.{key}", "missing required key for model tyre")
        choice(v.contact or CONTACTS[0], CONTACTS, "vehicle.contact")
        return replace(v, contact=v.contact or CONTACTS[0])
    if v.contact is not None:
        raise ConfigError("vehicle.contact", "the rigid model has no wheel to lift off "
                          "(its wheel is massless, on the road); use model: tyre or drop "
                          "the key")
    return v


def _validate_scenarios(cfg: Config, base: Path | None, cons: dict[str, Limit]
                        ) -> tuple[ScenarioSpec, ...] | None:
    for name, items in cfg.payloads.items():
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
            raise ConfigError(f"payloads.{name}", "use letters, digits, '_', '-', '.' only")
        if not items:
            raise ConfigError(f"payloads.{name}", "an empty payload; give at least one mass")
        for j, item in enumerate(items):
            on_body(item.x, cfg.vehicle, f"payloads.{name}[{j}].x")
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
        road = validate_road(sc.road, base, f"{at}.road")
        check_repeat(road, sc.T, cfg.wheelbase, f"{at}.road")
        if sc.dt is None and cfg.scenario.dt != "auto" and cfg.scenario.dt > sc.T:
            raise ConfigError(f"{at}.T", f"horizon {sc.T:g} s is shorter than the step "
                              f"scenario.dt = {cfg.scenario.dt:g} s")
        sc = replace(sc, dt=None if sc.dt is None else check_step_key(sc.dt, sc.T, at))
        validate_parts(sc.dampers, sc.bump_stops, at)
        for axle in ("front", "rear") if cfg.free_ratios and sc.dampers else ():
            own, top = (getattr(d, axle) if d is not None else None
                        for d in (sc.dampers, cfg.dampers))
            if own is not None and own.rebound_ratio != (top.rebound_ratio if top else 1.0):
                raise ConfigError(f"{at}.dampers.{axle}.rebound_ratio", "the rebound "
                                  "ratios are design variables (optimize.bounds.Rf, Rr), "
                                  "one for every load case; set the baseline's in the "
                                  "top-level dampers")
        # checked as merged; kept as given (a change to optimize.constraints, null a
        # removal), so a resolved config validates to itself
        merge_limits(cons, sc.constraints, f"{at}.constraints", legal_metrics(cfg.seats))
        out.append(replace(sc, road=road))
    if not sum(sc.weight for sc in out) > 0:
        raise ConfigError("scenarios", "at least one scenario weight must be > 0")
    return tuple(out)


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
    for i, st in enumerate(cfg.seats):
        on_body(st.x, cfg.vehicle, f"seats[{i}].x")


#: How far ahead of the front axle and behind the rear axle the body reaches (m).
OVERHANG = 1.5


def on_body(x: float, v: VehicleConfig, at: str) -> None:
    """Refuse a position (m ahead of the CG) that is off the body: further than
    :data:`OVERHANG` beyond either axle."""
    if not -(v.Lr + OVERHANG) <= x <= v.Lf + OVERHANG:
        raise ConfigError(at, f"{x:g} m is off the body (the axles are at {v.Lf:g} and "
                          f"{-v.Lr:g} m; overhangs up to {OVERHANG:g} m)")


def seat_alias(data: dict) -> dict:
    """``<metric>@<first seat>`` -> ``<metric>`` for the ISO 2631-1 metrics, which the
    first seat's figures and series spell so (``a_wz@driver`` is ``a_wz``): both
    spellings are accepted in weights, limits and sweeps. ``a_rms@<seat>`` is a metric of
    its own and keeps its name."""
    seats = data.get("seats")
    if not isinstance(seats, list) or not seats or not isinstance(seats[0], dict):
        return data
    tail = f"@{seats[0].get('name')}"

    def fix(name: Any) -> Any:
        if isinstance(name, str) and name.endswith(tail) and \
                name.removesuffix(tail) in COMFORT_METRICS:
            return name.removesuffix(tail)
        return name

    def keys(d: Any) -> Any:
        return {fix(k): v for k, v in d.items()} if isinstance(d, dict) else d

    out = dict(data)
    if isinstance(out.get("optimize"), dict):
        o = out["optimize"] = dict(out["optimize"])
        for k in ("weights", "constraints"):
            if k in o:
                o[k] = keys(o[k])
    if isinstance(out.get("pareto"), dict):
        pc = out["pareto"] = dict(out["pareto"])
        if isinstance(pc.get("objectives"), list):
            pc["objectives"] = [fix(k) for k in pc["objectives"]]
        if "reference" in pc:
            pc["reference"] = keys(pc["reference"])
    if isinstance(out.get("scenarios"), list):
        out["scenarios"] = [{**sc, "constraints": keys(sc["constraints"])}
                            if isinstance(sc, dict) and "constraints" in sc else sc
                            for sc in out["scenarios"]]
    return out


def _validate_optimize(o: OptimizeConfig, base: dict[str, float], merge: bool,
                       legal: tuple[str, ...]) -> OptimizeConfig:
    for k, w in o.weights.items():
        choice(k, _objectives(legal), "optimize.weights")
        if w < 0:
            raise ConfigError(f"optimize.weights.{k}", f"must be >= 0, got {w:g}")
    if not sum(o.weights.values()) > 0:
        raise ConfigError("optimize.weights", "at least one weight must be > 0")
    bounds = default_bounds()
    for k, (lo, hi) in o.bounds.items():
        choice(k, (*DESIGN_NAMES, *RATIO_NAMES), "optimize.bounds")
        if not 0 < lo < hi:
            raise ConfigError(f"optimize.bounds.{k}", f"need 0 < lower < upper, got [{lo:g}, "
                              f"{hi:g}]")
        bounds[k] = (lo, hi)
    ratios = [k for k in RATIO_NAMES if k in bounds]
    if len(ratios) == 1:  # the two ratios are design variables together
        other = next(k for k in RATIO_NAMES if k not in bounds)
        raise ConfigError(f"optimize.bounds.{other}", f"needed with {ratios[0]}: the "
                          "rebound ratios are design variables together (a narrow range "
                          "holds one nearly fixed)")
    cons = merge_limits(default_constraints() if merge else {}, o.constraints,
                         "optimize.constraints", legal)
    start = o.start
    if start is not None:
        for k, val in start.items():
            choice(k, tuple(base), "optimize.start")
            lo, hi = bounds[k]
            if not lo <= val <= hi:
                raise ConfigError(f"optimize.start.{k}", f"{val:g} outside bounds [{lo:g}, {hi:g}]")
        start = {**base, **start}
    steps = o.shooting_steps
    if steps != "auto" and (isinstance(steps, bool) or not isinstance(steps, int)
                            or steps < 1):
        raise ConfigError("optimize.shooting_steps", f"expected 'auto' or a whole number "
                          f">= 1, got {steps!r}")
    return replace(o, bounds=bounds, constraints=cons, start=start)


def _validate_pareto(p: ParetoConfig, legal: tuple[str, ...]) -> None:
    choice(p.method, PARETO_METHODS, "pareto.method")
    if len(p.objectives) not in (2, 3) or len(set(p.objectives)) != len(p.objectives):
        raise ConfigError("pareto.objectives", f"need 2 or 3 distinct metrics, got "
                          f"{list(p.objectives)}")
    for k in p.objectives:
        choice(k, _objectives(legal), "pareto.objectives")
    if p.points < 2:
        raise ConfigError("pareto.points", f"must be >= 2, got {p.points}")
    if p.points > MAX_POINTS:
        raise ConfigError("pareto.points", f"{p.points} is more than {MAX_POINTS}: each is "
                          "an NLP solve (seconds to minutes); sweep in parts")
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
        data = resolve_scenarios(seat_alias(class_alias(data)))
    cfg: Config = build(Config, data, "")
    choice(cfg.model, MODEL_KINDS, "model")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", cfg.name):
        raise ConfigError("name", f"use letters, digits, '_', '-', '.' only, got {cfg.name!r}")
    cfg = replace(cfg, vehicle=_validate_vehicle(cfg.vehicle, cfg.model))
    validate_parts(cfg.dampers, cfg.bump_stops)
    road = validate_road(cfg.road, base)
    cfg = replace(cfg, scenario=replace(cfg.scenario, dt=check_step_key(cfg.scenario.dt,
                                                               cfg.scenario.T, "scenario")))
    check_repeat(road, cfg.scenario.T, cfg.wheelbase, "road")
    if not cfg.scenario.tol < 0.1:
        raise ConfigError("scenario.tol", f"a relative error, expected < 0.1, got "
                          f"{cfg.scenario.tol:g}")
    _validate_seats(cfg)
    legal = legal_metrics(cfg.seats)
    opt = _validate_optimize(cfg.optimize, cfg.design, merge=not resolved, legal=legal)
    for k, val in cfg.design.items():
        lo, hi = opt.bounds[k]
        if not lo <= val <= hi and cfg.optimize.start is None:
            # the default start is the vehicle's design, and it must lie in the box
            where = (f"dampers.{'front' if k == 'Rf' else 'rear'}.rebound_ratio"
                     if k in RATIO_NAMES else f"vehicle.{k}")
            raise ConfigError(where, f"{val:g} outside optimize.bounds.{k} "
                              f"[{lo:g}, {hi:g}]; widen the bounds or give optimize.start")
    if cfg.pareto is not None:
        _validate_pareto(cfg.pareto, legal)
    choice(opt.aggregate, AGGREGATES, "optimize.aggregate")
    if (cfg.scenarios and cfg.pareto is not None and cfg.pareto.method == "weighted_sum"
            and opt.aggregate == "worst_case"):
        # a weighted sum of worst cases is not the worst case of the weighted sum the NLP
        # minimises: such points would not lie on the front of the aggregates
        raise ConfigError("pareto.method", "weighted_sum does not combine with "
                          "optimize.aggregate: worst_case; use epsilon")
    scenarios = _validate_scenarios(cfg, base, opt.constraints)
    metrics_need_their_parts(cfg, opt, scenarios)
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
