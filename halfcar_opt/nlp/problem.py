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

Several scenarios (load cases: payloads, speeds, roads) are one NLP: each scenario is
its own block of nodes (:class:`ShootingBlock`), and the blocks' design copies are tied
at their first nodes, so the KKT matrix stays banded block by block and the cost grows
linearly with the number of scenarios. Their metrics are combined by an *aggregate*: the
weighted sum over scenarios of each metric normalised by the vehicle's own value in that
scenario, or the worst case over scenarios (an epigraph variable). One scenario with
unit weight and unit normalisers is the single-event problem exactly.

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

from halfcar_opt.config.config import VehicleConfig
from halfcar_opt.interrupt import solver_output
from halfcar_opt.model.metrics import (
    aggregate,
    design_metrics,
    metric_set,
    objective_coefficients,
    sample_signals,
)
from halfcar_opt.model.vehicle import NU, NV, HalfCarModel, vehicle_numbers
from halfcar_opt.names import DESIGN_NAMES, metric_info
from halfcar_opt.numerics.integrate import INTERIOR, Grid, Trajectory, interior_signals, rk4_step
from halfcar_opt.numerics.stationary import Stationary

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
#: double to matter, and :meth:`ShootingBlock.missed` would catch it.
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
        The metrics in use, as the NLP computes them at the returned iterate: the
        aggregate over the scenarios (one scenario: the metrics themselves).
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
    scenario_metrics: list[dict[str, float]] = field(default_factory=list, repr=False)
    scenario_limits: list[dict[str, tuple[float | None, float | None]]] = field(
        default_factory=list, repr=False)
    #: The bounds of the solve: ``lbx, ubx, lbg, ubg``, and the rows ``g`` at the returned
    #: iterate (for the sensitivities' active set).
    bounds: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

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


