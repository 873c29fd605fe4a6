"""IPOPT's progress while it solves: one line per iteration (objective, infeasibility,
time), handed to a writer the command line owns (:mod:`halfcar_opt.output.terminal`)."""

from __future__ import annotations

import time
from collections.abc import Callable

import casadi as ca
import numpy as np


class SolveProgress(ca.Callback):
    """An IPOPT iteration callback that reports each iteration to ``write``.

    Parameters
    ----------
    nx, ng : int
        Sizes of the NLP's variables and rows.
    write : callable
        Takes one line (no newline); the caller decides where and how it shows.
    """

    #: Report nothing: set in a sweep's worker forked from the command, whose solvers
    #: would otherwise write to the command's terminal line.
    silent = False

    def __init__(self, nx: int, ng: int, write: Callable[[str], None]) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.write = nx, ng, write
        self.lbg, self.ubg = np.zeros(ng), np.zeros(ng)
        self.k, self.t0 = 0, time.perf_counter()
        self.construct("solve_progress", {})

    def start(self, lbg: np.ndarray, ubg: np.ndarray) -> None:
        """A new solve with these row bounds (the infeasibility is measured against them)."""
        self.lbg, self.ubg = np.asarray(lbg), np.asarray(ubg)
        self.k, self.t0 = 0, time.perf_counter()

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        if SolveProgress.silent:
            return [0]
        g = np.array(arg[ca.nlpsol_out().index("g")]).ravel()
        f = float(arg[ca.nlpsol_out().index("f")])
        inf = float(max(np.max(self.lbg - g, initial=0.0), np.max(g - self.ubg, initial=0.0)))
        self.write(f"IPOPT iteration {self.k}: J {f:.6g}, infeasibility {inf:.1e}, "
                   f"{time.perf_counter() - self.t0:.1f} s")
        self.k += 1
        return [0]
