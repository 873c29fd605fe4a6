"""halfcar-opt from Python: simulate the Avalon, optimise its dampers and springs, look
at one time series, and try a heavier car. CI runs this file (tests/test_api.py).

Run it from the repository root: ``python examples/api_example.py [--dt 0.001]``.
"""

import argparse
import dataclasses
from pathlib import Path

import halfcar_opt as hc

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """The example; guarded below, as every script that may start worker processes
    (``hc.pareto(..., workers=2)``) must be: the workers re-import the script."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dt", type=float, default=0.001, help="RK4 step (s); CI uses 0.005")
    args = ap.parse_args()

    cfg = hc.load_config(ROOT / "configs" / "avalon_paper.yaml")
    cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=args.dt))

    # 1. The vehicle's own design: every metric, with its unit
    base = hc.simulate(cfg)
    for name in ("a_rms", "l_rms", "d_max", "min_tyre_load"):
        print(f"baseline {name:14s} {base.metrics[name]:10.5g} {base.units[name]}")

    # 2. The optimum of the config's problem (re-simulated by the forward simulator)
    opt = hc.optimize(cfg)
    print(f"IPOPT {opt.status}: J {opt.J_baseline:.4f} -> {opt.J:.4f}; active: {opt.active}")
    print("optimum design:", {k: round(v, 1) for k, v in opt.optimum.design.items()})

    # 3. Time series are numpy arrays with units; the peak body acceleration over the hump
    t, zdd = opt.optimum.series["t"], opt.optimum.series["zdd"]
    k = abs(zdd).argmax()
    print(f"peak |zdd| {abs(zdd[k]):.3f} {opt.optimum.series_units['zdd']} at t = {t[k]:.3f} s")

    # 3b. Modes of the optimum (the car linearised about rest) and the ride rules as limits
    for name, m in opt.optimum.modes.items():
        print(f"  mode {name}: {m['f_Hz']:.3f} Hz, damping ratio {m['zeta']:.3f}")
    flat = dataclasses.replace(cfg, optimize=dataclasses.replace(cfg.optimize, constraints={
        **cfg.optimize.constraints, "olley_ratio": hc.Limit(max=0.9),
        "zeta_bounce": hc.Limit(min=0.3)}))
    ride = hc.optimize(flat)
    print(f"flat ride (Olley <= 0.9, bounce damping >= 0.3): J {ride.J:.4f}, Olley ratio "
          f"{ride.optimum.metrics['olley_ratio']:.3f}, active: {ride.active}")

    # 4. A variant made in Python is validated like a file: a 200 kg heavier body
    heavy = dataclasses.replace(cfg, vehicle=dataclasses.replace(cfg.vehicle, mass=1770.0,
                                                                 Iyy=3070.0))
    print("heavier body, same suspension: a_rms",
          f"{hc.simulate(heavy).metrics['a_rms']:.4f} m/s^2")
    try:
        hc.simulate(cfg, design={"Cf": -100.0})
    except hc.ConfigError as exc:
        print("refused:", exc)

    # 5. Load cases: one design for the driver alone and a laden car, at two speeds
    laden = (hc.PayloadItem(name="rear passengers", mass=150.0, x=-1.02),
             hc.PayloadItem(name="luggage", mass=80.0, x=-2.07))
    cases = dataclasses.replace(cfg, payloads={"laden": laden}, scenarios=(
        hc.ScenarioSpec(name="alone_15kmh", road=cfg.road, T=cfg.scenario.T),
        hc.ScenarioSpec(name="laden_25kmh", road=dataclasses.replace(cfg.road, speed=25 / 3.6),
                        T=cfg.scenario.T, payload="laden")))
    both = hc.optimize(cases)  # one Optimization, every load case under .scenarios
    print(f"load cases: J {both.J_baseline:.4f} -> {both.J:.4f}; design",
          {k: round(v) for k, v in both.design.items()})
    for name, sim in both.optimum.scenarios.items():
        print(f"  {name}: a_rms {sim.metrics['a_rms']:.4f} m/s^2, "
              f"d_max {sim.metrics['d_max']:.4f} m")
    top = max(both.sensitivity["parameters"], key=lambda e: abs(e["design"]["Cr"]))
    print(f"  Cr moves most with {top['name']}: {top['design']['Cr']:+.1f} N s/m "
          f"{top['per_label']}")

    # 6. Ride comfort by ISO 2631-1 at a seat, and a random road of ISO 8608 with its exact
    #    stationary statistics (the RMS values from the frequency response, no sampling)
    # (the filters' 100 Hz band limit needs steps below 4.3 ms: dt auto chooses one)
    seat = dataclasses.replace(cfg, seats=(hc.SeatConfig(name="driver", x=-0.12),),
                               scenario=dataclasses.replace(cfg.scenario, dt="auto"))
    ride = hc.simulate(seat)
    print(f"driver's seat over the hump: a_wz {ride.metrics['a_wz']:.3f} m/s^2, VDV "
          f"{ride.metrics['vdv']:.3f} m/s^1.75, crest factor {ride.metrics['crest']:.1f}")
    rough = dataclasses.replace(seat, moment=dataclasses.replace(cfg.moment, M0=0.0),
                                road=hc.RoadConfig(kind="iso8608", iso_class="C", speed=20.0),
                                scenario=dataclasses.replace(seat.scenario, T=6.0))
    on_c = hc.simulate(rough)
    print(f"class C at 72 km/h: a_wz {on_c.metrics['a_wz']:.3f} m/s^2 exact, "
          f"{on_c.only.time_domain['a_wz']:.3f} from the 6 s run")


if __name__ == "__main__":
    main()
