"""Compiled kernels: CasADi's generated C of a small function, built once by the
machine's C compiler and kept in an on-disk cache keyed by the code's hash.

The simulators run the same few functions (one RK4 step, the sampled signals) over
thousands of steps, hundreds of times a study; CasADi's interpreter takes about 3x the
compiled code's time. A run never waits for the compiler: a kernel not yet in the cache
is compiled in a background thread while the interpreted function serves, and later
simulators pick the compiled one up. The compiled code does the same floating-point
operations in the same order as the interpreter (no fast-math, no contraction to fused
multiply-adds), so a run gives the same bits either way (``tests/test_compiled.py``).

The cache is ``$HALFCAR_OPT_CACHE`` (default ``~/.cache/halfcar-opt``, or under
``$XDG_CACHE_HOME``); ``HALFCAR_OPT_CACHE=off`` or no C compiler (``$CC``, ``cc``,
``gcc``) keeps every kernel interpreted. Only files named by a hash are written there.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import casadi as ca

#: The compiler's flags: optimised, but IEEE arithmetic exactly as written.
FLAGS = ("-O1", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
#: Seconds a compile may take before it is abandoned (the interpreter goes on serving).
TIMEOUT = 120.0

_lock = threading.Lock()
_loaded: dict[str, ca.Function] = {}
_pending: dict[str, threading.Thread] = {}
_procs: set[subprocess.Popen] = set()
_keys: dict[int, tuple[ca.Function, str, str]] = {}
#: Simulator kernels used, by kind (``compiled``, ``interpreted``): what the bundles say.
USED = {"compiled": 0, "interpreted": 0}


def cache_dir() -> Path | None:
    """The kernel cache (``None``: compilation is off)."""
    env = os.environ.get("HALFCAR_OPT_CACHE")
    if env is not None and env.strip().lower() in ("off", "0", "no", "false", ""):
        return None
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "halfcar-opt"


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


def _compile(cc: str, src: str, target: Path) -> None:
    """Compile ``src`` into ``target`` via a private temporary file and an atomic rename
    (a half-written library is never seen; concurrent processes may race harmlessly)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        c, so = Path(tmp, "kernel.c"), Path(tmp, "kernel.so")
        c.write_text(src)
        proc = subprocess.Popen([cc, *FLAGS, str(c), "-o", str(so), "-lm"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with _lock:
            _procs.add(proc)
        try:
            ok = proc.wait(TIMEOUT) == 0
        except subprocess.TimeoutExpired:
            proc.kill()
            ok = False
        finally:
            with _lock:
                _procs.discard(proc)
        if ok:
            os.replace(so, target)


def _forked() -> None:
    # a forked worker has no compiling threads: a fresh lock (the parent's may have been
    # held at the fork) and nothing pending; what is loaded stays loaded
    global _lock
    _lock = threading.Lock()
    _pending.clear()
    _procs.clear()


os.register_at_fork(after_in_child=_forked)


@atexit.register
def _stop() -> None:
    # no compiler outlives the run that started it
    with _lock:
        procs = list(_procs)
    for proc in procs:
        proc.kill()


def compiled(fun: ca.Function, wait: bool = False) -> ca.Function:
    """``fun`` compiled, if its kernel is in the cache; else ``fun`` itself, with its
    compilation started in the background (``wait``: compiled before returning)."""
    folder, cc = cache_dir(), compiler()
    if folder is None or cc is None:
        return fun
    if id(fun) not in _keys:  # the code and its hash once per function (held: ids stay)
        src = _source(fun)
        _keys[id(fun)] = (fun, src, hashlib.sha256(
            "\n".join([ca.__version__, *FLAGS, src]).encode()).hexdigest()[:20])
    _, src, key = _keys[id(fun)]
    target = folder / f"{fun.name()}-{key}.so"
    with _lock:
        if key in _loaded:
            return _loaded[key]
        job = _pending.get(key)
        if job is None and not target.exists():
            job = threading.Thread(target=_compile, args=(cc, src, target), daemon=True)
            _pending[key] = job
            job.start()
    if wait and job is not None:
        job.join()
    if not target.exists():
        return fun
    try:
        ext = ca.external(fun.name(), str(target))
    except RuntimeError:  # a damaged file: the interpreter serves
        return fun
    with _lock:
        _loaded[key] = ext
        _pending.pop(key, None)
    return ext


def settle() -> None:
    """Wait for every compilation in progress (tests; a run never needs to)."""
    with _lock:
        jobs = list(_pending.values())
    for job in jobs:
        job.join()


def report() -> dict[str, object]:
    """What the simulators ran on, for result files."""
    folder, cc = cache_dir(), compiler()
    why = ("compilation off (HALFCAR_OPT_CACHE=off)" if folder is None else
           "no C compiler" if cc is None else None)
    return {"simulator_runs": dict(USED), "cache": None if folder is None else str(folder),
            "compiler": cc, "interpreted_because": why or (
                "the kernels were compiling in the background" if USED["interpreted"]
                else None)}
