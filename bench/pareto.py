"""Benchmark: our Pareto sweep against pymoo's NSGA-II on the same objectives and limits.

    python bench/pareto.py [--config configs/avalon_paper.yaml] [--points 25]
                           [--factor 10] [--workers 2]

For a 2-D (a_rms, d_max) and a 3-D (a_rms, d_max, l_rms) front: our epsilon-constraint
sweep (warm-started, and once cold-started for comparison), then NSGA-II whose every
evaluation is a forward simulation (our RK4 simulator, the fastest we have), given
``factor`` times our wall time. Both fronts are scored by the exact hypervolume against
the same reference point (our anchors' nadir + 10 % of the range). Requires pymoo.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import tempfile
import time
from pathlib import Path

import numpy as np

from halfcar_opt.config import Config, ParetoConfig, load_config
from halfcar_opt.names import DESIGN_NAMES
from halfcar_opt.pareto import hypervolume, make_front, non_dominated
from halfcar_opt.study import Study
from halfcar_opt.sweep import run_sweep

REPO = Path(__file__).resolve().parents[1]
_STUDY: dict[str, Study] = {}


def _evaluate(args: tuple[Config, np.ndarray, tuple[str, ...]]) -> np.ndarray:
    """One design -> objectives and constraint violations (<= 0 feasible), in a worker."""
    cfg, p, obj = args
    st = _STUDY.get(cfg.name) or _STUDY.setdefault(cfg.name, Study(cfg, threads=1))
    m = st.metrics(p)
    g = [m[k] - hi for k, (lo, hi) in st.limits.items() if hi is not None]
    g += [lo - m[k] for k, (lo, hi) in st.limits.items() if lo is not None]
    return np.array([m[k] for k in obj] + g)


def nsga2(cfg: Config, obj: tuple[str, ...], seconds: float, workers: int, pop: int = 40):
    """NSGA-II on the design box, stopped after ``seconds``; returns its feasible front."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize
    from pymoo.termination import get_termination

    o = cfg.optimize
    lo = np.array([o.bounds[k][0] for k in DESIGN_NAMES])
    hi = np.array([o.bounds[k][1] for k in DESIGN_NAMES])
    n_con = sum((lim[0] is not None) + (lim[1] is not None)
                for lim in ((c.min, c.max) for c in o.constraints.values()))
    pool = multiprocessing.get_context("spawn").Pool(workers)
    evals = [0]

    class Suspension(Problem):
        def __init__(self):
            super().__init__(n_var=4, n_obj=len(obj), n_ieq_constr=n_con, xl=lo, xu=hi)

        def _evaluate(self, X, out, *args, **kwargs):
            R = np.array(pool.map(_evaluate, [(cfg, x, obj) for x in X]))
            evals[0] += len(X)
            out["F"], out["G"] = R[:, :len(obj)], R[:, len(obj):]

    t0 = time.perf_counter()
    res = minimize(Suspension(), NSGA2(pop_size=pop), get_termination("time", seconds),
                   seed=1, verbose=False)
    wall = time.perf_counter() - t0
    pool.close()
    F = res.F if res.F is not None else np.zeros((0, len(obj)))
    F = np.atleast_2d(F)
    return F[non_dominated(F)], evals[0], wall


def ours(cfg: Config, workers: int, warm: bool):
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = run_sweep(cfg, Path(d) / "j.jsonl", workers=workers, quiet=True, warm_start=warm)
        wall = time.perf_counter() - t0
    obj = tuple(cfg.pareto.objectives)
    u = np.array([res.utopia[k] for k in obj])
    n = np.array([res.nadir[k] for k in obj])
    return res, make_front(res.records, obj, u, n), wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(REPO / "configs" / "avalon_paper.yaml"))
    ap.add_argument("--points", type=int, default=25)
    ap.add_argument("--factor", type=float, default=10.0,
                    help="NSGA-II gets this many times our wall time")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dt", type=float, default=None,
                    help="RK4 step for both methods (default: the config's)")
    args = ap.parse_args()
    base = load_config(args.config)
    if args.dt:
        base = dataclasses.replace(base, scenario=dataclasses.replace(base.scenario, dt=args.dt))
    for obj in (("a_rms", "d_max"), ("a_rms", "d_max", "l_rms")):
        cfg = dataclasses.replace(base, pareto=ParetoConfig(objectives=obj, points=args.points))
        res, front, wall = ours(cfg, args.workers, warm=True)
        res_c, front_c, wall_c = ours(cfg, args.workers, warm=False)
        its = sum(r["iterations"] for r in res.records)
        its_c = sum(r["iterations"] for r in res_c.records)
        F_n, n_eval, wall_n = nsga2(cfg, obj, args.factor * wall, args.workers)
        ref = front.reference
        hv, hv_n = front.hypervolume, hypervolume(F_n, ref)
        print(f"\n=== {cfg.name}, {len(obj)}-D front {obj}, dt {cfg.scenario.dt * 1e3:g} ms, "
              f"{args.workers} workers, reference {np.round(ref, 5)}")
        print(f"{'method':34s}{'wall s':>9s}{'evals':>10s}{'front':>7s}{'hypervolume':>14s}")
        print(f"{'ours, warm-started':34s}{wall:9.1f}{len(res.records):>10d}"
              f"{len(front.ids):7d}{hv:14.6g}   ({its} IPOPT iterations)")
        print(f"{'ours, cold-started':34s}{wall_c:9.1f}{len(res_c.records):>10d}"
              f"{len(front_c.ids):7d}{front_c.hypervolume:14.6g}   ({its_c} IPOPT iterations)")
        print(f"{'NSGA-II (pop 40), forward sims':34s}{wall_n:9.1f}{n_eval:10d}{len(F_n):7d}"
              f"{hv_n:14.6g}")
        print(f"ratios: NSGA-II time / ours {wall_n / wall:.1f}, hypervolume ours / NSGA-II "
              f"{hv / hv_n if hv_n else float('inf'):.4f}; cold / warm sweep time "
              f"{wall_c / wall:.2f}")


if __name__ == "__main__":
    main()
