"""Running a Pareto sweep: warm-started chains of solves on a serial, process-pool or Dask
executor, a journal written point by point, and resuming from it.

The chains are fixed by the sweep plan (:func:`halfcar_opt.study.pareto.sweep_specs`), not by
the number of workers: each chain's points are solved in order, the first warm-started
from the nearest anchor and each next one from the point before. So 1, 2 or 20 workers
do the same solves from the same starts, and give the same front.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from halfcar_opt.config.config import Config, ConfigError, config_to_dict
from halfcar_opt.errors import SweepError
from halfcar_opt.interrupt import worker_init
from halfcar_opt.model.metrics import objective_value
from halfcar_opt.study.loadcase import make_study
from halfcar_opt.study.pareto import PointSpec, anchor_specs, sweep_specs, utopia_nadir
from halfcar_opt.study.scenario import Evaluation, Study, design_vector

BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


# ----------------------------------------------------------------------------- one point
class SweepContext:
    """What one process needs to solve points of one sweep: the study of its config (the
    model, grid and built NLP) and the vehicle's own evaluation.

    Built once per process and config (:meth:`of`) and reused by every point that
    process solves; a caller that already has the study hands it over (:meth:`prime`).
    Worker processes receive the config with each task and build their own.
    """

    _built: ClassVar[dict[str, SweepContext]] = {}  # per process, by config_key

    def __init__(self, study: Study, base: Evaluation) -> None:
        self.study, self.base = study, base

    @classmethod
    def of(cls, cfg: Config, threads: int | None) -> SweepContext:
        """The context of ``cfg`` in this process, built on first use."""
        key = config_key(cfg)
        if key not in cls._built:
            st = make_study(cfg, threads=threads)
            base = st.evaluate(cfg.vehicle.design)
            st.problem(tuple(cfg.pareto.objectives) if cfg.pareto else ())
            cls._built[key] = cls(st, base)
        return cls._built[key]

    @classmethod
    def prime(cls, study: Study, base: Evaluation, cfg: Config | None = None) -> None:
        """Let in-process solves of ``cfg`` (default: the study's own) reuse a study (and
        its built NLP) the caller already has."""
        cls._built[config_key(cfg or study.cfg)] = cls(study, base)


def config_key(cfg: Config) -> str:
    """A hash of everything that changes the solves (not where results are written)."""
    d = config_to_dict(cfg)
    d.pop("output", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def solve_point(cfg: Config, spec: PointSpec, ranges: dict[str, float], warm: Any,
                threads: int | None = None) -> tuple[dict, tuple | None]:
    """Solve one sweep point; return its record and its warm-start data for the next.

    ``warm`` is ``None`` (start from the vehicle's design), a design dict (start from its
    simulation), or ``(w, lam_g, lam_x)`` of a neighbouring solution.
    """
    st = SweepContext.of(cfg, threads).study
    prob = st.problem(tuple(cfg.pareto.objectives) if cfg.pareto else ())
    limits = dict(st.limits)
    for k, eps in spec.limits.items():  # an epsilon limit tightens any configured one
        lo, hi = limits.get(k, (None, None))
        limits[k] = (lo, eps if hi is None else min(hi, eps))
    lam = (None, None)
    if isinstance(warm, tuple):
        w0, *lam = warm
    else:
        w0 = st.initial_guess(prob, warm or cfg.vehicle.design)
    t0 = time.perf_counter()
    sol = st.solve(prob, weights=spec.weights, f_norm=ranges, limits=limits,
                   bounds=cfg.optimize.bounds, w0=w0, lam_g0=lam[0], lam_x0=lam[1])
    metrics = st.metrics(design_vector(sol.design))  # the forward simulator is the judge
    record = {"id": spec.id, "kind": spec.kind, "chain": spec.chain, "success": sol.success,
              "status": sol.status, "iterations": sol.iterations,
              "time_s": time.perf_counter() - t0, "warm": isinstance(warm, tuple),
              "weights": spec.weights, "limits": spec.limits, "design": sol.design,
              "metrics": metrics}
    return record, ((sol.w, sol.lam_g, sol.lam_x) if sol.success else None)


# ----------------------------------------------------------------------------- executors
class SerialExecutor(cf.Executor):
    """Runs each task at submission, in this process (its futures are done at once)."""

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # handed to the caller through .result()
            fut.set_exception(exc)
        return fut


class WorkerPool(cf.ProcessPoolExecutor):
    """Worker processes (spawned, BLAS pinned to one thread each).

    Workers ignore SIGINT and exit when this process dies (:func:`worker_init`);
    ``shutdown(abort=True)`` terminates them rather than letting them finish their solve.
    """

    def __init__(self, workers: int) -> None:
        saved = {k: os.environ.get(k) for k in BLAS_ENV}
        os.environ.update(dict.fromkeys(BLAS_ENV, "1"))  # inherited by the spawned workers
        try:
            super().__init__(workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=worker_init, initargs=(os.getpid(),))
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False,
                 abort: bool = False) -> None:
        if abort:
            # the executor has no public "stop now"; its process table is the only handle
            for proc in list((getattr(self, "_processes", None) or {}).values()):
                proc.terminate()
        super().shutdown(wait=wait, cancel_futures=cancel_futures)


class DaskExecutor(cf.Executor):
    """A Dask distributed cluster (``address`` of a scheduler, or ``local``) through the
    ``concurrent.futures`` executor its client gives; shutting down closes the client
    (and a local cluster with its workers)."""

    def __init__(self, address: str, workers: int) -> None:
        try:
            import distributed
        except ImportError:
            raise SweepError("--dask needs the dask extra: pip install 'halfcar-opt[dask]'"
                             ) from None
        if address == "local":
            self.cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address=None, env=dict.fromkeys(BLAS_ENV, "1"))
            self.client = distributed.Client(self.cluster)
        else:
            self.cluster = None
            self.client = distributed.Client(address)
        self._ex = self.client.get_executor(pure=False)

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        return self._ex.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False,
                 abort: bool = False) -> None:
        # a remote scheduler keeps its own workers; a local cluster's go with it
        self._ex.shutdown(wait=wait and not abort)
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def executor(workers: int, dask: str | None) -> cf.Executor:
    """The executor a sweep runs on: Dask, worker processes, or this process."""
    if dask:
        return DaskExecutor(dask, workers)
    return WorkerPool(workers) if workers > 1 else SerialExecutor()


def _first_done(pending: set[cf.Future]) -> set[cf.Future]:
    return cf.wait(pending, return_when=cf.FIRST_COMPLETED).done


# ----------------------------------------------------------------------------- journal
class Journal:
    """One JSON line per finished point, flushed and synced at once.

    The first line names the tool and the sweep (:func:`config_key`); a resumed sweep
    refuses a journal of another one, and a file at the journal's path that is not a
    journal of ours is never overwritten. A line cut short by a kill is ignored. Only
    finished solves are written: an interrupted point is simply not there, and a resumed
    run solves it.
    """

    def __init__(self, path: Path, key: str, resume: bool) -> None:
        self.path, self.key = Path(path), key
        self.records: dict[str, dict] = {}
        head = self._head()
        if self.path.exists() and head is None:
            raise ConfigError("--out", f"{self.path} exists and is not a halfcar-opt sweep "
                              "journal; it is left alone")
        if resume and head is not None:
            if head.get("sweep") != key:
                raise SweepError(f"{self.path} is the journal of another sweep (config "
                                 "changed); remove it or run without --resume")
            for line in self.path.read_text(encoding="utf-8").splitlines()[1:]:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue  # the last line of a killed run
                self.records[rec["id"]] = rec
            self._fh = open(self.path, "a", encoding="utf-8")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w", encoding="utf-8")
            self._write({"tool": "halfcar-opt", "sweep": key})

    def _head(self) -> dict | None:
        try:
            with open(self.path, encoding="utf-8") as fh:
                head = json.loads(fh.readline())
        except (OSError, ValueError):
            return None
        return head if isinstance(head, dict) and "sweep" in head else None

    def _write(self, obj: dict) -> None:
        self._fh.write(json.dumps(obj) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def add(self, rec: dict) -> None:
        self.records[rec["id"]] = rec
        self._write(rec)

    def close(self) -> None:
        self._fh.close()


# ----------------------------------------------------------------------------- progress
class Progress:
    """One status line on stderr: the phase, points done, failures, time elapsed and left.

    The elapsed time runs from the start of the sweep. The time left is for the current
    phase, from the rate at which its points finish once every worker has finished one:
    a worker's first point carries its start-up (the model, the NLP, the warm-start
    solver), and anchors start cold, so neither rate is carried over.
    """

    def __init__(self, quiet: bool, workers: int = 1) -> None:
        self.quiet, self.tty, self.workers = quiet, sys.stderr.isatty(), max(1, workers)
        self.start = time.perf_counter()
        self.name, self.total, self.done, self.failed = "", 0, 0, 0
        self.times: list[float] = []

    def phase(self, name: str, total: int, done: int) -> None:
        """Start phase ``name`` of ``total`` points, ``done`` of them already journalled."""
        self.name, self.total, self.done, self.failed = name, total, done, 0
        self.times = [time.perf_counter()]
        if done and not self.quiet:
            print(f"pareto {name}: {done}/{total} points from the journal", file=sys.stderr)

    def left(self) -> str:
        """The phase's time left, from the completions after each worker's first."""
        n, skip = len(self.times) - 1, self.workers
        if self.done >= self.total:
            return ""
        if n <= skip:
            return ", estimating the time left"
        rate = (self.times[n] - self.times[skip]) / (n - skip)
        return f", ~{rate * (self.total - self.done):.0f} s left in this phase"

    def update(self, rec: dict) -> None:
        self.done += 1
        self.failed += not rec["success"]
        now = time.perf_counter()
        self.times.append(now)
        if self.quiet:
            return
        bar = "#" * int(20 * self.done / max(self.total, 1))
        line = (f"pareto {self.name:7s} [{bar:<20s}] {self.done}/{self.total}, "
                f"{self.failed} failed, {now - self.start:.0f} s elapsed{self.left()}")
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n",
              file=sys.stderr, flush=True)
        if self.tty and self.done == self.total:
            print(file=sys.stderr)


# ----------------------------------------------------------------------------- driver
@dataclass(frozen=True)
class SweepResult:
    """Every point's record, and the anchors' utopia and nadir."""

    records: list[dict]
    anchors: list[str]
    utopia: dict[str, float]
    nadir: dict[str, float]
    specs: list[PointSpec]


def _nearest_anchor(spec: PointSpec, anchors: list[dict], objectives: tuple[str, ...],
                    span: dict[str, float]) -> dict:
    if spec.limits:
        def dist(a):
            return sum(((a["metrics"][k] - v) / span[k]) ** 2 for k, v in spec.limits.items())
        return min(anchors, key=dist)
    best = max(objectives, key=lambda k: spec.weights.get(k, 0.0))
    return next(a for a in anchors if a["id"] == f"anchor-{best}")


def run_sweep(cfg: Config, journal_path: Path, *, workers: int = 1, dask: str | None = None,
              resume: bool = False, quiet: bool = False, warm_start: bool = True) -> SweepResult:
    """Compute the anchors, then the sweep's chains; journal every point as it finishes.

    Parameters
    ----------
    cfg : Config
        A config with a ``pareto`` section.
    journal_path : Path
        Where finished points are appended (kept for ``resume``).
    workers : int
        Worker processes (1: in this process).
    dask : str, optional
        A Dask scheduler address, or ``local`` for a LocalCluster of ``workers``.
    resume : bool
        Reuse the journal's finished points and compute only the missing ones.
    warm_start : bool
        Start each point from its neighbour (default); ``False`` starts every point from
        the vehicle's design, for comparison.
    """
    pc = cfg.pareto
    objectives = tuple(pc.objectives)
    journal = Journal(journal_path, config_key(cfg), resume)
    ex = executor(workers, dask)
    threads = None if (workers == 1 and not dask) else 1
    prog = Progress(quiet, workers if (workers > 1 or dask) else 1)
    aborted = True  # until the sweep ends normally: terminate the workers on the way out
    try:
        anchors = anchor_specs(objectives)
        # anchors are normalised by the vehicle's own metrics; the sweep by the front's range
        base = SweepContext.of(cfg, threads).base if isinstance(ex, SerialExecutor) else None
        f0 = base.metrics if base is not None else make_study(cfg).metrics(
            design_vector(cfg.vehicle.design))
        norm0 = {k: f0[k] for k in objectives}
        payload = _drive(ex, cfg, anchors, norm0, {}, journal, threads, prog, "anchors")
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
        _drive(ex, cfg, specs, span, heads, journal, threads, prog, "points", warm_start)
        _polish(ex, cfg, specs, span, journal, threads, quiet)
        aborted = False
    finally:
        if isinstance(ex, SerialExecutor):
            ex.shutdown()
        else:
            ex.shutdown(wait=True, cancel_futures=True, abort=aborted)
        journal.close()
    recs = [journal.records[s.id] for s in anchors + specs]
    return SweepResult(recs, [a.id for a in anchors], utopia, nadir, specs)


def utopia_nadir_of(journal: Journal, name: str, frac: float) -> float:
    """``frac`` of the way from the best to the worst anchor value of ``name``."""
    vals = [r["metrics"][name] for i, r in journal.records.items() if i.startswith("anchor-")]
    return min(vals) + frac * (max(vals) - min(vals))


def _own_value(rec: dict, spec: PointSpec, norm: dict[str, float]) -> float:
    """A point's value in another point's objective; inf where it breaks that point's limits."""
    m = rec["metrics"]
    if not rec["success"] or any(m[k] > v * (1 + 1e-9) for k, v in spec.limits.items()):
        return np.inf
    return objective_value(m, spec.weights, norm)


