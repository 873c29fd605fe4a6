"""Benchmark: the shipped load-case study against an expert's batched numpy + SLSQP.

    python bench/loadcases_expert.py [--repeat 3] [--dt 0.0025,0.001]

The study is ``configs/avalon_loadcases.yaml``: the real Avalon (unilateral tyres with a
footprint, asymmetric dampers with a knee, bump stops) over the hump in five load cases,
one design for all, ``J = sum_i w_i sum_s omega_s f_i^s / f_i^s(p0)`` over ``a_rms,
l_rms, d_max``, the bump stop ``d_max <= 0.10 m`` in the laden cases and the static
deflection ``<= 0.15 m`` in every case.

The alternative is what a skilled practitioner writes without our tool: the model's
right-hand side in numpy (docs/model.md, each part's law by ``np.where``), one
fixed-step RK4 roll-out batched over every (case, design) pair at once, the road's
footprint mean in closed form and precomputed once outside the timing, the quadratures
of ``a_rms`` and ``l_rms`` integrated as extra states, ``d_max`` the largest node
deflection, and SciPy's SLSQP on the scaled design with a forward-difference gradient
that is one batch of 5 designs x 5 cases. The static-deflection limits are bounds on the
stiffnesses. Its switches are stepped over, not located: ``--dt`` sets how fine (each
step is timed; at 2.5 ms its metrics agree with our exact simulator to 1e-4, d_max to
6e-4, at 1 ms to 2e-4).

Ours is the whole ``halfcar-opt configs/avalon_loadcases.yaml`` run, timed as a
process (step choice, the joint NLP, its refinements, exact re-simulation,
sensitivities, figures, files) and, separately, its optimisation alone
(``halfcar_opt.study.optimum.solve`` without sensitivities). Both optima are re-scored by
our exact event simulator (every switch on a node) and printed with the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from halfcar_opt.config.config import load_config
from halfcar_opt.config.loadcases import scenario_configs
from halfcar_opt.study.optimum import solve
from halfcar_opt.study.study import Study

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "avalon_loadcases.yaml"
G = 9.81
NAMES = ("Kf", "Kr", "Cf", "Cr")
#: SLSQP's tolerance on J: its default (1e-8 took 45 roll-outs instead of 17 and moved the
#: optimum by 6e-7 in J: the fixed grid's own bias, 5e-5, is far larger)
FTOL = 1e-6


def _hump_integral(s: np.ndarray, Lh: float, H: float) -> np.ndarray:
    """``int_0^s h`` of the circular hump (the circle's area, closed form)."""
    R = (Lh**2 / 4 + H**2) / (2 * H)
    x = np.clip(s, 0.0, Lh) - Lh / 2

    def F(x: np.ndarray) -> np.ndarray:
        return 0.5 * (x * np.sqrt(R**2 - x**2) + R**2 * np.arcsin(x / R)) - (R - H) * x
    return F(x) - F(-Lh / 2)


def _hump(s: np.ndarray, Lh: float, H: float) -> np.ndarray:
    R = (Lh**2 / 4 + H**2) / (2 * H)
    inside = (s > 0) & (s < Lh)
    return np.where(inside, np.sqrt(np.maximum(R**2 - (s - Lh / 2) ** 2, 0.0)) - (R - H), 0.0)


class Batched:
    """The five cases' numbers, their road inputs at every RK4 stage (built once), and a
    roll-out of any number of designs in all cases at once."""

    def __init__(self, dt: float) -> None:
        cfg = load_config(CONFIG)
        self.cases = scenario_configs(cfg)
        self.weights = np.array([spec.weight for spec, _ in self.cases])
        self.weights /= self.weights.sum()
        self.w = dict(cfg.optimize.weights)
        self.bounds = [tuple(cfg.optimize.bounds[k]) for k in NAMES]
        self.p0 = np.array([cfg.design[k] for k in NAMES])
        T = max(c.scenario.T for _, c in self.cases)
        self.T, self.n = T, round(T / dt)
        self.dt = T / self.n
        t = np.arange(self.n) * self.dt
        stages = np.stack([t, t + self.dt / 2, t + self.dt])  # (3, n)
        num = {k: [] for k in ("m", "I", "Lf", "Lr", "muf", "mur", "kt", "ct", "Tsf", "Tsr")}
        road, moment, parts, dlim, statics = [], [], [], [], []
        for _, c in self.cases:
            v, r = c.vehicle, c.road
            L = v.Lf + v.Lr
            Wf, Wr = v.mass * G * v.Lr / L, v.mass * G * v.Lf / L
            for k, x in (("m", v.mass), ("I", v.Iyy), ("Lf", v.Lf), ("Lr", v.Lr),
                         ("muf", v.muf), ("mur", v.mur), ("kt", v.kt), ("ct", v.ct),
                         ("Tsf", Wf + 2 * v.muf * G), ("Tsr", Wr + 2 * v.mur * G)):
                num[k].append(x)
            a = v.contact_length / 2
            axles = []
            for shift in (0.0, L):  # the rear wheel a wheelbase later
                s = r.speed * (stages - r.t_start) - shift
                if a > 0:  # the footprint's mean and its rate
                    h = (_hump_integral(s + a, r.length, r.height)
                         - _hump_integral(s - a, r.length, r.height)) / (2 * a)
                    hd = r.speed * (_hump(s + a, r.length, r.height)
                                    - _hump(s - a, r.length, r.height)) / (2 * a)
                else:
                    raise NotImplementedError("a point contact")
                axles += [h, hd]
            road.append(np.stack(axles))  # (4, 3, n)
            moment.append(np.where(stages >= c.moment.t_on, c.moment.M0, 0.0))
            ax = []
            for d, b in ((c.dampers.front, c.bump_stops.front),
                         (c.dampers.rear, c.bump_stops.rear)):
                if d.knee is None or b is None or r.kind != "circular_hump":
                    raise NotImplementedError("written for the shipped study's parts")
                ax.append((d.rebound_ratio, d.knee, d.blowoff, b.gap, b.k1, b.k3))
            parts.append(ax)
            lim = c.optimize.constraints.get("d_max")
            dlim.append(np.inf if lim is None or lim.max is None else lim.max)
            statics.append((Wf, Wr))
        self.num = {k: np.array(x) for k, x in num.items()}
        self.road = np.stack(road, axis=-1)  # (4, 3, n, S)
        self.moment = np.stack(moment, axis=-1)  # (3, n, S)
        self.parts = np.array(parts)  # (S, 2 axles, 6)
        self.dlim = np.array(dlim)
        # static deflection W / (2 K) <= 0.15 m in every case: a lower bound on K
        lim = cfg.optimize.constraints
        Wf, Wr = np.array(statics).max(axis=0)
        lo = [Wf / (2 * lim["static_defl_f"].max), Wr / (2 * lim["static_defl_r"].max)]
        self.bounds[0] = (max(self.bounds[0][0], lo[0]), self.bounds[0][1])
        self.bounds[1] = (max(self.bounds[1][0], lo[1]), self.bounds[1][1])
        self.S = len(self.cases)

    def metrics(self, P: np.ndarray) -> np.ndarray:
        """``a_rms, l_rms, d_max`` of designs ``P`` (D, 4) in every case: (D, S, 3)."""
        D, S = len(P), self.S
        num = {k: np.tile(x, D) for k, x in self.num.items()}  # rows: design-major
        Kf, Kr, Cf, Cr = (np.repeat(P[:, j], S) for j in range(4))
        part = np.tile(self.parts, (D, 1, 1))
        road = np.tile(self.road, (1, 1, 1, D))
        moment = np.tile(self.moment, (1, 1, D))
        m, Iyy, Lf, Lr = num["m"], num["I"], num["Lf"], num["Lr"]
        C = (Cf, Cr)
        K = (Kf, Kr)
        mu = (num["muf"], num["mur"])
        Ts = (num["Tsf"], num["Tsr"])
        kt, ct = num["kt"], num["ct"]

        def rhs(X: np.ndarray, j: int, k: int) -> tuple[np.ndarray, np.ndarray, tuple]:
            z, zd, th, thd, wf, wdf, wr, wdr = X[:8]
            hf, hdf, hr, hdr = road[:, k, j]
            zb = (z - Lf * th, z + Lr * th)
            zdb = (zd - Lf * thd, zd + Lr * thd)
            w, wd, h, hd = (wf, wr), (wdf, wdr), (hf, hr), (hdf, hdr)
            F, T, dfl = [], [], []
            for a in range(2):
                rho, knee, blow, gap, k1, k3 = (part[:, a, i] for i in range(6))
                d = w[a] - zb[a]
                v = wd[a] - zdb[a]
                c = np.where(v > 0, 4 * C[a] / (1 + rho), 4 * C[a] * rho / (1 + rho))
                g = np.where(np.abs(v) <= knee, v,
                             np.sign(v) * knee + blow * (v - np.sign(v) * knee))
                e = np.maximum(d - gap, 0.0)
                F.append(2 * K[a] * d + c * g + 2 * (k1 * e + k3 * e**3))
                Tk = 2 * kt * (h[a] - w[a]) + 2 * ct * (hd[a] - wd[a])
                T.append(np.maximum(Tk, -Ts[a]))  # the tyre only pushes: N = Ts + T >= 0
                dfl.append(d)
            zdd = (F[0] + F[1]) / m
            thdd = (-Lf * F[0] + Lr * F[1] + moment[k, j]) / Iyy
            dX = np.stack([zd, zdd, thd, thdd, wdf, (T[0] - F[0]) / (2 * mu[0]),
                           wdr, (T[1] - F[1]) / (2 * mu[1])])
            dq = np.stack([zdd**2, ((T[0] / Ts[0]) ** 2 + (T[1] / Ts[1]) ** 2) / 2])
            return dX, dq, dfl

        X, q = np.zeros((8, D * S)), np.zeros((2, D * S))
        dmax = np.zeros(D * S)
        h = self.dt
        for j in range(self.n):
            k1, c1, _ = rhs(X, j, 0)
            k2, c2, _ = rhs(X + h / 2 * k1, j, 1)
            k3, c3, _ = rhs(X + h / 2 * k2, j, 1)
            k4, c4, _ = rhs(X + h * k3, j, 2)
            X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = q + h / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
            zb = (X[0] - Lf * X[2], X[0] + Lr * X[2])
            dmax = np.maximum(dmax, np.maximum(np.abs(X[4] - zb[0]), np.abs(X[6] - zb[1])))
        out = np.stack([np.sqrt(q[0] / self.T), np.sqrt(q[1] / self.T), dmax])  # (3, D S)
        return out.T.reshape(D, S, 3)


def expert(dt: float) -> tuple[dict[str, float], float, int]:
    """The expert's SLSQP on the batched numpy model: its design, wall time and batches."""
    b = Batched(dt)  # data built outside the timing, as an expert would keep it
    t0 = time.perf_counter()
    base = b.metrics(b.p0[None, :])[0]  # (S, 3): each case's normaliser
    w = np.array([b.w["a_rms"], b.w["l_rms"], b.w["d_max"]])
    calls = {"batches": 1}
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def both(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J and the laden d_max slack at x and its 4 forward neighbours, one batch."""
        key = x.tobytes()
        if key not in cache:
            eps = 1e-6
            X = np.vstack([x, x + eps * np.eye(4)]) * b.p0
            M = b.metrics(X)  # (5, S, 3)
            calls["batches"] += 1
            J = ((M / base) * w).sum(axis=2) @ b.weights
            g = (b.dlim[None, :] - M[:, :, 2])[:, np.isfinite(b.dlim)]
            cache.clear()
            cache[key] = (np.concatenate([[J[0]], g[0]]),
                          np.vstack([(J[1:] - J[0]) / eps, ((g[1:] - g[0]) / eps).T]))
        return cache[key]

    bounds = [(lo / p, hi / p) for (lo, hi), p in zip(b.bounds, b.p0, strict=True)]
    x0 = np.clip(np.ones(4), [lo for lo, _ in bounds], [hi for _, hi in bounds])
    res = minimize(lambda x: both(x)[0][0], x0, jac=lambda x: both(x)[1][0],
                   method="SLSQP", bounds=bounds,
                   constraints=[{"type": "ineq", "fun": lambda x: both(x)[0][1:],
                                 "jac": lambda x: both(x)[1][1:]}],
                   options={"ftol": FTOL, "maxiter": 200})
    wall = time.perf_counter() - t0
    return dict(zip(NAMES, map(float, res.x * b.p0), strict=True)), wall, calls["batches"]


def rescored(design: dict[str, float]) -> tuple[float, dict[str, float]]:
    """``J`` of a design by our exact event simulator, and each laden case's d_max."""
    st = Study(load_config(CONFIG))
    ev = st.evaluate(design)
    return st.J(ev), {n: r.metrics["d_max"] for n, r in ev.scenarios.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--dt", default="0.0025,0.001", help="the expert's RK4 steps (s)")
    args = ap.parse_args()
    rows = {}
    for dt in map(float, args.dt.split(",")):
        t_exp, last = [], None
        for _ in range(args.repeat):
            design, wall, batches = expert(dt)
            t_exp.append(wall)
            last = (design, f"{batches} batched roll-outs")
        rows[f"expert, RK4 {dt * 1e3:g} ms"] = (statistics.median(t_exp), *last)
    t_opt, opt = [], None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        opt, _ = solve(Study(load_config(CONFIG)), sensitivity=False)
        t_opt.append(time.perf_counter() - t0)
    rows["ours, the optimisation"] = (statistics.median(t_opt), opt.optimum.design,
                                      f"{opt.solution.iterations} IPOPT iterations")
    t_run = []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "halfcar_opt.cli", "run", str(CONFIG),
                            "--out", str(Path(tmp) / "out"), "--quiet"], check=True)
            t_run.append(time.perf_counter() - t0)
    rows["ours, the whole run"] = (statistics.median(t_run), opt.optimum.design,
                                   "with sensitivities, exact re-simulation, figures, files")
    print(f"five load cases of the real Avalon, medians of {args.repeat}")
    for name, (wall, design, what) in rows.items():
        J, dm = rescored(design)
        laden = max(v for n, v in dm.items() if n.startswith("laden"))
        print(f"{name:24s} {wall:7.2f} s  J(exact) {J:.7f}  "
              + " ".join(f"{k} {design[k]:.1f}" for k in NAMES)
              + f"  laden d_max {laden:.5f}  ({what})")
    ours = rows["ours, the optimisation"][0]
    whole = rows["ours, the whole run"][0]
    for name, (wall, *_rest) in rows.items():
        if name.startswith("expert"):
            print(f"{name}: expert / ours {wall / ours:.2f}x (optimisation), "
                  f"{wall / whole:.2f}x (whole run); above 1: ours is faster")


if __name__ == "__main__":
    main()
