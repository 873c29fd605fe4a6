"""Fixed-step RK4 on a kink-aligned grid, for simulation and for multiple shooting.

One RK4 step function integrates the states *and* the running-metric quadratures, so
the simulator and the optimiser share one discretisation: a design's metrics from the
forward simulation equal the NLP's to rounding. The comfort filters' states take their
exact solution within the step (:mod:`~halfcar_opt.numerics.filters`), the vehicle's RK4.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from halfcar_opt.model.metrics import design_metrics, metric_set, running_integrands, sample_signals
from halfcar_opt.model.road import RoadInput
from halfcar_opt.model.vehicle import NU, HalfCarModel
from halfcar_opt.numerics.calls import evaluate
from halfcar_opt.numerics.compiled import USED, compiled
from halfcar_opt.numerics.filters import FilterBlock, filter_blocks, quadratic

#: Interior points of every step (fractions of it) where the peak and floor signals are
#: sampled too, on the step's cubic Hermite interpolant of the states. Node samples
#: alone miss a peak between two nodes by about |s''| h^2 / 8; at quarter steps that
#: error is 16x smaller, and the interpolant itself is accurate to O(h^4).
INTERIOR: tuple[float, ...] = (0.25, 0.5, 0.75)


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
    V : ndarray, shape (len(INTERIOR)*NU, N)
        Per interval, the inputs at its :data:`INTERIOR` sample points.
    """

    t: np.ndarray
    U: np.ndarray
    V: np.ndarray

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
    return grid_on(road, grid_times(T, dt, road.kinks(T)))


def moved_grid(grid: Grid, road: RoadInput, old_kinks: np.ndarray, T: float) -> Grid:
    """The grid of ``road`` with the topology of ``grid``: every node that was one of
    ``old_kinks`` moves to the corresponding kink of ``road`` (same order), the others
    stay. For a small change of the road (a speed, a height) this is the grid that
    varies smoothly with it, whose derivative the sensitivities of an optimum need."""
    new = road.kinks(T)
    if len(new) != len(old_kinks):
        raise ValueError("the change moves a kink out of the window")
    t = grid.t.copy()
    for a, b in zip(old_kinks, new, strict=True):
        t[np.flatnonzero(t == a)] = b
    if np.any(np.diff(t) <= 0):
        raise ValueError("the change reorders the grid's nodes")
    return grid_on(road, t)


def grid_on(road: RoadInput, t: np.ndarray) -> Grid:
    """The grid on nodes ``t`` (which hold every kink) with its stage inputs."""
    t0, t1 = t[:-1], t[1:]
    tm = (t0 + t1) / 2
    U = np.vstack([road.evaluate(t0, tm), road.evaluate(tm, tm), road.evaluate(t1, tm)])
    V = np.vstack([road.evaluate(t0 + f * (t1 - t0), tm) for f in INTERIOR])
    return Grid(t, U, V)


def interior_states(model: HalfCarModel) -> ca.Function:
    """The states at the :data:`INTERIOR` points of one step, from the cubic Hermite
    interpolant of its end states and their derivatives (``ode`` at the step's one-sided
    end inputs): accurate to O(h^4), like the RK4 nodes themselves.

    Returns
    -------
    casadi.Function
        ``(x0, x1, p, u0, u1, h) -> X`` with ``X`` of shape ``(nx, len(INTERIOR))``.
    """
    nx = model.nx
    x0, x1 = ca.SX.sym("x0", nx), ca.SX.sym("x1", nx)
    p = ca.SX.sym("p", model.n_par)
    u0, u1 = ca.SX.sym("u0", NU), ca.SX.sym("u1", NU)
    h = ca.SX.sym("h")
    f0, f1 = model.ode(x0, p, u0), model.ode(x1, p, u1)
    cols = [(2 * th**3 - 3 * th**2 + 1) * x0 + (th**3 - 2 * th**2 + th) * h * f0
            + (3 * th**2 - 2 * th**3) * x1 + (th**3 - th**2) * h * f1 for th in INTERIOR]
    return ca.Function("interior_states", [x0, x1, p, u0, u1, h], [ca.horzcat(*cols)],
                       ["x0", "x1", "p", "u0", "u1", "h"], ["X"])


