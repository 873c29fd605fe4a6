"""Benchmark: our RK4 multiple-shooting + IPOPT solve of the Avalon design problem against
what a user would write instead, in one run.

    python bench/optimize.py [--models rigid,tyre] [--repeat 3] [--skip-ivp]

(a) scipy SLSQP, every evaluation a ``solve_ivp`` simulation (RK45, rtol 1e-6,
    max_step 5 ms so the 0.216 s hump is not stepped over), finite-difference gradients;
(b) an expert's version: SLSQP on a numpy fixed-step RK4 simulator (1 ms), vectorised
    over the designs of a finite-difference gradient so one batch gives J and its gradient.

Every optimum is re-scored by one accurate simulation (halfcar_opt.reference: DOP853,
rtol 1e-11, piecewise between kinks). Prints wall times (build included), optima, J,
the ratios, where our time goes, and how our solve grows with the number of intervals.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from halfcar_opt import api, app
from halfcar_opt.config import Config, load_config
from halfcar_opt.reference import Reference
from halfcar_opt.results import provenance
from halfcar_opt.study import Study, design_vector

REPO = Path(__file__).resolve().parents[1]
CONFIG = {"rigid": REPO / "configs" / "avalon_paper.yaml", "tyre": REPO / "configs" / "avalon.yaml"}


# ----------------------------------------------------------------------------- (a), (b)
class UserProblem:
    """The same objective and limits as ours, written the way a user would."""

    def __init__(self, cfg: Config, simulate):
        self.cfg, self.simulate = cfg, simulate
        v = cfg.vehicle
        L = v.Lf + v.Lr
        self.Wf, self.Wr = v.mass * 9.81 * v.Lr / L, v.mass * 9.81 * v.Lf / L
        self.p0 = design_vector(v.design)
        self.lo = np.array([cfg.optimize.bounds[k][0] for k in ("Kf", "Kr", "Cf", "Cr")])
        self.hi = np.array([cfg.optimize.bounds[k][1] for k in ("Kf", "Kr", "Cf", "Cr")])
        self.f0 = self.simulate(self.p0[:, None])[:, 0]
        self.evals = 0
        self._cache: dict[tuple, np.ndarray] = {}  # SLSQP asks for f and g at the same x

    def J(self, f):
        return np.sum(f / self.f0[:, None], axis=0) / 3

    def solve(self, jac):
        cons = [{"type": "ineq", "fun": lambda x: 0.15 - self.Wf / (2 * x[0] * self.p0[0])},
                {"type": "ineq", "fun": lambda x: 0.15 - self.Wr / (2 * x[1] * self.p0[1])},
                {"type": "ineq", "fun": self.dmax_margin, **({"jac": self.dmax_jac} if jac
                                                              else {})}]
        opts = {"ftol": 1e-10, "maxiter": 200} | ({} if jac else {"eps": 1e-3})
        x0 = np.ones(4)
        return minimize(self.obj, x0, jac=self.obj_jac if jac else None, method="SLSQP",
                        bounds=list(zip(self.lo / self.p0, self.hi / self.p0, strict=True)),
                        constraints=cons, options=opts)

    def _eval(self, x):
        key = tuple(np.round(x, 15))
        if key not in self._cache:
            self.evals += 1
            self._cache[key] = self.simulate((x * self.p0)[:, None])[:, 0]
        return self._cache[key]

    def obj(self, x):
        return float(self.J(self._eval(x)[:, None])[0])

    def dmax_margin(self, x):
        return 0.10 - self._eval(x)[2]

    # (b): one vectorised batch gives value and forward-difference gradient
    def _grad(self, x, h=1e-6):
        X = np.hstack([x[:, None], x[:, None] + h * np.eye(4)])
        self.evals += 5
        F = self.simulate(X * self.p0[:, None])
        return F, h

    def obj_jac(self, x):
        F, h = self._grad(x)
        J = self.J(F)
        return (J[1:] - J[0]) / h

    def dmax_jac(self, x):
        F, h = self._grad(x)
        return -(F[2, 1:] - F[2, 0]) / h


def _road(cfg: Config, t):
    """Front and rear road height and velocity at times t (right-hand values)."""
    r, L = cfg.road, cfg.wheelbase
    R = (r.length**2 / 4 + r.height**2) / (2 * r.height)
    out = []
    for shift in (0.0, L):
        s = r.speed * (t - r.t_start) - shift
        on = (s >= 0) & (s < r.length)
        root = np.sqrt(np.clip(R**2 - (s - r.length / 2) ** 2, 1e-300, None))
        out += [np.where(on, root - (R - r.height), 0.0),
                np.where(on, -(s - r.length / 2) / root * r.speed, 0.0)]
    M = np.where(t >= cfg.moment.t_on, cfg.moment.M0, 0.0)
    return out, M


def _rhs_batch(cfg: Config, t, X, P):
    """Half-car RHS for a batch: X (nx, B), P (4, B). Returns xdot, zdd, tyre loads, defl."""
    return _rhs_road(cfg, _road(cfg, np.asarray(t)), X, P)


def _rhs_road(cfg: Config, road, X, P):
    """The RHS with the road inputs ``((hf, hdf, hr, hdr), M)`` given."""
    v = cfg.vehicle
    (hf, hdf, hr, hdr), M = road
    Kf, Kr, Cf, Cr = P
    z, zd, th, thd = X[0], X[1], X[2], X[3]
    zbf, zbr, zdbf, zdbr = z - v.Lf * th, z + v.Lr * th, zd - v.Lf * thd, zd + v.Lr * thd
    tyre = cfg.model == "tyre"
    wf, wdf, wr, wdr = (X[4], X[5], X[6], X[7]) if tyre else (hf, hdf, hr, hdr)
    Ff = 2 * Kf * (wf - zbf) + 2 * Cf * (wdf - zdbf)
    Fr = 2 * Kr * (wr - zbr) + 2 * Cr * (wdr - zdbr)
    zdd = (Ff + Fr) / v.mass
    thdd = (-v.Lf * Ff + v.Lr * Fr + M) / v.Iyy
    dx = [zd, zdd, thd, thdd]
    if tyre:
        Tf = 2 * v.kt * (hf - wf) + 2 * v.ct * (hdf - wdf)
        Tr = 2 * v.kt * (hr - wr) + 2 * v.ct * (hdr - wdr)
        dx += [wdf, (Tf - Ff) / (2 * v.muf), wdr, (Tr - Fr) / (2 * v.mur)]
    else:
        Tf, Tr = Ff, Fr
    return np.array(dx), zdd, Tf, Tr, wf - zbf, wr - zbr


def _static_loads(cfg: Config):
    v = cfg.vehicle
    L = v.Lf + v.Lr
    Wf, Wr = v.mass * 9.81 * v.Lr / L, v.mass * 9.81 * v.Lf / L
    if cfg.model == "tyre":
        return Wf + 2 * v.muf * 9.81, Wr + 2 * v.mur * 9.81
    return Wf, Wr


def _metrics_from_samples(cfg, t, zdd, Tf, Tr, df, dr):
    Sf, Sr = _static_loads(cfg)
    T = cfg.scenario.T
    a = np.sqrt(np.trapezoid(zdd**2, t, axis=0) / T)
    ll = np.sqrt(np.trapezoid(((Tf / Sf) ** 2 + (Tr / Sr) ** 2) / 2, t, axis=0) / T)
    d = np.maximum(np.abs(df).max(axis=0), np.abs(dr).max(axis=0))
    return np.array([a, ll, d])


def simulate_ivp(cfg: Config):
    """(a): one solve_ivp RK45 run per design, metrics on a 1 ms output grid."""
    nx = 8 if cfg.model == "tyre" else 4
    t_eval = np.arange(0.0, cfg.scenario.T + 5e-4, 1e-3)

    def run(P):
        out = []
        for p in P.T:
            f = lambda t, x, p=p: _rhs_batch(cfg, t, x[:, None], p[:, None])[0][:, 0]  # noqa: E731
            sol = solve_ivp(f, (0.0, cfg.scenario.T), np.zeros(nx), method="RK45", rtol=1e-6,
                            atol=1e-9, max_step=5e-3, t_eval=t_eval)
            _, zdd, Tf, Tr, df, dr = _rhs_batch(cfg, sol.t[:, None], sol.y[:, :, None],
                                                p[:, None, None])
            out.append(_metrics_from_samples(cfg, sol.t, zdd[:, 0], Tf[:, 0], Tr[:, 0],
                                             df[:, 0], dr[:, 0]))
        return np.array(out).T
    return run


def simulate_rk4(cfg: Config, dt: float = 1e-3):
    """(b): fixed-step RK4 in numpy, all designs of a batch at once."""
    nx = 8 if cfg.model == "tyre" else 4
    t = np.arange(0.0, cfg.scenario.T + dt / 2, dt)

    # the road does not depend on the design: evaluate it once, at nodes and midpoints
    (a, b, c, e), M = _road(cfg, t)
    (am, bm, cm, em), Mm = _road(cfg, t + dt / 2)
    node = [((a[k], b[k], c[k], e[k]), M[k]) for k in range(len(t))]
    mid = [((am[k], bm[k], cm[k], em[k]), Mm[k]) for k in range(len(t))]

    def run(P):
        B = P.shape[1]
        X = np.zeros((nx, B))
        zdd, Tf, Tr, df, dr = (np.zeros((len(t), B)) for _ in range(5))
        for k in range(len(t)):
            d, zdd[k], Tf[k], Tr[k], df[k], dr[k] = _rhs_road(cfg, node[k], X, P)
            if k == len(t) - 1:
                break
            k2 = _rhs_road(cfg, mid[k], X + dt / 2 * d, P)[0]
            k3 = _rhs_road(cfg, mid[k], X + dt / 2 * k2, P)[0]
            k4 = _rhs_road(cfg, node[k + 1], X + dt * k3, P)[0]
            X = X + dt / 6 * (d + 2 * k2 + 2 * k3 + k4)
        return _metrics_from_samples(cfg, t, zdd, Tf, Tr, df, dr)
    return run


# ----------------------------------------------------------------------------- ours
def ours(cfg: Config):
    """Build + solve as summary.json reports them; also the time to write the bundle."""
    t0 = time.perf_counter()
    st = Study(cfg)
    base = st.evaluate(cfg.vehicle.design)
    prob = st.problem()
    build = time.perf_counter() - t0
    sol = st.optimize(base)
    S = prob.solver.stats()
    evals = sum(v for k, v in S.items() if k.startswith("t_wall_nlp"))
    t1 = time.perf_counter()
    o = api.optimization(st, base, sol)
    with tempfile.TemporaryDirectory() as d:
        app.write_optimization(Path(d), o, provenance(cfg), csv_every=1)
    write = time.perf_counter() - t1
    t2 = time.perf_counter()
    again = st.optimize(base)  # the build reused: what a second solve costs
    return {"build": build, "solve": sol.solve_s, "total": build + sol.solve_s,
            "evals": evals, "ipopt": sol.solve_s - evals, "write": write,
            "resolve": time.perf_counter() - t2, "it": sol.iterations, "p": sol.design,
            "J": sol.J, "ok": sol.success and again.success}


def score(cfg: Config, ref: Reference, p, f0):
    m = ref.metrics(design_vector(p) if isinstance(p, dict) else p)
    return float(sum(m[k] / f0[k] for k in ("a_rms", "l_rms", "d_max")) / 3), m["d_max"]


def with_dt(cfg: Config, dt: float) -> Config:
    return dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=dt))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="rigid,tyre")
    ap.add_argument("--repeat", type=int, default=3, help="runs of ours (median)")
    ap.add_argument("--skip-ivp", action="store_true", help="skip the slow (a)")
    args = ap.parse_args()
    for model in args.models.split(","):
        cfg = load_config(CONFIG[model])
        ref = Reference(cfg)
        f0 = ref.metrics(design_vector(cfg.vehicle.design))
        print(f"\n=== {cfg.name} ({model} model), T = {cfg.scenario.T} s, dt = "
              f"{cfg.scenario.dt * 1e3:g} ms")
        runs = [ours(cfg) for _ in range(args.repeat)]
        med = {k: statistics.median(r[k] for r in runs) for k in
               ("build", "solve", "total", "evals", "ipopt", "write", "resolve")}
        o = runs[0]
        J_o, d_o = score(cfg, ref, o["p"], f0)
        # the whole process, without a configured Pareto sweep (bench/pareto.py times that)
        tmp = Path(tempfile.mkdtemp())
        doc = yaml.safe_load(CONFIG[model].read_text())
        doc.pop("pareto", None)
        (tmp / CONFIG[model].name).write_text(yaml.safe_dump(doc))
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "halfcar_opt.cli",
                               str(tmp / CONFIG[model].name), "--out", str(tmp / "out"),
                               "--quiet"], check=True)
        whole = time.perf_counter() - t0
        rows = [("ours (RK4 MS + IPOPT)", med["total"], o["p"], J_o, d_o, f"{o['it']} it")]
        for label, sim, jac, skip in (("(a) SLSQP + solve_ivp", simulate_ivp, False,
                                       args.skip_ivp),
                                      ("(b) SLSQP + numpy RK4", simulate_rk4, True, False)):
            if skip:
                continue
            t0 = time.perf_counter()
            up = UserProblem(cfg, sim(cfg))
            res = up.solve(jac)
            wall = time.perf_counter() - t0
            J_u, d_u = score(cfg, ref, res.x * up.p0, f0)
            rows.append((label, wall, dict(zip(("Kf", "Kr", "Cf", "Cr"), res.x * up.p0,
                                               strict=True)), J_u, d_u,
                         f"{up.evals} sims, {res.message[:28]}"))
        print(f"{'method':24s}{'wall s':>9s}{'Kf':>9s}{'Kr':>9s}{'Cf':>8s}{'Cr':>8s}"
              f"{'J (ref)':>11s}{'dJ %':>8s}{'d_max':>8s}{'ratio':>8s}  note")
        for label, wall, p, J, d, note in rows:
            print(f"{label:24s}{wall:9.2f}{p['Kf']:9.0f}{p['Kr']:9.0f}{p['Cf']:8.0f}"
                  f"{p['Cr']:8.0f}{J:11.6f}{100 * (J / J_o - 1):8.3f}{d:8.4f}"
                  f"{wall / med['total']:8.1f}  {note}")
        print(f"ours, median of {args.repeat}: build {med['build']:.2f} s (model, grid, NLP, "
              f"IPOPT set-up) + solve {med['solve']:.2f} s = {med['total']:.2f} s; in the solve: "
              f"function evaluations {med['evals']:.2f} s, IPOPT's own {med['ipopt']:.2f} s; "
              f"re-solve on the built NLP {med['resolve']:.2f} s; re-simulating and writing "
              f"the bundle {med['write']:.2f} s")
        print(f"whole 'halfcar-opt {CONFIG[model].name}' process (import, build, solve, "
              f"figures, files): {whole:.2f} s (rc {proc.returncode})")
        print(f"{'dt ms':>6s}{'steps':>8s}{'NLP vars':>10s}{'build s':>9s}{'solve s':>9s}"
              f"{'iters':>7s}{'ms/iter':>9s}{'us/iter/step':>14s}")
        for dt in (4e-3, 2e-3, 1e-3, 5e-4):
            st = Study(with_dt(cfg, dt))
            base = st.evaluate(cfg.vehicle.design)
            t0 = time.perf_counter()
            prob = st.problem()
            b = time.perf_counter() - t0
            s = st.optimize(base)
            print(f"{dt * 1e3:6.1f}{st.grid.N:8d}{prob.n_var:10d}{b:9.2f}{s.solve_s:9.2f}"
                  f"{s.iterations:7d}{1e3 * s.solve_s / s.iterations:9.1f}"
                  f"{1e6 * s.solve_s / s.iterations / st.grid.N:14.2f}")


if __name__ == "__main__":
    main()
