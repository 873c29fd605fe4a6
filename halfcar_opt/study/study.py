"""The study: one design for S >= 1 scenarios (load cases), and its design NLP.

A config without ``scenarios:`` is one scenario of weight 1 whose metrics stay in their
own units (SI): its aggregate of a metric is the metric itself. A config with
``scenarios:`` is ``S`` scenarios on one shared model (the laden vehicles differ only in
the numbers the model takes as parameters); each metric is normalised by the vehicle's
own value in each scenario and combined by ``optimize.aggregate``. Either way the design
problem is one NLP of the scenarios' shooting blocks
(:class:`~halfcar_opt.nlp.problem.DesignProblem`), and every limit of the config is a
limit on its scenario's metrics.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from halfcar_opt.config.config import (
    Config,
    ConfigError,
    ScenarioSpec,
    comfort_seats,
    scenario_configs,
    validate,
)
from halfcar_opt.model.metrics import aggregate, objective_value
from halfcar_opt.model.parts import parts_of, switches
from halfcar_opt.model.vehicle import HalfCarModel, build_model
from halfcar_opt.names import metric_info
from halfcar_opt.nlp.ipopt_options import ROUGH_IPOPT
from halfcar_opt.nlp.problem import DesignProblem, Solution
from halfcar_opt.nlp.transfer import multipliers
from halfcar_opt.numerics.accuracy import StepReport, smoothing_check
from halfcar_opt.numerics.integrate import Trajectory
from halfcar_opt.study.scenario import (
    Limits,
    Scenario,
    ScenarioRun,
    design_dict,
    design_vector,
    metrics_in_use,
)

#: Rebuilds of the NLP with more peak rows that one solve may take.
MAX_SCREEN_ROUNDS = 3
#: How far inside a static-deflection limit :func:`static_start` puts a spring.
START_MARGIN = 1e-3


@dataclass(frozen=True)
class Evaluation:
    """A design simulated in every scenario of a study.

    Attributes
    ----------
    design : dict
        ``{Kf, Kr, Cf, Cr}`` per corner (N/m, N s/m).
    metrics : dict
        The aggregate of each metric over the scenarios: with load cases dimensionless
        (each scenario's value over the vehicle's own there, so 1 for the vehicle's
        design); with one plain scenario, its metrics themselves (SI).
    scenarios : dict
        ``{name: ScenarioRun}``, each in the metrics' own units.
    """

    design: dict[str, float]
    metrics: dict[str, float]
    scenarios: dict[str, ScenarioRun]


def static_start(design: dict[str, float], cases: list[tuple[tuple[float, float], Limits]],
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


def scenario_path(path: str, i: int) -> str | None:
    """The key path in the scenario list of a load case's own key (``scenario.T`` ->
    ``scenarios[i].T``, ``road.fade`` -> ``scenarios[i].road.fade``); ``None`` for a key
    the load cases share (``vehicle.Kf``)."""
    if path in ("scenario.T", "scenario.dt"):
        return f"scenarios[{i}].{path.split('.')[1]}"
    if path.split(".")[0] in ("road", "moment"):
        return f"scenarios[{i}].{path}"
    return None


def _in_scenario(exc: ConfigError, i: int, name: str) -> ConfigError:
    """A load case's error, with the key path of the scenario list."""
    return ConfigError(scenario_path(exc.path, i) or exc.path,
                       f"{exc.reason} (load case {name})")


def _in_scenario_warning(warning: str, i: int, name: str) -> str:
    """A load case's warning (``<key path>: <reason>``), named as its error would be."""
    path, sep, reason = warning.partition(": ")
    at = scenario_path(path, i) if sep and " " not in path else None
    return f"{at or path}: {reason} (load case {name})" if sep else f"{name}: {warning}"


