"""A study over load cases: one design for several scenarios (payloads, speeds, roads).

Each scenario is a :class:`~halfcar_opt.study.scenario.Study` of its own (its grid, step and
simulator) on one shared model: the laden vehicles differ only in the numbers the model
takes as parameters. The design problem is one NLP of all their shooting blocks
(:class:`~halfcar_opt.nlp.problem.DesignProblem`), each metric normalised by the vehicle's
own value in that scenario and combined by the config's aggregate. The class offers the
interface of :class:`Study` that the optimiser and the Pareto sweep use, so a sweep over
load cases runs on the aggregates unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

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
from halfcar_opt.model.vehicle import HalfCarModel, build_model
from halfcar_opt.names import metric_info
from halfcar_opt.nlp.problem import DesignProblem, Solution
from halfcar_opt.numerics.accuracy import StepReport
from halfcar_opt.study.scenario import (
    Evaluation,
    Study,
    design_dict,
    design_vector,
    screened_solve,
    static_start,
)


@dataclass(frozen=True)
class LoadCaseEvaluation:
    """A design simulated in every scenario.

    Attributes
    ----------
    design : dict
        ``{Kf, Kr, Cf, Cr}`` per corner (N/m, N s/m).
    metrics : dict
        The aggregate of each metric over the scenarios (dimensionless: each scenario's
        value over the vehicle's own there); 1 for the vehicle's design.
    scenarios : dict
        ``{name: Evaluation}``, each in the metrics' own units.
    """

    design: dict[str, float]
    metrics: dict[str, float]
    scenarios: dict[str, Evaluation]


class LoadCaseStudy:
    """The scenarios of a config with ``scenarios:``, built once.

    Parameters
    ----------
    cfg : Config
        A validated config with a scenario list.
    threads : int, optional
        Threads for the NLP's function evaluations.
    baseline : LoadCaseEvaluation, optional
        The evaluation whose scenario metrics normalise the aggregates (default: the
        vehicle's design in this config). A study of a perturbed config given the
        original's baseline keeps the original objective (finite-difference checks of the
        sensitivities do so).
    steps : dict of str to StepReport, optional
        Scenarios whose RK4 step is given (a refinement after the optimum's check), with
        the report to carry on.

    Raises
    ------
    ConfigError
        A bad config, or a scenario whose step or horizon RK4 cannot take.
    """

    def __init__(self, cfg: Config, threads: int | None = None,
                 baseline: LoadCaseEvaluation | None = None,
                 steps: dict[str, StepReport] | None = None) -> None:
        cfg = validate(cfg)
        if not cfg.scenarios:
            raise ValueError("a load-case study needs a config with scenarios")
        self.cfg, self.threads = cfg, threads
        #: The model of the vehicle as configured; each scenario uses it with its numbers.
        self.model: HalfCarModel = build_model(cfg.vehicle, cfg.model, comfort_seats(cfg))
        self.specs: list[ScenarioSpec] = []
        #: ``{name: Study}`` of every scenario, in config order.
        self.studies: dict[str, Study] = {}
        steps = steps or {}
        for i, (spec, sub) in enumerate(scenario_configs(cfg)):
            self.specs.append(spec)
            given = steps.get(spec.name)
            try:
                self.studies[spec.name] = Study(
                    sub, threads, dt=None if given is None else given.dt, step=given,
                    model=self.model.with_vehicle(sub.vehicle))
            except ConfigError as exc:  # name the scenario's own key where it has one
                raise _in_scenario(exc, i, spec.name) from None
        self.names = list(self.studies)
        self._problem: DesignProblem | None = None
        self._base: LoadCaseEvaluation | None = baseline
        self._warnings: list[str] = []

    # ---------------------------------------------------------------- what it uses
    @property
    def warnings(self) -> list[str]:
        """The study's warnings and every scenario's, each prefixed with its name."""
        return self._warnings + [f"{n}: {w}" for n, st in self.studies.items()
                                 for w in st.warnings]

    def warn(self, message: str) -> None:
        """Record a warning about the study as a whole."""
        self._warnings.append(message)

    @property
    def step(self) -> dict[str, StepReport]:
        """Each scenario's step report."""
        return {n: st.step for n, st in self.studies.items()}

    @property
    def used_metrics(self) -> tuple[str, ...]:
        """Metrics the objective, any scenario's constraints or the sweep use."""
        o = self.cfg.optimize
        names = [k for k, w in o.weights.items() if w > 0]
        for st in self.studies.values():
            names += list(st.cfg.optimize.constraints)
        if self.cfg.pareto is not None:
            names += list(self.cfg.pareto.objectives)
        return tuple(dict.fromkeys(names))

    @property
    def limits(self) -> dict[str, tuple[float | None, float | None]]:
        """Limits on the aggregates (none in the config: its limits are per scenario)."""
        return {}

    @property
    def scenario_limits(self) -> list[dict[str, tuple[float | None, float | None]]]:
        """Each scenario's limits (metric units: optimize.constraints with its own merged
        on), config order."""
        return [st.limits for st in self.studies.values()]

    @property
    def weights(self) -> np.ndarray:
        """Scenario weights, scaled to sum to 1."""
        w = np.array([spec.weight for spec in self.specs])
        return w / w.sum()

    # ---------------------------------------------------------------- evaluations
    def baseline(self) -> LoadCaseEvaluation:
        """The vehicle's own design in every scenario (it normalises the aggregates)."""
        if self._base is None:
            self._base = self.evaluate(self.cfg.vehicle.design)
        return self._base

    def _aggregate(self, per: dict[str, dict[str, float]], base: dict[str, dict[str, float]]
                   ) -> dict[str, float]:
        names = [k for k in per[self.names[0]] if metric_info(k).objective]  # not sags, floors
        return aggregate([per[n] for n in self.names], [base[n] for n in self.names],
                         self.weights, self.cfg.optimize.aggregate, names)

    def evaluate(self, design: dict[str, float]) -> LoadCaseEvaluation:
        """Simulate a design in every scenario."""
        evs = {n: st.evaluate(design) for n, st in self.studies.items()}
        per = {n: ev.metrics for n, ev in evs.items()}
        base = per if self._base is None and design == self.cfg.vehicle.design else {
            n: e.metrics for n, e in self.baseline().scenarios.items()}
        return LoadCaseEvaluation(design=design_dict(design_vector(design)),
                                  metrics=self._aggregate(per, base), scenarios=evs)

    def scenario_metrics(self, p: np.ndarray) -> dict[str, dict[str, float]]:
        """Every metric of design ``p`` in every scenario (forward simulations)."""
        return {n: st.metrics(p) for n, st in self.studies.items()}

    def metrics(self, p: np.ndarray) -> dict[str, float]:
        """The aggregate of every metric of design ``p`` (forward simulations)."""
        base = {n: e.metrics for n, e in self.baseline().scenarios.items()}
        return self._aggregate(self.scenario_metrics(p), base)

    def objective(self, metrics: dict[str, float], baseline: dict[str, float],
                  weights: dict[str, float] | None = None,
                  scenarios: dict[str, dict[str, float]] | None = None) -> float:
        """``J`` of a design: from its aggregates (weighted sum), or from its scenarios'
        metrics (worst case: ``max_s sum_i w_i f_i^s / f_i^s(p0)``)."""
        weights = self.cfg.optimize.weights if weights is None else weights
        if self.cfg.optimize.aggregate == "worst_case":
            if scenarios is None:
                raise ValueError("the worst case needs each scenario's metrics")
            return max(self.scenario_J(scenarios, weights).values())
        return objective_value(metrics, weights, baseline)

    def scenario_J(self, scenarios: dict[str, dict[str, float]],
                   weights: dict[str, float] | None = None) -> dict[str, float]:
        """Each scenario's own ``J_s = sum_i w_i f_i^s / f_i^s(p0)`` (what the worst case
        takes the largest of)."""
        weights = self.cfg.optimize.weights if weights is None else weights
        base = self.baseline().scenarios
        return {n: objective_value(scenarios[n], weights, base[n].metrics) for n in self.names}

    # ---------------------------------------------------------------- the NLP
    def problem(self, extra_metrics: tuple[str, ...] = ()) -> DesignProblem:
        """The joint NLP of all scenarios, built on first use and then reused."""
        names = tuple(dict.fromkeys(self.used_metrics + tuple(extra_metrics)))
        if self._problem is None or not set(names) <= set(self._problem.metrics):
            blocks = [st.block(names) for st in self.studies.values()]
            for b, n in zip(blocks, self.names, strict=True):
                b.name = n
            base = self.baseline()
            norms = [{k: base.scenarios[n].metrics[k] if metric_info(k).objective else 1.0
                      for k in b.valued}
                     for n, b in zip(self.names, blocks, strict=True)]
            self._problem = DesignProblem(blocks, self.cfg.optimize.ipopt, self.threads,
                                          [spec.weight for spec in self.specs], norms,
                                          self.cfg.optimize.aggregate)
        return self._problem

    def initial_guess(self, prob: DesignProblem, design: dict[str, float]) -> np.ndarray:
        """Lifted variables of ``prob`` from simulations of ``design`` in every scenario."""
        p = design_vector(design)
        return prob.initial_guess([st.nlp_simulator.run(p) for st in self.studies.values()],
                                  p)

    def solve(self, prob: DesignProblem, **kw) -> Solution:
        """``prob.solve`` with every scenario's own limits, screened as
        :meth:`Study.solve` is."""
        kw = {**kw, "scenario_limits": self.scenario_limits}
        prob, sol = screened_solve(prob, [st.nlp_simulator for st in self.studies.values()],
                                   kw)
        self._problem = prob
        return sol

    def optimize(self, baseline: LoadCaseEvaluation | None = None,
                 weights: dict[str, float] | None = None,
                 limits: dict[str, tuple[float | None, float | None]] | None = None,
                 start: dict[str, float] | None = None) -> Solution:
        """Solve the load-case design problem from a simulated start.

        Parameters
        ----------
        baseline : LoadCaseEvaluation, optional
            The vehicle's design (its aggregates are 1, so it normalises nothing more).
        weights, limits : dict, optional
            Override the objective weights; limits on the aggregates.
        start : dict, optional
            Initial design (default ``optimize.start``, else the vehicle's design).
        """
        o = self.cfg.optimize
        weights = o.weights if weights is None else weights
        limits = self.limits if limits is None else limits
        start = start or o.start or static_start(self.cfg.vehicle.design, [
            (st.model.sprung_weight, lim) for st, lim in zip(self.studies.values(),
                                                            self.scenario_limits, strict=True)],
            o.bounds)
        prob = self.problem(tuple(weights) + tuple(limits))
        base = baseline or self.baseline()
        return self.solve(prob, weights=weights, f_norm=base.metrics, limits=limits,
                          bounds=o.bounds, w0=self.initial_guess(prob, start))

    def check(self, design: dict[str, float], label: str) -> dict[str, StepReport]:
        """Each scenario's discretisation error at ``design`` (:meth:`Study.check`)."""
        return {n: st.check(design, label) for n, st in self.studies.items()}


def _in_scenario(exc: ConfigError, i: int, name: str) -> ConfigError:
    """A scenario study's error, with the key path of the scenario list."""
    head = exc.path.split(".")[0]
    if exc.path == "scenario.T":
        return ConfigError(f"scenarios[{i}].T", exc.reason)
    if head in ("road", "moment"):
        return ConfigError(f"scenarios[{i}].{exc.path}", exc.reason)
    return ConfigError(exc.path, f"{exc.reason} (load case {name})")


def make_study(cfg: Config, threads: int | None = None) -> Study | LoadCaseStudy:
    """The study of a config: over its load cases if it lists scenarios."""
    return LoadCaseStudy(cfg, threads) if cfg.scenarios else Study(cfg, threads)
