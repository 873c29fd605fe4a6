"""Compiled kernels: CasADi's generated C of a function, built once by the machine's C
compiler and kept in an on-disk cache keyed by a hash of the function.

The simulators map a few small functions (one RK4 step, the sampled signals) over
thousands of steps, hundreds of times a study, and every IPOPT iteration evaluates each
shooting interval's Jacobian and Hessian (:mod:`~halfcar_opt.nlp.derivatives`).
CasADi's interpreter takes 3-5x the compiled code's time for them. A run never waits for
the compiler: a function not yet in the cache is handed to a background thread of the
lowest priority, which generates its code, compiles it at ``-O1`` (0.3 s for a
simulator kernel, 7 s for the rigid car's interval Hessian) and leaves it in the cache,
while the interpreter serves; the simulators and NLPs built after that use the compiled
code, and so does every later run. Once no ``-O1`` build is waiting, a second thread
compiles each kernel again at ``-O2`` (:data:`LEVELS`: 1.5-2x the compile, an IPOPT
iteration 14 % cheaper), and from then on runs load that one. The quick build first,
because a kernel whose compiling outlasts its process is never cached: short runs (a
test suite's) would otherwise run interpreted, run after run. Code over
:data:`MAX_SOURCE` stays interpreted: the compiler would need gigabytes for it
(``optimize.shooting_steps: auto`` keeps the interval derivatives under it,
:func:`~halfcar_opt.nlp.derivatives.compilable_steps`). The compiled code does the same
floating-point operations in the same order as the interpreter at either level (no
fast-math, no contraction to fused multiply-adds): a run gives the same bits either way
(``tests/test_compiled.py``).

The cache is ``$HALFCAR_OPT_CACHE`` (default ``$XDG_CACHE_HOME/halfcar-opt`` or
``~/.cache/halfcar-opt``); ``HALFCAR_OPT_CACHE=off``, or no C compiler (``$CC``, ``cc``,
``gcc``), keeps everything interpreted. ``HALFCAR_OPT_O2=off`` compiles at ``-O1``
only (:func:`compile_levels`; the test suite sets it) and still loads what is in the
cache at ``-O2``. Only files named by a hash are written there,
each through a temporary name and a rename; a lock file per kernel lets concurrent
processes compile it once.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca

#: The compiler's flags at every level: IEEE arithmetic exactly as written.
FLAGS = ("-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
#: The optimisation levels, in the order each kernel is built; a run loads the last one
#: in the cache. ``-O2`` makes an IPOPT iteration of the main job 14 % cheaper (the
#: interval Hessian 31 ms against 51 ms) with the same bits, but compiles 1.5-2x longer
#: (the main job's 11 kernels 31 s against 18 s), so it comes second.
LEVELS = ("-O1", "-O2")
#: Generated C beyond this many bytes stays interpreted: the compiler's memory grows
#: faster than the code (at -O1: 0.65 MB, 0.24 GB and 7 s; 7.6 MB, the real car's
#: interval Hessian, 5.7 GB and 150 s), and a background job must not take the machine's memory.
MAX_SOURCE = 1_500_000
#: Seconds one compile may take before it is abandoned (the interpreter goes on serving).
TIMEOUT = 900.0

_lock = threading.Lock()
#: id -> (the function, its cache file at each of :data:`LEVELS`)
_keys: dict[int, tuple[ca.Function, tuple[Path, ...]]] = {}
_queued: set[tuple[int, int]] = set()  # (id, level) handed to a background thread
_too_large: set[str] = set()  # kernels this process found too large to compile
_waited: set[str] = set()  # kernels this process ran interpreted while they compiled
_loaded: dict[int, ca.Function] = {}
_level: dict[int, int] = {}  # id -> the level its loaded kernel was built at
_found: dict[int, list[int]] = {}  # id -> the levels in the cache when first asked for
_jobs: list[queue.Queue] = [queue.Queue() for _ in LEVELS]  # one queue and thread a level
_worker: dict[int, threading.Thread] = {}
_procs: set[subprocess.Popen] = set()
#: What ran: simulator runs and NLP derivative builds, compiled or interpreted.
USED = {"compiled": 0, "interpreted": 0, "nlp_compiled": 0, "nlp_interpreted": 0}


def cache_dir() -> Path | None:
    """The kernel cache (``None``: compilation is off)."""
    env = os.environ.get("HALFCAR_OPT_CACHE")
    if env is not None and env.strip().lower() in ("off", "0", "no", "false", ""):
        return None
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "halfcar-opt"


def compile_levels() -> int:
    """How many of :data:`LEVELS` this process compiles: all, or the first alone where
    ``HALFCAR_OPT_O2`` is ``off``. The test suite sets it: the ``-O2`` builds of every
    kernel its many small runs ask for took a fifth of its time (238 s against 194 s),
    more than they save it."""
    env = os.environ.get("HALFCAR_OPT_O2", "").strip().lower()
    return 1 if env in ("off", "0", "no", "false") else len(LEVELS)


def compiler() -> str | None:
    """The C compiler's path (``None``: none found)."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and (path := shutil.which(name)):
            return path
    return None


