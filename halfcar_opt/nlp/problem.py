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

import dataclasses
import os
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from halfcar_opt.config.config import AGGREGATES
from halfcar_opt.interrupt import solver_output
from halfcar_opt.model.metrics import (
    aggregate,
    objective_coefficients,
)
from halfcar_opt.names import metric_info
from halfcar_opt.nlp.block import ShootingBlock
from halfcar_opt.nlp.derivatives import derivative_functions
from halfcar_opt.nlp.ipopt_options import DEFAULT_IPOPT, WARM_IPOPT, WARM_LINE_SEARCH
from halfcar_opt.nlp.progress import SolveProgress
from halfcar_opt.nlp.rows import RowLayout
from halfcar_opt.nlp.screening import carried_rows
from halfcar_opt.nlp.solution import Solution
from halfcar_opt.numerics.integrate import Trajectory

ACTIVE_RTOL = 1e-6  # a limit is active where the value is this close to it

def _intersect(a: tuple[float | None, float | None], b: tuple[float | None, float | None]
               ) -> tuple[float | None, float | None]:
    """The tighter of two ``(min, max)`` limits."""
    lo = [x for x in (a[0], b[0]) if x is not None]
    hi = [x for x in (a[1], b[1]) if x is not None]
    return (max(lo) if lo else None, min(hi) if hi else None)




