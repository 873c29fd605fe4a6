"""The design NLP: RK4 direct multiple shooting, solved by IPOPT with exact Hessians.

Decision variables, per grid node ``k = 0..N``, form one *lifted* shooting state

    w_k = [x_k / x_ref,  q_k / q_ref,  p_k / p_ref,  S_k / S_ref]

with ``x`` the vehicle state, ``q`` the running-metric quadratures, ``p`` the design and
``S`` the epigraph bounds of the peak metrics in use. ``p`` and ``S`` are copied from
node to node (``p_{k+1} = p_k``), and ``q`` accumulates like a state, so every
constraint couples two neighbouring nodes only and every metric is a function of the
last node alone (or the first, for design metrics). That keeps the KKT matrix banded:
IPOPT's cost grows linearly with the number of intervals, where the textbook form (one
shared design vector, the objective a function of a sum over all intervals) fills the
Hessian and grows with its square.

The problem is built once per model, grid and set of metrics in use. The objective
weights, metric limits and design bounds are solve-time data, so a Pareto sweep reuses
one build.
"""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .integrate import INTERIOR, Grid, Trajectory, interior_signals, rk4_step
from .interrupt import solver_output
from .metrics import (
    CONTINUOUS,
    DESIGN,
    FLOOR,
    PEAK,
    RUNNING,
    SIGNAL_ROWS,
    design_metrics,
    objective_coefficients,
    sample_signals,
)
from .names import DESIGN_NAMES
from .vehicle import NU, HalfCarModel

#: Our IPOPT defaults. The variables are scaled to O(1) by construction, so IPOPT's own
#: gradient scaling is off; bounds are not relaxed, so a returned design meets its
#: limits exactly rather than to 1e-8 (a static deflection of 0.15000000099 m is not
#: <= 0.15 m). ``expect_infeasible_problem`` lets IPOPT prove an impossible request
#: (``d_max <= 1 mm`` over a 10 cm hump) infeasible in ~25 iterations instead of running
#: to ``max_iter``; on feasible problems it costs a few iterations at most.
DEFAULT_IPOPT: dict[str, Any] = {
    "tol": 1e-9, "constr_viol_tol": 1e-9, "max_iter": 500, "print_level": 0, "sb": "yes",
    "linear_solver": "mumps", "mu_strategy": "adaptive", "nlp_scaling_method": "none",
    "bound_relax_factor": 0.0, "expect_infeasible_problem": "yes",
}
#: Added for a warm start from a neighbouring solution: start from its primal-dual point
#: and a small barrier parameter instead of pushing it back into the interior.
WARM_IPOPT: dict[str, Any] = {
    "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-6,
}
ACTIVE_RTOL = 1e-6  # a limit is active where the value is this close to it
#: Peak and floor rows go on the intervals where a run comes within this fraction of its
#: peak (or of its deepest dip below the static load); elsewhere a peak would have to
#: double to matter, and :meth:`DesignProblem.missed` would catch it.
SCREEN = 0.5
#: A run's sample beyond the NLP's bound by more than this (relative) is a missed peak.
MISS_RTOL = 1e-7


@dataclass(frozen=True)
class Solution:
    """Outcome of one IPOPT solve.

    Attributes
    ----------
    success : bool
        IPOPT converged to a (locally) optimal point.
    status : str
        IPOPT's return status (``Solve_Succeeded``, ``Infeasible_Problem_Detected``...).
    message : str
        One line for people.
    iterations : int
        IPOPT iterations.
    build_s, solve_s : float
        Wall time to build the NLP and solver (s; 0 when a build was reused) and to solve.
    design : dict
        ``{Kf, Kr, Cf, Cr}`` of the returned (last) iterate, per corner.
    J : float
        Objective value.
    metrics : dict
        The metrics in use, as the NLP computes them at the returned iterate.
    active : list of str
        Design bounds and metric limits that hold with equality.
    history : dict
        Per iteration: ``obj``, ``inf_pr``, ``inf_du``.
    rows_at : int
        Shooting intervals that carried peak and floor rows.
    screen_rounds : int
        Rebuilds with more rows after a peak was found outside them.
    w, lam_g, lam_x : ndarray
        Last iterate and its multipliers (kept on failure too; used for warm starts).
    """

    success: bool
    status: str
    message: str
    iterations: int
    build_s: float
    solve_s: float
    design: dict[str, float]
    J: float
    metrics: dict[str, float]
    active: list[str]
    history: dict[str, list[float]] = field(repr=False)
    w: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    rows_at: int = 0
    screen_rounds: int = 0

    @property
    def stats(self) -> dict[str, Any]:
        """Solver statistics for result files."""
        return {"success": self.success, "status": self.status, "message": self.message,
                "iterations": self.iterations, "build_s": self.build_s,
                "solve_s": self.solve_s, "intervals_with_peak_rows": self.rows_at,
                "screen_rounds": self.screen_rounds}


