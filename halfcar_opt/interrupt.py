"""Interrupts: SIGINT and SIGTERM end a run cleanly, and no worker outlives its parent.

* In the main process both signals raise :class:`KeyboardInterrupt` once (a second
  signal during the clean-up is ignored, so the clean-up finishes). The CLI turns that
  into exit code 130; a sweep's journal keeps every finished point for ``--resume``.
* CasADi catches a ``KeyboardInterrupt`` raised inside an IPOPT solve, stops the solve
  and prints a warning. :func:`solver_output` keeps that warning off the terminal and
  raises the interrupt again, so an interrupted solve is never mistaken for a failed one.
* Worker processes ignore SIGINT (a Ctrl-C reaches the whole process group; the parent
  decides) and watch their parent: when it is gone, even by SIGKILL, they exit.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import signal
import sys
import threading
from collections.abc import Iterator

_requested: list[int] = []


def _handler(signum: int, _frame: object) -> None:
    if _requested:  # already stopping: let the clean-up run
        return
    _requested.append(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


#: The signals that stop a command: each raises one ``KeyboardInterrupt`` (exit 130).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM of this (main) process raise one
    ``KeyboardInterrupt``; the handlers before it are restored after it (the command line
    may be called from a program that has its own)."""
    _requested.clear()
    before = {sig: signal.signal(sig, _handler) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def solver_output() -> Iterator[None]:
    """Hold what a solve writes to ``sys.stderr``; re-raise an interrupt it swallowed.

    CasADi reports an exception inside IPOPT's callbacks as a warning on ``sys.stderr``
    and returns ``NonIpopt_Exception_Thrown``. If that exception was an interrupt, raise
    ``KeyboardInterrupt`` here instead (and drop the warning); otherwise pass the text on.
    """
    real, buf = sys.stderr, io.StringIO()
    sys.stderr = buf
    try:
        yield
    finally:
        sys.stderr = real
    text = buf.getvalue()
    if "KeyboardInterrupt" in text or _requested:
        raise KeyboardInterrupt("interrupted during an IPOPT solve")
    if text:
        real.write(text)


def _exit_with_parent(parent: int) -> None:
    # getppid() changes (to 1 or a subreaper) when the parent dies, however it died
    while os.getppid() == parent:
        threading.Event().wait(0.25)
    os._exit(1)


def worker_init(parent: int) -> None:
    """Initialiser of a sweep worker process: ignore SIGINT, die with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            PR_SET_PDEATHSIG = 1  # the kernel kills us when the parent thread exits
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
    if os.getppid() != parent:  # the parent died before we got here
        os._exit(1)
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
