"""The car's non-linear parts in a config: damper laws, bump stops, and the airborne
time, which needs a tyre that can lift (docs/model.md, "The real car")."""

from __future__ import annotations

from halfcar_opt.config.schema import ConfigError
from halfcar_opt.config.sections import (
    BumpStopsConfig,
    Config,
    DampersConfig,
    OptimizeConfig,
    ScenarioSpec,
)


def validate_parts(dampers: DampersConfig | None, stops: BumpStopsConfig | None,
                   at: str = "") -> None:
    """The damper laws and bump stops of a config (or of a load case, ``at`` its key
    path prefix): a knee needs a blow-off slope and the reverse, a stop needs a rate."""
    pre = f"{at}." if at else ""
    for axle in ("front", "rear"):
        d = getattr(dampers, axle) if dampers is not None else None
        if d is not None:
            key = f"{pre}dampers.{axle}"
            if d.knee is not None and d.blowoff is None:
                raise ConfigError(f"{key}.knee", "a knee needs blowoff (the slope beyond it "
                                  "over the low-speed one; 1 would change nothing)")
            if d.blowoff is not None and d.knee is None:
                raise ConfigError(f"{key}.blowoff", "blowoff needs a knee (the suspension "
                                  "speed, m/s, beyond which it applies)")
        b = getattr(stops, axle) if stops is not None else None
        if b is not None and not (b.k1 > 0 or b.k3 > 0):
            raise ConfigError(f"{pre}bump_stops.{axle}", "a stop with k1 = k3 = 0 exerts "
                              "no force; give k1 and/or k3 > 0, or leave the axle out")


def airborne_needs_contact(cfg: Config, opt: OptimizeConfig,
                            scenarios: tuple[ScenarioSpec, ...] | None) -> None:
    """The airborne time exists only where a wheel can fly: the tyre model with the
    unilateral tyre."""
    if cfg.model == "tyre" and cfg.vehicle.contact == "unilateral":
        return
    uses = ["optimize.weights.t_air" for w in [opt.weights.get("t_air", 0)] if w]
    uses += ["optimize.constraints.t_air"] if "t_air" in opt.constraints else []
    uses += ["pareto.objectives"] if cfg.pareto and "t_air" in cfg.pareto.objectives else []
    uses += [f"scenarios[{i}].constraints.t_air" for i, sc in enumerate(scenarios or ())
             if sc.constraints.get("t_air") is not None]
    if uses:
        raise ConfigError(uses[0], "t_air (the airborne time) needs a wheel that can leave "
                          "the road: model tyre with vehicle.contact: unilateral")
