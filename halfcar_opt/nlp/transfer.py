"""A solution's multipliers carried onto the same design problem on other grids.

A refinement solves the problem again on a finer step (or a narrower smoothing width),
from the coarse optimum. From the design alone IPOPT starts its barrier afresh: the load
cases' refined solve took 11 iterations. The coarse solution's multipliers are a good
start on the new grid too, because each is the discretisation of something that does not
depend on the grid:

- a shooting gap's multiplier is the costate at the interval's end node (the
  derivative of the Lagrangian with respect to the state there), a function of time:
  it is interpolated at the new nodes' times;
- a path row's multiplier (a peak's epigraph row, a floor) is an impulse at the sample
  where the limit is active: it is moved, whole, to the new grid's nearest sample of the
  same signal, sign and kind of sample (a step's start, its end, an interior point);
- a metric's value, a design tie, an aggregate, a worst-case row: the same row, the same
  multiplier;
- the bounds: those at the first node (the rest state, the design box) and at the last
  (the quadratures' floor) are kept; the other nodes have none that can be active.

Rows and variables are scaled per block (by its reference run, which differs a little
from grid to grid), so the multipliers are carried in the rows' own units. A start built
this way took 4 iterations where the design alone took 11 (the load cases), to the same
optimum.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from halfcar_opt.nlp.screening import interval_starts
from halfcar_opt.numerics.integrate import INTERIOR

if TYPE_CHECKING:
    from halfcar_opt.nlp.block import ShootingBlock
    from halfcar_opt.nlp.problem import DesignProblem
    from halfcar_opt.nlp.solution import Solution

#: The kinds of sample a path row is taken at, within its RK4 step.
START, END, MID = 0, 1, 2


def path_rows(b: ShootingBlock) -> tuple[list[tuple], np.ndarray, np.ndarray]:
    """What each path row of one of ``b``'s intervals with rows constrains, in the order
    of its interval function: ``keys`` (per row: metric, sign, signal, kind of sample),
    ``at`` (per row: the RK4 step within the interval and the point within it, as a
    fraction of the step) and ``scale`` (per row: the reference value that divides it).

    Peaks are epigraph rows ``(S - s) / S_ref >= 0`` (sign 0) and ``(S + s) / S_ref
    >= 0`` (sign 1) on every sample (a continuous signal without the steps' starts,
    which are the ends before them); floors (sign 2) are ``s / F_ref`` on every sample.
    """
    M = b.steps
    every = ([(j, 0.0, START) for j in range(M)] + [(j, 1.0, END) for j in range(M)]
             + [(j, c, MID) for j in range(M) for c in INTERIOR])
    keys, at, scale = [], [], []
    signs = [(name, (0, 1), b.s_ref[i], name in b.ms.continuous)
             for i, name in enumerate(b.peaks)]
    signs += [(name, (2,), b.f_ref[name], False) for name in b.floors]
    for name, sgn, ref, continuous in signs:
        rows = b.ms.signal_rows[name]
        for j, c, kind in (every[M:] if continuous else every):
            for sign in sgn:
                for r in range(rows.stop - rows.start):
                    keys.append((name, sign, r, kind))
                    at.append((j, c))
                    scale.append(ref)
    if len(keys) != b.ng_int - b.nw:
        raise AssertionError(f"{b.name}: {len(keys)} path rows described, the interval "
                             f"function has {b.ng_int - b.nw}")
    return keys, np.array(at, dtype=float).reshape(-1, 2), np.array(scale, dtype=float)


def _times(b: ShootingBlock, at: np.ndarray) -> np.ndarray:
    """``(K, rows)``: the time (s) of each path row of each interval (a padded step,
    after the grid's end, has length 0 and the end's time)."""
    g = b.grid
    i = b.k0 + b.steps * np.arange(b.K)[:, None] + at[None, :, 0].astype(int)
    h = np.where(i < g.N, g.h[np.minimum(i, g.N - 1)], 0.0)
    return g.t[np.minimum(i, g.N)] + at[None, :, 1] * h


def interval_multipliers(old: ShootingBlock, new: ShootingBlock, lam: np.ndarray
                         ) -> np.ndarray:
    """The multipliers ``lam`` of ``old``'s interval rows carried onto ``new``'s (the
    same block on another grid): the gaps' interpolated in time, the path rows' moved
    to the nearest sample of their kind."""
    out = np.zeros(new.n_int)
    if not new.timed or not old.timed:
        return out
    so, nw = interval_starts(old.rows_at, old.nw, old.ng_int), old.nw
    sn = interval_starts(new.rows_at, new.nw, new.ng_int)
    gaps = lam[so[:, None] + np.arange(nw)] / old.w_scale  # (K_old, nw) in the rows' units
    t_old, t_new = old.grid.t[old.nodes[1:]], new.grid.t[new.nodes[1:]]  # the end nodes
    mine = np.column_stack([np.interp(t_new, t_old, gaps[:, i]) for i in range(nw)])
    out[(sn[:, None] + np.arange(nw)).ravel()] = (mine * new.w_scale).ravel()
    if new.ng_int == nw or not len(old.full) or not len(new.full):
        return out
    k_old, at_old, sc_old = path_rows(old)
    k_new, at_new, sc_new = path_rows(new)
    t_o, t_n = _times(old, at_old)[old.full], _times(new, at_new)[new.full]
    lam_o = lam[so[old.full][:, None] + nw + np.arange(len(k_old))] / sc_old
    rows_n = sn[new.full][:, None] + nw + np.arange(len(k_new))
    old_cols = _columns(k_old)
    for key, cn in _columns(k_new).items():
        co = old_cols.get(key)
        if co is None:
            continue
        tn, rn = t_n[:, cn].ravel(), rows_n[:, cn].ravel()
        order = np.argsort(tn, kind="stable")
        tn, rn = tn[order], rn[order]
        to, lo = t_o[:, co].ravel(), lam_o[:, co].ravel()
        if len(tn) == 1:
            near = np.zeros(len(to), dtype=int)
        else:
            i = np.clip(np.searchsorted(tn, to), 1, len(tn) - 1)
            near = np.where(np.abs(tn[i - 1] - to) <= np.abs(tn[i] - to), i - 1, i)
        np.add.at(out, rn[near], lo * sc_new[cn[0]])  # an impulse keeps its size
    return out


def _columns(keys: list[tuple]) -> dict[tuple, np.ndarray]:
    """The path rows of each key (:func:`path_rows`), in their order."""
    out: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        out.setdefault(k, []).append(i)
    return {k: np.array(v) for k, v in out.items()}


def multipliers(new: DesignProblem, old: DesignProblem, sol: Solution
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(lam_g, lam_x)``: the multipliers of ``sol`` (a solution of ``old``) carried
    onto ``new``, the same blocks and metrics on other grids, for a warm start."""
    blocks, mine = {b.name: b for b in old.blocks}, {b.name: b for b in new.blocks}
    lam_g = np.zeros(new.n_con)
    for grp in new.rows.groups:
        try:
            src = sol.lam_g[old.rows.find(grp.kind, grp.block, grp.metric).rows]
        except KeyError:  # a row the old problem did not have: no multiplier yet
            continue
        if grp.kind == "interval":
            lam_g[grp.rows] = interval_multipliers(blocks[grp.block], mine[grp.block], src)
        elif len(src) == grp.rows.stop - grp.rows.start:
            lam_g[grp.rows] = src
    lam_x = np.zeros(new.n_var)
    o0 = n0 = 0
    for b in new.blocks:
        o = blocks[b.name]
        nodes = sol.lam_x[o0:o0 + o.n_var].reshape(o.K + 1, o.nw) / o.w_scale
        kept = np.zeros((b.K + 1, b.nw))
        kept[0], kept[-1] = nodes[0], nodes[-1]  # the only nodes with bounds that bind
        lam_x[n0:n0 + b.n_var] = (kept * b.w_scale).ravel()
        o0, n0 = o0 + o.n_var, n0 + b.n_var
    lam_x[n0:] = sol.lam_x[o0:]  # the worst case's epigraph variable, if any
    return lam_g, lam_x
