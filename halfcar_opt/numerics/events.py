"""The exact simulator of a car with non-linear parts: every switch located on a node.

A part switches where its switching function ``sigma`` (:attr:`~halfcar_opt.model.
vehicle.HalfCarModel.switches`: the tyre's load argument, the suspension speed, the
deflection beyond a stop's gap) changes sign. There the right-hand side has a kink, and
an RK4 step across it falls to low order, as across a kink of the road. So, as the grid
already does for the road's kinks, the simulator puts a node on every switch:

1. run on the grid, at width 0 (the parts' exact laws);
2. find each step where an active ``sigma`` changes sign between its samples on the
   step's cubic Hermite interpolant (both ends and the :data:`~halfcar_opt.numerics.
   integrate.INTERIOR` points), and locate the root of the quartic through those five
   samples (exact for the states' part, which is cubic; O(h^5) for the input's) by
   regula falsi;
3. re-grid: the base grid (the road's kinks) plus every root, and run again;

until the roots stop moving (:data:`ROOT_TOL`). Each step then lies on one smooth piece
of every part, so RK4 keeps its order (``tests/test_parts.py`` measures it). The
airborne time is the sum of the steps on which a tyre carries no load, exactly.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from halfcar_opt.model.metrics import metric_set
from halfcar_opt.model.road import RoadInput
from halfcar_opt.model.vehicle import NU, HalfCarModel
from halfcar_opt.numerics.calls import evaluate
from halfcar_opt.numerics.compiled import compiled
from halfcar_opt.numerics.integrate import INTERIOR, Grid, Simulator, Trajectory

#: Roots closer than this (s) to a node of the base grid are on it.
ROOT_TOL = 1e-10
#: Passes stop when no root moves by more than this fraction of the grid's step. A node
#: ``e`` off the true switch costs ``O(J e^2)`` in the states (``J`` the jump of the
#: right-hand side's slope), and each pass shrinks ``e`` by about ``(h/tau)^2`` (the
#: interpolant's end slope is taken on the wrong side of the switch for ``e``): from
#: ~1e-5 s to ~2e-7 s at 2 ms, where ``J e^2`` is below 1e-10 of the states.
MOVE_TOL = 1e-4
#: Passes of run-locate-regrid at most.
MAX_PASSES = 6
#: Illinois (regula falsi) iterations on a bracket, and the bracket width (fraction of
#: the step) where they stop.
ROOT_ITERATIONS = 40
THETA_TOL = 1e-13
#: Where a step's switching functions are sampled (fractions of the step): both ends and
#: the interior points.
THETA = np.array([0.0, *INTERIOR, 1.0])


def _hermite(theta: np.ndarray, h: np.ndarray, x0: np.ndarray, x1: np.ndarray,
             f0: np.ndarray, f1: np.ndarray) -> np.ndarray:
    """The step's cubic Hermite interpolant of the states at fractions ``theta``."""
    t2, t3 = theta**2, theta**3
    return ((2 * t3 - 3 * t2 + 1) * x0 + (t3 - 2 * t2 + theta) * h * f0
            + (3 * t2 - 2 * t3) * x1 + (t3 - t2) * h * f1)


