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
