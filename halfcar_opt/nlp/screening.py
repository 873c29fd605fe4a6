"""Where a run's peaks and floors lie, per shooting interval: what decides which
intervals of a block carry the peak and floor rows
(:meth:`~halfcar_opt.nlp.block.ShootingBlock.screen`) and which a solution's run shows
to be missing (:meth:`~halfcar_opt.nlp.block.ShootingBlock.missed`)."""

from __future__ import annotations

import numpy as np

from halfcar_opt.numerics.integrate import INTERIOR, Trajectory


def interval_values(traj: Trajectory, rows: slice, peak: bool, k0: int, K: int,
                    steps: int) -> np.ndarray:
    """Per shooting interval (``K`` of ``steps`` RK4 steps each from step ``k0``): the
    peak ``max |s|`` (``peak``) or the smallest value ``min s`` (a floor) of the signals
    ``rows`` of ``traj.s_samples`` over all the samples of its steps (start, end and
    interior samples); the last interval's padding repeats the last step."""
    sig = traj.s_samples[rows]
    N = (sig.shape[1]) // (2 + len(INTERIOR))
    start, end = sig[:, :N], sig[:, N:2 * N]
    mid = sig[:, 2 * N:].reshape(-1, N, len(INTERIOR))
    if peak:
        per_step = np.maximum(np.abs(start).max(0), np.abs(end).max(0))
        per_step = np.maximum(per_step, np.abs(mid).max(axis=(0, 2)))
    else:
        per_step = np.minimum(np.minimum(start.min(0), end.min(0)), mid.min(axis=(0, 2)))
    tail = per_step[k0:]
    pad = K * steps - len(tail)
    tail = np.concatenate([tail, np.full(pad, tail[-1])]).reshape(K, steps)
    return tail.max(1) if peak else tail.min(1)


def interval_starts(at: np.ndarray, nw: int, ng: int) -> np.ndarray:
    """The first row of each interval among a block's interval rows, as
    :meth:`~halfcar_opt.nlp.block.ShootingBlock.rows` stacks them: the intervals with
    rows (``at``) first, ``ng`` rows each, then the others, ``nw`` gap rows each."""
    at = np.asarray(at, bool)
    full, bare = np.flatnonzero(at), np.flatnonzero(~at)
    s = np.empty(len(at), dtype=int)
    s[full] = np.arange(len(full)) * ng
    s[bare] = len(full) * ng + np.arange(len(bare)) * nw
    return s


def carried_rows(old_at: np.ndarray, new_at: np.ndarray, nw: int, ng: int) -> np.ndarray:
    """Where each interval row of a block with rows on the intervals ``new_at`` was in
    the same block with rows on ``old_at``: an index into the old block's interval rows,
    ``-1`` for a path row the old block did not have.

    A block stacks its interval rows as :meth:`~halfcar_opt.nlp.block.ShootingBlock.rows`
    does: the intervals with rows first, ``ng`` rows each (``nw`` gaps, then the path
    rows), then the others, ``nw`` gap rows each.
    """
    old_at, new_at = np.asarray(old_at, bool), np.asarray(new_at, bool)
    so, sn = interval_starts(old_at, nw, ng), interval_starts(new_at, nw, ng)
    out = np.full(ng * int(new_at.sum()) + nw * int((~new_at).sum()), -1)
    gaps = np.arange(nw)
    out[(sn[:, None] + gaps).ravel()] = (so[:, None] + gaps).ravel()  # every interval's
    both = np.flatnonzero(new_at & old_at)
    path = np.arange(nw, ng)
    out[(sn[both, None] + path).ravel()] = (so[both, None] + path).ravel()
    return out
