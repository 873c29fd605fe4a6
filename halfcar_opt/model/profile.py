"""The road profile's interface: a piecewise-smooth ``h(s)`` evaluated on named pieces.

A profile ``h(s)`` (m, over distance ``s`` in m from where the front wheel meets it) is
smooth between its *breaks*, where its slope (or curvature) jumps. A fixed-step
integrator must (i) put grid points on the instants a wheel passes a break and (ii)
evaluate each step on the smooth piece it lies on, i.e. take one-sided limits at the
step's ends, or RK4 falls to first order (docs/model.md, "Road input"). So every profile
evaluates ``h`` and ``h'`` *on a named piece*, extended to the piece's closed ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Profile:
    """A piecewise-smooth road profile.

    Attributes
    ----------
    breaks : ndarray
        Increasing distances (m) where the profile is not smooth. Piece ``i`` is
        ``[breaks[i-1], breaks[i]]``; piece 0 lies before the first break.
    """

    breaks: np.ndarray

    def piece(self, s: np.ndarray) -> np.ndarray:
        """Index of the piece that contains each ``s`` (a break belongs to the right)."""
        return np.searchsorted(self.breaks, s, side="right")

    def eval_on(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height (m) and slope (-) of the given pieces' formulas at ``s``."""
        raise NotImplementedError

    def window(self, s: np.ndarray, a: float, lo_p: np.ndarray, hi_p: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray] | None:
        """A footprint ``2a``'s mean and slope at ``s`` in closed form (the window's ends
        on the pieces ``lo_p``, ``hi_p``), or ``None``: the footprint's rule then."""
        return None

    def __call__(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height and slope at ``s``, right-hand limits at the breaks."""
        s = np.asarray(s, dtype=float)
        return self.eval_on(s, self.piece(s))
