"""Benchmark: our default Pareto sweep against pymoo's NSGA-II, in one run.

    python bench/pareto.py [--config configs/avalon_paper.yaml] [--workers 2]
                           [--generations 150] [--pop 40]

Ours: exactly ``halfcar-opt pareto CONFIG`` (the default sweep, epsilon-constraint on
``a_rms, l_rms, d_max``, 25 points + 3 anchors, warm-started chains, ``dt: auto``) as a
process, wall time of the whole process. NSGA-II: population 40, 150 generations (a
fixed budget), every generation one batched call of the expert's affine-map RK4
(``bench/affine.py``) at 2 ms on the kink-aligned grid, its data built outside the timing;
the design box as bounds, ``d_max <= 0.10 m`` and the static-deflection limits as
constraints. Both final fronts are re-scored by our simulator on the accuracy-controlled
grid (so both are judged by one yardstick), normalised by the vehicle's own metrics, and
scored by the exact hypervolume against the reference point 1.1 in every objective.
Requires pymoo (``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from affine import AffineRK4

from halfcar_opt.config.config import load_config
from halfcar_opt.names import DESIGN_NAMES
from halfcar_opt.study.pareto import hypervolume, non_dominated
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

REPO = Path(__file__).resolve().parents[1]
OBJ = ("a_rms", "l_rms", "d_max")


def nsga2(cfg, generations: int, pop: int):
    """NSGA-II on the design box; returns its final feasible designs, evaluations, wall."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    sim = AffineRK4(dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario,
                                                                          dt=2e-3)))
    o, v = cfg.optimize, cfg.vehicle
    lo = np.array([o.bounds[k][0] for k in DESIGN_NAMES])
    hi = np.array([o.bounds[k][1] for k in DESIGN_NAMES])
    L = v.Lf + v.Lr
    W = np.array([v.mass * 9.81 * v.Lr / L, v.mass * 9.81 * v.Lf / L])
    d_lim = o.constraints["d_max"].max

    class Suspension(Problem):
        def __init__(self):
            super().__init__(n_var=4, n_obj=3, n_ieq_constr=3, xl=lo, xu=hi)

        def _evaluate(self, X, out, *args, **kwargs):
            F = sim.metrics(X.T)  # the whole population in one batch: (3, pop)
            out["F"] = F.T
            static = W[None, :] / (2 * X[:, :2])  # static deflection, m
            out["G"] = np.column_stack([F[2] - d_lim, static - 0.15])

    t0 = time.perf_counter()
    res = minimize(Suspension(), NSGA2(pop_size=pop), ("n_gen", generations), seed=1,
                   verbose=False)
    wall = time.perf_counter() - t0
    X = np.atleast_2d(res.X) if res.X is not None else np.zeros((0, 4))
    return X, sim.evals, wall


def ours(config: Path, workers: int):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "front"
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "halfcar_opt.cli", "pareto", str(config),
                        "--out", str(out), "--workers", str(workers), "--quiet"], check=True)
        wall = time.perf_counter() - t0
        pj = json.loads((out / "pareto.json").read_text())
    X = np.array([[d[k] for k in DESIGN_NAMES] for d in pj["front"]["designs"]])
    return X, pj, wall


def rescored_hv(st: Study, X: np.ndarray, f0: np.ndarray) -> tuple[float, int]:
    """Hypervolume of designs ``X`` re-simulated by ``st``, normalised by ``f0``, against
    the reference point 1.1; the infeasible ones (by the same simulation) dropped."""
    F = []
    for p in X:
        m = st.metrics(p)
        if all((lo is None or m[k] >= lo * (1 - 1e-9)) and (hi is None or m[k] <= hi * (1 + 1e-9))
               for k, (lo, hi) in st.scenario_limits[0].items()):
            F.append([m[k] for k in OBJ])
    F = np.array(F) / f0 if F else np.zeros((0, 3))
    F = F[non_dominated(F)] if len(F) else F
    return hypervolume(F, np.full(3, 1.1)), len(F)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(REPO / "configs" / "avalon_paper.yaml"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--generations", type=int, default=150)
    ap.add_argument("--pop", type=int, default=40)
    args = ap.parse_args()
    cfg = load_config(args.config)
    st = Study(cfg)
    base = st.metrics(design_vector(cfg.vehicle.design))
    f0 = np.array([base[k] for k in OBJ])
    X_o, pj, wall_o = ours(Path(args.config), args.workers)
    X_n, n_eval, wall_n = nsga2(cfg, args.generations, args.pop)
    hv_o, n_o = rescored_hv(st, X_o, f0)
    hv_n, n_n = rescored_hv(st, X_n, f0)
    print(f"=== {cfg.name}: 3-D front {OBJ}, objectives / vehicle's own, reference 1.1; "
          f"both re-scored on our {st.scenarios[cfg.name].dt * 1e3:g} ms grid")
    print(f"{'method':44s}{'wall s':>8s}{'evals':>9s}{'front':>7s}{'hypervolume':>13s}")
    print(f"{'ours: halfcar-opt pareto (whole process)':44s}{wall_o:8.1f}"
          f"{pj['points']['total']:>9d}{n_o:7d}{hv_o:13.6g}   (sweep alone "
          f"{pj['time_s']['wall']:.1f} s, {pj['points']['success']} solved)")
    print(f"{f'NSGA-II pop {args.pop}, {args.generations} gen, affine RK4 2 ms':44s}"
          f"{wall_n:8.1f}{n_eval:9d}{n_n:7d}{hv_n:13.6g}")
    print(f"ratios: NSGA-II time / ours {wall_n / wall_o:.2f}; hypervolume ours / NSGA-II "
          f"{hv_o / hv_n if hv_n else float('inf'):.4f}")


if __name__ == "__main__":
    main()
