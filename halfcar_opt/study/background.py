"""A Pareto sweep as a handle: run where it is waited for, or in a thread of this process
beside other work (the optimum of the same study), to be waited for or stopped.

A sweep's solves are independent of the study's optimum: its anchors start from the
vehicle's design and its chains from the anchors. The optimum's solve keeps one core
mostly idle (IPOPT's linear solver, MUMPS, runs on one), so a sweep whose workers start
beside it finishes that much sooner. Its points are the same as after the optimum: the
same pinned config, the same plan (:func:`~halfcar_opt.study.sweep.run_sweep`); only when
they are computed changes.
"""

from __future__ import annotations

import contextlib
import tempfile
import threading
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

from halfcar_opt.errors import SweepError
from halfcar_opt.study.journal import Progress
from halfcar_opt.study.pareto import make_front
from halfcar_opt.study.results import ParetoRun, design_run
from halfcar_opt.study.sweep import PointSolver, SweepResult, run_sweep, sweep_executor

#: What to do when a sweep's worker processes die while they start.
GUARD = ("put the script's calls under `if __name__ == \"__main__\":` (worker processes "
         "of a sweep re-import the script that starts them), or sweep with workers=1")


class Sweep:
    """A sweep of ``local``'s config, journalled at ``journal`` (default a temporary file).

    With ``beside`` it starts now in a thread (its points on worker processes, so the
    thread only waits and journals) and prints no progress until :meth:`show`;
    otherwise :meth:`result` runs it in the calling thread. A sweep in this process's
    own solver (one worker, no Dask) shares that solver's NLP, so it never runs beside.

    Parameters
    ----------
    local : PointSolver
        The solver of the sweep's config, built in the calling thread (the thread uses
        its baseline and config only, and solves nothing on it).
    journal : Path, optional
        Where the finished points are journalled (kept for ``resume``).
    workers, dask, resume, quiet
        As :func:`~halfcar_opt.study.sweep.run_sweep`.
    beside : bool
        Start now, in a thread.
    """

    def __init__(self, local: PointSolver, journal: Path | None, *, workers: int,
                 dask: str | None, resume: bool, quiet: bool, beside: bool) -> None:
        self.local, self.t0 = local, time.perf_counter()
        self._tmp = tempfile.TemporaryDirectory() if journal is None else None
        self.path = Path(journal) if journal is not None else Path(self._tmp.name) / "j.jsonl"
        #: The journal is this run's own (not a resumed one's): discarded with the sweep.
        self.fresh = not (resume and self.path.exists())
        parallel = workers > 1 or dask is not None
        self.progress = Progress(quiet, workers if parallel else 1)
        self.progress.muted = beside
        self.stop = threading.Event()
        self._run_args = {"workers": workers, "dask": dask, "resume": resume, "quiet": quiet}
        self._out: SweepResult | None = None
        self._exc: BaseException | None = None
        self._thread: threading.Thread | None = None
        if beside and parallel:
            # the workers are forked here, before the thread starts and this one solves
            self._run_args["ex"] = ex = sweep_executor(local, workers, dask)
            try:
                self._thread = threading.Thread(target=self._run, name="halfcar-opt sweep",
                                                daemon=True)
                self._thread.start()
            except BaseException:  # an interrupt here: no worker is left without a sweep
                ex.shutdown(wait=True, cancel_futures=True, abort=True)
                raise

    def _run(self) -> None:
        try:
            self._out = run_sweep(self.local, self.path, progress=self.progress,
                                  stop=self.stop, **self._run_args)
        except BaseException as exc:  # handed to the waiting thread by result()
            self._exc = exc

    @property
    def forked(self) -> bool:
        """Whether the sweep's worker processes were forked from this one, with its
        study and NLP (``False``: spawned, or not started yet: a sweep that is not beside
        starts its workers in :meth:`result`)."""
        return bool(getattr(self._run_args.get("ex"), "forked", False))

    def show(self) -> None:
        """Print the sweep's progress from now on (the work beside it is done)."""
        self.progress.muted = False

    def result(self) -> ParetoRun:
        """Wait for the sweep (or run it here) and return its front.

        An interrupt while waiting stops the sweep (its journal keeps every finished
        point) and is raised again; so is the sweep's own error.
        """
        try:
            if self._thread is None:
                self._run()
            else:
                while self._thread.is_alive():  # a signal interrupts a short join
                    self._thread.join(0.5)
        except BaseException:
            self.cancel()
            raise
        self._cleanup()
        if isinstance(self._exc, BrokenProcessPool):
            raise SweepError(f"the sweep's worker processes died: {GUARD}") from None
        if self._exc is not None:
            raise self._exc
        res, study = self._out, self.local.study
        pc = self.local.cfg.pareto
        obj = tuple(pc.objectives)
        ref = None if pc.reference is None else [pc.reference[k] for k in obj]
        front = make_front(res.records, obj, np.array([res.utopia[k] for k in obj]),
                           np.array([res.nadir[k] for k in obj]), ref)
        return ParetoRun(objectives=obj, X=front.X, F=front.F, records=res.records,
                         front=front, baseline=design_run(study, self.local.base),
                         wall_s=time.perf_counter() - self.t0, utopia=res.utopia,
                         nadir=res.nadir, anchors=res.anchors, config=self.local.cfg)

    def cancel(self, discard: bool = False) -> None:
        """Stop the sweep: its workers are terminated, its journal keeps the finished
        points; with ``discard`` a journal this run started is removed (a sweep of a grid
        the optimum then refined, so no later run resumes it)."""
        self.stop.set()
        if self._thread is not None:
            self._thread.join()  # the interrupt handler ignores a second signal meanwhile
        if discard and self.fresh:
            self.path.unlink(missing_ok=True)
        self._cleanup()

    def _cleanup(self) -> None:
        if self._tmp is not None:
            with contextlib.suppress(OSError):
                self._tmp.cleanup()
            self._tmp = None