def _polish(ex, cfg: Config, specs: list[PointSpec], norm: dict[str, float], journal: Journal,
            threads: int | None, quiet: bool) -> None:
    """Re-solve a point from any solved point that is feasible for it and better in its own
    objective (a failed point: from the best feasible one). Each solve is local, and a
    weighted sum over a nearly straight front has minima at both ends that score almost
    the same; this leaves every point no worse than any other the sweep found.
    Deterministic: it depends only on the records.
    """
    for planned in specs:
        rec = journal.records[planned.id]
        spec = PointSpec(planned.id, planned.kind, planned.weights, rec["limits"], planned.chain)
        mine = _own_value(rec, spec, norm)
        vals = {r["id"]: _own_value(r, spec, norm) for r in journal.records.values()
                if r["id"] != spec.id}
        best = min(vals, key=vals.get, default=None)
        # a failed point scores inf: any feasible point is a start for it (IPOPT can call
        # a point infeasible from a start that breaks its limits, though one meets them)
        margin = 1e-9 * max(abs(mine), 1.0) if np.isfinite(mine) else 0.0
        if best is None or not vals[best] < mine - margin:
            continue
        fut = ex.submit(solve_point, cfg, spec, norm, journal.records[best]["design"], threads)
        new, _ = fut.result()
        if _own_value(new, spec, norm) < mine:
            new["polished_from"] = best
            journal.add(new)
            if not quiet:
                print(f"pareto polish: {spec.id} re-solved from {best}: improved",
                      file=sys.stderr)