class DesignProblem:
    """The design NLP over one or more scenarios that share one design.

    Parameters
    ----------
    blocks : list of ShootingBlock
        One per scenario; the first carries the design bounds, the others' design copies
        are tied to it.
    ipopt : dict, optional
        IPOPT options over :data:`~halfcar_opt.nlp.ipopt_options.DEFAULT_IPOPT`.
    threads : int
        Threads that evaluate the intervals (default: up to 2 cores); 1 in worker
        processes that already run in parallel.
    scenario_weights : sequence of float, optional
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
    progress : callable, optional
        Takes a line per IPOPT iteration (:class:`~halfcar_opt.nlp.progress.SolveProgress`).
    """

    def __init__(self, blocks: list[ShootingBlock], ipopt: dict[str, Any] | None = None,
                 threads: int | None = None, scenario_weights: list[float] | None = None,
                 norms: list[dict[str, float]] | None = None,
                 aggregate: str = "weighted_sum",
                 progress: Callable[[str], None] | None = None) -> None:
        t0 = time.perf_counter()
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate {aggregate!r}, expected one of {AGGREGATES}")
        self.blocks, self.aggregate, self.progress = list(blocks), aggregate, progress
        S = len(self.blocks)
        self.threads = min(2, os.cpu_count() or 1) if threads is None else int(threads)
        om = np.ones(S) if scenario_weights is None else np.asarray(scenario_weights, dtype=float)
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

    def rebuilt(self, rows_at: list[np.ndarray]) -> DesignProblem:
        """The same problem with rows on the intervals ``rows_at`` of each block."""
        return DesignProblem([b.rebuilt(r) for b, r in zip(self.blocks, rows_at, strict=True)],
                             self.ipopt_options, self.threads, list(self.omega),
                             self.norms, self.aggregate, self.progress)

    def carried(self, old: DesignProblem, lam_g: np.ndarray) -> np.ndarray:
        """Multipliers of ``old``'s rows (``lam_g``) on this problem's rows, where this is
        ``old`` rebuilt with more path rows: each row keeps its own, a new row gets 0."""
        by = {b.name: (b, o) for b, o in zip(self.blocks, old.blocks, strict=True)}
        lam_g = np.asarray(lam_g)
        out = np.zeros(self.n_con)
        for grp in self.rows.groups:
            src = lam_g[old.rows.find(grp.kind, grp.block, grp.metric).rows]
            if grp.kind == "interval":
                b, o = by[grp.block]
                at = carried_rows(o.rows_at, b.rows_at, b.nw, b.ng_int)
                src = np.where(at >= 0, src[np.maximum(at, 0)], 0.0)
            out[grp.rows] = src
        return out

    # ------------------------------------------------------------------ building
    def expressions(self, data: list[tuple] | None = None, kernels: bool = True,
                    fast: bool = False) -> dict:
        """The NLP as expressions: ``x, p, f, g``, the metric values ``vals`` (per block,
        stacked), the row layout of ``g`` (:class:`~halfcar_opt.nlp.rows.RowLayout`), the
        rows in ``pieces`` as ``g`` stacks them (each ``(s, rows)``: ``s`` the block whose
        interval rows they are, else ``None``) and the blocks' node matrices ``nodes``,
        with ``data`` (per block ``(U, H, v)``) in place of the fixed data when given
        (symbols, for sensitivities), and the calls of exact statistics' design kernels
        in ``exact`` (``kernels`` ``False``: none, CasADi's own derivatives throughout,
        the reference that tests check the NLP's derivatives against). ``fast``: the
        interval rows on their compiled kernels (:meth:`ShootingBlock.rows`), which
        nothing can differentiate: the ``g`` IPOPT evaluates, whose derivatives are
        :mod:`~halfcar_opt.nlp.derivatives`'."""
        S, nm = len(self.blocks), len(self.valued)
        Ws = [ca.MX.sym(f"W{i}", b.nw, b.K + 1) for i, b in enumerate(self.blocks)]
        tau = ca.MX.sym("tau", 1 if self.aggregate == "worst_case" else 0)
        c = ca.MX.sym("c", nm, S)  # objective coefficient of each metric in each block
        layout = RowLayout()
        rows, vals, exact = [], [], []
        for i, (b, W) in enumerate(zip(self.blocks, Ws, strict=True)):
            r, v, call = b.rows(W, self.threads, None if data is None else data[i], kernels,
                                fast)
            if call is not None:
                exact.append(call)
            layout.add("interval", r.numel(), b.name)
            for n in v:
                layout.add("value", 1, b.name, n)
            rows += [(i, r), (None, ca.vertcat(*v.values()))]
            vals.append([v[n] for n in self.valued])
        P = self.blocks[0].layout.p
        for b, W in zip(self.blocks[1:], Ws[1:], strict=True):  # one design: tie the copies
            layout.add("tie", P.stop - P.start, b.name)
            rows.append((None, W[b.layout.p, 0] - Ws[0][P, 0]))
        if self._agg_rows:
            for n in self.aggregated:
                layout.add("aggregate", 1, None, n)
                rows.append((None, sum(self.omega[s] / self.norms[s][n]
                                       * vals[s][self.valued.index(n)] for s in range(S))))
        per_block = [sum(c[j, s] * vals[s][j] for j in range(nm)) if nm else 0
                     for s in range(S)]
        if self.aggregate == "worst_case":
            for b, J in zip(self.blocks, per_block, strict=True):
                layout.add("worst_case", 1, b.name)
                rows.append((None, tau - J))  # tau >= J_s
            f = tau
        else:
            f = sum(per_block)
        x = ca.vertcat(*(ca.vec(W) for W in Ws), tau)
        g = ca.vertcat(*(r for _, r in rows))
        assert layout.size == g.numel()  # the layout is the rows
        return {"x": x, "p": ca.vec(c), "f": f, "g": g, "layout": layout,
                "vals": ca.vertcat(*(ca.vertcat(*v) for v in vals)), "pieces": rows,
                "nodes": Ws, "exact": exact}

    def _build_nlp(self) -> None:
        ex = self.expressions(fast=True)  # g on the compiled interval kernels
        self._metric_fun = ca.Function("metric_values", [ex["x"]], [ex["vals"]])
        self._nlp = {k: ex[k] for k in ("x", "p", "f", "g")}
        #: What each row of ``g`` constrains (:class:`~halfcar_opt.nlp.rows.RowLayout`).
        self.rows: RowLayout = ex["layout"]
        self._ipopt = {**DEFAULT_IPOPT, **self.ipopt_options}
        #: IPOPT's iterations reported to ``progress`` (none without it).
        self._watch = (None if self.progress is None else
                       SolveProgress(ex["x"].numel(), ex["g"].numel(), self.progress))
        #: The Jacobian and Hessian functions IPOPT calls, assembled interval by interval
        #: (:mod:`~halfcar_opt.nlp.derivatives`).
        self.derivatives = derivative_functions(self.blocks, ex, self.threads)
        self.solver = self._make_solver(self._ipopt)
        self._warm_solvers: dict[bool, ca.Function] = {}
        self.n_var, self.n_con = ex["x"].numel(), ex["g"].numel()
        self.n_blocks_var = sum(b.n_var for b in self.blocks)

    def _make_solver(self, ipopt: dict[str, Any]) -> ca.Function:
        opts = {"ipopt": ipopt, "print_time": False, "error_on_fail": False,
                # g runs on compiled kernels (no derivatives of their own): IPOPT has
                # its Jacobian and Hessian from ours, and lam_p is not used
                "no_nlp_grad": True, "calc_lam_p": False,
                **self.derivatives}
        if self._watch is not None:
            opts["iteration_callback"] = self._watch
        return ca.nlpsol("halfcar", "ipopt", self._nlp, opts)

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
        lbg, ubg = np.zeros(self.n_con), np.zeros(self.n_con)  # ties: equalities
        lbx, ubx = [], []
        for s, b in enumerate(self.blocks):
            bb = b.bounds(bounds if s == 0 else None, blim[s])
            lbx.append(bb["lbx"])
            ubx.append(bb["ubx"])
            at = self.rows.find("interval", b.name).rows
            lbg[at], ubg[at] = bb["lbg"], bb["ubg"]
            for j, n in enumerate(b.valued):
                at = self.rows.find("value", b.name, n).rows
                lbg[at], ubg[at] = bb["lbv"][j], bb["ubv"][j]
        for grp in self.rows.of_kind("aggregate"):
            lo, hi = limits.get(grp.metric, (None, None))
            lbg[grp.rows] = -np.inf if lo is None else lo
            ubg[grp.rows] = np.inf if hi is None else hi
        for grp in self.rows.of_kind("worst_case"):
            ubg[grp.rows] = np.inf  # tau - J_s >= 0
        c = self.coefficients(weights, f_norm)
        if self.aggregate == "worst_case":
            lbx.append([-np.inf])
            ubx.append([np.inf])
            if len(w0) == self.n_blocks_var:  # start tau at the worst scenario's J
                vals = np.array(self._metric_fun(np.concatenate([w0, [0.0]]))).ravel()
                J = (vals.reshape(len(self.blocks), -1).T * c).sum(0)
                w0 = np.concatenate([w0, [J.max()]])
        args = {"x0": w0, "p": c.ravel(order="F"), "lbx": np.concatenate(lbx),
                "ubx": np.concatenate(ubx), "lbg": lbg, "ubg": ubg}
        if lam_g0 is not None and len(lam_g0) != self.n_con:
            lam_g0 = lam_x0 = None  # multipliers of another row set (a rebuild): primal only
        if lam_g0 is None:
            return self._run(self.solver, args, blim)
        args.update(lam_g0=lam_g0, lam_x0=lam_x0)
        sol = self._run(self._warm(True), args, blim)
        if sol.success or self._warm(False) is self._warm(True):
            return sol
        # the penalty line search failed: the filter's, from the same warm point
        again = self._run(self._warm(False), args, blim)
        return dataclasses.replace(again, iterations=sol.iterations + again.iterations,
                                   solve_s=sol.solve_s + again.solve_s)

    def _warm(self, penalty: bool) -> ca.Function:
        """The solver of warm starts (each built once, on its first use): with the line
        search of :data:`~halfcar_opt.nlp.ipopt_options.WARM_LINE_SEARCH` (``penalty``,
        unless the config chooses a line search), else with the config's (the filter)."""
        penalty = penalty and "line_search_method" not in self._ipopt
        if penalty not in self._warm_solvers:
            self._warm_solvers[penalty] = self._make_solver(
                {**WARM_IPOPT, **self._ipopt, **(WARM_LINE_SEARCH if penalty else {})})
        return self._warm_solvers[penalty]

    def _run(self, solver: ca.Function, args: dict, blim: list[dict]) -> Solution:
        t0 = time.perf_counter()
        if self._watch is not None:
            self._watch.start(args["lbg"], args["ubg"])
        with solver_output():  # an interrupt inside IPOPT is raised, not a failed solve
            res = solver(**args)
        return self._solution(solver, res, args, time.perf_counter() - t0, blim)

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
        for j, k in enumerate(b0.design_names):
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
            design={k: float(v) for k, v in zip(b0.design_names, p, strict=True)},
            J=float(res["f"]), metrics=metrics, active=active,
            history={k: list(map(float, it.get(k, []))) for k in ("obj", "inf_pr", "inf_du")},
            w=w, lam_g=np.array(res["lam_g"]).ravel(), lam_x=np.array(res["lam_x"]).ravel(),
            intervals_with_rows=sum(len(b.full) for b in self.blocks), scenario_metrics=per_block,
            scenario_limits=blim, bounds={**{k: args[k] for k in ("lbx", "ubx", "lbg", "ubg")},
                                          "g": np.array(res["g"]).ravel()})
