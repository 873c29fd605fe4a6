"""Where a sweep's points are solved: this process, worker processes, or a Dask cluster,
each behind the ``concurrent.futures`` executor interface, so the sweep's driver is one.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable

from halfcar_opt.errors import SweepError
from halfcar_opt.interrupt import worker_init

BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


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
    """Worker processes: forked with ``seed``, else spawned (BLAS pinned to one thread).

    With ``seed`` (a callable, run in each worker after it starts) the workers are forked
    from this process, where it can fork safely (Linux: macOS's system libraries do not
    survive a fork, which is why Python spawns there; and no other thread of Python's: a
    thread that holds a lock at the fork leaves it held in the child). They are forked
    at once, here, and inherit what this process has built (a sweep's study and NLP: no
    set-up of their own). Otherwise, or without ``seed``, they are spawned on demand and
    build their own.

    Workers ignore SIGINT and exit when this process dies (:func:`worker_init`);
    ``shutdown(abort=True)`` terminates them rather than letting them finish their solve.
    """

    def __init__(self, workers: int, seed: Callable[[], None] | None = None) -> None:
        #: Whether the workers were forked, seeded (else spawned).
        self.forked = (seed is not None and threading.active_count() == 1
                       and sys.platform.startswith("linux"))
        if self.forked:
            super().__init__(workers, mp_context=multiprocessing.get_context("fork"),
                             initializer=_seeded, initargs=(os.getpid(), seed))
            try:
                self.submit(int)  # the first task forks every worker, now, in this thread
            except BaseException:  # an interrupt that waited for the fork: none left
                self.shutdown(wait=True, cancel_futures=True, abort=True)
                raise
            return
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

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        # the workers it spawns start with SIGINT blocked: a Ctrl-C to the process group
        # while they import is the parent's to act on (worker_init then ignores it)
        before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return super().submit(fn, *args, **kwargs)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, before)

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


def _seeded(parent: int, seed: Callable[[], None]) -> None:
    worker_init(parent)
    seed()


def executor(workers: int, dask: str | None, seed: Callable[[], None] | None = None
             ) -> cf.Executor:
    """The executor a sweep runs on: Dask, worker processes (forked with ``seed`` where
    they can be: :class:`WorkerPool`), or this process."""
    if dask:
        return DaskExecutor(dask, workers)
    return WorkerPool(workers, seed) if workers > 1 else SerialExecutor()


#: How often a wait for a sweep's solves looks whether it was told to stop (s).
STOP_POLL = 0.2


def first_done(pending: set[cf.Future], stop: threading.Event | None = None
               ) -> set[cf.Future]:
    """The futures of ``pending`` that are done, after waiting for the first.

    Raises ``KeyboardInterrupt`` once ``stop`` is set: a sweep that runs in a thread
    beside other work (:mod:`~halfcar_opt.study.background`) is stopped so, as the main
    thread is by a signal, and its clean-up is the same.
    """
    while True:
        if stop is not None and stop.is_set():
            raise KeyboardInterrupt("the sweep was stopped")
        done = cf.wait(pending, timeout=None if stop is None else STOP_POLL,
                       return_when=cf.FIRST_COMPLETED).done
        if done:
            return done


