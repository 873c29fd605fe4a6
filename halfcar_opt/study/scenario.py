"""A study's set-up and forward evaluations: config -> model, road, grid, simulator.

Everything here is data in, data out; writing files and drawing figures happen later
(:mod:`halfcar_opt.output.bundle`, :mod:`halfcar_opt.output.plots`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from halfcar_opt.config.config import Config, comfort_seats, validate
from halfcar_opt.model.metrics import (
    metric_set,
    metrics_from_samples,
    modal_analysis,
    needed_filters,
    objective_value,
    static_loads,
)
from halfcar_opt.model.road import RoadInput, road_input
from halfcar_opt.model.vehicle import HalfCarModel, build_model, lean_model
from halfcar_opt.names import DESIGN_NAMES
from halfcar_opt.nlp.problem import DesignProblem, ShootingBlock, Solution
from halfcar_opt.numerics.accuracy import Ladder, StepReport, choose_step
from halfcar_opt.numerics.checks import (
    LONGEST_STEP,
    box_corners,
    check_fade,
    check_horizon,
    check_step,
    largest_stable_step,
)
from halfcar_opt.numerics.integrate import Grid, Simulator, Trajectory
from halfcar_opt.numerics.stationary import Stationary

#: Rebuilds of the NLP with more peak rows that one solve may take.
MAX_SCREEN_ROUNDS = 3


def design_vector(design: dict[str, float]) -> np.ndarray:
    """``{Kf, Kr, Cf, Cr}`` -> ``p`` in :data:`DESIGN_NAMES` order."""
    return np.array([float(design[k]) for k in DESIGN_NAMES])


def design_dict(p: np.ndarray) -> dict[str, float]:
    """``p`` -> ``{Kf, Kr, Cf, Cr}`` (plain floats)."""
    return {k: float(v) for k, v in zip(DESIGN_NAMES, np.asarray(p).ravel(), strict=True)}


@dataclass(frozen=True)
class Evaluation:
    """A design simulated over the scenario, with all its metrics.

    Attributes
    ----------
    design : dict
        ``{Kf, Kr, Cf, Cr}`` per corner (N/m, N s/m).
    metrics : dict
        Every metric of :data:`halfcar_opt.names.METRICS`, SI.
    static : dict
        Static axle loads (N); the static deflections are in ``metrics``.
    modes : dict
        Damped modes of the linearised model: ``{name: {f_Hz, zeta}}``.
    trajectory : Trajectory
        The time histories.
    time_domain : dict
        With exact stationary statistics: the time-domain estimates of the metrics taken
        from them (the run over the realisation), to compare.
    """

    design: dict[str, float]
    metrics: dict[str, float]
    static: dict[str, float]
    modes: dict[str, dict[str, float]]
    trajectory: Trajectory
    time_domain: dict[str, float] = field(default_factory=dict)


#: How far inside a static-deflection limit :func:`static_start` puts a spring.
START_MARGIN = 1e-3


def static_start(design: dict[str, float], cases: list[tuple[tuple[float, float], dict]],
                 bounds: dict[str, tuple[float, float]]) -> dict[str, float]:
    """``design`` with each spring stiffened just enough that its static deflection
    ``W / (2 K)`` meets every case's ``static_defl_*`` limit (clipped to the bounds).

    ``cases`` holds each scenario's sprung axle weights and its limits. A start that
    breaks a limit which depends on the design alone makes IPOPT's first iterations
    wander (a laden car's rear spring: 44 iterations instead of 17); projecting it onto
    those limits costs nothing and changes no optimum.
    """
    out = dict(design)
    for (Wf, Wr), limits in cases:
        for k, W, name in (("Kf", Wf, "static_defl_f"), ("Kr", Wr, "static_defl_r")):
            hi = limits.get(name, (None, None))[1]
            if hi is not None and hi > 0:
                out[k] = max(out[k], W / (2 * hi) * (1 + START_MARGIN))
    return {k: float(np.clip(v, *bounds[k])) for k, v in out.items()}


def screened_solve(prob: DesignProblem, simulators: list, kw: dict
                   ) -> tuple[DesignProblem, Solution]:
    """``prob.solve(**kw)``, then the forward simulation of the result in every block
    (``simulators``, one per block) checked against what the NLP assumed: where a peak or
    floor lies outside the intervals that carry its rows, those intervals get rows and the
    solve is repeated from the result (at most :data:`MAX_SCREEN_ROUNDS` times).

    Returns the problem (rebuilt, if it was) and the solution.
    """
    sol = prob.solve(**kw)
    for rounds in range(1, MAX_SCREEN_ROUNDS + 1):
        p = design_vector(sol.design)
        trs = [sim.run(p) for sim in simulators]
        missed = [b.missed(tr, sol.scenario_metrics[s], sol.scenario_limits[s])
                  for s, (b, tr) in enumerate(zip(prob.blocks, trs, strict=True))]
        if not sol.success or not any(m.any() for m in missed):
            break
        prob = prob.rebuilt([b.rows_at | m | b.screen(tr)
                             for b, m, tr in zip(prob.blocks, missed, trs, strict=True)])
        sol = dataclasses.replace(prob.solve(**{**kw, "w0": sol.w, "lam_g0": None,
                                                "lam_x0": None}), screen_rounds=rounds)
    return prob, sol


class Study:
    """The model, inputs, grid and simulator of one config, built once.

    Parameters
    ----------
    cfg : Config
        A validated config.
    threads : int, optional
        Threads for the NLP's function evaluations (default: up to 2 cores).
    dt : float, optional
        Use this RK4 step (s) instead of ``scenario.dt`` (or its automatic choice): the
        refinement of an optimum that missed ``tol`` builds its study so.
    step : StepReport, optional
        The report to carry on with such a ``dt`` (how the step came about).
    model : HalfCarModel, optional
        The model, already built (a load case: the study's own model with the laden
        vehicle's numbers, :meth:`HalfCarModel.with_vehicle`).

    Raises
    ------
    ConfigError
        A bad config, a step RK4 cannot take, a horizon that misses the event.
    """

    def __init__(self, cfg: Config, threads: int | None = None, dt: float | None = None,
                 step: StepReport | None = None, model: HalfCarModel | None = None) -> None:
        cfg = validate(cfg)  # a Config made in Python is checked like a loaded file
        self.cfg, self.threads = cfg, threads
        self.model: HalfCarModel = model or build_model(cfg.vehicle, cfg.model,
                                                         comfort_seats(cfg))
        self.road: RoadInput = road_input(cfg)
        #: The exact stationary statistics of a random road (``statistics: exact``): the
        #: RMS metrics come from them, the peaks and the VDV from the run.
        self.stationary: Stationary | None = (
            Stationary(self.model, cfg.road) if cfg.road.kind == "iso8608"
            and cfg.road.statistics == "exact" else None)
        T, p0 = cfg.scenario.T, design_vector(cfg.vehicle.design)
        self.ladder = Ladder(self.model, self.road, T)
        #: Physics warnings about the scenario (coarse step, unsettled horizon), one line each.
        self.warnings: list[str] = check_horizon(self.model, self.road, T, p0)
        self.warnings += check_fade(self.model, cfg.road, p0)
        auto = cfg.scenario.dt == "auto"
        if dt is None and auto:
            # stable for every design the optimiser may visit, then as coarse as tol allows
            corners = box_corners(cfg.optimize.bounds, DESIGN_NAMES)
            h_stable, _ = largest_stable_step(self.model, [*corners, p0])
            start = design_vector(cfg.optimize.start or cfg.vehicle.design)
            step = choose_step(self.ladder, start, self._timed(self.used_metrics),
                               cfg.scenario.tol,
                               h_stable / LONGEST_STEP, self.road.max_step)
            dt = step.dt
        elif dt is None:
            dt = cfg.scenario.dt
        #: How the step was chosen and the estimated error of every metric on it.
        self.step: StepReport = step or StepReport(dt=dt, auto=auto, tol=cfg.scenario.tol)
        self.dt = float(dt)
        self.simulator = self.ladder.simulator(self.dt)  # the ladder's grid, not a new one
        self.grid: Grid = self.simulator.grid
        if not auto:  # an explicit step: refuse what RK4 cannot take, warn when coarse
            self.warnings += check_step(self.model, self.dt, float(self.grid.h.max()),
                                        [p0], "the vehicle's design")
            if self.dt > self.road.max_step:
                self.warnings.append(
                    f"scenario.dt: {self.dt:g} s does not resolve the road's highest "
                    f"frequency (8 steps a period need dt <= {self.road.max_step:.3g} s)")
        self._problem: DesignProblem | None = None
        self._nlp_sims: dict = {}
        self._nlp_sim: Simulator = self.simulator
        self._box_checked = auto  # an automatic step is stable over the whole box

    def warn(self, message: str) -> None:
        """Record a warning about the study."""
        self.warnings.append(message)

    def check(self, design: dict[str, float], label: str) -> StepReport:
        """Estimate the discretisation error of every metric at ``design`` (a run at half
        the step) and record it in :attr:`step` as checked at ``label``."""
        p = design_vector(design)
        self.step.errors = self.ladder.errors(self.dt, p, self._timed(self.used_metrics))
        if self.stationary is not None:  # the frequency rule's error, not the step's
            err = self.stationary.error(p)
            self.step.errors.update({k: err[k] for k in self.used_metrics if k in err})
        self.step.checked_at = label
        return self.step

    @property
    def exact(self) -> tuple[str, ...]:
        """The metrics taken from the exact stationary statistics (none without them)."""
        return self.stationary.names if self.stationary is not None else ()

    def _timed(self, names: tuple[str, ...]) -> tuple[str, ...]:
        """The metrics of ``names`` that the time-domain run computes (whose error is the
        step's)."""
        return tuple(k for k in names if k not in self.exact)

    @property
    def used_metrics(self) -> tuple[str, ...]:
        """Metrics the objective, the constraints or the Pareto sweep use."""
        o = self.cfg.optimize
        names = [k for k, w in o.weights.items() if w > 0] + list(o.constraints)
        if self.cfg.pareto is not None:
            names += list(self.cfg.pareto.objectives)
        return tuple(dict.fromkeys(names))

    def nlp_model(self, metrics: tuple[str, ...]) -> tuple[HalfCarModel, Simulator]:
        """The model an NLP over ``metrics`` needs and its simulator on this grid: the
        study's model with only the comfort filters those metrics read (a filter the
        report alone needs is 8 states at every node of the NLP for nothing)."""
        m = lean_model(self.model, *needed_filters(self.model, metrics))
        if m is self.model:
            return m, self.simulator
        key = (m.filtered, m.pitch_filter)
        if key not in self._nlp_sims:
            self._nlp_sims[key] = Simulator(m, self.grid)
        return m, self._nlp_sims[key]

    @property
    def nlp_simulator(self) -> Simulator:
        """The simulator of the model of the last block built (:meth:`block`)."""
        return self._nlp_sim

    def block(self, metrics: tuple[str, ...]) -> ShootingBlock:
        """This scenario's shooting block for ``metrics`` (scaled by a simulation of the
        vehicle's own design), on :meth:`nlp_model`."""
        if not self._box_checked:  # the optimiser may visit the whole box (start included)
            self.warnings += check_step(
                self.model, self.dt, float(self.grid.h.max()),
                box_corners(self.cfg.optimize.bounds, DESIGN_NAMES),
                "the design box (optimize.bounds)")
            self._box_checked = True
        p0 = design_vector(self.cfg.vehicle.design)
        model, self._nlp_sim = self.nlp_model(metrics)
        st = (None if self.stationary is None else self.stationary if model is self.model
              else Stationary(model, self.cfg.road))
        return ShootingBlock(model, self.grid, self.cfg.scenario.T, metrics,
                             self._nlp_sim.run(p0), p0, self.cfg.optimize.shooting_steps,
                             stationary=st, speed=self.cfg.road.speed)

    def problem(self, extra_metrics: tuple[str, ...] = ()) -> DesignProblem:
        """The design NLP, built on first use and then reused.

        Scaling comes from a simulation of the vehicle's own design. ``extra_metrics``
        (say a sweep's objectives) are built in too; asking for more than the cached
        problem has rebuilds it.
        """
        names = tuple(dict.fromkeys(self.used_metrics + tuple(extra_metrics)))
        if self._problem is None or not set(names) <= set(self._problem.metrics):
            self._problem = DesignProblem([self.block(names)], self.cfg.optimize.ipopt,
                                          self.threads)
        return self._problem

    def initial_guess(self, prob: DesignProblem, design: dict[str, float]) -> np.ndarray:
        """Lifted variables of ``prob`` from a simulation of ``design``."""
        p = design_vector(design)
        return prob.initial_guess(self.nlp_simulator.run(p), p)

    @property
    def limits(self) -> dict[str, tuple[float | None, float | None]]:
        """The config's metric limits as ``{name: (min, max)}``."""
        return {k: (v.min, v.max) for k, v in self.cfg.optimize.constraints.items()}

    def optimize(self, baseline: Evaluation, weights: dict[str, float] | None = None,
                 limits: dict[str, tuple[float | None, float | None]] | None = None,
                 start: dict[str, float] | None = None) -> Solution:
        """Solve the design problem from a simulated start (all shooting gaps closed).

        Parameters
        ----------
        baseline : Evaluation
            The vehicle's own design: its metrics normalise the objective.
        weights, limits : dict, optional
            Override the config's objective weights and metric limits.
        start : dict, optional
            Initial design (default ``optimize.start``, else the vehicle's design).
        """
        o = self.cfg.optimize
        weights = o.weights if weights is None else weights
        limits = self.limits if limits is None else limits
        start = start or o.start or static_start(self.cfg.vehicle.design, [
            (self.model.sprung_weight, limits)], o.bounds)
        prob = self.problem(tuple(weights) + tuple(limits))
        p = design_vector(start)
        w0 = prob.initial_guess(self.nlp_simulator.run(p), p)
        return self.solve(prob, weights=weights, f_norm=baseline.metrics, limits=limits,
                          bounds=o.bounds, w0=w0)

    def solve(self, prob: DesignProblem, **kw) -> Solution:
        """``prob.solve(**kw)``, then the forward simulation of the result checked against
        what the NLP assumed: where a peak or floor lies outside the intervals that carry
        its rows, those intervals get rows and the solve is repeated from the result.

        The returned solution meets every limit on every sample of the simulator, as the
        full NLP's would; ``Solution.screen_rounds`` counts the rebuilds.
        """
        prob, sol = screened_solve(prob, [self.nlp_simulator], kw)
        self._problem = prob
        return sol

    def objective(self, metrics: dict[str, float], baseline: dict[str, float],
                  weights: dict[str, float] | None = None) -> float:
        """``J = sum_i w_i f_i / f_i(baseline)`` from metric values."""
        weights = self.cfg.optimize.weights if weights is None else weights
        return objective_value(metrics, weights, baseline)

    def metrics(self, p: np.ndarray) -> dict[str, float]:
        """All metrics of design ``p`` by forward simulation (cheap: no modal analysis);
        with exact statistics, the RMS metrics are the stationary ones."""
        out = self.ladder.metrics(self.dt, p)
        if self.stationary is not None:
            out.update(self.stationary.metrics(p))
        return out

    def evaluate(self, design: dict[str, float]) -> Evaluation:
        """Simulate a design and collect metrics, static quantities and modes."""
        p = design_vector(design)
        tr = self.simulator.run(p)
        met = metrics_from_samples(metric_set(self.model), tr.q, tr.s_samples,
                                   tr.design_values, self.cfg.scenario.T)
        timed = {}
        if self.stationary is not None:
            exact = self.stationary.metrics(p)
            timed = {k: met[k] for k in exact}
            met.update(exact)
        return Evaluation(design=design_dict(p), metrics=met, static=static_loads(self.model),
                          modes=modal_analysis(self.model, p), trajectory=tr,
                          time_domain=timed)

    def timeseries(self, ev: Evaluation, every: int = 1) -> dict[str, tuple[str, np.ndarray]]:
        """Columns for ``timeseries.csv`` and the figures: ``{name: (unit, values)}``.

        One row at every grid node and at every interior sample point of every step
        (:meth:`Simulator.dense`): the samples the peak metrics are taken from. Inputs and
        outputs at a node are right-hand limits (the last node: left). ``every > 1`` keeps
        every n-th row, plus the kinks and the last row.
        """
        return self.thin(self._columns(ev), every)

    def thin(self, cols: dict[str, tuple[str, np.ndarray]], every: int
             ) -> dict[str, tuple[str, np.ndarray]]:
        """Every ``every``-th row of time-series columns, plus the kinks and the last row."""
        if every <= 1:
            return cols
        t = cols["t"][1]
        keep = np.zeros(len(t), dtype=bool)
        keep[::every] = True
        keep[-1] = True
        keep |= np.isin(t, self.road.kinks(self.cfg.scenario.T))
        return {k: (u, v[keep]) for k, (u, v) in cols.items()}

    def _columns(self, ev: Evaluation) -> dict[str, tuple[str, np.ndarray]]:
        t, x, u, y = self.simulator.dense(ev.trajectory, design_vector(ev.design))
        cols: dict[str, tuple[str, np.ndarray]] = {"t": ("s", t)}
        m = self.model
        for names, units, values in ((m.state_names, m.state_units, x),
                                     (m.input_names, m.input_units, u),
                                     (m.output_names, m.output_units, y)):
            cols.update({n: (un, v) for n, un, v in zip(names, units, values, strict=True)})
        return cols