class Study:
    """The scenarios of a config and its design NLP, built once.

    Parameters
    ----------
    cfg : Config
        A config (validated here, as a loaded file is).
    threads : int, optional
        Threads for the NLP's function evaluations (default: up to 2 cores).
    baseline : Evaluation, optional
        The evaluation whose scenario metrics normalise the aggregates (default: the
        vehicle's design in this config). A study of a perturbed config given the
        original's baseline keeps the original objective (finite-difference checks of the
        sensitivities do so).
    steps : dict of str to StepReport, optional
        Scenarios whose RK4 step is given (a refinement after the optimum's check), with
        the report to carry on.
    progress : callable, optional
        Takes a line per IPOPT iteration of the study's solves (the command line shows
        it on one updating line).

    Raises
    ------
    ConfigError
        A bad config, or a scenario whose step or horizon RK4 cannot take.
    """

    def __init__(self, cfg: Config, threads: int | None = None,
                 baseline: Evaluation | None = None,
                 steps: dict[str, StepReport] | None = None,
                 progress: Callable[[str], None] | None = None) -> None:
        cfg = validate(cfg)  # a Config made in Python is checked like a loaded file
        self.cfg, self.threads, self.progress = cfg, threads, progress
        #: Load cases: metrics relative to the vehicle's own in each (else SI, one case).
        self.relative = bool(cfg.scenarios)
        #: The model of the vehicle as configured; each scenario uses it with its numbers.
        cases = (scenario_configs(cfg) if self.relative
                 else [(ScenarioSpec(name=cfg.name, road=cfg.road, T=cfg.scenario.T,
                                     moment=cfg.moment), cfg)])
        parts = [parts_of(sub) for _, sub in cases]
        # one model carries every load case's parts; each case sets their numbers
        self.model: HalfCarModel = build_model(
            cfg.vehicle, cfg.model, comfort_seats(cfg), parts=parts_of(cfg),
            structure=functools.reduce(operator.or_, (pa.structure for pa in parts)))
        self.specs: list[ScenarioSpec] = [spec for spec, _ in cases]
        self.aggregate = cfg.optimize.aggregate if self.relative else "weighted_sum"
        #: ``{name: Scenario}`` in config order.
        self.scenarios: dict[str, Scenario] = {}
        steps = steps or {}
        for i, (spec, sub) in enumerate(cases):
            given = steps.get(spec.name)
            used = metrics_in_use(cfg.optimize, [sub.optimize.constraints], cfg.pareto)
            try:
                self.scenarios[spec.name] = Scenario(
                    sub, spec.name, used, dt=None if given is None else given.dt, step=given,
                    model=self.model.with_vehicle(sub.vehicle, parts[i]))
            except ConfigError as exc:  # name the scenario's own key where it has one
                raise (_in_scenario(exc, i, spec.name) if self.relative else exc) from None
        self.names = list(self.scenarios)
        #: Metrics the objective, any scenario's limits or the sweep use.
        self.used_metrics = metrics_in_use(
            cfg.optimize, [sc.cfg.optimize.constraints for sc in self.scenarios.values()],
            cfg.pareto)
        self._problem: DesignProblem | None = None
        self._base: Evaluation | None = baseline
        self._warnings: list[str] = []

    # ---------------------------------------------------------------- what it uses
    @property
    def warnings(self) -> list[str]:
        """The study's warnings and every scenario's (named, where there are load cases)."""
        return self._warnings + [_in_scenario_warning(w, i, n) if self.relative else w
                                 for i, (n, sc) in enumerate(self.scenarios.items())
                                 for w in sc.warnings]

    def warn(self, message: str) -> None:
        """Record a warning about the study as a whole."""
        self._warnings.append(message)

    @property
    def steps(self) -> dict[str, StepReport]:
        """Each scenario's step report."""
        return {n: sc.step for n, sc in self.scenarios.items()}

    @property
    def scenario_limits(self) -> list[Limits]:
        """Each scenario's limits in the metrics' units, config order."""
        return [sc.limits for sc in self.scenarios.values()]

    @property
    def scenario_weights(self) -> np.ndarray:
        """The scenarios' weights in the aggregate, scaled to sum to 1."""
        w = np.array([spec.weight for spec in self.specs])
        return w / w.sum()

    @property
    def switching(self) -> bool:
        """Whether a scenario's car has parts that switch (its NLP is smoothed)."""
        return switches(self.cfg)

    def pinned(self) -> Config:
        """The config with each scenario's step pinned to this study's (a sweep's)."""
        if not self.relative:
            return replace(self.cfg, scenario=replace(self.cfg.scenario, dt=self.scenarios[
                self.names[0]].dt))
        return replace(self.cfg, scenarios=tuple(replace(sc, dt=self.scenarios[sc.name].dt)
                                                 for sc in self.cfg.scenarios))

    # ---------------------------------------------------------------- evaluations
    def baseline(self) -> Evaluation:
        """The vehicle's own design in every scenario (it normalises the aggregates)."""
        if self._base is None:
            self._base = self.evaluate(self.cfg.design)
        return self._base

    def aggregate_of(self, per: dict[str, dict[str, float]],
                     base: dict[str, dict[str, float]] | None = None) -> dict[str, float]:
        """The aggregate of each metric of the scenarios' metrics ``per``: with load cases
        :func:`~halfcar_opt.model.metrics.aggregate` of the metrics that can be objectives
        (not sags or floors), normalised by ``base`` (default: the baseline's); with one
        plain scenario, all of its metrics."""
        if not self.relative:
            return dict(per[self.names[0]])
        if base is None:
            base = {n: e.metrics for n, e in self.baseline().scenarios.items()}
        names = [k for k in per[self.names[0]] if metric_info(k).objective]
        return aggregate([per[n] for n in self.names], [base[n] for n in self.names],
                         self.scenario_weights, self.aggregate, names)

    def evaluate(self, design: dict[str, float]) -> Evaluation:
        """Simulate a design in every scenario."""
        runs = {n: sc.evaluate(design) for n, sc in self.scenarios.items()}
        p = design_dict(design_vector(design))
        per = {n: r.metrics for n, r in runs.items()}
        if self._base is None and p == design_dict(design_vector(self.cfg.design)):
            # the vehicle's design normalises itself: it is the baseline
            self._base = Evaluation(p, self.aggregate_of(per, base=per), runs)
            return self._base
        return Evaluation(design=p, metrics=self.aggregate_of(per), scenarios=runs)

    def scenario_metrics(self, p: np.ndarray) -> dict[str, dict[str, float]]:
        """Every metric of design ``p`` in every scenario (forward simulations)."""
        return {n: sc.metrics(p) for n, sc in self.scenarios.items()}

    def metrics(self, p: np.ndarray) -> dict[str, float]:
        """The aggregate of every metric of design ``p`` (forward simulations)."""
        return self.aggregate_of(self.scenario_metrics(p))

    def scenario_J(self, per: dict[str, dict[str, float]],
                   weights: dict[str, float] | None = None) -> dict[str, float]:
        """Each scenario's own ``J_s = sum_i w_i f_i^s / f_i^s(p0)``."""
        weights = self.cfg.optimize.weights if weights is None else weights
        base = self.baseline().scenarios
        return {n: objective_value(per[n], weights, base[n].metrics) for n in self.names}

    def J(self, ev: Evaluation, weights: dict[str, float] | None = None) -> float:
        """The objective of an evaluated design, the one definition of ``J``: the
        weighted sum ``sum_i w_i A_i / A_i(p0)`` of the aggregates, or the worst
        scenario's ``J_s``."""
        weights = self.cfg.optimize.weights if weights is None else weights
        if self.aggregate == "worst_case":
            return max(self.scenario_J({n: r.metrics for n, r in ev.scenarios.items()},
                                       weights).values())
        return objective_value(ev.metrics, weights, self.baseline().metrics)

    def violations(self, ev: Evaluation) -> list[str]:
        """The limits that an evaluated design does not meet (named by scenario where
        there are load cases)."""
        out = []
        for n, sc in self.scenarios.items():
            at = f"{n}: " if self.relative else ""
            for k, (lo, hi) in sc.limits.items():
                v = ev.scenarios[n].metrics[k]
                if lo is not None and v < lo:
                    out.append(f"{at}{k} = {v:.6g} < {lo:.6g}")
                if hi is not None and v > hi:
                    out.append(f"{at}{k} = {v:.6g} > {hi:.6g}")
        return out

    # ---------------------------------------------------------------- the NLP
    def problem(self, extra_metrics: tuple[str, ...] = ()) -> DesignProblem:
        """The NLP of all scenarios, built on first use and then reused; asking for more
        metrics than the built one carries rebuilds it."""
        names = tuple(dict.fromkeys(self.used_metrics + tuple(extra_metrics)))
        if self._problem is None or not set(names) <= set(self._problem.metrics):
            blocks = [sc.block(names) for sc in self.scenarios.values()]
            norms = None
            if self.relative:
                base = self.baseline()
                norms = [{k: base.scenarios[n].metrics[k] if metric_info(k).objective
                          else 1.0 for k in b.valued}
                         for n, b in zip(self.names, blocks, strict=True)]
            ipopt = {**(ROUGH_IPOPT if self.switching else {}), **self.cfg.optimize.ipopt}
            self._problem = DesignProblem(blocks, ipopt, self.threads,
                                          [spec.weight for spec in self.specs], norms,
                                          self.aggregate, self.progress)
        return self._problem

    def initial_guess(self, prob: DesignProblem, design: dict[str, float]) -> np.ndarray:
        """Lifted variables of ``prob`` from simulations of ``design`` in every scenario."""
        p = design_vector(design)
        return prob.initial_guess(self._runs(prob, p), p)

    def _runs(self, prob: DesignProblem, p: np.ndarray) -> list[Trajectory | None]:
        """Each block's run of design ``p`` on its scenario's NLP simulator (``None`` for a
        block without shooting, which needs none)."""
        return [sc.nlp_simulator.run(p) if b.timed else None
                for sc, b in zip(self.scenarios.values(), prob.blocks, strict=True)]

    def solve(self, prob: DesignProblem, **kw) -> Solution:
        """``prob.solve(**kw)`` with every scenario's own limits, then the forward
        simulation of the result checked against what the NLP assumed: where a peak or
        floor lies outside the intervals that carry its rows, those intervals get rows and
        the solve is repeated from the result (at most :data:`MAX_SCREEN_ROUNDS` times).

        The returned solution meets every limit on every sample of the simulators, as the
        full NLP's would; ``Solution.screen_rounds`` counts the rebuilds.
        """
        kw = {**kw, "scenario_limits": self.scenario_limits}
        sol = prob.solve(**kw)
        its, secs = sol.iterations, sol.solve_s  # over every solve of every round
        for rounds in range(1, MAX_SCREEN_ROUNDS + 1):
            trs = self._runs(prob, design_vector(sol.design))
            missed = [b.missed(tr, sol.scenario_metrics[s], sol.scenario_limits[s])
                      for s, (b, tr) in enumerate(zip(prob.blocks, trs, strict=True))]
            if not sol.success or not any(m.any() for m in missed):
                break
            new = prob.rebuilt([b.rows_at | m | b.screen(tr)
                                for b, m, tr in zip(prob.blocks, missed, trs, strict=True)])
            # warm from the solution: its multipliers on the rows it had, its run as the
            # lifted point (the epigraph bounds raised to the run's peaks, so that the new
            # rows hold where its states are). On configs/avalon.yaml's d_max anchor: 12
            # iterations to the same optimum (to 1e-12) instead of 28 from a cold start
            again = new.solve(**{**kw, "w0": new.initial_guess(trs, design_vector(sol.design)),
                                 "lam_g0": new.carried(prob, sol.lam_g), "lam_x0": sol.lam_x})
            its, secs = its + again.iterations, secs + again.solve_s
            if not again.success:  # a cold start from the solution's point, as it was
                again = new.solve(**{**kw, "w0": sol.w, "lam_g0": None, "lam_x0": None})
                its, secs = its + again.iterations, secs + again.solve_s
            prob, sol = new, replace(again, screen_rounds=rounds, iterations=its,
                                     solve_s=secs)
        self._problem = prob
        return sol

    def optimize(self, weights: dict[str, float] | None = None,
                 limits: Limits | None = None,
                 start: dict[str, float] | None = None,
                 warm: tuple[DesignProblem, Solution] | None = None) -> Solution:
        """Solve the design problem from a simulated start (all shooting gaps closed).

        Parameters
        ----------
        weights : dict, optional
            Override the config's objective weights.
        limits : dict, optional
            Limits on the aggregates (with one plain scenario: on its metrics), over the
            scenarios' own.
        start : dict, optional
            Initial design (default ``optimize.start``, else the vehicle's design moved
            onto the static-deflection limits).
        warm : (DesignProblem, Solution), optional
            A solution on other grids (a refinement's) and the problem it solved: its
            design and multipliers (:func:`~halfcar_opt.nlp.transfer.multipliers`) start
            IPOPT; if that fails, its design alone.
        """
        o = self.cfg.optimize
        weights = o.weights if weights is None else weights
        limits = {} if limits is None else limits
        start = (warm[1].design if warm else start) or o.start or static_start(
            self.cfg.design, [(sc.sprung_weight, lim) for sc, lim in zip(
                self.scenarios.values(), self.scenario_limits, strict=True)], o.bounds)
        prob = self.problem(tuple(weights) + tuple(limits))
        kw = {"weights": weights, "f_norm": self.baseline().metrics, "limits": limits,
              "bounds": o.bounds, "w0": self.initial_guess(prob, start)}
        if warm is None:
            return self.solve(prob, **kw)
        lam_g, lam_x = multipliers(prob, *warm)
        sol = self.solve(prob, **kw, lam_g0=lam_g, lam_x0=lam_x)
        if sol.success:
            return sol
        again = self.solve(self.problem(), **kw)  # from the design alone, as a cold start
        return replace(again, iterations=sol.iterations + again.iterations,
                       solve_s=sol.solve_s + again.solve_s)

    def check_smoothing(self, sol: Solution) -> None:
        """Record in each scenario's step report how far the smoothed NLP's metrics at
        the solution are from the exact simulator's (:func:`~halfcar_opt.numerics.
        accuracy.smoothing_check`); scenarios without switching parts have nothing to
        check."""
        p = design_vector(sol.design)
        for sc, nlp in zip(self.scenarios.values(), sol.scenario_metrics, strict=True):
            if sc.step.delta is not None:
                exact, sharp = sc.metrics(p), sc.nlp_grid_metrics(p)
                sc.step.smoothing = smoothing_check(nlp, exact, sc.model)
                sc.step.smoothing_parts = {
                    "width": max(smoothing_check(nlp, sharp, sc.model).values(), default=0.0),
                    "grid": max(smoothing_check({k: sharp[k] for k in nlp}, exact,
                                                sc.model).values(), default=0.0)}

    def estimate_error(self, design: dict[str, float], label: str) -> dict[str, StepReport]:
        """Each scenario's discretisation error at ``design`` (``Scenario.estimate_error``)."""
        return {n: sc.estimate_error(design, label) for n, sc in self.scenarios.items()}
