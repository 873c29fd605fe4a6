"""Benchmark: our RK4 multiple-shooting + IPOPT solve of the Avalon design problem against
what a practitioner would write instead, all in one run.

    python bench/optimize.py [--models rigid,tyre] [--repeat 3] [--skip-ivp] [--main-job]

(a) the typical scipy loop: SLSQP, every evaluation a ``solve_ivp`` run (RK45, rtol 1e-6,
    max_step 5 ms so the 0.216 s hump is not stepped over) of a plain-float RHS,
    finite-difference gradients, the static-deflection limits as stiffness bounds;
(b) the expert's: SLSQP on the exact affine map of an RK4 step (``bench/affine.py``,
    ``Phi, G*`` per design and step length, the recursion batched over designs) on the
    same kink-aligned 1 ms grid, whose data is built once outside the timing; the
    finite-difference gradient is one batch of 5 designs;
(c) ours, as ``halfcar-opt`` runs it: ``dt: auto`` (the step chosen for tol 1e-4), build
    + solve, the optimum checked on half the step.

Every optimum is re-scored by the independent adaptive reference (reference:
DOP853, rtol 1e-11). Prints medians, ratios, where our time goes, our time per step per
IPOPT iteration on four grids, and a cold run (a fresh process: there is no compile
cache, ours builds its functions in every process) against warm runs. With
``--main-job``: the README's main job too (``halfcar-opt configs/avalon.yaml``, its sweep
included, a whole process), against one typical scipy optimisation, (a) of the first model.
"""

from __future__ import annotations

import argparse
import compileall
import dataclasses
import importlib.util
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from affine import AffineRK4
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

import halfcar_opt
from halfcar_opt.config.config import Config, ConfigError, load_config
from halfcar_opt.output.bundle import provenance
from halfcar_opt.output.drawing import render
from halfcar_opt.output.study_bundle import write_optimization
from halfcar_opt.study import optimum
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the independent reference lives with the tests
from reference import Reference  # noqa: E402

CONFIG = {"rigid": REPO / "configs" / "avalon_paper.yaml", "tyre": REPO / "configs" / "avalon.yaml"}
NAMES = ("Kf", "Kr", "Cf", "Cr")


# ----------------------------------------------------------------------------- (a), (b)
class UserProblem:
    """The same objective and limits as ours, written the way a user would: the design
    scaled by the vehicle's, the static-deflection limits as lower stiffness bounds."""

    def __init__(self, cfg: Config, simulate):
        self.cfg, self.simulate = cfg, simulate
        v = cfg.vehicle
        L = v.Lf + v.Lr
        Wf, Wr = v.mass * 9.81 * v.Lr / L, v.mass * 9.81 * v.Lf / L
        self.p0 = design_vector(v.design)
        self.lo = np.array([cfg.optimize.bounds[k][0] for k in NAMES])
        self.hi = np.array([cfg.optimize.bounds[k][1] for k in NAMES])
        self.lo[0] = max(self.lo[0], Wf / (2 * 0.15))  # static deflection <= 0.15 m
        self.lo[1] = max(self.lo[1], Wr / (2 * 0.15))
        self.f0 = self.simulate(self.p0[:, None])[:, 0]
        self.evals = 0
        self._cache: dict[tuple, np.ndarray] = {}  # SLSQP asks for f and g at the same x

    def J(self, f):
        return np.sum(f / self.f0[:, None], axis=0) / 3

    def solve(self, batch_gradient: bool):
        cons = [{"type": "ineq", "fun": self.dmax_margin,
                 **({"jac": self.dmax_jac} if batch_gradient else {})}]
        opts = {"ftol": 1e-10, "maxiter": 200} | ({} if batch_gradient else {"eps": 1e-3})
        return minimize(self.obj, np.ones(4), jac=self.obj_jac if batch_gradient else None,
                        method="SLSQP", constraints=cons, options=opts,
                        bounds=list(zip(self.lo / self.p0, self.hi / self.p0, strict=True)))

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

    # (b): one batch of 5 designs gives the value and the forward-difference gradient
    def _batch(self, x, h=1e-6):
        key = ("batch", *np.round(x, 15))
        if key not in self._cache:
            X = np.hstack([x[:, None], x[:, None] + h * np.eye(4)])
            self.evals += 5
            self._cache[key] = self.simulate(X * self.p0[:, None])
        return self._cache[key], h

    def obj_jac(self, x):
        F, h = self._batch(x)
        J = self.J(F)
        return (J[1:] - J[0]) / h

    def dmax_jac(self, x):
        F, h = self._batch(x)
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


