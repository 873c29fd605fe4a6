"""The outcome of one IPOPT solve, as plain data (design, metrics, active set, history,
the last iterate and its multipliers)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Solution:
    """Outcome of one IPOPT solve.

    Attributes
    ----------
    success : bool
        IPOPT converged to a (locally) optimal point.
    status : str
        IPOPT's return status (``Solve_Succeeded``, ``Infeasible_Problem_Detected``...).
    message : str
        One line for people.
    iterations : int
        IPOPT iterations, of every solve (a screening round's repeat included).
    build_s, solve_s : float
        Wall time to build the NLP and solver (s; 0 when a build was reused) and to solve.
    design : dict
        ``{Kf, Kr, Cf, Cr}`` of the returned (last) iterate, per corner.
    J : float
        Objective value.
    metrics : dict
        The metrics in use, as the NLP computes them at the returned iterate: the
        aggregate over the scenarios (one scenario: the metrics themselves).
    active : list of str
        Design bounds and metric limits that hold with equality.
    history : dict
        Per iteration: ``obj``, ``inf_pr``, ``inf_du``.
    intervals_with_rows : int
        Shooting intervals that carried peak and floor rows.
    screen_rounds : int
        Rebuilds with more rows after a peak was found outside them.
    w, lam_g, lam_x : ndarray
        Last iterate and its multipliers (kept on failure too; used for warm starts).
    """

    success: bool
    status: str
    message: str
    iterations: int
    build_s: float
    solve_s: float
    design: dict[str, float]
    J: float
    metrics: dict[str, float]
    active: list[str]
    history: dict[str, list[float]] = field(repr=False)
    w: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    intervals_with_rows: int = 0
    screen_rounds: int = 0
    scenario_metrics: list[dict[str, float]] = field(default_factory=list, repr=False)
    scenario_limits: list[dict[str, tuple[float | None, float | None]]] = field(
        default_factory=list, repr=False)
    #: The bounds of the solve: ``lbx, ubx, lbg, ubg``, and the rows ``g`` at the returned
    #: iterate (for the sensitivities' active set).
    bounds: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def stats(self) -> dict[str, Any]:
        """Solver statistics for result files."""
        return {"success": self.success, "status": self.status, "message": self.message,
                "iterations": self.iterations, "build_s": self.build_s,
                "solve_s": self.solve_s, "intervals_with_peak_rows": self.intervals_with_rows,
                "screen_rounds": self.screen_rounds}