def _lagrange(th: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """The Lagrange basis of ``nodes`` at the points ``th``, shape (len(th), len(nodes))."""
    out = np.ones((len(th), len(nodes)))
    for j, xj in enumerate(nodes):
        for m, xm in enumerate(nodes):
            if m != j:
                out[:, j] *= (th - xm) / (xj - xm)
    return out


class EventSimulator:
    """The exact forward simulation of a model with parts, on ``grid`` plus its switches.

    Parameters
    ----------
    model : HalfCarModel
        The model (its width is ignored: the exact laws are width 0).
    road : RoadInput
        The inputs (a root's input is evaluated on the road's own piece).
    grid : Grid
        The base grid (the road's kinks on nodes).
    """

    def __init__(self, model: HalfCarModel, road: RoadInput, grid: Grid) -> None:
        self.model, self.road, self.grid = model.with_width(0.0), road, grid
        self.rows = model.active_switches()
        self.names = [model.switch_names[i] for i in self.rows]
        self.base = Simulator(self.model, grid)
        nx = self.model.nx
        x, p, u = ca.SX.sym("x", nx), ca.SX.sym("p", self.model.n_par), ca.SX.sym("u", NU)
        sig = self.model.switches(x, p, u)[self.rows]
        # sigma is affine in x and u: its coefficients are functions of p alone
        self._affine = ca.Function("sigma_affine", [p], [
            ca.jacobian(sig, x), ca.jacobian(sig, u),
            ca.substitute(sig, ca.vertcat(x, u), ca.DM.zeros(nx + NU))])
        self._ode = compiled(self.model.ode)  # the Hermite slopes at every node
        self._odes: dict[int, ca.Function] = {}
        ms = metric_set(self.model)
        self._t_air = ms.quadrature.index("t_air") if "t_air" in ms.quadrature else None
        self._tyres = [i for i, n in enumerate(self.names) if n.startswith("tyre_")]

    def run(self, p: np.ndarray, x0: np.ndarray | None = None) -> Trajectory:
        """Simulate design ``p`` exactly: every switch on a node.

        Returns
        -------
        Trajectory
            On its own grid (``Trajectory.grid``), with the switching instants
            (``Trajectory.switches``) and the exact airborne time in its quadratures.
        """
        if not self.rows:
            return self.base.run(p, x0)
        P = self.model.params(p)
        Sx, Su, s0 = (np.array(a) for a in self._affine(P))
        sim, roots = self.base, None
        move = MOVE_TOL * float(np.median(self.grid.h))
        for _ in range(MAX_PASSES):
            tr = sim.run(p, x0)
            sig = self._samples(sim.grid, tr, P, Sx, Su, s0.ravel())
            found = self._locate(sim.grid, sig)
            t_new = np.sort(np.concatenate([r for r in found.values()]))
            if roots is not None and len(t_new) == len(roots) and (
                    not len(t_new) or np.max(np.abs(t_new - roots)) <= move):
                break
            roots = t_new
            sim = Simulator(self.model, self._regrid(self._merge(roots)))
        else:
            tr = sim.run(p, x0)
            sig = self._samples(sim.grid, tr, P, Sx, Su, s0.ravel())
        q = tr.q.copy()
        if self._t_air is not None:  # on the grid of the last run, from its samples
            q[self._t_air] = self._airborne(sim.grid, sig)
        return Trajectory(t=tr.t, x=tr.x, q=q, s_samples=tr.s_samples,
                          design_values=tr.design_values, grid=sim.grid, switches=found)

    def dense(self, tr: Trajectory, p: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`Simulator.dense` of a run on its own grid."""
        return self.base.dense(tr, p)

    # ---------------------------------------------------------------- the roots
    def _merge(self, roots: np.ndarray) -> np.ndarray:
        """The base grid's nodes with the roots that are not already on one."""
        t = self.grid.t
        i = np.clip(np.searchsorted(t, roots), 1, len(t) - 1)
        near = np.minimum(np.abs(roots - t[i - 1]), np.abs(roots - t[i])) <= ROOT_TOL
        return np.unique(np.concatenate([t, roots[~near]]))

    def _regrid(self, t: np.ndarray) -> Grid:
        """The grid on nodes ``t`` (the base grid's and the roots): the steps of the base
        grid keep their stage inputs, only the split ones are evaluated anew (on their
        base step's piece of the road)."""
        base = self.grid
        j = np.clip(np.searchsorted(base.t, t[:-1], side="right") - 1, 0, base.N - 1)
        whole = (t[:-1] == base.t[j]) & (t[1:] == base.t[j + 1])
        U, V = base.U[:, j].copy(), base.V[:, j].copy()
        split = np.flatnonzero(~whole)
        if len(split):
            t0, t1 = t[split], t[split + 1]
            tm = (t0 + t1) / 2
            U[:, split] = np.vstack([self.road.evaluate(t0, tm), self.road.evaluate(tm, tm),
                                     self.road.evaluate(t1, tm)])
            V[:, split] = np.vstack([self.road.evaluate(t0 + f * (t1 - t0), tm)
                                     for f in INTERIOR])
        return Grid(t, U, V)

    def _samples(self, g: Grid, tr: Trajectory, P: np.ndarray, Sx: np.ndarray,
                 Su: np.ndarray, s0: np.ndarray) -> np.ndarray:
        """``sigma`` at each step's ends and interior points (:data:`THETA`), shape
        (rows, N, 2 + m), from the step's cubic Hermite interpolant."""
        x0, x1 = tr.x[:, :-1], tr.x[:, 1:]
        if g.N not in self._odes:  # the base grid's size recurs in every run
            if len(self._odes) > 8:  # the re-grids' sizes vary with the design
                self._odes.clear()
            self._odes[g.N] = self._ode.map(g.N)
        ode = self._odes[g.N]
        (f0,) = evaluate(ode, x0, P, g.u_start)
        (f1,) = evaluate(ode, x1, P, g.u_end)
        m, N = len(INTERIOR), g.N
        X = _hermite(THETA[None, None, :], g.h[None, :, None], x0[..., None], x1[..., None],
                     f0[..., None], f1[..., None])  # (nx, N, 2 + m)
        V = g.V.reshape(m, NU, N).transpose(1, 2, 0)  # inputs at the interior points
        U = np.concatenate([g.u_start[..., None], V, g.u_end[..., None]], axis=2)
        return (np.einsum("rx,xnk->rnk", Sx, X) + np.einsum("ru,unk->rnk", Su, U)
                + s0[:, None, None])

    def _locate(self, g: Grid, sig: np.ndarray) -> dict[str, np.ndarray]:
        """Every sign change of an active ``sigma`` (its :meth:`_samples` ``sig``) inside
        a step, located on the step's interpolant: ``{switch name: times}``."""
        theta = THETA
        pos = sig > 0
        r, k, j = np.nonzero(pos[:, :, 1:] != pos[:, :, :-1])  # row, step, sub-bracket
        t0, h = g.t[k], g.h[k]
        # sigma on the step as the quartic through its five samples: exact for the states'
        # part (the interpolant is cubic), O(h^5) for the input's (smooth on the step),
        # and no road evaluations (a random road's under a footprint is costly)
        samples = sig[r, k, :]

        def sigma(th: np.ndarray) -> np.ndarray:
            return np.einsum("nk,nk->n", _lagrange(th, theta), samples)

        # Illinois: regula falsi that halves the stale end's value, superlinear on the
        # smooth bracket (the root of sigma on the step's interpolant)
        a, b = theta[j].copy(), theta[j + 1].copy()
        fa, fb = sig[r, k, j].copy(), sig[r, k, j + 1].copy()
        side = np.zeros(len(a))
        for _ in range(ROOT_ITERATIONS):
            if not len(a) or np.max(b - a) <= THETA_TOL:
                break
            c = np.clip((a * fb - b * fa) / np.where(fb != fa, fb - fa, 1.0), a, b)
            c = np.where((c <= a) | (c >= b) | (fb == fa), (a + b) / 2, c)
            fc = sigma(c)
            left = (fc > 0) == (fa > 0)  # the root lies in [c, b]
            a, fa, b, fb = (np.where(left, c, a), np.where(left, fc, fa),
                            np.where(left, b, c), np.where(left, fb, fc))
            # the end that stayed twice running has its value halved
            fb = np.where(left & (side == 1), fb / 2, fb)
            fa = np.where(~left & (side == -1), fa / 2, fa)
            side = np.where(left, 1, -1)
        t = t0 + (a + b) / 2 * h
        return {name: np.sort(t[r == i]) for i, name in enumerate(self.names)}

    def _airborne(self, g: Grid, sig: np.ndarray) -> float:
        """The airborne time (s), summed over the axles: the steps (each on one side of
        every switch) whose tyre load argument (in ``sig``) is negative at the midpoint."""
        mid = 1 + INTERIOR.index(0.5)
        return float(sum(g.h[sig[i, :, mid] < 0].sum() for i in self._tyres))
