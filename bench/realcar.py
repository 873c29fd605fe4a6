"""Benchmark: the real car's parts against the linear car, on the same study, in one run.

    python bench/realcar.py [--repeat 3]

The study is ``configs/avalon.yaml`` without its sweep, solved as ``halfcar-opt`` solves
it (``halfcar_opt.study.optimum.solve``: the automatic step, the NLP's build and solve,
the accuracy checks, the step refinements and the smoothing homotopy, the exact
re-simulation), once with the shipped parts (unilateral tyre, asymmetric dampers with a
knee, bump stops, footprint) and once with the linear car (``contact: linear``, no
``dampers``, no ``bump_stops``, point contact). The median of the repeats is printed for
each, with the part of it in IPOPT and the ratio real / linear. Target (issue 16): the
optimisation within 1.5x the linear model's time.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from pathlib import Path

import yaml

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.study.optimum import solve
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1.5


def docs() -> dict[str, dict]:
    """The shipped study as it is (``real``) and as the linear car (``linear``)."""
    real = yaml.safe_load((ROOT / "configs" / "avalon.yaml").read_text())
    real.pop("pareto", None)
    lin = copy.deepcopy(real)
    for k in ("dampers", "bump_stops"):
        lin.pop(k, None)
    lin["vehicle"]["contact"] = "linear"
    lin["vehicle"]["contact_length"] = 0.0
    return {"linear": lin, "real": real}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rows = {}
    for name, doc in docs().items():
        times, ipopt, last = [], [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            opt, st = solve(Study(config_from_dict(copy.deepcopy(doc), name=name)),
                            sensitivity=False)
            times.append(time.perf_counter() - t0)
            ipopt.append(opt.solution.solve_s)
            last = (opt, st)
        opt, st = last
        sc = next(iter(st.scenarios.values()))
        rows[name] = (statistics.median(times), statistics.median(ipopt), opt, sc)
        print(f"{name:7s} whole solve {rows[name][0]:6.2f} s (median of {args.repeat}), "
              f"IPOPT {rows[name][1]:5.2f} s, {opt.solution.iterations} iterations, "
              f"dt {sc.dt * 1e3:g} ms, J {opt.J:.6f}, {opt.status}")
    ratio = rows["real"][0] / rows["linear"][0]
    print(f"real / linear: {ratio:.2f}x (target <= {TARGET}x: "
          f"{'met' if ratio <= TARGET else 'missed'})")
    sc = rows["real"][3]
    tr = sc.simulator.run(design_vector(rows["real"][2].design))
    print(f"real car at the optimum: the exact simulator's grid {tr.grid.N} steps (base "
          f"{sc.grid.N}); smoothing {sc.step.smoothing_dict()}")


if __name__ == "__main__":
    main()
