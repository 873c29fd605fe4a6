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