def _scalar_rhs(cfg: Config, p):
    """The RHS as a user writes it for ``solve_ivp``: plain floats and ``math``, no numpy
    on scalars (which would make every call several times slower)."""
    v, r, mo = cfg.vehicle, cfg.road, cfg.moment
    Kf, Kr, Cf, Cr = map(float, p)
    m, Iy, a, b, V, t0 = v.mass, v.Iyy, v.Lf, v.Lr, r.speed, r.t_start
    Lh, H, L = r.length, r.height, a + b
    R = (Lh**2 / 4 + H**2) / (2 * H)
    tyre = cfg.model == "tyre"

    def road(s):
        if 0.0 <= s < Lh:
            root = math.sqrt(max(R * R - (s - Lh / 2) ** 2, 1e-300))
            return root - (R - H), -(s - Lh / 2) / root * V
        return 0.0, 0.0

    def f(t, x):
        s = V * (t - t0)
        hf, hdf = road(s)
        hr, hdr = road(s - L)
        M = mo.M0 if t >= mo.t_on else 0.0
        z, zd, th, thd = x[0], x[1], x[2], x[3]
        wf, wdf, wr, wdr = (x[4], x[5], x[6], x[7]) if tyre else (hf, hdf, hr, hdr)
        Ff = 2 * Kf * (wf - z + a * th) + 2 * Cf * (wdf - zd + a * thd)
        Fr = 2 * Kr * (wr - z - b * th) + 2 * Cr * (wdr - zd - b * thd)
        dx = [zd, (Ff + Fr) / m, thd, (-a * Ff + b * Fr + M) / Iy]
        if tyre:
            Tf = 2 * v.kt * (hf - wf) + 2 * v.ct * (hdf - wdf)
            Tr = 2 * v.kt * (hr - wr) + 2 * v.ct * (hdr - wdr)
            dx += [wdf, (Tf - Ff) / (2 * v.muf), wdr, (Tr - Fr) / (2 * v.mur)]
        return dx
    return f


def simulate_ivp(cfg: Config):
    """(a): one solve_ivp RK45 run per design (scalar RHS), metrics from its dense
    output on a 1 ms grid (vectorised, once per run)."""
    nx = 8 if cfg.model == "tyre" else 4
    t_eval = np.arange(0.0, cfg.scenario.T + 5e-4, 1e-3)

    def run(P):
        out = []
        for p in P.T:
            sol = solve_ivp(_scalar_rhs(cfg, p), (0.0, cfg.scenario.T), np.zeros(nx),
                            method="RK45", rtol=1e-6, atol=1e-9, max_step=5e-3, t_eval=t_eval)
            _, zdd, Tf, Tr, df, dr = _rhs_batch(cfg, sol.t[:, None], sol.y[:, :, None],
                                                p[:, None, None])
            out.append(_metrics_from_samples(cfg, sol.t, zdd[:, 0], Tf[:, 0], Tr[:, 0],
                                             df[:, 0], dr[:, 0]))
        return np.array(out).T
    return run


# ----------------------------------------------------------------------------- ours
def ours(cfg: Config):
    """What ``halfcar-opt`` does before writing: ``api.optimize`` (the step choice, model,
    grid, NLP build, solve, the optimum's check on half the step and its re-simulation),
    timed whole; then the bundle written, and a re-solve on the built NLP."""
    t0 = time.perf_counter()
    o, st = optimum.solve(Study(cfg))  # what api.optimize does, keeping the study
    total = time.perf_counter() - t0
    sol = o.solution
    S = st.problem().solver.stats()
    evals = sum(v for k, v in S.items() if k.startswith("t_wall_nlp"))
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        figures: list = []
        write_optimization(Path(d), o, provenance(cfg), 1, figures)
        render(figures)
    write = time.perf_counter() - t1
    t2 = time.perf_counter()
    again = st.optimize()  # the build reused: what a second solve costs
    return {"build": sol.build_s, "solve": sol.solve_s, "total": total,
            "evals": evals, "ipopt": sol.solve_s - evals, "write": write,
            "resolve": time.perf_counter() - t2, "it": sol.iterations, "p": sol.design,
            "J": sol.J, "ok": o.success and again.success,
            "dt": st.scenarios[cfg.name].dt, "rows": sol.intervals_with_rows,
            "K": st.problem().blocks[0].K}


