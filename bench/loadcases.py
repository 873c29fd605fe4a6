"""Benchmark: the cost of one design for N load cases, N = 1, 2, 4, 8, in one run.

    python bench/loadcases.py [--model rigid] [--repeat 3] [--counts 1,2,4,8]

The study is the Avalon on the hump (``configs/avalon_paper.yaml`` for the rigid model,
``configs/avalon.yaml`` for the tyre model) with N scenarios: speeds spread over 10 to
30 km/h, every other one fully laden (``configs/avalon_loadcases.yaml``'s payload), each
with the bump stop (``d_max <= 0.10 m``) and the static-deflection limits. Each count is
timed as ``halfcar-opt`` runs it (the studies with their automatic steps, the joint NLP's
build, the solve from the default start), in a fresh ``Study`` per repeat; the
median of the repeats is printed with the time per scenario and per RK4 step per IPOPT
iteration, which is what "linear in N" means: the KKT matrix stays banded block by block,
so each iteration costs the sum of the blocks, and only the iteration count may grow.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from pathlib import Path

import yaml

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.study.study import Study

ROOT = Path(__file__).resolve().parents[1]
#: The whole single-event rigid study as issue 8 measured it cold (s): the target that an
#: 8-scenario study must beat.
TODAY_ONE_SCENARIO_S = 8.6


def study_doc(model: str, n: int) -> dict:
    """The Avalon with ``n`` load cases."""
    base = yaml.safe_load((ROOT / "configs" / ("avalon_paper.yaml" if model == "rigid"
                                               else "avalon.yaml")).read_text())
    lc = yaml.safe_load((ROOT / "configs" / "avalon_loadcases.yaml").read_text())
    d = copy.deepcopy(base)
    d.pop("pareto", None)
    d["name"] = f"bench_{model}_{n}"
    d["payloads"] = {"laden": lc["payloads"]["laden"]}
    speeds = [10 + 20 * i / max(n - 1, 1) for i in range(n)]
    d["scenarios"] = [{"name": f"case{i}_{v:.0f}kmh", "road": {"speed": v / 3.6},
                       **({"payload": "laden"} if i % 2 else {})}
                      for i, v in enumerate(speeds)]
    return d


def run_once(model: str, n: int) -> dict:
    t0 = time.perf_counter()
    lc = Study(config_from_dict(study_doc(model, n)))
    lc.baseline()
    t1 = time.perf_counter()
    prob = lc.problem()
    t2 = time.perf_counter()
    sol = lc.optimize()
    t3 = time.perf_counter()
    steps = sum(st.grid.N for st in lc.scenarios.values())
    return {"setup": t1 - t0, "build": t2 - t1, "solve": t3 - t2, "total": t3 - t0,
            "iterations": sol.iterations, "status": sol.status, "steps": steps,
            "variables": prob.n_var, "J": sol.J,
            "us_per_step_iter": 1e6 * sol.solve_s / max(sol.iterations, 1) / steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="rigid", choices=("rigid", "tyre"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--counts", default="1,2,4,8")
    args = ap.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    rows = {}
    for n in counts:
        runs = [run_once(args.model, n) for _ in range(args.repeat)]
        med = {k: statistics.median(r[k] for r in runs) for k in
               ("setup", "build", "solve", "total", "us_per_step_iter")}
        rows[n] = {**runs[0], **med}
    print(f"\n{args.model} model, medians of {args.repeat} (2-core machine; noisy)")
    print(f"{'N':>3}{'steps':>8}{'vars':>8}{'iter':>6}{'setup s':>9}{'build s':>9}"
          f"{'solve s':>9}{'total s':>9}{'per case s':>11}{'us/step/it':>11}{'vs N=1':>8}")
    one = rows[counts[0]]["total"] / counts[0]
    for n, r in rows.items():
        print(f"{n:3d}{r['steps']:8d}{r['variables']:8d}{r['iterations']:6d}{r['setup']:9.2f}"
              f"{r['build']:9.2f}{r['solve']:9.2f}{r['total']:9.2f}{r['total'] / n:11.2f}"
              f"{r['us_per_step_iter']:11.1f}{r['total'] / n / one:8.2f}")
    for n, r in rows.items():
        if r["status"] != "Solve_Succeeded":
            print(f"N={n}: IPOPT {r['status']}")
    if 8 in rows:
        t8 = rows[8]["total"]
        verdict = "met" if t8 < TODAY_ONE_SCENARIO_S else "MISSED"
        print(f"8 scenarios: {t8:.2f} s against one scenario's {TODAY_ONE_SCENARIO_S} s before "
              f"(issue 8, cold): {verdict} ({TODAY_ONE_SCENARIO_S / t8:.2f}x)")


if __name__ == "__main__":
    main()