class ShootingBlock:
    """The multiple-shooting block of one scenario: its nodes, gap and path rows, metric
    values and bounds. :class:`DesignProblem` assembles one or more blocks into the NLP.

    Parameters
    ----------
    model : HalfCarModel
        The dynamics, with the scenario's vehicle numbers (payload included).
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
    steps : int
        RK4 steps of the grid per shooting interval. The steps are the simulator's own
        (same ``h``, same one-sided inputs), unrolled inside the interval, so the NLP
        and the forward simulation share one discretisation whatever ``steps`` is.
    rows_at : ndarray of bool, optional
        The shooting intervals that carry the peak and floor rows (default: those where
        the reference run comes near its peak, :meth:`screen`). The other intervals carry
        only their gap constraints; :meth:`missed` finds a peak the screen left out, for a
        rebuild with more rows.
    name : str
        The scenario's name (for messages).
    stationary : Stationary, optional
        The exact stationary statistics of a random road: its RMS metrics are taken from
        it (functions of the design, the vehicle and the speed) instead of the
        time-domain quadratures, which the block then does not carry.
    speed : float, optional
        The road's speed (m/s), with ``stationary``: a number of the block's data.
    """

    def __init__(self, model: HalfCarModel, grid: Grid, T: float, metrics: tuple[str, ...],
                 reference: Trajectory, p_ref: np.ndarray, steps: int = 1,
                 rows_at: np.ndarray | None = None, name: str = "",
                 stationary: Stationary | None = None, speed: float | None = None) -> None:
        self.model, self.grid, self.T, self.steps, self.name = model, grid, T, int(steps), name
        self.metrics = tuple(dict.fromkeys(metrics))
        self.stationary, self.speed = stationary, speed
        #: The metrics of the stationary statistics (exact), in its order.
        self.exact = tuple(k for k in (stationary.names if stationary else ())
                           if k in self.metrics)
        self.ms = ms = metric_set(model)
        unknown = [m for m in self.metrics if m not in ms.quadrature + ms.peak + ms.floor
                   + ms.design]
        if unknown:
            raise ValueError(f"metrics {unknown} cannot be optimised or limited on this "
                             f"model (offered: {', '.join(ms.names)})")
        self.peaks = [m for m in self.metrics if m in ms.peak]
        self.floors = [m for m in self.metrics if m in ms.floor]
        self.q_idx = [ms.quadrature.index(m) for m in self.metrics
                      if m in ms.quadrature and m not in self.exact]
        #: Whether any metric needs the run (a quadrature, a peak, a floor): a block of
        #: exact stationary and design metrics alone has no shooting intervals at all.
        self.timed = bool(self.q_idx or self.peaks or self.floors)
        self.nx, self.nq, self.ns = model.nx, len(self.q_idx), len(self.peaks)
        self.layout = NodeLayout.of(self.nx, self.nq, len(DESIGN_NAMES), self.ns)
        self.nw = self.layout.size
        self._chunk_grid()
        # --- scaling from the reference run: every variable O(1)
        sig = reference.s_samples
        self.x_ref = _floor(np.max(np.abs(reference.x), axis=1), 1e-6)
        self.q_ref = _floor(reference.q[self.q_idx], 1e-12)
        self.p_ref = np.asarray(p_ref, dtype=float)
        rows = ms.signal_rows
        self.s_ref = np.array([_floor(np.max(np.abs(sig[rows[m]])), 1e-9) for m in self.peaks])
        self.f_ref = {m: _floor(np.max(np.abs(sig[rows[m]])), 1e-9) for m in self.floors}
        self.w_scale = np.concatenate([self.x_ref, self.q_ref, self.p_ref, self.s_ref])
        self.reference = reference
        self.rows_at = self.screen(reference) if rows_at is None else np.asarray(rows_at, bool)
        self.full, self.bare = np.flatnonzero(self.rows_at), np.flatnonzero(~self.rows_at)
        if self.timed:
            self._build_interval()
        else:
            self._interval = self._gaps_only = None
            self._floor_rows, self._scales = {}, self.w_scale
        #: Metrics with a value (all but the floors, which are pointwise rows only).
        self.valued = [m for m in self.metrics if m not in ms.floor]
        # rows of an interval with rows
        self.ng_int = self.nw + (self._interval.size1_out(1) if self.timed else 0)
        self.n_int = self.ng_int * len(self.full) + self.nw * len(self.bare)
        self.n_var = self.nw * (self.K + 1)

    def rebuilt(self, rows_at: np.ndarray) -> ShootingBlock:
        """The same block with rows on the intervals ``rows_at``."""
        return ShootingBlock(self.model, self.grid, self.T, self.metrics, self.reference,
                             self.p_ref, self.steps, rows_at, self.name, self.stationary,
                             self.speed)

    # ------------------------------------------------------------------ screening
    def interval_values(self, traj: Trajectory, name: str) -> np.ndarray:
        """Per shooting interval: the peak ``max |s|`` (peak metric) or the smallest value
        ``min s`` (floor metric) of ``name``'s signals over all the samples of its steps."""
        N, n_in = self.grid.N, len(INTERIOR)
        sig = traj.s_samples[self.ms.signal_rows[name]]
        start, end, mid = sig[:, :N], sig[:, N:2 * N], sig[:, 2 * N:].reshape(-1, N, n_in)
        if name in self.ms.peak:
            per_step = np.maximum(np.abs(start).max(0), np.abs(end).max(0))
            per_step = np.maximum(per_step, np.abs(mid).max(axis=(0, 2)))
        else:
            per_step = np.minimum(np.minimum(start.min(0), end.min(0)), mid.min(axis=(0, 2)))
        steps = per_step[self.k0:]
        pad = self.K * self.steps - len(steps)
        steps = np.concatenate([steps, np.full(pad, steps[-1])]).reshape(self.K, self.steps)
        return steps.max(1) if name in self.ms.peak else steps.min(1)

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

    def missed(self, traj: Trajectory, values: dict[str, float],
               limits: dict[str, tuple[float | None, float | None]]) -> np.ndarray:
        """Intervals without rows where the run of a solution breaks what the NLP assumed:
        a peak above the NLP's epigraph bound (``values``: this block's metrics at the
        solution), or a floor below its limit."""
        out = np.zeros(self.K, dtype=bool)
        for name in self.peaks:
            out |= self.interval_values(traj, name) > values[name] * (1 + MISS_RTOL)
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
        self.k0, self.K = k0, -(-(g.N - k0) // M)
        if not self.timed:  # one node (the design); no interval to shoot
            self.k0, self.K = 0, 0
        self.U_chunks, self.H_chunks = self.chunks(g)
        self.nodes = np.minimum(k0 + M * np.arange(self.K + 1), g.N)  # grid index of each node

    def chunks(self, g: Grid) -> tuple[np.ndarray, np.ndarray]:
        """A grid's stage inputs and steps by shooting interval (this block's layout):
        ``U`` (column k: the inputs of the steps of interval k), ``H`` (their lengths)."""
        M, k0 = self.steps, self.k0
        UV = np.vstack([g.U, g.V])  # per step: RK4 stage inputs, then interior-sample inputs
        if self.K == 0:
            return np.zeros((M * UV.shape[0], 0)), np.zeros((M, 0))
        pad = self.K * M - (g.N - k0)
        U = np.hstack([UV[:, k0:], np.repeat(UV[:, -1:], pad, axis=1)])
        H = np.concatenate([g.h[k0:], np.zeros(pad)])
        return U.T.reshape(self.K, M * U.shape[0]).T, H.reshape(self.K, M).T

    def _split(self, w: ca.SX, sc: Any = None) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """A node's blocks ``x, q, p, s`` in their units (the variables are scaled by
        ``sc``, default this block's :attr:`w_scale`)."""
        L = self.layout
        sc = self.w_scale if sc is None else sc
        return tuple(w[b] * sc[b] for b in (L.x, L.q, L.p, L.s))

    def _build_interval(self) -> None:
        """The interval functions, shared by every block of the same model (and payload
        variants of it), steps and metrics: the scaling is an input, so one function and
        its derivatives serve all of a study's scenarios (built once, not per block)."""
        key = ("interval", self.steps, tuple(self.peaks), tuple(self.floors),
               tuple(self.q_idx))
        if key not in self.model.cache:
            self.model.cache[key] = self._make_interval()
        self._interval, self._gaps_only, self._floor_rows = self.model.cache[key]
        self._scales = np.concatenate([self.w_scale, self.s_ref,
                                       [self.f_ref[n] for n in self.floors]])

    def _make_interval(self) -> tuple[ca.Function, ca.Function, dict[str, np.ndarray]]:
        """``(w_k, w_k+1, U, H, v, scales) -> (gaps, path)`` for one shooting interval, in
        SX; ``v`` the vehicle's numbers, ``scales`` the node scaling, then the peaks' and
        the floors' reference values."""
        m, M, nu3 = self.model, self.steps, 3 * NU
        nuv = nu3 + len(INTERIOR) * NU
        wk, wn = ca.SX.sym("wk", self.nw), ca.SX.sym("wn", self.nw)
        U, H, vp = ca.SX.sym("U", nuv * M), ca.SX.sym("H", M), ca.SX.sym("v", NV)
        scales = ca.SX.sym("scales", self.nw + self.ns + len(self.floors))
        sc, s_ref = scales[:self.nw], scales[self.nw:self.nw + self.ns]
        f_ref = dict(zip(self.floors, ca.vertsplit(scales[self.nw + self.ns:]), strict=True))
        x, q, p, s = self._split(wk, sc)
        xn, qn, pn, sn = self._split(wn, sc)
        pf = ca.vertcat(p, vp)  # the model's parameters: the design and the vehicle
        W = m.static_load(pf)
        step, sig, inner = rk4_step(m), sample_signals(m), interior_signals(m)
        starts, ends, mids = [], [], []
        for j in range(M):
            u, v = U[j * nuv:j * nuv + nu3], U[j * nuv + nu3:(j + 1) * nuv]
            xf, dq = step(x, pf, u, H[j])
            starts.append(sig(m.outputs(x, pf, u[:NU]), W))   # right limits at the step's start
            ends.append(sig(m.outputs(xf, pf, u[2 * NU:]), W))  # left limits at its end
            between = inner(x, xf, pf, u[:NU], u[2 * NU:], v, H[j])  # on the Hermite cubic
            mids += [between[:, c] for c in range(len(INTERIOR))]
            x, q = xf, q + dq[self.q_idx]
        gaps = (ca.vertcat(x, q, p, s) - ca.vertcat(xn, qn, pn, sn)) / sc  # close the gaps
        # the samples of the simulator's metrics: both one-sided limits at the nodes (a
        # continuous signal has one value there) and the interior points of every step
        every = [*starts, *ends, *mids]
        path: list[ca.SX] = []
        for i, name in enumerate(self.peaks):
            rows = self.ms.signal_rows[name]
            for smp in ([*ends, *mids] if name in self.ms.continuous else every):
                # epigraph: -S <= signal <= S
                path += [(s[i] - smp[rows]) / s_ref[i], (s[i] + smp[rows]) / s_ref[i]]
        floor_rows: dict[str, np.ndarray] = {}
        for name in self.floors:
            rows = self.ms.signal_rows[name]
            first = self.nw + sum(int(r.numel()) for r in path)
            for smp in every:
                path.append(smp[rows] / f_ref[name])
            last = self.nw + sum(int(r.numel()) for r in path)
            floor_rows[name] = np.arange(first, last)
        path_v = ca.vertcat(*path) if path else ca.SX(0, 1)
        # one node per repeated subexpression: the vehicle's numbers are symbols, so each
        # inlined RK4 stage would otherwise recompute the same 1/m, W, ... (and their
        # derivatives): ~25 % of an iteration
        both = ca.cse(ca.vertcat(gaps, path_v))
        gaps, path_v = both[:self.nw], both[self.nw:]
        args = [wk, wn, U, H, vp, scales]
        return (ca.Function("interval", args, [gaps, path_v]),
                ca.Function("interval_gaps", args, [gaps]), floor_rows)

    def data(self) -> tuple[ca.DM, ca.DM, ca.DM]:
        """The block's fixed data: stage inputs ``U``, steps ``H``, vehicle numbers ``v``."""
        return (ca.DM(self.U_chunks), ca.DM(self.H_chunks),
                ca.DM(self.numbers(self.model.vehicle, self.speed)))

    def numbers(self, vehicle: VehicleConfig, speed: float | None) -> np.ndarray:
        """The block's numbers in its data: the vehicle's :data:`~halfcar_opt.model.vehicle.
        VEHICLE_PARAMS`, then (with stationary statistics) the speed, which they depend on
        outside the grid."""
        v = vehicle_numbers(vehicle)
        return np.append(v, speed) if self.stationary is not None else v

    def rows(self, W: ca.MX, threads: int, data: tuple | None = None
             ) -> tuple[ca.MX, dict[str, ca.MX]]:
        """The block's constraint rows (gaps and path rows, interval by interval) and its
        metric values, of the node matrix ``W`` (nw, K+1).

        ``data`` = ``(U, H, v)`` replaces the fixed data (symbols, for sensitivities).
        """
        U, H, vp = self.data() if data is None else data

        def mapped(fun: ca.Function, idx: np.ndarray) -> list[ca.MX]:
            # the intervals are independent: evaluate them (and derivatives) on threads
            n, i = len(idx), idx.tolist()
            fm = fun.map(n, "thread", threads) if threads > 1 else fun.map(n)
            return fm.call([W[:, i], W[:, [k + 1 for k in i]], U[:, i], H[:, i],
                            ca.repmat(vp[:NV], 1, n), ca.repmat(ca.DM(self._scales), 1, n)])

        out = []
        if len(self.full):  # gaps and path rows of an interval together (close in the KKT)
            out.append(ca.vec(ca.vertcat(*mapped(self._interval, self.full))))
        if len(self.bare):
            out.append(ca.vec(mapped(self._gaps_only, self.bare)[0]))
        rows = ca.vertcat(*out) if out else ca.MX(0, 1)
        return rows, self._metric_exprs(W[:, 0], W[:, self.K], vp)

    def _metric_exprs(self, w0: ca.MX, wN: ca.MX, vp: ca.MX) -> dict[str, ca.MX]:
        """Each metric with a value (:attr:`valued`) as a function of the first and last
        node."""
        _, q, _, s = self._split(wN)
        _, _, p, _ = self._split(w0)
        dm = design_metrics(self.model)(ca.vertcat(p, vp[:NV]))
        st = (self.stationary.function(ca.vertcat(p, vp[:NV]), vp[NV]) if self.exact
              else None)
        out = {}
        ms = self.ms
        for name in self.valued:
            if name in self.exact:
                out[name] = st[self.stationary.names.index(name)]
            elif name in ms.quadrature:
                qi = q[self.q_idx.index(ms.quadrature.index(name))]
                # the one value of docs/model.md's metric (MetricSet.value), symbolically
                out[name] = qi ** 0.25 if ms.info[name].kind == "dose" else ca.sqrt(qi / self.T)
            elif name in ms.peak:
                out[name] = s[self.peaks.index(name)]
            elif name in ms.design:
                out[name] = dm[ms.design.index(name)]
        return out

    def initial_guess(self, traj: Trajectory, p: np.ndarray) -> np.ndarray:
        """Lifted variables from a forward simulation of design ``p``: zero gaps."""
        L = self.layout
        Wp = np.zeros((self.nw, self.K + 1))
        Wp[L.x] = traj.x[:, self.nodes]
        # the quadratures along the nodes, from the same RK4 step as the NLP's
        _, dq = rk4_step(self.model).map(self.grid.N)(traj.x[:, :-1], self.model.params(p),
                                                       self.grid.U, self.grid.h[None, :])
        dq = np.array(dq)[self.q_idx]
        dq[:, :self.k0] = 0.0
        q = np.hstack([np.zeros((self.nq, 1)), np.cumsum(dq, axis=1)])
        Wp[L.q] = q[:, self.nodes]
        Wp[L.p] = np.asarray(p, dtype=float)[:, None]
        Wp[L.s] = np.array([np.max(np.abs(traj.s_samples[self.ms.signal_rows[name]]))
                            for name in self.peaks])[:, None]
        return (Wp / self.w_scale[:, None]).ravel(order="F")

    def bounds(self, design: dict[str, tuple[float, float]] | None,
               limits: dict[str, tuple[float | None, float | None]]) -> dict[str, np.ndarray]:
        """Variable and row bounds of the block: ``lbx, ubx`` (its nodes), ``lbg, ubg``
        (its interval rows), ``lbv, ubv`` (its metric values, :attr:`valued`).

        ``design`` is the design box (``None``: the design is free here, as in every block
        but the first, whose copy the others are tied to).
        """
        K, nw, L = self.K, self.nw, self.layout
        lbx = np.full((nw, K + 1), -np.inf)
        ubx = np.full((nw, K + 1), np.inf)
        for b in (L.x, L.q):  # start at rest, quadratures from zero
            lbx[b, 0] = ubx[b, 0] = 0.0
        lbx[L.q, K] = 0.0  # integrals of squares: keeps sqrt(q/T) real on every iterate
        if design is not None:
            lbx[L.p, 0] = [design[k][0] for k in DESIGN_NAMES] / self.p_ref
            ubx[L.p, 0] = [design[k][1] for k in DESIGN_NAMES] / self.p_ref
        lbx[L.s] = 0.0  # epigraph bounds are non-negative
        lbg = np.zeros((self.ng_int, len(self.full)))
        ubg = np.zeros((self.ng_int, len(self.full)))
        ubg[nw:] = np.inf  # epigraph rows >= 0
        for name, rows in self._floor_rows.items():
            lo = limits.get(name, (None, None))[0]
            lbg[rows] = -np.inf if lo is None else lo / self.f_ref[name]
        gap0 = np.zeros(nw * len(self.bare))  # the intervals without rows: gaps closed
        lbv, ubv = [], []
        for name in self.valued:
            lo, hi = limits.get(name, (None, None))
            lbv.append(-np.inf if lo is None else lo)
            ubv.append(np.inf if hi is None else hi)
        return {"lbx": lbx.ravel(order="F"), "ubx": ubx.ravel(order="F"),
                "lbg": np.concatenate([lbg.ravel(order="F"), gap0]),
                "ubg": np.concatenate([ubg.ravel(order="F"), gap0]),
                "lbv": np.array(lbv), "ubv": np.array(ubv)}


def _intersect(a: tuple[float | None, float | None], b: tuple[float | None, float | None]
               ) -> tuple[float | None, float | None]:
    """The tighter of two ``(min, max)`` limits."""
    lo = [x for x in (a[0], b[0]) if x is not None]
    hi = [x for x in (a[1], b[1]) if x is not None]
    return (max(lo) if lo else None, min(hi) if hi else None)


AGGREGATES = ("weighted_sum", "worst_case")


class DesignProblem:
    """The design NLP over one or more scenarios that share one design.

    Parameters
    ----------
    blocks : list of ShootingBlock
        One per scenario; the first carries the design bounds, the others' design copies
        are tied to it.
    ipopt : dict, optional
        IPOPT options over :data:`DEFAULT_IPOPT`.
    threads : int
        Threads that evaluate the intervals (default: up to 2 cores); 1 in worker
        processes that already run in parallel.
    weights : sequence of float, optional
        Scenario weights ``omega_s`` (default equal), scaled to sum to 1.
    norms : list of dict, optional
        Per scenario, the value that normalises each metric (default 1: metrics in their
        units, as a single-scenario study has them).
    aggregate : {"weighted_sum", "worst_case"}
        How a metric is combined over the scenarios: ``A_i = sum_s omega_s f_i^s / n_i^s``
        or ``A_i = max_s f_i^s / n_i^s``. The objective ``J = sum_i c_i A_i`` (weighted
        sum) or ``J = max_s sum_i c_i f_i^s / n_i^s`` (worst case, by an epigraph
        variable ``tau``); a limit on ``A_i`` is one row (weighted sum) or a limit on
        every scenario's ``f_i^s / n_i^s`` (worst case).
    """

    def __init__(self, blocks: list[ShootingBlock], ipopt: dict[str, Any] | None = None,
                 threads: int | None = None, weights: list[float] | None = None,
                 norms: list[dict[str, float]] | None = None,
                 aggregate: str = "weighted_sum") -> None:
        t0 = time.perf_counter()
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate {aggregate!r}, expected one of {AGGREGATES}")
        self.blocks, self.aggregate = list(blocks), aggregate
        S = len(self.blocks)
        self.threads = min(2, os.cpu_count() or 1) if threads is None else int(threads)
        om = np.ones(S) if weights is None else np.asarray(weights, dtype=float)
        self.omega = om / om.sum()
        self.norms = [dict.fromkeys(b.valued, 1.0) | (norms[i] if norms else {})
                      for i, b in enumerate(self.blocks)]
        self.ipopt_options = dict(ipopt or {})
        b0 = self.blocks[0]
        self.metrics, self.valued = b0.metrics, b0.valued
        #: The metrics that have an aggregate (those that can be objectives; a static sag
        #: or a frequency is limited per scenario only).
        self.aggregated = [n for n in self.valued if metric_info(n).objective]
        #: Rows of the aggregate of each such metric (weighted sum of several scenarios).
        self._agg_rows = aggregate == "weighted_sum" and S > 1
        self._build_nlp()
        self.build_s = time.perf_counter() - t0

    @classmethod
    def single(cls, model: HalfCarModel, grid: Grid, T: float, metrics: tuple[str, ...],
               reference: Trajectory, p_ref: np.ndarray, ipopt: dict[str, Any] | None = None,
               steps: int = 1, threads: int | None = None,
               rows_at: np.ndarray | None = None) -> DesignProblem:
        """The problem of one scenario, its metrics in their own units."""
        return cls([ShootingBlock(model, grid, T, metrics, reference, p_ref, steps, rows_at)],
                   ipopt, threads)

    def rebuilt(self, rows_at: list[np.ndarray]) -> DesignProblem:
        """The same problem with rows on the intervals ``rows_at`` of each block."""
        return DesignProblem([b.rebuilt(r) for b, r in zip(self.blocks, rows_at, strict=True)],
                             self.ipopt_options, self.threads, list(self.omega),
                             self.norms, self.aggregate)

    # a single scenario's block, under the names the one-scenario code uses
    def __getattr__(self, name: str) -> Any:
        if name in ("model", "grid", "T", "reference", "p_ref", "steps", "K", "nx", "nq",
                    "layout", "rows_at", "nw", "full", "bare", "k0", "nodes"):
            return getattr(self.__dict__["blocks"][0], name)
        raise AttributeError(name)

    # ------------------------------------------------------------------ building
    def expressions(self, data: list[tuple] | None = None) -> dict[str, ca.MX]:
        """The NLP as expressions: ``x, p, f, g`` and the metric values ``vals``
        (per block, stacked), with ``data`` (per block ``(U, H, v)``) in place of the
        fixed data when given (symbols, for sensitivities)."""
        S, nm = len(self.blocks), len(self.valued)
        Ws = [ca.MX.sym(f"W{i}", b.nw, b.K + 1) for i, b in enumerate(self.blocks)]
        tau = ca.MX.sym("tau", 1 if self.aggregate == "worst_case" else 0)
        c = ca.MX.sym("c", nm, S)  # objective coefficient of each metric in each block
        rows, vals = [], []
        for i, (b, W) in enumerate(zip(self.blocks, Ws, strict=True)):
            r, v = b.rows(W, self.threads, None if data is None else data[i])
            rows += [r, ca.vertcat(*v.values())]
            vals.append([v[n] for n in self.valued])
        P = self.blocks[0].layout.p
        for b, W in zip(self.blocks[1:], Ws[1:], strict=True):  # one design: tie the copies
            rows.append(W[b.layout.p, 0] - Ws[0][P, 0])
        if self._agg_rows:
            rows.append(ca.vertcat(*(sum(self.omega[s] / self.norms[s][n]
                                         * vals[s][self.valued.index(n)] for s in range(S))
                                     for n in self.aggregated)))
        per_block = [sum(c[j, s] * vals[s][j] for j in range(nm)) if nm else 0
                     for s in range(S)]
        if self.aggregate == "worst_case":
            rows.append(ca.vertcat(*(tau - J for J in per_block)))  # tau >= J_s
            f = tau
        else:
            f = sum(per_block)
        x = ca.vertcat(*(ca.vec(W) for W in Ws), tau)
        return {"x": x, "p": ca.vec(c), "f": f, "g": ca.vertcat(*rows),
                "vals": ca.vertcat(*(ca.vertcat(*v) for v in vals))}

    def _build_nlp(self) -> None:
        ex = self.expressions()
        self._metric_fun = ca.Function("metric_values", [ex["x"]], [ex["vals"]])
        self._nlp = {k: ex[k] for k in ("x", "p", "f", "g")}
        self._ipopt = {**DEFAULT_IPOPT, **self.ipopt_options}
        self.solver = self._make_solver(self._ipopt)
        self._warm_solver: ca.Function | None = None
        self.n_var, self.n_con = ex["x"].numel(), ex["g"].numel()
        self.n_blocks_var = sum(b.n_var for b in self.blocks)

    def _make_solver(self, ipopt: dict[str, Any]) -> ca.Function:
        return ca.nlpsol("halfcar", "ipopt", self._nlp,
                         {"ipopt": ipopt, "print_time": False, "error_on_fail": False})

    # ------------------------------------------------------------------ solving
    def initial_guess(self, trajs: Trajectory | list[Trajectory], p: np.ndarray) -> np.ndarray:
        """Lifted variables from forward simulations (one per block) of design ``p``."""
        trajs = trajs if isinstance(trajs, list) else [trajs]
        return np.concatenate([b.initial_guess(t, p)
                               for b, t in zip(self.blocks, trajs, strict=True)])

    def coefficients(self, weights: dict[str, float], f_norm: dict[str, float]) -> np.ndarray:
        """``c[j, s]``: the objective coefficient of valued metric ``j`` in block ``s``."""
        coef = objective_coefficients(weights, f_norm)
        S = len(self.blocks)
        c = np.zeros((len(self.valued), S))
        for j, n in enumerate(self.valued):
            for s in range(S):
                scale = 1.0 if self.aggregate == "worst_case" else self.omega[s]
                if coef.get(n):
                    c[j, s] = coef[n] * scale / self.norms[s][n]
        return c

    def block_limits(self, limits: dict[str, tuple[float | None, float | None]],
                     scenario_limits: list[dict] | None = None) -> list[dict]:
        """Per block, its limits in the metrics' units: its own (``scenario_limits``) and
        those aggregate limits that act on every block (all of them for the worst case or
        a single scenario; floors always)."""
        S = len(self.blocks)
        out = [dict(scenario_limits[s]) if scenario_limits else {} for s in range(S)]
        for name, (lo, hi) in limits.items():
            if self._agg_rows and name in self.aggregated:
                continue  # a row of its own
            if name not in self.aggregated and name in self.valued and S > 1:
                raise ValueError(f"{name} has no aggregate; limit it per scenario")
            if self.aggregate == "worst_case" and S > 1 and lo is not None:
                raise ValueError(f"a lower limit on the worst case of {name} is not a "
                                 "constraint on each scenario")
            for s in range(S):
                n = self.norms[s].get(name, 1.0)
                lim = (None if lo is None else lo * n, None if hi is None else hi * n)
                out[s][name] = _intersect(out[s].get(name, (None, None)), lim)
        return out

    def solve(self, *, weights: dict[str, float], f_norm: dict[str, float],
              limits: dict[str, tuple[float | None, float | None]],
              bounds: dict[str, tuple[float, float]], w0: np.ndarray,
              lam_g0: np.ndarray | None = None, lam_x0: np.ndarray | None = None,
              scenario_limits: list[dict] | None = None) -> Solution:
        """Solve for ``J = sum_i w_i A_i / f_norm_i`` under the limits.

        Parameters
        ----------
        weights : dict
            Objective weight per metric in use (absent: 0).
        f_norm : dict
            Normalising value of each weighted metric (its baseline value).
        limits : dict
            ``{metric: (min, max)}`` on the aggregates ``A_i`` (one scenario: on the
            metrics), ``None`` for no limit.
        bounds : dict
            ``{Kf: (lo, hi), ...}`` design box, per corner (SI).
        w0 : ndarray
            Initial lifted variables (:meth:`initial_guess` or a previous ``Solution.w``).
        lam_g0, lam_x0 : ndarray, optional
            Initial multipliers for a warm start.
        scenario_limits : list of dict, optional
            Per block, limits in the metrics' units on that scenario alone.
        """
        for name in list(weights) + list(limits):
            if name not in self.metrics:
                raise ValueError(f"metric {name!r} was not built into this problem")
        blim = self.block_limits(limits, scenario_limits)
        lbx, ubx, lbg, ubg = [], [], [], []
        for s, b in enumerate(self.blocks):
            bb = b.bounds(bounds if s == 0 else None, blim[s])
            lbx.append(bb["lbx"])
            ubx.append(bb["ubx"])
            lbg += [bb["lbg"], bb["lbv"]]
            ubg += [bb["ubg"], bb["ubv"]]
        nties = len(DESIGN_NAMES) * (len(self.blocks) - 1)
        lbg.append(np.zeros(nties))
        ubg.append(np.zeros(nties))
        if self._agg_rows:
            for n in self.aggregated:
                lo, hi = limits.get(n, (None, None))
                lbg.append([-np.inf if lo is None else lo])
                ubg.append([np.inf if hi is None else hi])
        c = self.coefficients(weights, f_norm)
        if self.aggregate == "worst_case":
            lbg.append(np.zeros(len(self.blocks)))
            ubg.append(np.full(len(self.blocks), np.inf))
            lbx.append([-np.inf])
            ubx.append([np.inf])
            if len(w0) == self.n_blocks_var:  # start tau at the worst scenario's J
                vals = np.array(self._metric_fun(np.concatenate([w0, [0.0]]))).ravel()
                J = (vals.reshape(len(self.blocks), -1).T * c).sum(0)
                w0 = np.concatenate([w0, [J.max()]])
        args = {"x0": w0, "p": c.ravel(order="F"), "lbx": np.concatenate(lbx),
                "ubx": np.concatenate(ubx), "lbg": np.concatenate(lbg),
                "ubg": np.concatenate(ubg)}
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
        return self._solution(solver, res, args, solve_s, blim)

    def values(self, w: np.ndarray) -> list[dict[str, float]]:
        """Per block, the valued metrics at the lifted point ``w``."""
        vals = np.array(self._metric_fun(w)).ravel().reshape(len(self.blocks), -1)
        return [dict(zip(self.valued, map(float, v), strict=True)) for v in vals]

    def aggregate_of(self, per_block: list[dict[str, float]]) -> dict[str, float]:
        """The aggregate ``A_i`` of each metric over the blocks (:class:`DesignProblem`)."""
        return aggregate(per_block, self.norms, self.omega, self.aggregate, self.aggregated)

    def _solution(self, solver: ca.Function, res: dict, args: dict, solve_s: float,
                  blim: list[dict]) -> Solution:
        st = solver.stats()
        w = np.array(res["x"]).ravel()
        b0 = self.blocks[0]
        P = b0.layout.p  # the design block of the first node (its copies equal it)
        p = w[P] * b0.p_ref
        per_block = self.values(w)
        metrics = self.aggregate_of(per_block)
        if len(self.blocks) == 1 and all(v == 1.0 for v in self.norms[0].values()):
            # one scenario in the metrics' own units: every metric, limits-only ones too
            metrics = {**per_block[0], **metrics}
        active = []
        for j, k in enumerate(DESIGN_NAMES):
            lo, hi = args["lbx"][P][j], args["ubx"][P][j]
            ps = w[P][j]
            if abs(ps - lo) <= ACTIVE_RTOL * max(abs(lo), 1.0):
                active.append(f"{k} >= {lo * b0.p_ref[j]:.6g}")
            if abs(ps - hi) <= ACTIVE_RTOL * max(abs(hi), 1.0):
                active.append(f"{k} <= {hi * b0.p_ref[j]:.6g}")
        multi = len(self.blocks) > 1
        for s, b in enumerate(self.blocks):
            for n in self.valued:
                v = per_block[s][n]
                lo, hi = blim[s].get(n, (None, None))
                for bound, sym in ((lo, ">="), (hi, "<=")):
                    if bound is not None and abs(v - bound) <= ACTIVE_RTOL * max(abs(bound),
                                                                                 1e-12):
                        active.append(f"{b.name + ': ' if multi else ''}{n} {sym} {bound:.6g}")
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
            rows_at=sum(len(b.full) for b in self.blocks), scenario_metrics=per_block,
            scenario_limits=blim, bounds={**{k: args[k] for k in ("lbx", "ubx", "lbg", "ubg")},
                                          "g": np.array(res["g"]).ravel()})
