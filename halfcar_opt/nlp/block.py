"""The multiple-shooting block of one scenario: its lifted nodes, the RK4 steps unrolled
in each interval, the peak (epigraph) and floor rows where a run screens them in, its
metric values and bounds. :class:`~halfcar_opt.nlp.problem.DesignProblem` assembles one
or more blocks into the NLP.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from halfcar_opt.config.config import VehicleConfig
from halfcar_opt.model.metrics import DESIGN, design_metrics, metric_set, sample_signals
from halfcar_opt.model.modes import ZETA_METRICS
from halfcar_opt.model.vehicle import NU, NV, HalfCarModel, design_params
from halfcar_opt.names import N_DESIGN, design_names
from halfcar_opt.nlp.rows import NodeLayout
from halfcar_opt.nlp.screening import interval_values
from halfcar_opt.numerics.calls import evaluate
from halfcar_opt.numerics.compiled import compiled
from halfcar_opt.numerics.integrate import INTERIOR, Grid, Trajectory, interior_signals, rk4_step
from halfcar_opt.numerics.stationary import ExactCall, Stationary

#: An interval carries the peak (floor) rows where the reference run comes within this
#: fraction of its peak (deepest dip); a peak elsewhere would have to more than
#: double to matter, and :meth:`ShootingBlock.missed` would catch it.
SCREEN = 0.5
#: A run's sample beyond the NLP's bound by more than this (relative) is a missed peak.
MISS_RTOL = 1e-7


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
    reference : Trajectory or None
        A simulation (of the vehicle's design) that sets the variable scaling; ``None``
        for a block that does not shoot (``timed`` false), which needs none.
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
                 reference: Trajectory | None, p_ref: np.ndarray, steps: int = 1,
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
        #: Whether any metric needs the run (:meth:`~halfcar_opt.model.metrics.MetricSet.
        #: shoots`): a block without has no shooting intervals at all.
        self.timed = ms.shoots(self.metrics, self.exact)
        self.nx, self.nq, self.ns = model.nx, len(self.q_idx), len(self.peaks)
        self.design_names = design_names(len(p_ref))  # Rf, Rr too where they are free
        self.layout = NodeLayout.of(self.nx, self.nq, len(self.design_names), self.ns)
        self.nw = self.layout.size
        self._chunk_grid()
        # --- scaling from the reference run: every variable O(1)
        self.p_ref = np.asarray(p_ref, dtype=float)
        self.scaling_run = reference
        if self.timed:
            sig, rows = reference.s_samples, ms.signal_rows
            self.x_ref = _floor(np.max(np.abs(reference.x), axis=1), 1e-6)
            self.q_ref = _floor(reference.q[self.q_idx], 1e-12)
            self.s_ref = np.array([_floor(np.max(np.abs(sig[rows[m]])), 1e-9)
                                   for m in self.peaks])
            self.f_ref = {m: _floor(np.max(np.abs(sig[rows[m]])), 1e-9) for m in self.floors}
        else:  # one node, its states fixed at rest: any scale is exact for them
            self.x_ref, self.q_ref, self.s_ref, self.f_ref = np.ones(self.nx), [], [], {}
        self.w_scale = np.concatenate([self.x_ref, self.q_ref, self.p_ref, self.s_ref])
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

    def rebuilt(self, rows_at: np.ndarray | None = None, steps: int | None = None
                ) -> ShootingBlock:
        """The same block with rows on the intervals ``rows_at`` (default: screened
        anew), or with ``steps`` RK4 steps per interval (and its intervals screened)."""
        return ShootingBlock(self.model, self.grid, self.T, self.metrics, self.scaling_run,
                             self.p_ref, self.steps if steps is None else steps, rows_at,
                             self.name, self.stationary, self.speed)

    # ------------------------------------------------------------------ screening
    def interval_values(self, traj: Trajectory, name: str) -> np.ndarray:
        """Per shooting interval: the peak ``max |s|`` (peak metric) or the smallest value
        ``min s`` (floor metric) of ``name``'s signals over all the samples of its steps."""
        return interval_values(traj, self.ms.signal_rows[name], name in self.ms.peak,
                               self.k0, self.K, self.steps)

    def screen(self, traj: Trajectory | None) -> np.ndarray:
        """The intervals where a run comes within :data:`SCREEN` of its peak (or its
        deepest dip below the static tyre load, for a floor): where rows are needed (none,
        and no run, in a block that does not shoot)."""
        keep = np.zeros(self.K, dtype=bool)
        for name in self.peaks:
            v = self.interval_values(traj, name)
            keep |= v >= SCREEN * v.max()
        for name in self.floors:
            rest = min(self.model.static_tyre_load)
            depth = rest - self.interval_values(traj, name)
            keep |= depth >= SCREEN * depth.max()
        return keep

    def missed(self, traj: Trajectory | None, values: dict[str, float],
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
        self._interval, self._gaps_only, self._floor_rows = self.interval_for(self.steps)
        self._scales = np.concatenate([self.w_scale, self.s_ref,
                                       [self.f_ref[n] for n in self.floors]])

    def interval_for(self, steps: int) -> tuple[ca.Function, ca.Function,
                                                dict[str, np.ndarray]]:
        """The interval functions of this block's metrics with ``steps`` RK4 steps
        (:meth:`_make_interval`), built once per model."""
        key = ("interval", steps, *map(tuple, (self.peaks, self.floors, self.q_idx)),
               len(self.design_names))
        if key not in self.model.cache:
            self.model.cache[key] = self._make_interval(steps)
        return self.model.cache[key]

    def _make_interval(self, M: int) -> tuple[ca.Function, ca.Function, dict[str, np.ndarray]]:
        """``(w_k, w_k+1, U, H, v, scales) -> (gaps, path)`` for one shooting interval of
        ``M`` RK4 steps, in SX; ``v`` the vehicle's numbers, ``scales`` the node scaling,
        then the peaks' and the floors' reference values."""
        m, nu3 = self.model, 3 * NU
        nuv = nu3 + len(INTERIOR) * NU
        wk, wn = ca.SX.sym("wk", self.nw), ca.SX.sym("wn", self.nw)
        U, H, vp = ca.SX.sym("U", nuv * M), ca.SX.sym("H", M), ca.SX.sym("v", NV)
        scales = ca.SX.sym("scales", self.nw + self.ns + len(self.floors))
        sc, s_ref = scales[:self.nw], scales[self.nw:self.nw + self.ns]
        f_ref = dict(zip(self.floors, ca.vertsplit(scales[self.nw + self.ns:]), strict=True))
        x, q, p, s = self._split(wk, sc)
        xn, qn, pn, sn = self._split(wn, sc)
        pf = design_params(p, vp)  # the model's parameters: the design and the vehicle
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
        v = self.model.numbers_of(vehicle)
        return np.append(v, speed) if self.stationary is not None else v

    def rows(self, W: ca.MX, threads: int, data: tuple | None = None, kernels: bool = True,
             fast: bool = False) -> tuple[ca.MX, dict[str, ca.MX], ExactCall | None]:
        """The block's constraint rows (gaps and path rows, interval by interval: first
        the intervals with rows, :attr:`full`, then the others, :attr:`bare`), its
        metric values, of the node matrix ``W`` (nw, K+1), and the call of the exact
        statistics' design kernels (``kernels``, numeric data) in them, else ``None``.

        ``data`` = ``(U, H, v)`` replaces the fixed data (symbols, for sensitivities).
        ``fast``: the interval functions on their compiled kernels, where cached (the
        same bits, values only: no derivatives; IPOPT's ``g`` at every trial point).
        """
        data = self.data() if data is None else data
        funs = self.interval_functions
        with_rows, gaps = tuple(map(compiled, funs)) if fast and self.timed else funs
        out = []
        if len(self.full):  # gaps and path rows of an interval together (close in the KKT)
            out.append(ca.vec(ca.vertcat(*self.mapped(with_rows, self.full, W, threads, data))))
        if len(self.bare):
            out.append(ca.vec(self.mapped(gaps, self.bare, W, threads, data)[0]))
        rows = ca.vertcat(*out) if out else ca.MX(0, 1)
        return (rows, *self._metric_exprs(W[:, 0], W[:, self.K], data[2], kernels))

    def mapped(self, fun: ca.Function, idx: np.ndarray, W: ca.MX, threads: int,
               data: tuple, *extra: ca.MX) -> list[ca.MX]:
        """``fun`` (an interval function, or a derivative of one with ``extra`` inputs)
        evaluated on the intervals ``idx`` with the block's ``data`` (:meth:`data`), side
        by side: the intervals are independent, so they (and their derivatives) run on
        ``threads``."""
        U, H, vp = data
        n, i = len(idx), idx.tolist()
        fm = fun.map(n, "thread", threads) if threads > 1 else fun.map(n)
        return fm.call([W[:, i], W[:, [k + 1 for k in i]], U[:, i], H[:, i],
                        ca.repmat(vp[:NV], 1, n), ca.repmat(ca.DM(self._scales), 1, n),
                        *extra])

    @property
    def interval_functions(self) -> tuple[ca.Function, ca.Function]:
        """The functions of an interval with rows and of one without (gaps only)."""
        return self._interval, self._gaps_only

    def _metric_exprs(self, w0: ca.MX, wN: ca.MX, vp: ca.MX, kernels: bool = True
                      ) -> tuple[dict[str, ca.MX], ExactCall | None]:
        """Each metric with a value (:attr:`valued`) as a function of the first and last
        node, and the call of the stationary kernels among them."""
        _, q, _, s = self._split(wN)
        _, _, p, _ = self._split(w0)
        modes = any(n in ZETA_METRICS for n in self.valued)  # Newton on the modes if used
        P = design_params(p, vp[:NV])
        dm = design_metrics(self.model, modes)(P)
        # numeric data: IPOPT differentiates in the design alone, by the kernels'
        # derivatives (symbolic data, sensitivities: CasADi's own of the rule)
        st, call = (self.stationary.nlp_values(P, vp[NV], kernels and isinstance(vp, ca.DM)
                                               and p.numel() == N_DESIGN)
                    if self.exact else (None, None))
        out = {}
        ms = self.ms
        for name in self.valued:
            if name in self.exact:
                out[name] = st[self.stationary.names.index(name)]
            elif name in ms.quadrature:
                qi = q[self.q_idx.index(ms.quadrature.index(name))]
                # the one value of docs/model.md's metric (MetricSet.value), symbolically
                kind = ms.info[name].kind
                out[name] = (qi if kind == "time" else qi ** 0.25 if kind == "dose"
                             else ca.sqrt(qi / self.T))
            elif name in ms.peak:
                out[name] = s[self.peaks.index(name)]
            elif name in ms.design:
                out[name] = dm[DESIGN.index(name)]
        return out, call

    def initial_guess(self, traj: Trajectory | None, p: np.ndarray) -> np.ndarray:
        """Lifted variables from a forward simulation of design ``p``: zero gaps (a block
        that does not shoot takes no simulation, ``None``: its one node is the design)."""
        L = self.layout
        Wp = np.zeros((self.nw, self.K + 1))
        if not self.timed:
            Wp[L.p] = np.asarray(p, dtype=float)[:, None]
            return (Wp / self.w_scale[:, None]).ravel(order="F")
        Wp[L.x] = traj.x[:, self.nodes]
        # the quadratures along the nodes, from the same RK4 step as the NLP's
        _, dq = evaluate(rk4_step(self.model).map(self.grid.N), traj.x[:, :-1],
                         self.model.params(p), self.grid.U, self.grid.h[None, :])
        dq = dq[self.q_idx]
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
            lbx[L.p, 0] = [design[k][0] for k in self.design_names] / self.p_ref
            ubx[L.p, 0] = [design[k][1] for k in self.design_names] / self.p_ref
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