def _source(fun: ca.Function) -> str:
    cg = ca.CodeGenerator(f"{fun.name()}.c", {"with_header": False, "casadi_real": "double"})
    cg.add(fun)
    return cg.dump()


def code_size(fun: ca.Function) -> int:
    """Bytes of C that CasADi generates for ``fun`` (what :data:`MAX_SOURCE` limits)."""
    return len(_source(fun))


def _targets(folder: Path, fun: ca.Function, basis: ca.Function | None,
             tag: str) -> tuple[Path, ...]:
    """The cache files of ``fun``, one per level of :data:`LEVELS`: named by a hash of
    CasADi's version, the flags and the serialised function (or of ``basis`` and ``tag``,
    when ``fun`` is a derivative that CasADi generates deterministically from ``basis``:
    cheap to hash, where the code of an interval's Hessian takes a second to generate).
    The first level's name has no level in it (the caches of runs before there were
    levels stay valid)."""
    body = (basis or fun).serialize()
    out = []
    for i, level in enumerate(LEVELS):
        key = hashlib.sha256("\n".join([ca.__version__, level, *FLAGS, tag, body]).encode())
        suffix = "" if i == 0 else "." + level.lstrip("-")  # name-hash.O2.so
        out.append(folder / f"{fun.name()}-{key.hexdigest()[:20]}{suffix}.so")
    return tuple(out)


