"""Benchmark: a ride design for an ISO 8608 road from its exact stationary statistics.

    python bench/stationary.py [--repeat 3] [--speed 27.78] [--road B]

The problem: the Avalon (4-DOF) at 100 km/h on a class B road, minimise
``a_wz / a_wz(p0) + l_rms / l_rms(p0)`` (the driver's Wk-weighted RMS acceleration at
``x = -0.12 m`` and the RMS dynamic tyre load, both exact stationary values over the
ISO 8608 band) in the default box under the static-deflection limits.

* ours: ``halfcar_opt.study.study.Study`` with ``statistics: exact``; the block of stationary
  metrics has no shooting, IPOPT works on the design alone with exact derivatives of the
  frequency integral (:mod:`halfcar_opt.numerics.stationary`). Timed as the NLP's build plus the
  solve from the vehicle's design; the study's set-up and baseline (the time-domain
  scenario that the tool builds beside the exact statistics) are timed too and printed,
  with the whole from the config against numpy + SLSQP.
* numpy + SLSQP: what a skilled practitioner writes: the mass, damping and stiffness
  matrices in numpy, the frequency response of every frequency in one batched
  ``np.linalg.solve``, the Wk weighting from the standard's formula, the same
  frequency nodes (so the same quadrature), SLSQP with forward-difference gradients, the
  static-deflection limits as bounds on the springs. Timed from the first evaluation.

Both optima are re-scored by the numpy evaluator; the ratio is the median time of
numpy + SLSQP over ours.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import minimize

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.model.iso2631 import WK
from halfcar_opt.numerics.stationary import DELAY_PANELS, PANELS_PER_DECADE, frequency_rule
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

ROOT = Path(__file__).resolve().parents[1]


def config(speed: float, road: str):
    d = yaml.safe_load((ROOT / "configs" / "avalon.yaml").read_text())
    d.pop("pareto")
    # the linear car (exact stationary statistics hold for it alone): the linear tyre,
    # symmetric linear dampers, no stops, point contact
    d = {k: v for k, v in d.items() if k not in ("dampers", "bump_stops")}
    d["vehicle"] = {**d["vehicle"], "contact": "linear", "contact_length": 0.0}
    d["name"] = "bench_stationary"
    d["moment"] = {"M0": 0.0, "t_on": 0.0}
    d["road"] = {"kind": "iso8608", "class": road, "speed": speed, "fade": 50.0}
    d["scenario"] = {"T": 6.0, "dt": "auto"}
    d["seats"] = [{"name": "driver", "x": -0.12}]
    d["optimize"]["weights"] = {"a_wz": 0.5, "l_rms": 0.5}
    d["optimize"]["constraints"] = {"d_max": None, "static_defl_f": {"max": 0.15},
                                    "static_defl_r": {"max": 0.15}}
    return config_from_dict(d)


class NumpyRide:
    """The two metrics in vectorised numpy on the given spatial-frequency nodes."""

    def __init__(self, cfg, n: np.ndarray, w: np.ndarray) -> None:
        v = cfg.vehicle
        self.v, self.speed, self.x = v, cfg.road.speed, cfg.seats[0].x
        gd = 64e-6 * 4.0 ** "ABCDEFGH".index(cfg.road.iso_class)
        self.g = w * gd * (n / 0.1) ** -2.0
        self.s = 2j * np.pi * cfg.road.speed * n
        self.Wk = WK.analogue(cfg.road.speed * n)  # the standard's formula
        self.delay = np.exp(-self.s * (v.Lf + v.Lr) / cfg.road.speed)
        self.Tf = v.mass * 9.81 * v.Lr / (v.Lf + v.Lr) + 2 * v.muf * 9.81
        self.Tr = v.mass * 9.81 * v.Lf / (v.Lf + v.Lr) + 2 * v.mur * 9.81
        self.evaluations = 0

    def metrics(self, p: np.ndarray) -> tuple[float, float]:
        self.evaluations += 1
        v, (Kf, Kr, Cf, Cr) = self.v, p
        Lf, Lr, kt = v.Lf, v.Lr, 2 * v.kt

        def mat(a, b):
            return np.array([[2 * (a + b), -2 * a * Lf + 2 * b * Lr, -2 * a, -2 * b],
                             [-2 * a * Lf + 2 * b * Lr, 2 * (a * Lf**2 + b * Lr**2),
                              2 * a * Lf, -2 * b * Lr],
                             [-2 * a, 2 * a * Lf, 2 * a, 0.0], [-2 * b, -2 * b * Lr, 0.0, 2 * b]])
        K = mat(Kf, Kr) + np.diag([0, 0, kt, kt])
        C, M = mat(Cf, Cr), np.diag([v.mass, v.Iyy, 2 * v.muf, 2 * v.mur])
        s = self.s[:, None, None]
        Z = s**2 * M + s * C + K  # (nf, 4, 4)
        F = np.zeros((len(self.s), 4), complex)
        F[:, 2], F[:, 3] = kt, kt * self.delay
        q = np.linalg.solve(Z, F[..., None])[..., 0]
        acc = self.s[:, None] ** 2 * q
        a_w = self.Wk * (acc[:, 0] - self.x * acc[:, 1])
        tf, tr = kt * (1 - q[:, 2]) / self.Tf, kt * (self.delay - q[:, 3]) / self.Tr
        a_wz = np.sqrt(np.sum(self.g * np.abs(a_w) ** 2))
        l_rms = np.sqrt(np.sum(self.g * (np.abs(tf) ** 2 + np.abs(tr) ** 2) / 2))
        return float(a_wz), float(l_rms)


def ours(cfg):
    t0 = time.perf_counter()
    st = Study(cfg)
    t1 = time.perf_counter()
    st.baseline()
    t2 = time.perf_counter()
    sol = st.optimize()
    t3 = time.perf_counter()
    return {"design": design_vector(sol.design), "time": t3 - t2, "setup": t1 - t0,
            "baseline": t2 - t1,
            "iterations": sol.iterations, "status": sol.status,
            "build": sol.stats["build_s"], "solve": sol.stats["solve_s"]}


def numpy_slsqp(cfg, n, w):
    t0 = time.perf_counter()
    ev = NumpyRide(cfg, n, w)
    p0 = design_vector(cfg.vehicle.design)
    a0, l0 = ev.metrics(p0)
    v = cfg.vehicle
    Wf, Wr = v.mass * 9.81 * v.Lr / (v.Lf + v.Lr), v.mass * 9.81 * v.Lf / (v.Lf + v.Lr)
    b = cfg.optimize.bounds
    # the static-deflection limits W/(2K) <= 0.15 m as lower bounds on the springs
    lo = [max(b["Kf"][0], Wf / 0.3), max(b["Kr"][0], Wr / 0.3), b["Cf"][0], b["Cr"][0]]
    hi = [b["Kf"][1], b["Kr"][1], b["Cf"][1], b["Cr"][1]]

    def J(x):
        a, lr = ev.metrics(x * p0)
        return 0.5 * a / a0 + 0.5 * lr / l0

    res = minimize(J, np.ones(4), method="SLSQP",
                   bounds=list(zip(np.array(lo) / p0, np.array(hi) / p0, strict=True)),
                   options={"ftol": 1e-12, "maxiter": 200})
    return {"design": res.x * p0, "time": time.perf_counter() - t0,
            "evaluations": ev.evaluations, "status": res.message}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--speed", type=float, default=100 / 3.6)
    ap.add_argument("--road", default="B")
    args = ap.parse_args()
    cfg = config(args.speed, args.road)
    st = Study(cfg)
    n = st.scenarios[cfg.name].stationary.n
    L = cfg.vehicle.Lf + cfg.vehicle.Lr
    n2, w2 = frequency_rule(*cfg.road.band, PANELS_PER_DECADE, DELAY_PANELS / L)
    assert np.allclose(n, n2)
    judge = NumpyRide(cfg, n2, w2)
    p0 = design_vector(cfg.vehicle.design)
    a0, l0 = judge.metrics(p0)

    def score(p):
        a, lr = judge.metrics(p)
        return 0.5 * a / a0 + 0.5 * lr / l0

    runs = {"ours (IPOPT, exact AD)": [ours(cfg) for _ in range(args.repeat)],
            "numpy + SLSQP (FD)": [numpy_slsqp(cfg, n2, w2) for _ in range(args.repeat)]}
    med = {k: statistics.median(r["time"] for r in v) for k, v in runs.items()}
    print(f"{len(n)} frequency nodes; class {args.road} at {args.speed * 3.6:.0f} km/h; "
          f"medians of {args.repeat}")
    for k, v in runs.items():
        r = v[0]
        extra = (f"{r['iterations']} it (build {r['build']:.3f} s, solve {r['solve']:.3f} s; "
                 f"not timed: the study's set-up {r['setup']:.2f} s, its baseline "
                 f"{r['baseline']:.2f} s)"
                 if "iterations" in r else f"{r['evaluations']} evaluations")
        print(f"{k:26s} {med[k]:7.3f} s  J {score(r['design']):.8f}  {extra}  "
              f"design {np.round(r['design']).tolist()}")
    ratio = med["numpy + SLSQP (FD)"] / med["ours (IPOPT, exact AD)"]
    print(f"ratio numpy+SLSQP / ours: {ratio:.3f} (below 1: numpy + SLSQP is faster)")
    whole = statistics.median(r["setup"] + r["baseline"] + r["time"]
                              for r in runs["ours (IPOPT, exact AD)"])
    print(f"ours from the config (the study's set-up, its baseline, the optimisation): "
          f"{whole:.3f} s, ratio numpy+SLSQP / that {med['numpy + SLSQP (FD)'] / whole:.3f}")


if __name__ == "__main__":
    main()
