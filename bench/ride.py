"""Benchmark: the ride study's optimum against issue 17's target, with IPOPT's barrier
parameter oracles side by side, in one run.

    python bench/ride.py [--repeat 3] [--oracles probing,quality-function] [--whole]

The study is ``configs/avalon_ride.yaml`` (three load cases, the driver's ISO 2631-1
filters in the NLP, exact stationary statistics on the two random roads) without its
sweep. Its optimum is solved as ``halfcar-opt`` solves it
(``halfcar_opt.study.study.Study.optimize``: the NLP's build, the start and the solve
with its screen), once per oracle. The shipped config takes ``probing``;
``quality-function`` is IPOPT's default. For each: the median time, the IPOPT
iterations, the function evaluations' share, J and the design; the ratio to the target
(issue 17: the optimum in at most 15 s).

With ``--whole``, the whole ``halfcar-opt configs/avalon_ride.yaml`` process is timed
too (its sweep, sensitivities, exact re-simulations, figures and files; the sweep starts
beside the optimum), against the target of the whole run (at most 60 s).

The kernels compile in the background on a first run: run it twice, and quote the
second.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.study.study import Study

ROOT = Path(__file__).resolve().parents[1]
TARGET = 15.0
#: Issue 17's target for the whole run, with its sweep (s).
TARGET_WHOLE = 60.0


def config(oracle: str):
    """The shipped ride study without its sweep, with the barrier parameter's oracle."""
    d = yaml.safe_load((ROOT / "configs" / "avalon_ride.yaml").read_text())
    d.pop("pareto", None)
    d["optimize"]["ipopt"] = {**(d["optimize"].get("ipopt") or {}), "mu_oracle": oracle}
    return config_from_dict(d)


def run(oracle: str) -> dict:
    """One optimum: its time, iterations, evaluations' time, J and design."""
    st = Study(config(oracle))
    st.baseline()
    t0 = time.perf_counter()
    sol = st.optimize()
    wall = time.perf_counter() - t0
    stats = st.problem().solver.stats()
    evals = sum(v for k, v in stats.items() if k.startswith("t_wall_nlp"))
    return {"time": wall, "iterations": sol.iterations, "evals": evals, "J": sol.J,
            "status": sol.status, "design": sol.design, "build": sol.stats["build_s"],
            "solve": sol.stats["solve_s"]}


def whole() -> float:
    """One whole ``halfcar-opt configs/avalon_ride.yaml`` process, into a throwaway folder
    (s)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "halfcar_opt.cli", "run",
                        str(ROOT / "configs" / "avalon_ride.yaml"), "--out",
                        str(Path(tmp) / "out"), "--quiet"], check=True)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--oracles", default="probing,quality-function")
    ap.add_argument("--whole", action="store_true", help="time the whole run too")
    args = ap.parse_args()
    oracles = args.oracles.split(",")
    runs: dict[str, list[dict]] = {o: [] for o in oracles}
    for _ in range(args.repeat):  # interleaved: the machine's drift hits both alike
        for o in oracles:
            runs[o].append(run(o))
    print(f"configs/avalon_ride.yaml, the optimum alone; medians of {args.repeat}")
    print(f"{'mu_oracle':18s} {'optimum s':>9s} {'build s':>7s} {'solve s':>7s} "
          f"{'evals s':>7s} {'its':>4s}  {'J':>14s}  design")
    med = {}
    for o, rs in runs.items():
        med[o] = statistics.median(r["time"] for r in rs)
        r = sorted(rs, key=lambda r: r["time"])[len(rs) // 2]
        design = ", ".join(f"{k} {v:.6g}" for k, v in r["design"].items())
        print(f"{o:18s} {med[o]:9.2f} {r['build']:7.2f} {r['solve']:7.2f} {r['evals']:7.2f} "
              f"{r['iterations']:4d}  {r['J']:.12f}  {design}  ({r['status']})")
    for o in oracles:
        print(f"{o}: {med[o] / TARGET:.2f}x the target of {TARGET:g} s "
              f"({'met' if med[o] <= TARGET else 'missed'})")
    if len(oracles) > 1:
        a, b = oracles[:2]
        print(f"ratio {b} / {a}: {med[b] / med[a]:.2f}")
    if args.whole:
        times = [whole() for _ in range(args.repeat)]
        t = statistics.median(times)
        print(f"the whole run (halfcar-opt configs/avalon_ride.yaml): median {t:.1f} s of "
              f"{', '.join(f'{x:.1f}' for x in times)}; {t / TARGET_WHOLE:.2f}x the target "
              f"of {TARGET_WHOLE:g} s ({'met' if t <= TARGET_WHOLE else 'missed'})")


if __name__ == "__main__":
    main()