def _build(cc: str, src: str, target: Path, level: str = LEVELS[0]) -> None:
    """Compile ``src`` into ``target`` (once across processes: a lock file per kernel;
    through a private temporary file and an atomic rename, so a half-written library is
    never seen)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    for old in target.parent.glob(".build-*"):  # ours, left by a run killed mid-compile
        if time.time() - old.stat().st_mtime > 2 * TIMEOUT:
            shutil.rmtree(old, ignore_errors=True)
    with open(target.with_suffix(".lock"), "w") as lock:
        if sys.platform != "win32":
            import fcntl

            fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be compiling it
        if target.exists():
            return
        with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
            c, so = Path(tmp, "kernel.c"), Path(tmp, "kernel.so")
            c.write_text(src)
            # a process group of its own: the driver's children (cc1, as, ld) are killed
            # with it; killing the driver alone left cc1 compiling for minutes after
            # the run that started it had ended
            group = {} if sys.platform == "win32" else {"process_group": 0}
            proc = subprocess.Popen([cc, level, *FLAGS, str(c), "-o", str(so), "-lm"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                    **group)
            with _lock:
                _procs.add(proc)
            try:
                ok = proc.wait(TIMEOUT) == 0
            except subprocess.TimeoutExpired:
                _kill(proc)
                ok = False
            finally:
                with _lock:
                    _procs.discard(proc)
            if ok:
                os.replace(so, target)


def _process(fun: ca.Function, targets: tuple[Path, ...], level: int) -> None:
    cc = compiler()
    target = targets[level]
    if cc is None or target.exists() or _large(targets).exists():
        return
    src = _source(fun)  # CasADi releases the GIL: the run goes on
    if len(src) > MAX_SOURCE:  # remembered, so that no run generates it again
        target.parent.mkdir(parents=True, exist_ok=True)
        _large(targets).write_text(f"{len(src)} bytes of C\n")
        return
    _build(cc, src, target, LEVELS[level])


def _large(targets: tuple[Path, ...]) -> Path:
    """The marker of a kernel too large to compile (at any level: it is the code)."""
    return targets[0].with_suffix(".too-large")


def _work(level: int) -> None:
    if hasattr(os, "setpriority") and sys.platform.startswith("linux"):
        # this thread (and the compilers it starts) only takes what the run leaves idle
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
    jobs = _jobs[level]
    while True:
        fun, targets = jobs.get()
        try:
            for quicker in _jobs[:level]:  # every quicker build waiting goes first
                quicker.join()
            _process(fun, targets, level)
        except Exception:  # a kernel that does not compile stays as it is
            pass
        finally:
            jobs.task_done()


def _forked() -> None:
    # a forked worker has no compiling thread: a fresh lock (the parent's may have been
    # held at the fork), nothing queued; what is loaded stays loaded
    global _lock, _jobs
    _lock, _jobs = threading.Lock(), [queue.Queue() for _ in LEVELS]
    _queued.clear()
    _waited.clear()
    _worker.clear()
    _procs.clear()


os.register_at_fork(after_in_child=_forked)


def _kill(proc: subprocess.Popen) -> None:
    """Kill a compiler and every process it started (its process group)."""
    try:
        if sys.platform == "win32":
            proc.kill()
        else:
            os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


@atexit.register
def _stop() -> None:
    # no compiler outlives the run that started it
    with _lock:
        procs = list(_procs)
    for proc in procs:
        _kill(proc)


def compiled(fun: ca.Function, basis: ca.Function | None = None, tag: str = "",
             wait: bool = False) -> ca.Function:
    """``fun`` compiled at the last of :data:`LEVELS` in the cache; else ``fun`` itself.
    The levels above the one loaded are queued for the background threads (``wait``:
    the first level compiled here first). ``basis`` and ``tag`` name a derivative by
    what it is generated from (:func:`_targets`)."""
    key = id(fun)
    if key in _loaded:
        return _loaded[key]
    folder = cache_dir()
    if folder is None or compiler() is None:
        return fun
    if key not in _keys:  # held: the id stays this function's
        _keys[key] = (fun, _targets(folder, fun, basis, tag))
        _found[key] = [i for i, t in enumerate(_keys[key][1]) if t.exists()]
    targets = _keys[key][1]
    if wait:
        _process(fun, targets, 0)
    if _large(targets).exists():
        with _lock:
            _too_large.add(fun.name())
        return fun
    have = [i for i, t in enumerate(targets) if t.exists()]
    with _lock:
        if not have:
            _waited.add(fun.name())  # served by the interpreter while it compiles
        for level in range(have[-1] + 1 if have else 0, compile_levels()):
            if (key, level) not in _queued:
                _queued.add((key, level))
                _jobs[level].put((fun, targets))
                if level not in _worker:
                    _worker[level] = threading.Thread(
                        target=_work, args=(level,), name=f"halfcar-opt-cc{LEVELS[level]}",
                        daemon=True)
                    _worker[level].start()
    for level in reversed(have):
        try:
            ext = ca.external(fun.name(), str(targets[level]))
        except RuntimeError:  # a damaged file: the level below, or the interpreter
            continue
        _loaded[key], _level[key] = ext, level
        return ext
    return fun


def compile_queued(say: Callable[[str], None] | None = None) -> dict[str, int]:
    """Compile every kernel this process has asked for and not found in the cache at the
    last level it compiles (:func:`compile_levels`), here and now (the calling thread,
    at normal priority), and wait for those the background threads may be on:
    ``halfcar-opt warm``. The quicker levels are skipped: a run loads the last one.
    ``say`` is told each kernel compiled here as it is done.

    Returns
    -------
    dict
        Of the kernels asked for: ``cached`` (in the cache at that level or above when
        asked for),
        ``compiled`` (now), ``too_large`` (over :data:`MAX_SOURCE`, never compiled) and
        ``failed`` (the compiler refused it or took over :data:`TIMEOUT`).
    """
    top = compile_levels() - 1
    for level, jobs in enumerate(_jobs):
        while True:
            try:
                fun, targets = jobs.get_nowait()
            except queue.Empty:
                break
            if level != top:  # the last level's job of the same kernel is queued too
                jobs.task_done()
                continue
            t0 = time.perf_counter()
            try:
                _process(fun, targets, top)
            except Exception:  # as in the background: a kernel that does not compile
                pass
            finally:
                jobs.task_done()
            if say:
                what = ("compiled" if targets[top].exists() else
                        "too large" if _large(targets).exists() else "failed")
                say(f"{fun.name()}: {what} ({time.perf_counter() - t0:.1f} s)")
    for jobs in _jobs:
        jobs.join()  # the background threads' last ones
    with _lock:
        kernels = [(key, targets) for key, (_, targets) in _keys.items()]
        # a level at or above the last one compiled here is what a run loads
        found = {key for key, levels in _found.items() if levels and levels[-1] >= top}
    counts = {"cached": 0, "compiled": 0, "too_large": 0, "failed": 0}
    for key, targets in kernels:
        now = any(t.exists() for t in targets[top:])
        counts["cached" if key in found else "compiled" if now else
               "too_large" if _large(targets).exists() else "failed"] += 1
    return counts


def pending() -> list[str]:
    """The kernels this process ran interpreted because they were not compiled yet, and
    that are still not in the cache at any level: the background compiler did not
    finish them before the run's end (it runs at the lowest priority, and a run's end
    stops it), so the next run would run them interpreted again. ``halfcar-opt warm``
    compiles them."""
    with _lock:
        kernels = [(fun.name(), targets) for fun, targets in _keys.values()]
        waited = set(_waited)
    return sorted({n for n, ts in kernels if n in waited and not _large(ts).exists()
                   and not any(t.exists() for t in ts)})


def report() -> dict[str, object]:
    """What the simulators and the NLP's derivatives ran on, at which optimisation level
    the kernels loaded were built, and why anything ran interpreted, for result files."""
    folder, cc = cache_dir(), compiler()
    why = ["compilation off (HALFCAR_OPT_CACHE=off)" if folder is None else
           "no C compiler" if cc is None else ""]
    with _lock:
        kernels = [(fun.name(), targets) for fun, targets in _keys.values()]
        levels = [_level[key] for key in _loaded]
    large = sorted(_too_large | {n for n, ts in kernels if _large(ts).exists()})
    waiting = sorted(_waited - set(large))
    if waiting:
        why.append("not yet in the cache when first asked for (compiled in the background "
                   "meanwhile): " + ", ".join(waiting))
    if large:
        why.append(f"over {MAX_SOURCE / 1e6:g} MB of C, never compiled: " + ", ".join(large))
    return {"simulator_runs": {k: USED[k] for k in ("compiled", "interpreted")},
            "nlp_derivatives": {"compiled": USED["nlp_compiled"],
                                "interpreted": USED["nlp_interpreted"]},
            "kernels_loaded": {lv: levels.count(i) for i, lv in enumerate(LEVELS)},
            "cache": None if folder is None else str(folder), "compiler": cc,
            "interpreted_because": "; ".join(w for w in why if w) or None}