def _drive(ex, cfg: Config, specs: list[PointSpec], norm: dict[str, float],
           heads: dict[int, Any], journal: Journal, threads: int | None,
           prog: Progress, phase: str, warm_start: bool = True) -> dict[str, Any]:
    """Run ``specs`` chain by chain, in parallel across chains, journalling each point.

    Returns the warm-start data of the points solved here (not those of the journal).
    """
    chains: dict[int, list[PointSpec]] = {}
    for s in specs:
        chains.setdefault(s.chain, []).append(s)
    todo: dict[int, list[PointSpec]] = {}
    warm: dict[int, Any] = {}
    for c, pts in chains.items():
        done = [p for p in pts if p.id in journal.records]
        rest = pts[len(done):]
        if rest:
            todo[c] = rest
            # resumed: seed from the last finished point of the chain (its design)
            warm[c] = journal.records[done[-1].id]["design"] if done else heads.get(c)
            if not warm_start:
                warm[c] = None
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
                    **spec.limits, name: utopia_nadir_of(journal, name, frac)}, spec.chain)
        pending[ex.submit(solve_point, cfg, spec, norm, warm[c], threads)] = (c, spec.id)

    for c in list(todo):
        launch(c)
    while pending:
        for fut in _first_done(set(pending)):
            c, sid = pending.pop(fut)
            rec, nxt = fut.result()
            payload[sid] = nxt
            journal.add(rec)
            prog.update(rec)
            # a failed point leaves the chain to start its next one from the last design
            warm[c] = (nxt if nxt is not None else rec["design"]) if warm_start else None
            if todo[c]:
                launch(c)
    return payload
