"""Running a Pareto sweep: warm-started chains of solves on a serial, process-pool or Dask
executor, a journal written point by point, and resuming from it.

The chains are fixed by the sweep plan (:func:`halfcar_opt.study.pareto.sweep_specs`), not by
the number of workers: each chain's points are solved in order, the first warm-started
from the nearest anchor and each next one from the point before. So 1, 2 or 20 workers
do the same solves from the same starts, and give the same front.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import hashlib
import json
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_opt.config.config import Config, config_to_dict
from halfcar_opt.errors import SweepError
from halfcar_opt.model.metrics import objective_value
from halfcar_opt.nlp.problem import DesignProblem
from halfcar_opt.nlp.progress import SolveProgress
from halfcar_opt.study.executors import SerialExecutor, executor, first_done
from halfcar_opt.study.journal import Journal, Progress
from halfcar_opt.study.pareto import (
    PointSpec,
    anchor_objective,
    anchor_specs,
    anchor_start,
    lexicographic_spec,
    sweep_specs,
    utopia_nadir,
)
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study


# ----------------------------------------------------------------------------- one point
class PointSolver:
    """What one process needs to solve points of one sweep: the study of its config (the
    model, grid and built NLP) and the vehicle's own evaluation, built once and used by
    every point that process solves.

    The caller's process hands its own (:func:`run_sweep`'s ``local``); a worker process
    builds one for the sweep it serves (:func:`_solve_remote`). ``cfg`` (default the
    study's) is the config the workers and the journal know the sweep by: the study's with
    its steps pinned (:meth:`Study.pinned`), so that every process solves on one grid.
    """

    def __init__(self, study: Study, cfg: Config | None = None) -> None:
        self.study, self.cfg = study, cfg or study.cfg
        self.base = study.baseline()
        #: The NLP every point starts from. A solve that finds a peak outside its rows
        #: rebuilds the study's NLP with more; the next point must not inherit that, or
        #: its NLP would depend on which points this process happened to solve before.
        self.objectives = tuple(self.cfg.pareto.objectives) if self.cfg.pareto else ()
        self.prob = study.problem(self.objectives)

    def solve(self, spec: PointSpec, ranges: dict[str, float], warm: Any
              ) -> tuple[dict, tuple | None]:
        """Solve one sweep point; return its record and its warm-start data for the next.

        ``warm`` is ``None`` (start from the vehicle's design), a design dict (start from
        its simulation), or ``(w, lam_g, lam_x)`` of a neighbouring solution. An anchor
        is solved in two stages (:func:`~halfcar_opt.study.pareto.lexicographic_spec`,
        its own objective held within the scenarios' tolerance ``scenario.tol``); its
        record is the second's, with the first's in ``first_stage``.
        """
        record, nxt = self._solve(spec, ranges, warm)
        if spec.kind != "anchor" or not record["success"]:
            return record, nxt
        first = {k: record[k] for k in ("status", "iterations", "design", "metrics")}
        lex = lexicographic_spec(spec, record["metrics"][anchor_objective(spec)],
                                 self.cfg.scenario.tol)
        # on the NLP the first stage ended on (with the rows of any peak it found outside
        # the screened ones), so that its multipliers fit: a warm start
        second, nxt2 = self._solve(lex, ranges, nxt, self.study.problem(self.objectives))
        if not second["success"]:  # the first stage stands, and says why it is alone
            return {**record, "second_stage": second["status"]}, nxt
        return {**second, "iterations": first["iterations"] + second["iterations"],
                "time_s": record["time_s"] + second["time_s"], "warm": record["warm"],
                "first_stage": first}, nxt2

    def _solve(self, spec: PointSpec, ranges: dict[str, float], warm: Any,
               prob: DesignProblem | None = None) -> tuple[dict, tuple | None]:
        """One solve of ``spec`` from ``warm`` (as :meth:`solve`) on ``prob`` (default
        the sweep's NLP, :attr:`prob`)."""
        st, cfg, prob = self.study, self.cfg, prob or self.prob
        limits = {k: (None, eps) for k, eps in spec.limits.items()}  # on the aggregates
        lam = (None, None)
        if isinstance(warm, tuple):
            w0, *lam = warm
        else:
            w0 = st.initial_guess(prob, warm or cfg.design)
        t0 = time.perf_counter()
        sol = st.solve(prob, weights=spec.weights, f_norm=ranges, limits=limits,
                       bounds=cfg.optimize.bounds, w0=w0, lam_g0=lam[0], lam_x0=lam[1])
        metrics = st.metrics(design_vector(sol.design))  # the forward simulator is the judge
        record = {"id": spec.id, "kind": spec.kind, "chain": spec.chain,
                  "success": sol.success, "status": sol.status, "iterations": sol.iterations,
                  "time_s": time.perf_counter() - t0, "warm": isinstance(warm, tuple),
                  "weights": spec.weights, "limits": spec.limits, "design": sol.design,
                  "metrics": metrics}
        return record, ((sol.w, sol.lam_g, sol.lam_x) if sol.success else None)


#: In a worker process: the solver of the one sweep it serves (keyed by its config).
_WORKER: dict[str, PointSolver] = {}


def _solve_remote(cfg: Config, spec: PointSpec, ranges: dict[str, float], warm: Any
                  ) -> tuple[dict, tuple | None]:
    """A point solved in a worker process, on the solver it built for ``cfg`` (one at a
    time: a worker that is handed another sweep drops the old one)."""
    key = config_key(cfg)
    if key not in _WORKER:
        _WORKER.clear()
        _WORKER[key] = PointSolver(Study(cfg, threads=1))
    return _WORKER[key].solve(spec, ranges, warm)


def _adopt(key: str, local: PointSolver) -> None:
    """In a worker forked from the sweep's process: serve the sweep on the solver that
    process built (its study, baseline and NLP, inherited), silently."""
    SolveProgress.silent = True  # its solvers report to the parent's terminal line
    _WORKER.clear()
    _WORKER[key] = local


def sweep_executor(local: PointSolver, workers: int, dask: str | None) -> cf.Executor:
    """The executor of ``local``'s sweep (:func:`~halfcar_opt.study.executors.executor`):
    its worker processes forked with ``local`` where they can be, else spawned."""
    return executor(workers, dask, functools.partial(_adopt, config_key(local.cfg), local))


#: The sweep plan's version, in every journal's key: a journal of an older plan (2:
#: lexicographic anchors; 3: a 2-objective sweep's chains of equal lengths; 4: travel
#: anchors from the stiff corner, rows started from the row below) holds other points and
#: is not resumed.
PLAN = 4


def config_key(cfg: Config) -> str:
    """A hash of everything that changes the solves (not where results are written)."""
    d = config_to_dict(cfg)
    d.pop("output", None)
    d["plan"] = PLAN
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- driver
@dataclass(frozen=True)
class SweepResult:
    """Every point's record, and the anchors' utopia and nadir."""

    records: list[dict]
    anchors: list[str]
    utopia: dict[str, float]
    nadir: dict[str, float]


def _nearest_anchor(spec: PointSpec, anchors: list[dict], objectives: tuple[str, ...],
                    span: dict[str, float]) -> dict:
    if spec.limits:
        def dist(a):
            return sum(((a["metrics"][k] - v) / span[k]) ** 2 for k, v in spec.limits.items())

        # a start that breaks the point's limits sends the warm start (barrier 1e-6) into
        # IPOPT's restoration phase: on configs/avalon.yaml the middle row's first point
        # took 157 iterations from the nearer a_rms anchor (d_max above the row's level),
        # 14 from the d_max anchor (below it), to the same optimum
        ok = [a for a in anchors if all(a["metrics"][k] <= v for k, v in spec.limits.items())]
        return min(ok or anchors, key=dist)
    best = max(objectives, key=lambda k: spec.weights.get(k, 0.0))
    return next(a for a in anchors if a["id"] == f"anchor-{best}")


def run_sweep(local: PointSolver, journal_path: Path, *, workers: int = 1,
              dask: str | None = None, resume: bool = False, quiet: bool = False,
              progress: Progress | None = None, stop: threading.Event | None = None,
              ex: cf.Executor | None = None) -> SweepResult:
    """Compute the anchors, then the sweep's chains; journal every point as it finishes.

    Parameters
    ----------
    local : PointSolver
        The solver of the sweep's config (with a ``pareto`` section) in this process:
        the serial executor solves on it; worker processes build their own.
    journal_path : Path
        Where finished points are appended (kept for ``resume``).
    workers : int
        Worker processes (1: in this process).
    dask : str, optional
        A Dask scheduler address, or ``local`` for a LocalCluster of ``workers``.
    resume : bool
        Reuse the journal's finished points and compute only the missing ones.
    progress : Progress, optional
        The progress line (default one of ``quiet``'s).
    stop : threading.Event, optional
        Once set, the sweep stops as on an interrupt (its workers terminated, its journal
        kept): how a sweep in a thread is stopped (:mod:`~halfcar_opt.study.background`).
    ex : Executor, optional
        Where the points are solved (default :func:`sweep_executor`'s, made here); the
        sweep shuts it down.
    """
    cfg = local.cfg
    pc = cfg.pareto
    objectives = tuple(pc.objectives)
    try:
        journal = Journal(journal_path, config_key(cfg), resume)
    except BaseException:
        if ex is not None:  # handed in, its workers already started: not left running
            _close(ex, abort=True)
        raise
    ex = ex or sweep_executor(local, workers, dask)
    prog = progress or Progress(quiet, workers if (workers > 1 or dask) else 1)
    aborted = True  # until the sweep ends normally: terminate the workers on the way out
    try:
        anchors = anchor_specs(objectives)
        def submit(spec: PointSpec, norm: dict[str, float], warm: Any) -> cf.Future:
            if isinstance(ex, SerialExecutor):
                return ex.submit(local.solve, spec, norm, warm)
            return ex.submit(_solve_remote, cfg, spec, norm, warm)

        # anchors are normalised by the vehicle's own metrics; the sweep by the front's range
        norm0 = {k: local.base.metrics[k] for k in objectives}
        starts = {a.chain: anchor_start(a, cfg.design, cfg.optimize.bounds) for a in anchors}
        payload = _drive(submit, anchors, norm0, starts, journal, prog, "anchors", stop)
        a_recs = [journal.records[a.id] for a in anchors]
        bad = [r for r in a_recs if not r["success"]]
        if bad:
            raise SweepError(f"anchor {bad[0]['id']} failed: IPOPT status {bad[0]['status']}")
        Fa = np.array([[r["metrics"][k] for k in objectives] for r in a_recs])
        u, n = utopia_nadir(Fa)
        utopia = dict(zip(objectives, map(float, u), strict=True))
        nadir = dict(zip(objectives, map(float, n), strict=True))
        span = {k: max(nadir[k] - utopia[k], 1e-12 * max(abs(nadir[k]), 1.0))
                for k in objectives}
        specs = sweep_specs(pc.method, objectives, pc.points, utopia, nadir)
        heads = {}
        for s in specs[::-1]:  # reversed: the first spec of each chain wins
            a = _nearest_anchor(s, a_recs, objectives, span)
            heads[s.chain] = payload.get(a["id"]) or a["design"]
        _drive(submit, specs, span, heads, journal, prog, "points", stop)
        _polish(submit, specs, span, journal, quiet, cfg.scenario.tol, stop)
        aborted = False
    finally:
        _close(ex, aborted)
        journal.close()
    recs = [journal.records[s.id] for s in anchors + specs]
    return SweepResult(recs, [a.id for a in anchors], utopia, nadir)


def _close(ex: cf.Executor, abort: bool) -> None:
    """Shut ``ex`` down: its workers terminated with ``abort``, else once idle."""
    if isinstance(ex, SerialExecutor):
        ex.shutdown()
    else:
        ex.shutdown(wait=True, cancel_futures=True, abort=abort)


def anchor_level(journal: Journal, name: str, frac: float) -> float:
    """``frac`` of the way from the best to the worst anchor value of ``name``."""
    vals = [r["metrics"][name] for i, r in journal.records.items() if i.startswith("anchor-")]
    return min(vals) + frac * (max(vals) - min(vals))


def _own_value(rec: dict, spec: PointSpec, norm: dict[str, float], rtol: float) -> float:
    """A point's value in another point's objective; inf where it breaks that point's
    limits by more than ``rtol`` (relative)."""
    m = rec["metrics"]
    if not rec["success"] or any(m[k] > v + rtol * abs(v) for k, v in spec.limits.items()):
        return np.inf
    return objective_value(m, spec.weights, norm)


#: Rounds of :func:`_polish` at most (a round's improvements may make better starts).
POLISH_ROUNDS = 3


def _polish(submit: Callable, specs: list[PointSpec], norm: dict[str, float],
            journal: Journal, quiet: bool, rtol: float, stop: threading.Event | None = None
            ) -> None:
    """Re-solve a point from any solved point that is feasible for it and better in its own
    objective (a failed point: from the best feasible one). Each solve is local, and a
    weighted sum over a nearly straight front has minima at both ends that score almost
    the same; this leaves every point no worse than any other the sweep found.

    Both judgements are made to ``rtol``, the accuracy of the metrics (``scenario.tol``).
    The records hold the forward simulator's metrics, and the NLP meets its limits on its
    own grid and smoothing: the simulator's value of an active limit is off by up to that
    accuracy, either way (on configs/avalon.yaml up to 9.5e-5 of 1e-4). Judged to 1e-9,
    every point on an active limit was infeasible for its own limits, and each was
    re-solved from another point, in vain: 8 solves, 21 s of the main job.

    A round chooses every re-solve from the records as they stand and submits them all
    at once (the workers solve them side by side), then takes the improvements in the
    plan's order; a start already tried for a point is not tried again, and the next
    round sees the improved points. Deterministic: it depends only on the records.
    """
    tried: set[tuple[str, str]] = set()
    for _ in range(POLISH_ROUNDS):
        round_: list[tuple[PointSpec, float, str, Any]] = []
        for planned in specs:
            rec = journal.records[planned.id]
            spec = PointSpec(planned.id, planned.kind, planned.weights, rec["limits"],
                             planned.chain)
            mine = _own_value(rec, spec, norm, rtol)
            vals = {r["id"]: _own_value(r, spec, norm, rtol) for r in journal.records.values()
                    if r["id"] != spec.id}
            best = min(vals, key=vals.get, default=None)
            # a failed point scores inf: any feasible point is a start for it (IPOPT can
            # call a point infeasible from a start that breaks its limits, though one
            # meets them)
            margin = rtol * abs(mine) if np.isfinite(mine) else 0.0  # better beyond noise
            if best is None or not vals[best] < mine - margin or (spec.id, best) in tried:
                continue
            tried.add((spec.id, best))
            round_.append((spec, mine, best,
                           submit(spec, norm, journal.records[best]["design"])))
        improved = False
        for spec, mine, best, fut in round_:
            if stop is not None:  # a sweep in a thread: stoppable while it waits
                first_done({fut}, stop)
            new, _ = fut.result()
            if _own_value(new, spec, norm, rtol) < mine:
                new["polished_from"] = best
                journal.add(new)
                improved = True
                if not quiet:
                    print(f"pareto polish: {spec.id} re-solved from {best}: improved",
                          file=sys.stderr)
        if not improved:
            return


def _drive(submit: Callable, specs: list[PointSpec], norm: dict[str, float],
           heads: dict[int, Any], journal: Journal, prog: Progress, phase: str,
           stop: threading.Event | None = None) -> dict[str, Any]:
    """Run ``specs`` chain by chain, in parallel across chains, journalling each point.
    A chain whose first point has a ``start`` waits for that point and starts from its
    solution (from ``heads`` where it failed).

    Returns the warm-start data of the points solved here (not those of the journal).
    """
    chains: dict[int, list[PointSpec]] = {}
    for s in specs:
        chains.setdefault(s.chain, []).append(s)
    todo: dict[int, list[PointSpec]] = {}
    warm: dict[int, Any] = {}
    waiting: dict[int, str] = {}  # chain -> the point its first one starts from
    ids = {s.id for s in specs}
    for c, pts in chains.items():
        done = [p for p in pts if p.id in journal.records]
        rest = pts[len(done):]
        if rest:
            todo[c] = rest
            # resumed: seed from the last finished point of the chain (its design)
            warm[c] = journal.records[done[-1].id]["design"] if done else heads.get(c)
            first = pts[0].start
            if not done and first is not None:
                got = journal.records.get(first)
                if got is None and first in ids:
                    waiting[c] = first
                elif got is not None and got["success"]:  # resumed: its design
                    warm[c] = got["design"]
    total = len(specs)
    prog.phase(phase, total, total - sum(map(len, todo.values())))
    pending: dict[Any, tuple[int, str]] = {}
    payload: dict[str, Any] = {}

    def launch(c: int) -> None:
        spec = todo[c].pop(0)
        if spec.between is not None:
            _, lo, hi, _ = spec.between
            got = {i: journal.records[i] for i in (lo, hi)}
            if all(r["success"] for r in got.values()):
                spec = spec.resolve({i: r["metrics"] for i, r in got.items()})
            else:  # a row end failed: spread over the anchors' range instead
                name, *_, frac = spec.between
                spec = PointSpec(spec.id, spec.kind, spec.weights, {
                    **spec.limits, name: anchor_level(journal, name, frac)}, spec.chain)
        pending[submit(spec, norm, warm[c])] = (c, spec.id)

    for c in list(todo):
        if c not in waiting:
            launch(c)
    while pending:
        for fut in first_done(set(pending), stop):
            c, sid = pending.pop(fut)
            rec, nxt = fut.result()
            payload[sid] = nxt
            journal.add(rec)
            prog.update(rec)
            # the chains that waited for this point first: the rows' starts are the
            # sweep's longest path, so they go ahead of this chain's next point
            for w in [w for w, first in waiting.items() if first == sid]:
                del waiting[w]
                if nxt is not None:  # else from its head, as set above
                    warm[w] = nxt
                launch(w)
            # a failed point leaves the chain to start its next one from the last design
            warm[c] = nxt if nxt is not None else rec["design"]
            if todo[c]:
                launch(c)
    return payload