def score(cfg: Config, ref: Reference, p, f0):
    m = ref.metrics(design_vector(p) if isinstance(p, dict) else p)
    return float(sum(m[k] / f0[k] for k in ("a_rms", "l_rms", "d_max")) / 3), m["d_max"]


def with_dt(cfg: Config, dt: float) -> Config:
    return dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=dt))


def affine(cfg: Config):
    """(b)'s simulator, its grid data built here (outside the timed optimisation)."""
    return AffineRK4(with_dt(cfg, 1e-3)).metrics


def compiled_package() -> str:
    """Make sure the package's bytecode exists, as a regular ``pip install`` leaves it, and
    say what was done. An editable install run with ``PYTHONDONTWRITEBYTECODE=1`` (this
    machine's environment sets it) has none and compiles every module's source again in
    each process: 2.47 s a paper run against 2.04 s, measured."""
    pkg = Path(halfcar_opt.__file__).parent
    stale = [p for p in pkg.rglob("*.py")
             if not Path(importlib.util.cache_from_source(str(p))).is_file()]
    if stale:
        compileall.compile_dir(pkg, quiet=1)
    return f"the package's bytecode: {len(stale)} modules compiled now" if stale else \
        "the package's bytecode: present"


def whole_process(model: str) -> float:
    """Wall time of one ``halfcar-opt CONFIG`` process without a Pareto sweep (s)."""
    tmp = Path(tempfile.mkdtemp())
    doc = yaml.safe_load(CONFIG[model].read_text())
    doc.pop("pareto", None)
    (tmp / CONFIG[model].name).write_text(yaml.safe_dump(doc))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "halfcar_opt.cli", str(tmp / CONFIG[model].name),
                    "--out", str(tmp / "out"), "--quiet"], check=True)
    return time.perf_counter() - t0


def main_job() -> float:
    """Wall time of the README's main job, one whole ``halfcar-opt configs/avalon.yaml``
    process with its Pareto sweep, into a temporary folder (s)."""
    tmp = Path(tempfile.mkdtemp())
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "halfcar_opt.cli", str(CONFIG["tyre"]),
                    "--out", str(tmp / "out"), "--quiet"], check=True)
    return time.perf_counter() - t0


