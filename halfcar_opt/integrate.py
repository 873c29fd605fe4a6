"""Fixed-step RK4 on a kink-aligned grid, for simulation and for multiple shooting.

One RK4 step function integrates the states *and* the running-metric quadratures, so
the simulator and the optimiser share one discretisation: a design's metrics from the
forward simulation equal the NLP's to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .metrics import RUNNING, design_metrics, running_integrands, sample_signals
from .road import RoadInput
from .vehicle import NU, HalfCarModel

NQ = len(RUNNING)


@dataclass(frozen=True)
class Grid:
    """Time grid and the inputs each RK4 step sees.

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Node times (s), containing every kink of the inputs.
    U : ndarray, shape (3*NU, N)
        Per interval, the inputs at its start, midpoint and end, each evaluated on the
        interval's own smooth piece (one-sided limits at the ends).
    """

    t: np.ndarray
    U: np.ndarray

    @property
    def h(self) -> np.ndarray:
        """Step lengths (s), shape (N,)."""
        return np.diff(self.t)

    @property
    def N(self) -> int:
        """Number of intervals."""
        return len(self.t) - 1

    @property
    def u_start(self) -> np.ndarray:
        """Inputs at each interval's start (right-hand limits), shape (NU, N)."""
        return self.U[:NU]

    @property
    def u_end(self) -> np.ndarray:
        """Inputs at each interval's end (left-hand limits), shape (NU, N)."""
        return self.U[2 * NU:]


def grid_times(T: float, dt: float, kinks: np.ndarray) -> np.ndarray:
    """Uniform nodes of step about ``dt`` on ``[0, T]`` with every kink inserted.

    A uniform node closer than ``dt/3`` to a kink is moved onto it, so no step is
    shorter than ``dt/3`` unless two kinks are that close themselves.
    """
    n = max(1, round(T / dt))
    t = np.linspace(0.0, T, n + 1)
    step = T / n
    keep = np.ones_like(t, dtype=bool)
    for k in kinks:
        near = np.abs(t - k) < step / 3
        near[[0, -1]] = False  # the window's ends stay
        keep &= ~near
    return np.unique(np.concatenate([t[keep], kinks]))


def make_grid(road: RoadInput, T: float, dt: float) -> Grid:
    """Build the kink-aligned grid and its stage inputs for a scenario."""
    t = grid_times(T, dt, road.kinks(T))
    t0, t1 = t[:-1], t[1:]
    tm = (t0 + t1) / 2
    U = np.vstack([road.evaluate(t0, tm), road.evaluate(tm, tm), road.evaluate(t1, tm)])
    return Grid(t, U)


def rk4_step(model: HalfCarModel) -> ca.Function:
    """One RK4 step of the states and the running quadratures.

    Returns
    -------
    casadi.Function
        ``(x, p, u, h) -> (xf, dq)``: ``u`` stacks the inputs at the step's start,
        midpoint and end (``3*NU``), ``h`` is the step (s), ``dq`` the quadrature
        increments of :data:`halfcar_opt.metrics.RUNNING`.
    """
    x = ca.SX.sym("x", model.nx)
    p = ca.SX.sym("p", 4)
    u = ca.SX.sym("u", 3 * NU)
    h = ca.SX.sym("h")
    c = running_integrands(model)

    def rhs(xx: ca.SX, uu: ca.SX) -> tuple[ca.SX, ca.SX]:
        return model.ode(xx, p, uu), c(model.outputs(xx, p, uu))

    u0, um, u1 = u[:NU], u[NU:2 * NU], u[2 * NU:]
    k1, c1 = rhs(x, u0)
    k2, c2 = rhs(x + h / 2 * k1, um)
    k3, c3 = rhs(x + h / 2 * k2, um)
    k4, c4 = rhs(x + h * k3, u1)
    xf = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    dq = h / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
    return ca.Function("rk4", [x, p, u, h], [xf, dq], ["x", "p", "u", "h"], ["xf", "dq"])


@dataclass(frozen=True)
class Trajectory:
    """A simulated run on a :class:`Grid`.

    Attributes
    ----------
    t : ndarray (N+1,)
        Node times (s).
    x : ndarray (nx, N+1)
        States at the nodes.
    q : ndarray (NQ,)
        Running quadratures over the window.
    y_start, y_end : ndarray (NY, N)
        Outputs at each interval's start (right limits) and end (left limits).
    s_samples : ndarray (6, 2N)
        Peak/floor signals at both one-sided limits of the nodes.
    design_values : ndarray (4,)
        Design metrics of the simulated design.
    """

    t: np.ndarray
    x: np.ndarray
    q: np.ndarray
    y_start: np.ndarray
    y_end: np.ndarray
    s_samples: np.ndarray
    design_values: np.ndarray

    @property
    def y_nodes(self) -> np.ndarray:
        """Outputs at every node, right limits except at the last (NY, N+1)."""
        return np.hstack([self.y_start, self.y_end[:, -1:]])


class Simulator:
    """Forward RK4 simulation of one model on one grid, built once and reused.

    The whole roll-out is one ``mapaccum`` of :func:`rk4_step`; outputs and signals are
    ``map``-ped over the nodes. Only ``p`` changes between calls, so a grid search
    over designs pays the build once.
    """

    def __init__(self, model: HalfCarModel, grid: Grid) -> None:
        self.model, self.grid = model, grid
        nx, N = model.nx, grid.N
        step = rk4_step(model)
        xa = ca.SX.sym("xa", nx + NQ)
        p = ca.SX.sym("p", 4)
        u = ca.SX.sym("u", 3 * NU)
        h = ca.SX.sym("h")
        xf, dq = step(xa[:nx], p, u, h)
        aug = ca.Function("aug", [xa, p, u, h], [ca.vertcat(xf, xa[nx:] + dq)])
        self._roll = aug.mapaccum("rollout", N)
        yu = ca.SX.sym("u", NU)
        xs = ca.SX.sym("x", nx)
        y = model.outputs(xs, p, yu)
        self._out = ca.Function("ys", [xs, p, yu], [y, sample_signals(model)(y)]).map(N)
        self._design = design_metrics(model)
        self._U = ca.DM(grid.U)
        self._H = ca.DM(grid.h).T

    def run(self, p: np.ndarray, x0: np.ndarray | None = None) -> Trajectory:
        """Simulate design ``p = [Kf, Kr, Cf, Cr]`` (per corner, SI) from ``x0`` (default rest).

        Returns
        -------
        Trajectory
        """
        nx = self.model.nx
        p = ca.DM(np.asarray(p, dtype=float))
        x0 = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float)
        xa = np.array(self._roll(np.concatenate([x0, np.zeros(NQ)]), p, self._U, self._H))
        x = np.hstack([x0[:, None], xa[:nx]])
        ys, ss = self._out(x[:, :-1], p, self.grid.u_start)
        ye, se = self._out(x[:, 1:], p, self.grid.u_end)
        return Trajectory(
            t=self.grid.t, x=x, q=xa[nx:, -1].copy(), y_start=np.array(ys), y_end=np.array(ye),
            s_samples=np.hstack([np.array(ss), np.array(se)]),
            design_values=np.array(self._design(p)).ravel())
