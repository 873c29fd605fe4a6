"""Calling a CasADi function on numpy arrays without converting them.

A plain call converts every numpy argument into a ``DM`` and every result back, element
by element through Python: for one 8192-step roll-out of the states that is 20-30 ms,
against 0.1 ms for the function itself. :func:`evaluate` hands CasADi the arrays' own
memory instead (its buffer interface), so the simulators spend their time simulating.
The function runs the same code on the same numbers: the results are the same bits.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


def _argument(a: Any, sp: ca.Sparsity) -> np.ndarray | None:
    """``a`` as a column-major array of the input's shape (a column repeated across a
    mapped input's columns, as CasADi broadcasts it), or ``None`` where a plain call is
    needed (a sparse input, a shape CasADi would reject or treat otherwise)."""
    if not sp.is_dense():
        return None
    a = np.asarray(a, dtype=float)
    rows, cols = sp.shape
    if a.size == rows * cols and (a.ndim < 2 or a.shape == (rows, cols)):
        a = a.reshape(rows, cols, order="F") if a.ndim < 2 else a
    elif a.size == rows and cols > 1 and (a.ndim < 2 or a.shape == (rows, 1)):
        a = np.broadcast_to(a.reshape(rows, 1), (rows, cols))
    else:
        return None
    return np.asfortranarray(a)


def evaluate(fun: ca.Function, *args: Any) -> list[np.ndarray]:
    """``fun(*args)`` on numpy arrays (or numbers), each result a dense float array of
    the output's shape; the same values as ``[np.array(r) for r in fun(*args)]``."""
    ins = [_argument(a, fun.sparsity_in(i)) for i, a in enumerate(args)]
    if len(args) != fun.n_in() or any(a is None or not a.size for a in ins) or not all(
            fun.sparsity_out(i).is_dense() and fun.sparsity_out(i).nnz()
            for i in range(fun.n_out())):
        out = fun(*args)
        out = out if isinstance(out, tuple | list) else [out]
        return [np.array(r, dtype=float) for r in out]
    outs = [np.empty(fun.sparsity_out(i).shape, order="F") for i in range(fun.n_out())]
    buf, run = fun.buffer()
    for i, a in enumerate(ins):
        buf.set_arg(i, memoryview(a.ravel(order="F")))  # views: the arrays stay alive here
    for i, r in enumerate(outs):
        buf.set_res(i, memoryview(r.ravel(order="F")))
    run()
    return outs


def evaluate_map(fun: ca.Function, n: int, *args: Any, threads: int = 1) -> list[np.ndarray]:
    """``evaluate(fun.map(n, "thread", threads), *args)``: ``fun`` on ``n`` instances, an
    argument either one instance's (shared by all) or the ``n`` instances' side by side
    (``(rows, n * cols)``), each result the ``n`` instances' side by side.

    The instances run ``threads`` at a time, through one map of ``threads`` instances and
    one buffer: building a map costs more than linearly in its instances (the load
    cases' NLP function: 0.05 s for 2, 0.32 s for 10, 2.0 s for 40), and a buffer's work
    memory is allocated once. The same code runs on each instance: the same bits.
    """
    k = max(1, min(threads, n))
    shapes = [fun.sparsity_in(i).shape for i in range(fun.n_in())]
    dense = all(fun.sparsity_in(i).is_dense() for i in range(fun.n_in())) and all(
        fun.sparsity_out(i).is_dense() for i in range(fun.n_out()))
    if not dense or len(args) != fun.n_in() or n < 1:
        return evaluate(fun.map(n, "thread", k), *args)
    ins = []
    for a, (r, c) in zip(args, shapes, strict=True):
        a = np.asarray(a, dtype=float)
        if a.size == r * c:  # shared: one copy per instance of the small map
            ins.append((np.asfortranarray(np.tile(a.reshape(r, c, order="F"), (1, k))), False))
        elif a.size == r * c * n:
            ins.append((np.asfortranarray(a.reshape(r, c * n, order="F")), True))
        else:
            return evaluate(fun.map(n, "thread", k), *args)
    fm = fun.map(k, "thread", k) if k > 1 else fun
    outs = [np.empty((fun.sparsity_out(i).size1(), fun.sparsity_out(i).size2() * n), order="F")
            for i in range(fun.n_out())]
    step_out = [np.empty((o.shape[0], o.shape[1] // n * k), order="F") for o in outs]
    buf, run = fm.buffer()
    for i, r in enumerate(step_out):
        buf.set_res(i, memoryview(r.ravel(order="F")))
    for start in range(0, n, k):
        # the last step may hold fewer instances: its last one fills the map's others
        idx = [min(start + j, n - 1) for j in range(k)]
        held = []  # this step's arguments, alive until run() has read them
        for i, ((a, per), (_, c)) in enumerate(zip(ins, shapes, strict=True)):
            if per:  # columns of F-ordered memory: a view where the instances are in a row
                a = (a[:, start * c:(start + k) * c] if start + k <= n else
                     np.asfortranarray(np.hstack([a[:, j * c:(j + 1) * c] for j in idx])))
            held.append(a.ravel(order="F"))
            buf.set_arg(i, memoryview(held[-1]))
        run()
        m = min(k, n - start)
        for o, r in zip(outs, step_out, strict=True):
            w = r.shape[1] // k
            o[:, start * w:(start + m) * w] = r[:, :m * w]
    return outs
