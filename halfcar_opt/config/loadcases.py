"""Load cases: payloads (the laden vehicle's mass, CG and inertia), seats, limits merged
per scenario, and each scenario as a single-scenario config."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from halfcar_opt.config.schema import ConfigError, choice
from halfcar_opt.config.sections import (
    Config,
    Limit,
    PayloadItem,
    ScenarioSpec,
    SeatConfig,
    VehicleConfig,
)
from halfcar_opt.names import (
    COMFORT_METRICS,
    METRICS,
    metric_info,
    seat_metric_names,
)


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


def merge_limits(base: dict[str, Limit], given: dict[str, Limit | None], at: str,
                  legal: tuple[str, ...] = tuple(METRICS)) -> dict[str, Limit]:
    """``given`` merged onto ``base`` (``None`` removes a limit), each one checked;
    ``legal`` the metric names the config offers."""
    cons = dict(base)
    for k, lim in given.items():
        choice(k, legal, at)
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


def class_alias(data: dict) -> dict:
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


def resolve_scenarios(data: dict) -> dict:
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
            for key in ("dampers", "bump_stops"):  # a case's parts, axle by axle
                top, own = data.get(key), sc.get(key)
                if isinstance(top, dict) and isinstance(own, dict):
                    sc[key] = {a: {**top[a], **own[a]} if isinstance(top.get(a), dict)
                               and isinstance(own.get(a), dict) else own.get(a, top.get(a))
                               for a in dict.fromkeys([*top, *own])}
                elif key not in sc and top is not None:
                    sc[key] = top
        out.append(sc)
    return {**data, "scenarios": out}


def scenario_configs(cfg: Config) -> list[tuple[ScenarioSpec, Config]]:
    """Each load case as a single-scenario config: the laden vehicle, the scenario's road,
    moment and horizon, and its own constraints (no sweep, no scenario list)."""
    out = []
    for sc in cfg.scenarios or ():
        v = laden(cfg.vehicle, cfg.payloads[sc.payload] if sc.payload else ())
        if sc.contact_length is not None:
            v = replace(v, contact_length=sc.contact_length)
        own = merge_limits(cfg.optimize.constraints, sc.constraints, "",
                            legal_metrics(cfg.seats))
        # the seats stay where they are on the body; measured from the laden CG
        seats = comfort_seats(cfg)
        seats = tuple(SeatConfig(n, x + v.Lf - cfg.vehicle.Lf) for n, x in seats) or None
        opt = replace(cfg.optimize, constraints=own, start=cfg.optimize.start
                      or cfg.design)
        out.append((sc, replace(cfg, name=f"{cfg.name}-{sc.name}", vehicle=v, road=sc.road,
                                moment=sc.moment, scenario=replace(
                                    cfg.scenario, T=sc.T,
                                    dt=cfg.scenario.dt if sc.dt is None else sc.dt),
                                optimize=opt, pareto=None, scenarios=None, payloads={},
                                seats=seats, dampers=sc.dampers if sc.dampers is not None
                                else cfg.dampers, bump_stops=sc.bump_stops
                                if sc.bump_stops is not None else cfg.bump_stops)))
    return out