def cold_ours(model: str) -> float:
    """Build + solve of ours in a fresh process: everything built from nothing."""
    code = ("import time, halfcar_opt as hc; from halfcar_opt.study.study import Study; "
            f"cfg = hc.load_config({str(CONFIG[model])!r}); t = time.perf_counter(); "
            "st = Study(cfg); s = st.optimize(); "
            "print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="rigid,tyre")
    ap.add_argument("--repeat", type=int, default=3, help="runs of ours and (b) (median)")
    ap.add_argument("--skip-ivp", action="store_true", help="skip the slow (a)")
    ap.add_argument("--main-job", action="store_true",
                    help="time the README's main job too, against (a)")
    args = ap.parse_args()
    typical: list[float] = []  # (a)'s wall times, of each model
    for model in args.models.split(","):
        cfg = load_config(CONFIG[model])
        ref = Reference(cfg)
        f0 = ref.metrics(design_vector(cfg.vehicle.design))
        print(f"\n=== {cfg.name} ({model} model), T = {cfg.scenario.T} s")
        runs = [ours(cfg) for _ in range(args.repeat)]
        med = {k: statistics.median(r[k] for r in runs) for k in
               ("build", "solve", "total", "evals", "ipopt", "write", "resolve")}
        o = runs[0]
        J_o, d_o = score(cfg, ref, o["p"], f0)
        rows = [("(c) ours: RK4 MS + IPOPT", [r["total"] for r in runs], o["p"], J_o, d_o,
                 f"{o['it']} it, dt {o['dt'] * 1e3:g} ms auto, {o['rows']} of {o['K']} "
                 "intervals with peak rows")]
        alts = [("(b) SLSQP + affine RK4", affine, True, args.repeat)]
        if not args.skip_ivp:
            alts.insert(0, ("(a) SLSQP + solve_ivp", simulate_ivp, False, 1))
        for label, make, batch, reps in alts:
            sim = make(cfg)  # grid data, outside the timing
            walls, res, up = [], None, None
            for _ in range(reps):
                t0 = time.perf_counter()
                up = UserProblem(cfg, sim)
                res = up.solve(batch)
                walls.append(time.perf_counter() - t0)
            J_u, d_u = score(cfg, ref, res.x * up.p0, f0)
            rows.append((label, walls, dict(zip(NAMES, res.x * up.p0, strict=True)), J_u,
                         d_u, f"{up.evals} sims, {res.message[:24]}"))
        ours_t = statistics.median(rows[0][1])
        print(f"{'method':26s}{'median s':>9s}{'Kf':>8s}{'Kr':>8s}{'Cf':>7s}{'Cr':>7s}"
              f"{'J (ref)':>10s}{'dJ %':>8s}{'d_max':>8s}{'x ours':>8s}  note")
        for label, walls, p, J, d, note in rows:
            w = statistics.median(walls)
            print(f"{label:26s}{w:9.2f}{p['Kf']:8.0f}{p['Kr']:8.0f}{p['Cf']:7.0f}"
                  f"{p['Cr']:7.0f}{J:10.6f}{100 * (J / J_o - 1):8.3f}{d:8.4f}"
                  f"{w / ours_t:8.1f}  {note}")
        # the machine's speed moves within minutes: the median of the repeats (one run
        # of 7.9 s where the next five took 4.8-8.4 s, median 5.0 s)
        print(compiled_package())
        wholes = [whole_process(model) for _ in range(args.repeat)]
        whole = statistics.median(wholes)
        cold = cold_ours(model)
        print(f"ours, median of {args.repeat}: {med['total']:.2f} s in all, of which NLP build "
              f"{med['build']:.2f} s + solve {med['solve']:.2f} s; "
              f"in the solve: function evaluations {med['evals']:.2f} s, IPOPT's own "
              f"{med['ipopt']:.2f} s; re-solve on the built NLP {med['resolve']:.2f} s; "
              f"re-simulating and writing the bundle {med['write']:.2f} s")
        print(f"cold (fresh process, build + solve): {cold:.2f} s; warm: {med['total']:.2f} s")
        a_t = [statistics.median(r[1]) for r in rows if r[0].startswith("(a)")]
        typical += a_t
        print(f"whole 'halfcar-opt {CONFIG[model].name}' process (import, step choice, build, "
              f"solve, check, figures, files): median of {len(wholes)} {whole:.2f} s "
              f"({', '.join(f'{w:.2f}' for w in wholes)})"
              + (f"; (a) / whole process = {a_t[0] / whole:.1f}x" if a_t else ""))
        print(f"{'dt ms':>6s}{'steps':>8s}{'NLP vars':>10s}{'build s':>9s}{'solve s':>9s}"
              f"{'iters':>7s}{'ms/iter':>9s}{'us/iter/step':>14s}")
        for dt in (2e-2, 1e-2, 5e-3, 1e-3):
            st = Study(with_dt(cfg, dt))
            st.baseline()
            t0 = time.perf_counter()
            try:
                prob = st.problem()
            except ConfigError as exc:  # beyond RK4's stability limit over the design box
                print(f"{dt * 1e3:6.1f}  refused: {exc.reason[:60]}")
                continue
            b = time.perf_counter() - t0
            s = st.optimize()
            N = st.scenarios[cfg.name].grid.N
            print(f"{dt * 1e3:6.1f}{N:8d}{prob.n_var:10d}{b:9.2f}{s.solve_s:9.2f}"
                  f"{s.iterations:7d}{1e3 * s.solve_s / s.iterations:9.1f}"
                  f"{1e6 * s.solve_s / s.iterations / N:14.2f}")

    if args.main_job:
        jobs = [main_job() for _ in range(args.repeat)]
        job = statistics.median(jobs)
        print(f"\nthe README's main job (halfcar-opt configs/avalon.yaml, its sweep "
              f"included): median of {len(jobs)} {job:.1f} s "
              f"({', '.join(f'{w:.1f}' for w in jobs)})"
              + (f"; {job / typical[0]:.2f}x one typical scipy optimisation ((a), "
                 f"{typical[0]:.1f} s; the target: at most 1.0x)" if typical else ""))


if __name__ == "__main__":
    main()
