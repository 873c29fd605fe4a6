"""The NLP's constraint Jacobian and Lagrangian Hessian, assembled interval by interval.

Nearly all of the NLP is its shooting intervals: each is one function of two neighbouring
nodes, the same for every interval of a block. CasADi's automatic derivatives of the
whole NLP treat the mapped intervals as one operation and colour the full matrices: a
Hessian evaluation is several directional sweeps through every interval. Here each
interval's Jacobian and Hessian are differentiated once, symbolically (SX, common
subexpressions shared between the directions), evaluated for all intervals side by side
on threads and scattered into the sparse matrices (:func:`_scatter`: each place sums its
entries, in their order). The rest of the NLP (metric values of the first and last
nodes, ties, aggregates) is small and keeps CasADi's own derivatives. The result is the
same matrix to rounding (tested against CasADi's), 2.5-4x faster to evaluate; compiled
(once its kernels are in the cache, :mod:`~halfcar_opt.numerics.compiled`) another
3.5-4.8x.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from halfcar_opt.nlp.block import ExactCall, ShootingBlock
from halfcar_opt.numerics.compiled import MAX_SOURCE, USED, cache_dir, code_size, compiled

#: What each of :func:`_local`'s functions is, for the kernel cache's key (the code of
#: a derivative is CasADi's, generated deterministically from the interval function).
TAGS = ("jacobian wrt [wk; wn] of vertcat(outputs)", "triu hessian wrt [wk; wn] of lam'out")


def _local(fun: ca.Function, cache: dict) -> tuple[ca.Function, ca.Function]:
    """An interval function's Jacobian ``(ins) -> (out, d out / d[wk; wn])`` and its
    Hessian ``(ins, lam) -> triu(d^2 lam'out / d[wk; wn]^2)`` (the upper triangle of
    the two nodes' block), built once per interval function."""
    key = ("derivatives", fun.name(), id(fun))
    if key not in cache:
        ins = [ca.SX.sym(fun.name_in(i), fun.sparsity_in(i)) for i in range(fun.n_in())]
        out = ca.vertcat(*fun(*ins)) if fun.n_out() > 1 else fun(*ins)
        w = ca.vertcat(ins[0], ins[1])  # the interval's two nodes
        lam = ca.SX.sym("lam", out.numel())
        hess = ca.triu(ca.hessian(ca.dot(lam, out), w)[0])
        cache[key] = (ca.Function(f"{fun.name()}_jac", ins, [out, ca.jacobian(out, w)]),
                      ca.Function(f"{fun.name()}_hess", [*ins, lam], [hess]))
    return cache[key]


def compilable_steps(block: ShootingBlock, most: int = 10) -> int:
    """The most RK4 steps per shooting interval, up to ``most``, whose largest interval
    kernel (the Jacobian or the Hessian of the intervals with rows) stays within
    :data:`~halfcar_opt.numerics.compiled.MAX_SOURCE` of C, so that the NLP's
    derivatives compile.

    The code grows about linearly with the steps (each step's nonzeros depend on both
    nodes once past the first): it is measured at 1 and 2 steps, extrapolated, and the
    count so found measured too (one step fewer while over). The answer depends on the
    model and the metrics alone, never on the machine or the cache, so a study solves
    the same NLP everywhere. Measuring generates the code (0.4 s a count for the real
    car, three counts per interval function): the answer is kept in this process and in
    the kernel cache (:func:`_remembered`), under a hash of everything it depends on.
    """
    if not block.timed:
        return most
    cache = block.model.cache

    sizes: dict[int, int] = {}

    def size(m: int) -> int:  # the largest kernel: the Jacobian or Hessian with rows
        if m not in sizes:
            sizes[m] = max(map(code_size, _local(block.interval_for(m)[0], cache)))
        return sizes[m]

    # one answer per interval function (a refined grid's study has new models of the same
    # functions; hashing the function is ~1 ms, measuring 0.3-1 s): the code CasADi
    # generates for its derivatives follows from it, CasADi's version and the limit
    body = block.interval_for(1)[0].serialize()
    key = hashlib.sha256("\n".join([ca.__version__, str(most), str(MAX_SOURCE), *TAGS, body]
                                   ).encode()).hexdigest()[:20]
    if key not in _STEPS:
        m = _remembered(key, most)
        if m is None:
            one, two = size(1), size(2)
            m = int(np.clip(1 + (MAX_SOURCE - one) // max(two - one, 1), 1, most))
            while m > 1 and size(m) > MAX_SOURCE:
                m -= 1
            _remember(key, m)
        _STEPS[key] = m
    return _STEPS[key]


#: :func:`compilable_steps`' answers in this process, by the hash of what they depend on.
_STEPS: dict[str, int] = {}


def _memo(key: str) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / f"steps-{key}.txt"


def _remembered(key: str, most: int) -> int | None:
    """A :func:`compilable_steps` answer from the kernel cache (``None``: not there,
    unreadable, or not a count it can be)."""
    path = _memo(key)
    try:
        m = int(path.read_text()) if path is not None else None
    except (OSError, ValueError):
        return None
    return m if m is not None and 1 <= m <= most else None


def _remember(key: str, m: int) -> None:
    """Keep a :func:`compilable_steps` answer in the kernel cache (through a temporary
    name and a rename, as its kernels; a cache that cannot be written is left alone)."""
    path = _memo(key)
    if path is None:
        return
    tmp: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=".steps-")
        tmp = Path(name)
        with os.fdopen(fd, "w") as f:
            f.write(f"{m}\n")
        os.replace(tmp, path)
    except OSError:
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()


def _scatter(values: ca.MX, local: ca.Sparsity, rows0: np.ndarray, cols0: np.ndarray,
             shape: tuple[int, int]) -> ca.MX:
    """Interval ``j``'s matrix (sparsity ``local``, its nonzeros in ``values`` side by
    side) placed with its first row at ``rows0[j]`` and first column at ``cols0[j]`` in a
    matrix of ``shape``; entries that land on one place are summed, in their order."""
    r, c = local.get_triplet()
    R = (rows0[:, None] + np.asarray(r)[None, :]).ravel()
    C = (cols0[:, None] + np.asarray(c)[None, :]).ravel()
    # the places in CasADi's compressed-column order, found by numpy (CasADi's triplet
    # constructor, the 0/1 assembly matrix and its product took 2.3 s of the ride
    # study's 6.6 s NLP build); a place's entries are gathered and added in their order,
    # as the 0/1 product adds them, so the sums are the same bits
    n, (nr, nc) = len(R), shape
    places, where = np.unique(C.astype(np.int64) * nr + R, return_inverse=True)
    where = where.ravel()
    colind = np.searchsorted(places // nr, np.arange(nc + 1))
    sp = ca.Sparsity(nr, nc, colind.tolist(), (places % nr).tolist())
    order = np.argsort(where, kind="stable")  # the entries place by place, in their order
    counts = np.bincount(where, minlength=len(places))
    first = np.cumsum(counts) - counts
    padded = ca.vertcat(values, ca.MX.zeros(1))  # entry n: a zero for a place with fewer
    nz = None
    for k in range(int(counts.max(initial=0))):
        idx = np.where(counts > k, order[np.minimum(first + k, n - 1)], n)
        term = padded[idx.tolist()]
        nz = term if nz is None else nz + term
    return ca.MX(sp, nz if nz is not None else ca.MX(0, 1))


def interval_parts(block: ShootingBlock, W: ca.MX, col0: int, n_x: int, lam: ca.MX | None,
                   threads: int, data: tuple | None = None
                   ) -> tuple[ca.MX, ca.MX, ca.MX | None, bool]:
    """The rows of ``block``'s intervals (as :meth:`ShootingBlock.rows` stacks them),
    their Jacobian (rows x ``n_x``, the block's nodes from column ``col0``), the upper
    triangle of ``sum lam_i d^2 row_i / dx^2`` (``n_x`` square; each interval's block
    sits on the diagonal, at its own nodes), ``lam`` the multipliers of those rows, and
    whether the derivatives run compiled (:mod:`~halfcar_opt.numerics.compiled`).
    ``lam`` ``None``: no Hessian (``None`` in its place). ``data`` (``(U, H, v)``,
    default the block's own) may be expressions."""
    nw = block.nw
    data = block.data() if data is None else data
    rows, jacs, hessians, fast_all, at = [], [], [], True, 0
    for fun, idx in zip(block.interval_functions, (block.full, block.bare), strict=True):
        if not len(idx):
            continue
        plain = _local(fun, block.model.cache)
        jac, hess = fast = tuple(compiled(f, fun, tag) for f, tag in zip(plain, TAGS,
                                                                          strict=True))
        fast_all &= all(f is not g for f, g in zip(fast, plain, strict=True))
        ng = fun.size1_out(0) + (fun.size1_out(1) if fun.n_out() > 1 else 0)
        g, J = block.mapped(jac, idx, W, threads, data)
        first_row = at + ng * np.arange(len(idx))
        first_col = col0 + nw * np.asarray(idx)
        rows.append(ca.vec(g))
        jacs.append(_scatter(_nonzeros(J), jac.sparsity_out(1), first_row, first_col,
                             (block.n_int, n_x)))
        if lam is not None:
            L = ca.reshape(lam[at:at + ng * len(idx)], ng, len(idx))
            (Hm,) = block.mapped(hess, idx, W, threads, data, L)
            hessians.append(_scatter(_nonzeros(Hm), hess.sparsity_out(0), first_col,
                                     first_col, (n_x, n_x)))
        at += ng * len(idx)
    return (ca.vertcat(*rows) if rows else ca.MX(0, 1), sum(jacs, ca.MX(block.n_int, n_x)),
            None if lam is None else sum(hessians, ca.MX(n_x, n_x)), fast_all)


def _nonzeros(M: ca.MX) -> ca.MX:
    """The nonzeros of a mapped matrix, interval after interval (column-major)."""
    return M.nz[:]


def _assembled(blocks: list[ShootingBlock], ex: dict, threads: int, lam_g: ca.MX,
               rest: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX, list[bool]]:
    """``g``, ``dg/dx``, the intervals' part of the Lagrangian Hessian (upper triangle),
    ``rest`` plus the Lagrangian ``lam_g'g`` of the other rows, and per block whether its
    intervals' derivatives run compiled."""
    x = ex["x"]
    n_x = x.numel()
    rows, jacs, hess, fast, at = [], [], ca.MX(n_x, n_x), [], 0
    starts = np.cumsum([0] + [b.n_var for b in blocks])  # each block's first variable
    for s, piece in ex["pieces"]:
        n = piece.numel()
        if s is not None:  # block s's interval rows
            gi, Ji, Hi, ok = interval_parts(blocks[s], ex["nodes"][s], int(starts[s]), n_x,
                                            lam_g[at:at + n], threads)
            rows.append(gi)
            jacs.append(Ji)
            hess += Hi
            fast.append(ok)
        else:
            rows.append(piece)
            jacs.append(ca.jacobian(piece, x))
            rest += ca.dot(lam_g[at:at + n], piece)
        at += n
    return ca.vertcat(*rows), ca.vertcat(*jacs), hess, rest, fast


def rest_hessian(rest: ca.MX, x: ca.MX, calls: list[ExactCall]) -> ca.MX:
    """``d^2 rest / dx^2``; through each call of exact stationary statistics by the chain
    rule, with the kernels' Hessian in the design.

    With ``u`` the calls' mean integrands (``u_i = m_i(d_i(x))``, ``d_i`` affine):
    ``H = R_xx + R_xu U + U' R_ux + U' R_uu U + sum_i D_i' M_i(mu_i) D_i``, ``R`` the
    derivatives of ``rest`` with ``u`` held as symbols, ``U = du/dx`` (the kernels'
    Jacobian), ``D_i = dd_i/dx``, ``mu_i = dR/du_i`` and ``M_i(mu) = d^2 (mu'm_i) / dd^2``
    the kernels' Hessian: no derivative of second order goes through the frequency rule.
    """
    if not calls:
        return ca.hessian(rest, x)[0]
    Ds = [ca.jacobian(c.d, x) for c in calls]
    if any(ca.depends_on(D, x) for D in Ds):
        # the kernels' Jacobian has no derivatives of its own: the chain rule needs it
        raise ValueError("the design of exact statistics must be affine in the NLP's "
                         "variables")
    us = [ca.MX.sym(f"u{i}", c.mean.sparsity()) for i, c in enumerate(calls)]
    means = [c.mean for c in calls]
    R = ca.graph_substitute([rest], means, us)[0]
    u = ca.vertcat(*us)
    U = ca.vertcat(*(c.kernels.jacobian(c.d, c.r, c.v) @ D
                     for c, D in zip(calls, Ds, strict=True)))
    Rx = ca.gradient(R, x)
    Rxu = ca.jacobian(Rx, u) @ U
    H = (ca.jacobian(Rx, x) + Rxu + Rxu.T + U.T @ ca.hessian(R, u)[0] @ U)
    for c, D, ui in zip(calls, Ds, us, strict=True):
        H += D.T @ c.kernels.hessian(c.d, c.r, c.v, ca.gradient(R, ui)) @ D
    return ca.graph_substitute([H], us, means)[0]


def derivative_functions(blocks: list[ShootingBlock], ex: dict, threads: int
                         ) -> dict[str, ca.Function]:
    """IPOPT's ``jac_g`` ``(x, p) -> (g, dg/dx)`` and ``hess_lag`` ``(x, p, lam_f,
    lam_g) -> triu(d^2 (lam_f f + lam_g'g) / dx^2)`` of the NLP's expressions ``ex``
    (:meth:`~halfcar_opt.nlp.problem.DesignProblem.expressions`: its row ``pieces`` in
    the order of ``g``, each ``(s, rows)`` with ``s`` the block whose interval rows they
    are, else ``None``, and the blocks' node matrices ``nodes``)."""
    x, p, f, g = ex["x"], ex["p"], ex["f"], ex["g"]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    rows, jac, hess, rest, fast = _assembled(blocks, ex, threads, lam_g, lam_f * f)
    hess += ca.triu(rest_hessian(rest, x, ex["exact"]))  # everything but the intervals
    if fast:
        USED["nlp_compiled" if all(fast) else "nlp_interpreted"] += 1
    return {"jac_g": ca.Function("nlp_jac_g", [x, p], [rows, jac], ["x", "p"],
                                 ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])}