@dataclass(frozen=True)
class NodeLayout:
    """The blocks of one lifted shooting node ``w_k``, in order: states ``x``, running
    quadratures ``q``, the design copy ``p`` and the epigraph bounds ``s`` of the peaks.
    Declared once; every index into a node follows from it."""

    x: slice
    q: slice
    p: slice
    s: slice

    @classmethod
    def of(cls, nx: int, nq: int, npar: int, ns: int) -> NodeLayout:
        """Blocks of sizes ``nx, nq, npar, ns``, one after the other."""
        ends = np.cumsum([0, nx, nq, npar, ns])
        return cls(*(slice(int(a), int(b)) for a, b in itertools.pairwise(ends)))

    @property
    def size(self) -> int:
        """Entries of one node."""
        return self.s.stop


def _floor(a: np.ndarray, lo: float) -> np.ndarray:
    return np.maximum(np.abs(np.asarray(a, dtype=float)), lo)


class DesignProblem:
    """The multiple-shooting NLP of one model on one grid.

    Parameters
    ----------
    model : HalfCarModel
        The dynamics.
    grid : Grid
        Kink-aligned grid with the stage inputs.
    T : float
        Horizon (s), for the RMS metrics.
    metrics : sequence of str
        Every metric the objective or a constraint may use (now or in a later solve).
    reference : Trajectory
        A simulation (of the vehicle's design) that sets the variable scaling.
    p_ref : ndarray
        Design that scales the design variables (the vehicle's own).
    ipopt : dict, optional
        IPOPT options over :data:`DEFAULT_IPOPT`.
    threads : int
        Threads that evaluate the intervals (default: up to 2 cores); 1 in worker
        processes that already run in parallel.
    steps : int
        RK4 steps of the grid per shooting interval. The steps are the simulator's own
        (same ``h``, same one-sided inputs), unrolled inside the interval, so the NLP
        and the forward simulation share one discretisation whatever ``steps`` is.
    rows_at : ndarray of bool, optional
        The shooting intervals that carry the peak and floor rows (default: those where
        the reference run comes near its peak, :meth:`screen`). The other intervals carry
        only their gap constraints; :meth:`missed` finds a peak the screen left out, for a
        rebuild with more rows.
    """

    def __init__(self, model: HalfCarModel, grid: Grid, T: float, metrics: tuple[str, ...],
                 reference: Trajectory, p_ref: np.ndarray,
                 ipopt: dict[str, Any] | None = None, steps: int = 1,
                 threads: int | None = None, rows_at: np.ndarray | None = None) -> None:
        t0 = time.perf_counter()
        self.threads = min(2, os.cpu_count() or 1) if threads is None else int(threads)
        self.model, self.grid, self.T, self.steps = model, grid, T, int(steps)
        self.metrics = tuple(dict.fromkeys(metrics))
        unknown = [m for m in self.metrics if m not in RUNNING + PEAK + FLOOR + DESIGN]
        if unknown:
            raise ValueError(f"unknown metrics {unknown}")
        self.peaks = [m for m in self.metrics if m in PEAK]
        self.floors = [m for m in self.metrics if m in FLOOR]
        self.q_idx = [RUNNING.index(m) for m in self.metrics if m in RUNNING]
        self.nx, self.nq, self.ns = model.nx, len(self.q_idx), len(self.peaks)
        self.layout = NodeLayout.of(self.nx, self.nq, len(DESIGN_NAMES), self.ns)
        self.nw = self.layout.size
        self._chunk_grid()
        # --- scaling from the reference run: every variable O(1)
        sig = reference.s_samples
        self.x_ref = _floor(np.max(np.abs(reference.x), axis=1), 1e-6)
        self.q_ref = _floor(reference.q[self.q_idx], 1e-12)
        self.p_ref = np.asarray(p_ref, dtype=float)
        self.s_ref = np.array([_floor(np.max(np.abs(sig[SIGNAL_ROWS[m]])), 1e-9)
                               for m in self.peaks])
        self.f_ref = {m: _floor(np.max(np.abs(sig[SIGNAL_ROWS[m]])), 1e-9) for m in self.floors}
        self.w_scale = np.concatenate([self.x_ref, self.q_ref, self.p_ref, self.s_ref])
        self.reference, self.ipopt_options = reference, dict(ipopt or {})
        self.rows_at = self.screen(reference) if rows_at is None else np.asarray(rows_at, bool)
        self._build_interval()
        self._build_nlp(self.ipopt_options)
        self.build_s = time.perf_counter() - t0

    # ------------------------------------------------------------------ screening
    def interval_values(self, traj: Trajectory, name: str) -> np.ndarray:
        """Per shooting interval: the peak ``max |s|`` (peak metric) or the smallest value
        ``min s`` (floor metric) of ``name``'s signals over all the samples of its steps."""
        N, n_in = self.grid.N, len(INTERIOR)
        sig = traj.s_samples[SIGNAL_ROWS[name]]
        start, end, mid = sig[:, :N], sig[:, N:2 * N], sig[:, 2 * N:].reshape(-1, N, n_in)
        if name in PEAK:
            per_step = np.maximum(np.abs(start).max(0), np.abs(end).max(0))
            per_step = np.maximum(per_step, np.abs(mid).max(axis=(0, 2)))
        else:
            per_step = np.minimum(np.minimum(start.min(0), end.min(0)), mid.min(axis=(0, 2)))
        steps = per_step[self.k0:]
        pad = self.K * self.steps - len(steps)
        steps = np.concatenate([steps, np.full(pad, steps[-1])]).reshape(self.K, self.steps)
        return steps.max(1) if name in PEAK else steps.min(1)

    def screen(self, traj: Trajectory) -> np.ndarray:
        """The intervals where a run comes within :data:`SCREEN` of its peak (or its
        deepest dip below the static tyre load, for a floor): where rows are needed."""
        keep = np.zeros(self.K, dtype=bool)
        for name in self.peaks:
            v = self.interval_values(traj, name)
            keep |= v >= SCREEN * v.max()
        for name in self.floors:
            rest = min(self.model.static_tyre_load)
            depth = rest - self.interval_values(traj, name)
            keep |= depth >= SCREEN * depth.max()
        return keep

    def missed(self, traj: Trajectory, sol: Solution,
               limits: dict[str, tuple[float | None, float | None]]) -> np.ndarray:
        """Intervals without rows where the run of a solution breaks what the NLP assumed:
        a peak above the NLP's epigraph bound, or a floor below its limit."""
        out = np.zeros(self.K, dtype=bool)
        for name in self.peaks:
            out |= self.interval_values(traj, name) > sol.metrics[name] * (1 + MISS_RTOL)
        for name in self.floors:
            lo = limits.get(name, (None, None))[0]
            if lo is not None:
                out |= self.interval_values(traj, name) < lo - MISS_RTOL * abs(lo)
        return out & ~self.rows_at

    # ------------------------------------------------------------------ building
    def _chunk_grid(self) -> None:
        """Group the grid's steps into shooting intervals of ``steps`` RK4 steps.

        Before the first step with a non-zero input the vehicle is exactly at rest
        (the states are deviations from equilibrium), so shooting starts there unless a
        floor metric (whose static value counts) is in use. The last interval is padded
        with zero-length steps, which RK4 maps to the identity.
        """
        g, M = self.grid, self.steps
        live = np.flatnonzero(np.any(g.U != 0.0, axis=0))
        k0 = int(live[0]) if len(live) and not self.floors else 0
        n = g.N - k0
        K = -(-n // M)
        pad = K * M - n
        UV = np.vstack([g.U, g.V])  # per step: RK4 stage inputs, then interior-sample inputs
        U = np.hstack([UV[:, k0:], np.repeat(UV[:, -1:], pad, axis=1)])
        H = np.concatenate([g.h[k0:], np.zeros(pad)])
        self.k0, self.K = k0, K
        self.U_chunks = U.T.reshape(K, M * U.shape[0]).T  # column k: steps of interval k
        self.H_chunks = H.reshape(K, M).T
        self.nodes = np.minimum(k0 + M * np.arange(K + 1), g.N)  # grid index of each node

    def _split(self, w: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """A node's blocks ``x, q, p, s`` in their units (the variables are scaled)."""
        L, sc = self.layout, self.w_scale
        return tuple(w[b] * sc[b] for b in (L.x, L.q, L.p, L.s))

    def _build_interval(self) -> None:
        """``(w_k, w_k+1, U, H) -> (gaps, path)`` for one shooting interval, in SX."""
        m, M, nu3 = self.model, self.steps, 3 * NU
        nuv = nu3 + len(INTERIOR) * NU
        wk, wn = ca.SX.sym("wk", self.nw), ca.SX.sym("wn", self.nw)
        U, H = ca.SX.sym("U", nuv * M), ca.SX.sym("H", M)
        x, q, p, s = self._split(wk)
        xn, qn, pn, sn = self._split(wn)
        step, sig, inner = rk4_step(m), sample_signals(m), interior_signals(m)
        starts, ends, mids = [], [], []
        for j in range(M):
            u, v = U[j * nuv:j * nuv + nu3], U[j * nuv + nu3:(j + 1) * nuv]
            xf, dq = step(x, p, u, H[j])
            starts.append(sig(m.outputs(x, p, u[:NU])))   # right limits at the step's start
            ends.append(sig(m.outputs(xf, p, u[2 * NU:])))  # left limits at its end
            between = inner(x, xf, p, u[:NU], u[2 * NU:], v, H[j])  # on the Hermite cubic
            mids += [between[:, c] for c in range(len(INTERIOR))]
            x, q = xf, q + dq[self.q_idx]
        gaps = (ca.vertcat(x, q, p, s) - ca.vertcat(xn, qn, pn, sn)) / self.w_scale  # close gaps
        # the samples of the simulator's metrics: both one-sided limits at the nodes (a
        # continuous signal has one value there) and the interior points of every step
        every = [*starts, *ends, *mids]
        path: list[ca.SX] = []
        for i, name in enumerate(self.peaks):
            rows = SIGNAL_ROWS[name]
            for smp in ([*ends, *mids] if name in CONTINUOUS else every):
                # epigraph: -S <= signal <= S
                path += [(s[i] - smp[rows]) / self.s_ref[i], (s[i] + smp[rows]) / self.s_ref[i]]
        self._floor_rows: dict[str, np.ndarray] = {}
        for name in self.floors:
            rows = SIGNAL_ROWS[name]
            first = self.nw + sum(int(r.numel()) for r in path)
            for smp in every:
                path.append(smp[rows] / self.f_ref[name])
            last = self.nw + sum(int(r.numel()) for r in path)
            self._floor_rows[name] = np.arange(first, last)
        path_v = ca.vertcat(*path) if path else ca.SX(0, 1)
        self._interval = ca.Function("interval", [wk, wn, U, H], [gaps, path_v])
        self._gaps_only = ca.Function("interval_gaps", [wk, wn, U, H], [gaps])

    def _metric_exprs(self, w0: ca.MX, wN: ca.MX) -> dict[str, ca.MX]:
        """Each metric in use with a value (not the floors, which are pointwise rows only),
        as a function of the first and last node."""
        _, q, _, s = self._split(wN)
        _, _, p, _ = self._split(w0)
        dm = design_metrics(self.model)(p)
        out = {}
        for name in self.metrics:
            if name in RUNNING:
                out[name] = ca.sqrt(q[self.q_idx.index(RUNNING.index(name))] / self.T)
            elif name in PEAK:
                out[name] = s[self.peaks.index(name)]
            elif name in DESIGN:
                out[name] = dm[DESIGN.index(name)]
        return out

    def _build_nlp(self, ipopt: dict[str, Any]) -> None:
        K = self.K
        W = ca.MX.sym("W", self.nw, K + 1)
        c = ca.MX.sym("c", len(self.metrics))  # objective coefficient of each metric
        U, H = ca.DM(self.U_chunks), ca.DM(self.H_chunks)
        self.full, self.bare = np.flatnonzero(self.rows_at), np.flatnonzero(~self.rows_at)

        def mapped(fun: ca.Function, idx: np.ndarray) -> list[ca.MX]:
            # the intervals are independent: evaluate them (and derivatives) on threads
            n, i = len(idx), idx.tolist()
            fm = fun.map(n, "thread", self.threads) if self.threads > 1 else fun.map(n)
            return fm.call([W[:, i], W[:, [k + 1 for k in i]], U[:, i], H[:, i]])

        rows = []
        if len(self.full):  # gaps and path rows of an interval together (close in the KKT)
            rows.append(ca.vec(ca.vertcat(*mapped(self._interval, self.full))))
        if len(self.bare):
            rows.append(ca.vec(mapped(self._gaps_only, self.bare)[0]))
        vals = self._metric_exprs(W[:, 0], W[:, K])
        self._val_idx = [i for i, n in enumerate(self.metrics) if n in vals]
        vals_used = ca.vertcat(*vals.values())
        f = sum(c[i] * vals[self.metrics[i]] for i in self._val_idx)
        g = ca.vertcat(*rows, vals_used)
        self.ng_int = self.nw + self._interval.size1_out(1)  # rows of an interval with rows
        self.n_int = self.ng_int * len(self.full) + self.nw * len(self.bare)
        self._metric_fun = ca.Function("metric_values", [ca.vec(W)], [vals_used])
        self._nlp = {"x": ca.vec(W), "p": c, "f": f, "g": g}
        self._ipopt = {**DEFAULT_IPOPT, **ipopt}
        self.solver = self._make_solver(self._ipopt)
        self._warm_solver: ca.Function | None = None
        self.n_var, self.n_con = W.numel(), g.numel()

    def _make_solver(self, ipopt: dict[str, Any]) -> ca.Function:
        return ca.nlpsol("halfcar", "ipopt", self._nlp,
                         {"ipopt": ipopt, "print_time": False, "error_on_fail": False})

    # ------------------------------------------------------------------ solving
    def initial_guess(self, traj: Trajectory, p: np.ndarray) -> np.ndarray:
        """Lifted variables from a forward simulation of design ``p``: zero gaps."""
        L = self.layout
        Wp = np.zeros((self.nw, self.K + 1))
        Wp[L.x] = traj.x[:, self.nodes]
        # the quadratures along the nodes, from the same RK4 step as the NLP's
        _, dq = rk4_step(self.model).map(self.grid.N)(traj.x[:, :-1], p, self.grid.U,
                                                       self.grid.h[None, :])
        dq = np.array(dq)[self.q_idx]
        dq[:, :self.k0] = 0.0
        q = np.hstack([np.zeros((self.nq, 1)), np.cumsum(dq, axis=1)])
        Wp[L.q] = q[:, self.nodes]
        Wp[L.p] = np.asarray(p, dtype=float)[:, None]
        Wp[L.s] = np.array([np.max(np.abs(traj.s_samples[SIGNAL_ROWS[name]]))
                            for name in self.peaks])[:, None]
        return (Wp / self.w_scale[:, None]).ravel(order="F")

    def solve(self, *, weights: dict[str, float], f_norm: dict[str, float],
              limits: dict[str, tuple[float | None, float | None]],
              bounds: dict[str, tuple[float, float]], w0: np.ndarray,
              lam_g0: np.ndarray | None = None,
              lam_x0: np.ndarray | None = None) -> Solution:
        """Solve for the weighted objective ``sum w_i f_i / f_norm_i`` under the limits.

        Parameters
        ----------
        weights : dict
            Objective weight per metric in use (absent: 0).
        f_norm : dict
            Normalising value of each weighted metric (its baseline value).
        limits : dict
            ``{metric: (min, max)}``, ``None`` for no limit.
        bounds : dict
            ``{Kf: (lo, hi), ...}`` design box, per corner (SI).
        w0 : ndarray
            Initial lifted variables (:meth:`initial_guess` or a previous ``Solution.w``).
        lam_g0, lam_x0 : ndarray, optional
            Initial multipliers for a warm start.
        """
        K, nw, L = self.K, self.nw, self.layout
        for name in list(weights) + list(limits):
            if name not in self.metrics:
                raise ValueError(f"metric {name!r} was not built into this problem")
        lbx = np.full((nw, K + 1), -np.inf)
        ubx = np.full((nw, K + 1), np.inf)
        for b in (L.x, L.q):  # start at rest, quadratures from zero
            lbx[b, 0] = ubx[b, 0] = 0.0
        lbx[L.q, K] = 0.0  # integrals of squares: keeps sqrt(q/T) real on every iterate
        lbx[L.p, 0] = [bounds[k][0] for k in DESIGN_NAMES] / self.p_ref
        ubx[L.p, 0] = [bounds[k][1] for k in DESIGN_NAMES] / self.p_ref
        lbx[L.s] = 0.0  # epigraph bounds are non-negative
        lbg = np.zeros((self.ng_int, len(self.full)))
        ubg = np.zeros((self.ng_int, len(self.full)))
        ubg[nw:] = np.inf  # epigraph rows >= 0
        for name, rows in self._floor_rows.items():
            lo = limits.get(name, (None, None))[0]
            lbg[rows] = -np.inf if lo is None else lo / self.f_ref[name]
        gap0 = np.zeros(nw * len(self.bare))  # the intervals without rows: gaps closed
        lbv, ubv = [], []
        for i in self._val_idx:
            lo, hi = limits.get(self.metrics[i], (None, None))
            lbv.append(-np.inf if lo is None else lo)
            ubv.append(np.inf if hi is None else hi)
        coef = objective_coefficients(weights, f_norm)
        c = [coef.get(n, 0.0) for n in self.metrics]
        args = {"x0": w0, "p": c, "lbx": lbx.ravel(order="F"), "ubx": ubx.ravel(order="F"),
                "lbg": np.concatenate([lbg.ravel(order="F"), gap0, lbv]),
                "ubg": np.concatenate([ubg.ravel(order="F"), gap0, ubv])}
        solver = self.solver
        if lam_g0 is not None and len(lam_g0) != self.n_con:
            lam_g0 = lam_x0 = None  # multipliers of another row set (a rebuild): primal only
        if lam_g0 is not None:
            args.update(lam_g0=lam_g0, lam_x0=lam_x0)
            if self._warm_solver is None:  # built once, on the first warm start
                self._warm_solver = self._make_solver({**WARM_IPOPT, **self._ipopt})
            solver = self._warm_solver
        t0 = time.perf_counter()
        with solver_output():  # an interrupt inside IPOPT is raised, not a failed solve
            res = solver(**args)
        solve_s = time.perf_counter() - t0
        return self._solution(solver, res, args, solve_s)

    def _solution(self, solver: ca.Function, res: dict, args: dict, solve_s: float) -> Solution:
        st = solver.stats()
        w = np.array(res["x"]).ravel()
        P = self.layout.p  # the design block of the first node (its copies equal it)
        p = w[P] * self.p_ref
        vals = np.array(self._metric_fun(w)).ravel()
        metrics = {self.metrics[i]: float(v) for i, v in zip(self._val_idx, vals, strict=True)}
        active = []
        for j, k in enumerate(DESIGN_NAMES):
            lo, hi = args["lbx"][P][j], args["ubx"][P][j]
            ps = w[P][j]
            if abs(ps - lo) <= ACTIVE_RTOL * max(abs(lo), 1.0):
                active.append(f"{k} >= {lo * self.p_ref[j]:.6g}")
            if abs(ps - hi) <= ACTIVE_RTOL * max(abs(hi), 1.0):
                active.append(f"{k} <= {hi * self.p_ref[j]:.6g}")
        n_int = self.n_int
        for i, (lo, hi) in zip(self._val_idx, zip(args["lbg"][n_int:], args["ubg"][n_int:],
                                                   strict=True), strict=True):
            v = metrics[self.metrics[i]]
            for bound, sym in ((lo, ">="), (hi, "<=")):
                if np.isfinite(bound) and abs(v - bound) <= ACTIVE_RTOL * max(abs(bound), 1e-12):
                    active.append(f"{self.metrics[i]} {sym} {bound:.6g}")
        it = st.get("iterations", {})
        status = st["return_status"]
        success = bool(st["success"])
        msg = ("optimal" if success else
               f"IPOPT stopped: {status} after {st['iter_count']} iterations")
        return Solution(
            success=success, status=status, message=msg, iterations=int(st["iter_count"]),
            build_s=self.build_s, solve_s=solve_s,
            design={k: float(v) for k, v in zip(DESIGN_NAMES, p, strict=True)},
            J=float(res["f"]), metrics=metrics, active=active,
            history={k: list(map(float, it.get(k, []))) for k in ("obj", "inf_pr", "inf_du")},
            w=w, lam_g=np.array(res["lam_g"]).ravel(), lam_x=np.array(res["lam_x"]).ravel(),
            rows_at=len(self.full))