def interior_signals(model: HalfCarModel) -> ca.Function:
    """The peak/floor signals at the :data:`INTERIOR` points of one step.

    Returns
    -------
    casadi.Function
        ``(x0, x1, p, u0, u1, v, h) -> s`` with ``s`` of shape ``(NS, len(INTERIOR))``:
        the outputs at the :func:`interior_states`, with the inputs ``v`` at those points.
    """
    nx = model.nx
    x0, x1 = ca.SX.sym("x0", nx), ca.SX.sym("x1", nx)
    p = ca.SX.sym("p", model.n_par)
    u0, u1 = ca.SX.sym("u0", NU), ca.SX.sym("u1", NU)
    v = ca.SX.sym("v", len(INTERIOR) * NU)
    h = ca.SX.sym("h")
    X = interior_states(model)(x0, x1, p, u0, u1, h)
    sig = sample_signals(model)
    W = model.static_load(p)
    cols = [sig(model.outputs(X[:, j], p, v[j * NU:(j + 1) * NU]), W)
            for j in range(len(INTERIOR))]
    return ca.Function("interior_signals", [x0, x1, p, u0, u1, v, h], [ca.horzcat(*cols)],
                       ["x0", "x1", "p", "u0", "u1", "v", "h"], ["s"])


def rk4_step(model: HalfCarModel) -> ca.Function:
    """One RK4 step of the states and the running quadratures (the comfort filters'
    states: their exact solution for the stages' accelerations, :func:`_filtered_step`).

    Returns
    -------
    casadi.Function
        ``(x, p, u, h) -> (xf, dq)``: ``p`` the model's parameters
        (:meth:`HalfCarModel.params`), ``u`` stacks the inputs at the step's start,
        midpoint and end (``3*NU``), ``h`` is the step (s), ``dq`` the quadrature
        increments of the model's quadrature metrics
        (:attr:`~halfcar_opt.model.metrics.MetricSet.quadrature`).
    """
    x = ca.SX.sym("x", model.nx)
    p = ca.SX.sym("p", model.n_par)
    u = ca.SX.sym("u", 3 * NU)
    h = ca.SX.sym("h")
    c = running_integrands(model)

    W = model.static_load(p)

    def rhs(xx: ca.SX, uu: ca.SX) -> tuple[ca.SX, ca.SX]:
        return model.ode(xx, p, uu), c(model.outputs(xx, p, uu), W)

    u0, um, u1 = u[:NU], u[NU:2 * NU], u[2 * NU:]
    blocks = filter_blocks(model)
    if blocks:
        xf, dq = _filtered_step(model, blocks, x, p, u0, um, u1, h, rhs)
    else:
        k1, c1 = rhs(x, u0)
        k2, c2 = rhs(x + h / 2 * k1, um)
        k3, c3 = rhs(x + h / 2 * k2, um)
        k4, c4 = rhs(x + h * k3, u1)
        xf = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        dq = h / 6 * (c1 + 2 * c2 + 2 * c3 + c4)
    out = ca.cse(ca.vertcat(xf, dq))  # the stages share the vehicle's derived numbers
    return ca.Function("rk4", [x, p, u, h], [out[:model.nx], out[model.nx:]],
                       ["x", "p", "u", "h"], ["xf", "dq"])


def _filtered_step(model: HalfCarModel, blocks: tuple[FilterBlock, ...], x: ca.SX,
                   p: ca.SX, u0: ca.SX, um: ca.SX, u1: ca.SX, h: ca.SX, rhs: Callable
                   ) -> tuple[ca.SX, ca.SX]:
    """One step of a model with comfort filters: RK4 on the vehicle's states, the
    filters' exact solution for the quadratic through the stages' accelerations
    (:mod:`~halfcar_opt.numerics.filters`), the quadratures by RK4's weights with the
    filter states at the stages' times (``t``, ``t + h/2`` twice, ``t + h``)."""
    nm = model.n_mech
    w0 = x[nm:]
    xm = [x[:nm]]
    k = []
    for i, (a, uu) in enumerate(((0.0, u0), (0.5, um), (0.5, um), (1.0, u1))):
        if i:
            xm.append(x[:nm] + a * h * k[-1])
        k.append(model.ode(ca.vertcat(xm[-1], w0), p, uu)[:nm])
    # the filters' inputs at the stages: outputs of the vehicle's states alone
    y = [model.outputs(ca.vertcat(xs, w0), p, uu) for xs, uu in zip(xm, (u0, um, um, u1),
                                                                     strict=True)]
    w_half, w_end = [], []
    for b in blocks:
        a = [yi[b.output] for yi in y]
        c = quadratic(a[0], (a[1] + a[2]) / 2, a[3], h)
        wb = w0[b.start - nm:b.start - nm + b.filt.n]
        w_half.append(b.filt.propagate(wb, c, h / 2))
        w_end.append(b.filt.propagate(wb, c, h))
    wh, we = ca.vertcat(*w_half), ca.vertcat(*w_end)
    c = [rhs(ca.vertcat(xs, ws), uu)[1] for xs, ws, uu in
         zip(xm, (w0, wh, wh, we), (u0, um, um, u1), strict=True)]
    xf = ca.vertcat(x[:nm] + h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3]), we)
    return xf, h / 6 * (c[0] + 2 * c[1] + 2 * c[2] + c[3])


