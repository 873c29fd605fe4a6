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


def metrics_need_their_parts(cfg: Config, opt: OptimizeConfig,
                             scenarios: tuple[ScenarioSpec, ...] | None) -> None:
    """A metric of a part the model does not have is refused where it is used: the
    airborne time needs a wheel that can fly (the tyre model with the unilateral tyre),
    a wheel-hop damping ratio needs the wheels (the tyre model)."""
    tyre = cfg.model == "tyre"
    missing = {"t_air": None if tyre and cfg.vehicle.contact == "unilateral" else
               "t_air (the airborne time) needs a wheel that can leave the road: model tyre "
               "with vehicle.contact: unilateral"}
    for k in ("zeta_hop_f", "zeta_hop_r"):
        missing[k] = None if tyre else f"{k} (a wheel-hop mode) needs the wheels: model tyre"
    for k, why in missing.items():
        if why is None:
            continue
        uses = [f"optimize.weights.{k}" for w in [opt.weights.get(k, 0)] if w]
        uses += [f"optimize.constraints.{k}"] if opt.constraints.get(k) is not None else []
        uses += ["pareto.objectives"] if cfg.pareto and k in cfg.pareto.objectives else []
        uses += [f"scenarios[{i}].constraints.{k}" for i, sc in enumerate(scenarios or ())
                 if sc.constraints.get(k) is not None]
        if uses:
            raise ConfigError(uses[0], why)