@dataclass(frozen=True)
class Trajectory:
    """A simulated run on a :class:`Grid`.

    Attributes
    ----------
    t : ndarray (N+1,)
        Node times (s).
    x : ndarray (nx, N+1)
        States at the nodes.
    q : ndarray (nq,)
        The quadratures over the window (:attr:`~halfcar_opt.model.metrics.MetricSet.quadrature`).
    s_samples : ndarray (6, (2 + len(INTERIOR)) N)
        Peak/floor signals at both one-sided limits of the nodes and at the interior
        points of every step.
    design_values : ndarray (4,)
        Design metrics of the simulated design.
    grid : Grid, optional
        The grid of the run where it is not the simulator's own (the exact simulator's,
        with every switch of the parts on a node).
    switches : dict, optional
        The exact simulator's switching instants ``{switch name: times (s)}``.
    """

    t: np.ndarray
    x: np.ndarray
    q: np.ndarray
    s_samples: np.ndarray
    design_values: np.ndarray
    grid: Grid | None = None
    switches: dict | None = None


def model_outputs(model: HalfCarModel, x: np.ndarray, p: np.ndarray, u: np.ndarray
                  ) -> np.ndarray:
    """The model's outputs at many points at once: states ``x`` (nx, n), inputs ``u``."""
    return evaluate(model.outputs.map(x.shape[1]), x, p, u)[0]


#: Steps of one roll-out call at most: CasADi builds a longer ``mapaccum`` about 15x
#: slower (0.3 s at 10^4 steps against 0.02 s at 8192), so a long run is rolled out in
#: pieces of this many steps, each starting from the last one's end (the same numbers).
CHUNK = 8192


def pieces(N: int) -> list[int]:
    """The lengths of the roll-out's pieces for ``N`` steps (:data:`CHUNK`)."""
    return [CHUNK] * (N // CHUNK) + ([N % CHUNK] if N % CHUNK else [])


def _base_kernels(model: HalfCarModel) -> tuple[ca.Function, ...]:
    """The per-step functions every simulator of the model maps over its steps: the RK4
    step with the quadratures, the node signals, the interior signals and states
    (built once per model family)."""
    key = ("simulator_base",)
    if key not in model.cache:
        nx, nq = model.nx, len(metric_set(model).quadrature)
        step = rk4_step(model)
        xa = ca.SX.sym("xa", nx + nq)
        p = ca.SX.sym("p", model.n_par)
        u = ca.SX.sym("u", 3 * NU)
        h = ca.SX.sym("h")
        xf, dq = step(xa[:nx], p, u, h)
        aug = ca.Function("aug", [xa, p, u, h], [ca.vertcat(xf, xa[nx:] + dq)])
        yu = ca.SX.sym("u", NU)
        xs = ca.SX.sym("x", nx)
        y = model.outputs(xs, p, yu)
        signals = ca.Function("signals", [xs, p, yu], [sample_signals(model)(
            y, model.static_load(p))])
        model.cache[key] = (aug, signals, interior_signals(model), interior_states(model))
    return model.cache[key]


def _kernels(model: HalfCarModel, N: int) -> tuple[tuple[ca.Function, ...], bool]:
    """The simulator's functions for ``N`` steps (built once per model family and ``N``:
    the exact simulator re-grids every design, and most of its grids repeat a size), and
    whether they run compiled (:mod:`~halfcar_opt.numerics.compiled`: once a kernel is
    compiled, the next simulators of the size use it)."""
    plain = _base_kernels(model)
    base = tuple(compiled(f) for f in plain)
    done = all(b is not f for b, f in zip(base, plain, strict=True))
    key = ("simulator", N, done)
    if key in model.cache:
        return model.cache[key], done
    aug, signals, inner, states = base
    rolls = {n: aug.mapaccum("rollout", n) for n in set(pieces(N))}
    out = (rolls, signals.map(N), inner.map(N), states.map(N))
    if len(model.cache) < 200:  # a long random road re-grids to many sizes: bounded
        model.cache[key] = out
    return out, done


class Simulator:
    """Forward RK4 simulation of one model on one grid, built once and reused.

    The roll-out is a ``mapaccum`` of :func:`rk4_step` (in pieces of :data:`CHUNK`);
    outputs and signals are ``map``-ped over the nodes. Only ``p`` changes between calls,
    so a grid search over designs pays the build once.
    """

    def __init__(self, model: HalfCarModel, grid: Grid) -> None:
        self.model, self.grid = model, grid
        self.nq = len(metric_set(model).quadrature)
        k, self.compiled = _kernels(model, grid.N)
        rolls, self._signals, self._inner, self._states_between = k
        self._design = design_metrics(model)
        self._V = np.asfortranarray(grid.V)  # the memory CasADi reads (numerics/calls.py)
        self._H = np.asfortranarray(grid.h[None, :])
        ends = np.cumsum([0, *pieces(grid.N)])
        #: Per piece of the roll-out: its function, and its steps' inputs and lengths.
        self._pieces = [(rolls[b - a], np.asfortranarray(grid.U[:, a:b]),
                         np.asfortranarray(grid.h[None, a:b]))
                        for a, b in itertools.pairwise(ends)]

    def run(self, p: np.ndarray, x0: np.ndarray | None = None) -> Trajectory:
        """Simulate design ``p = [Kf, Kr, Cf, Cr]`` (per corner, SI) from ``x0`` (default rest).

        Returns
        -------
        Trajectory
        """
        nx = self.model.nx
        p = np.asarray(self.model.params(p), dtype=float)
        x0 = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float)
        USED["compiled" if self.compiled else "interpreted"] += 1
        start, parts = np.concatenate([x0, np.zeros(self.nq)]), []
        for roll, U, H in self._pieces:
            (xa,) = evaluate(roll, start, p, U, H)
            parts.append(xa)
            start = xa[:, -1]
        xa = np.hstack(parts)
        x = np.hstack([x0[:, None], xa[:nx]])
        g = self.grid
        (ss,) = evaluate(self._signals, x[:, :-1], p, g.u_start)  # right limits at starts
        (se,) = evaluate(self._signals, x[:, 1:], p, g.u_end)  # left limits at step ends
        (si,) = evaluate(self._inner, x[:, :-1], x[:, 1:], p, g.u_start, g.u_end, self._V,
                         self._H)
        return Trajectory(t=g.t, x=x, q=xa[nx:, -1].copy(), s_samples=np.hstack([ss, se, si]),
                          design_values=evaluate(self._design, p)[0].ravel())

    def dense(self, tr: Trajectory, p: np.ndarray) -> tuple[np.ndarray, ...]:
        """A run at every node and every :data:`INTERIOR` point of every step, for time
        series: ``t`` (n,), states (nx, n), inputs (NU, n), outputs (NY, n).

        Between the nodes the states are the Hermite interpolant the peak metrics are
        sampled on, so a series' extreme is the metric (at a node: the right-hand limit,
        at the last node the left one).
        """
        if tr.grid is not None and tr.grid is not self.grid:
            return Simulator(self.model, tr.grid).dense(tr, p)
        g, m = self.grid, len(INTERIOR)
        p = np.asarray(self.model.params(p), dtype=float)
        (Xi,) = evaluate(self._states_between, tr.x[:, :-1], tr.x[:, 1:], p, g.u_start,
                         g.u_end, self._H)  # (nx, m N), step-major
        N = g.N

        def interleave(node_vals: np.ndarray, inner: np.ndarray, last: np.ndarray) -> np.ndarray:
            rows = node_vals.shape[0]
            both = np.concatenate([node_vals[:, :, None], inner.reshape(rows, N, m)], axis=2)
            return np.hstack([both.reshape(rows, N * (m + 1)), last[:, None]])

        t = interleave(g.t[None, :-1], (g.t[:-1, None] + np.outer(g.h, INTERIOR)).reshape(1, -1),
                       g.t[-1:])[0]
        x = interleave(tr.x[:, :-1], Xi, tr.x[:, -1])
        v = g.V.reshape(m, NU, N).transpose(1, 2, 0).reshape(NU, N * m)  # step-major
        u = interleave(g.u_start, v, g.u_end[:, -1])
        # where the inputs jump, the left-hand limit too: a row just before the node's own
        jumps = 1 + np.flatnonzero(np.any(g.u_end[:, :-1] != g.u_start[:, 1:], axis=0))
        at = jumps * (m + 1)
        t = np.insert(t, at, g.t[jumps])
        x = np.insert(x, at, tr.x[:, jumps], axis=1)
        u = np.insert(u, at, g.u_end[:, jumps - 1], axis=1)
        y = model_outputs(self.model, x, p, u)
        return t, x, u, y
