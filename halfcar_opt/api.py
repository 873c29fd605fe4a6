"""The Python API: a study's computations as functions that return result objects.

    >>> import halfcar_opt as hc
    >>> cfg = hc.load_config("configs/avalon_paper.yaml")
    >>> run = hc.simulate(cfg)                      # the vehicle's own design
    >>> run.metrics["a_rms"], run.units["a_rms"]    # (1.1231..., 'm/s^2')
    >>> opt = hc.optimize(cfg)                      # IPOPT; opt.optimum is re-simulated
    >>> opt.optimum.design, opt.J, opt.status
    >>> opt.optimum.series["zdd"]                   # numpy array; .series_units["zdd"]

Every function validates its config exactly as the command line does (a config made with
``dataclasses.replace`` included) and raises :class:`ConfigError` naming the key path. The
command line (:mod:`halfcar_opt.commands`) writes its bundles from these same objects.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_opt.config.config import Config, ConfigError, ParetoConfig, load_config, validate
from halfcar_opt.names import DESIGN_NAMES, DESIGN_UNITS, metric_info
from halfcar_opt.nlp.problem import Solution
from halfcar_opt.nlp.sensitivity import sensitivities
from halfcar_opt.study.loadcase import LoadCaseEvaluation, LoadCaseStudy, make_study
from halfcar_opt.study.pareto import ParetoFront, make_front
from halfcar_opt.study.scenario import Evaluation, Study

__all__ = ["ConfigError", "LoadCaseOptimization", "Optimization", "ParetoRun", "Simulation",
           "load_config", "optimize", "pareto", "simulate"]


@dataclass(frozen=True)
class Simulation:
    """One design simulated over the scenario.

    Attributes
    ----------
    design : dict
        ``{Kf, Kr, Cf, Cr}`` per corner (N/m, N s/m).
    metrics : dict
        Every metric by its result-file name (SI; units in :attr:`units`).
    static : dict
        Static axle loads (N).
    modes : dict
        Damped modes of the linearised model, ``{name: {f_Hz, zeta}}``.
    series : dict of str to ndarray
        Time histories on the grid: ``t`` (s), states, road inputs, outputs.
    series_units : dict of str to str
        The unit of each series.
    warnings : list of str
        Physics warnings about the scenario (coarse step, unsettled horizon).
    accuracy : dict
        The step and how it was chosen, and the estimated relative discretisation error
        of every metric in use (:meth:`halfcar_opt.numerics.accuracy.StepReport.as_dict`).
    """

    design: dict[str, float]
    metrics: dict[str, float]
    static: dict[str, float]
    modes: dict[str, dict[str, float]]
    series: dict[str, np.ndarray] = field(repr=False)
    series_units: dict[str, str] = field(repr=False)
    warnings: list[str]
    accuracy: dict
    study: Study = field(repr=False, compare=False)
    evaluation: Evaluation = field(repr=False, compare=False)

    @property
    def columns(self) -> dict[str, tuple[str, np.ndarray]]:
        """The series as ``{name: (unit, values)}``, the form of the figures and CSVs."""
        return {k: (self.series_units[k], v) for k, v in self.series.items()}

    @property
    def units(self) -> dict[str, str]:
        """Units of :attr:`design` and :attr:`metrics` entries."""
        return {**DESIGN_UNITS, **{k: metric_info(k).unit for k in self.metrics}}

    def to_pandas(self) -> Any:
        """The series as a ``pandas.DataFrame`` indexed by time, columns ``name [unit]``
        (needs pandas, which halfcar-opt does not itself depend on)."""
        import pandas as pd

        cols = {f"{k} [{self.series_units[k]}]": v for k, v in self.series.items() if k != "t"}
        return pd.DataFrame(cols, index=pd.Index(self.series["t"], name="t [s]"))


@dataclass(frozen=True)
class Optimization:
    """The optimum of a study's design problem, against the vehicle's own design.

    Attributes
    ----------
    baseline, optimum : Simulation
        The vehicle's design and the returned design, both by forward simulation (on a
        failed solve, ``optimum`` is the last iterate: check :attr:`success`).
    J_baseline, J : float
        The objective of each (``J = sum_i w_i f_i / f_i(baseline)``).
    success : bool
        Whether IPOPT converged.
    status : str
        IPOPT's return status.
    active : list of str
        Bounds and limits that hold with equality at the optimum.
    violated : list of str
        Limits the returned design does not meet (empty on success).
    solution : Solution
        The solver's record (iterations, times, history, multipliers).
    """

    baseline: Simulation
    optimum: Simulation
    J_baseline: float
    J: float
    success: bool
    status: str
    active: list[str]
    violated: list[str]
    solution: Solution = field(repr=False)
    sensitivity: dict | None = field(default=None, repr=False)


@dataclass(frozen=True)
class LoadCaseOptimization:
    """The optimum of a load-case study: one design for every scenario.

    Attributes
    ----------
    design_baseline, design : dict
        The vehicle's design and the returned design (per corner).
    baseline, optimum : dict of str to Simulation
        Each scenario's forward simulation of the two designs.
    aggregate_baseline, aggregate : dict
        The aggregate of each metric over the scenarios (``optimize.aggregate``; each
        scenario's value over the vehicle's own there, so the baseline's are 1).
    J_baseline, J : float
        The objective of each.
    success, status, active, violated, solution
        As in :class:`Optimization`; the active and violated limits name their scenario.
    sensitivity : dict
        The derivatives of the optimal design and of ``J`` with respect to the vehicle's
        and the scenarios' numbers and the active limits
        (:func:`halfcar_opt.nlp.sensitivity.sensitivities`); ``None`` after a failed solve.
    study : LoadCaseStudy
        The study (its scenarios' studies, the NLP).
    """

    design_baseline: dict[str, float]
    design: dict[str, float]
    baseline: dict[str, Simulation] = field(repr=False)
    optimum: dict[str, Simulation] = field(repr=False)
    aggregate_baseline: dict[str, float] = field(repr=False)
    aggregate: dict[str, float] = field(repr=False)
    J_baseline: float
    J: float
    success: bool
    status: str
    active: list[str]
    violated: list[str]
    solution: Solution = field(repr=False)
    sensitivity: dict | None = field(repr=False)
    study: LoadCaseStudy = field(repr=False, compare=False)


@dataclass(frozen=True)
class ParetoRun:
    """A Pareto sweep: every point's record and the front.

    Attributes
    ----------
    objectives : tuple of str
        The swept metrics.
    X, F : ndarray
        Designs ``(n, 4)`` (``Kf, Kr, Cf, Cr``) and objective values ``(n, m)`` of the
        front's points.
    records : list of dict
        Every solve (anchors, sweep points): id, status, design, metrics, limits.
    front : ParetoFront
        Hypervolume, reference point, utopia, nadir, knee.
    baseline : Simulation or LoadCaseEvaluation
        The vehicle's own design (over load cases: its evaluation in every scenario,
        whose aggregates are the front's axes).
    wall_s : float
        Wall time of the sweep (s).
    """

    objectives: tuple[str, ...]
    X: np.ndarray = field(repr=False)
    F: np.ndarray = field(repr=False)
    records: list[dict] = field(repr=False)
    front: ParetoFront = field(repr=False)
    baseline: Simulation | LoadCaseEvaluation
    wall_s: float
    utopia: dict[str, float]
    nadir: dict[str, float]
    anchors: list[str]


def _as_config(cfg: Config | str | Path) -> Config:
    return load_config(cfg) if isinstance(cfg, str | Path) else validate(cfg)


def design_of(cfg: Config, design: dict[str, float] | None) -> dict[str, float]:
    """A full design: the vehicle's, with ``design``'s entries over it, checked as the
    config's own ``vehicle.Kf`` ... are.

    Raises
    ------
    ConfigError
        ``design.<name>``: an unknown name or a bad value.
    """
    design = dict(design or {})
    for k in design:
        if k not in DESIGN_NAMES:
            raise ConfigError(f"design.{k}", f"unknown, expected one of {', '.join(DESIGN_NAMES)}")
    # a design to simulate need not lie in the optimiser's box: pin the start (which
    # does) so that only the values themselves are checked
    opt = dataclasses.replace(cfg.optimize, start=cfg.optimize.start or cfg.vehicle.design)
    try:
        vehicle = validate(dataclasses.replace(
            cfg, vehicle=dataclasses.replace(cfg.vehicle, **design), optimize=opt)).vehicle
    except ConfigError as exc:
        raise ConfigError(exc.path.replace("vehicle.", "design.", 1), exc.reason) from None
    return vehicle.design


def _simulation(study: Study, ev: Evaluation) -> Simulation:
    cols = study.timeseries(ev)
    return Simulation(design=ev.design, metrics=ev.metrics, static=ev.static, modes=ev.modes,
                      series={k: v for k, (_, v) in cols.items()},
                      series_units={k: u for k, (u, _) in cols.items()},
                      warnings=list(study.warnings), accuracy=study.step.as_dict(),
                      study=study, evaluation=ev)


def simulate(cfg: Config | str | Path, design: dict[str, float] | None = None,
             study: Study | None = None) -> Simulation | dict[str, Simulation]:
    """Simulate a design (default: the vehicle's own) over the config's scenario; over
    each of its load cases (``{name: Simulation}``) if it lists scenarios.

    Parameters
    ----------
    cfg : Config or path
        A config (validated here) or the path of a YAML config.
    design : dict, optional
        Some or all of ``Kf, Kr, Cf, Cr`` (per corner, N/m and N s/m) over the vehicle's.
    study : Study, optional
        A study of ``cfg`` already built (to reuse its model and grid).
    """
    study = study or make_study(_as_config(cfg))
    design = design_of(study.cfg, design)
    if isinstance(study, LoadCaseStudy):
        study.check(design, "simulated design")
        ev = study.evaluate(design)
        return {n: _simulation(st, ev.scenarios[n]) for n, st in study.studies.items()}
    study.check(design, "simulated design")
    return _simulation(study, study.evaluate(design))


def violations(study: Study, metrics: dict[str, float]) -> list[str]:
    """The config's metric limits that a simulated design does not meet."""
    out = []
    for k, (lo, hi) in study.limits.items():
        v = metrics[k]
        if lo is not None and v < lo:
            out.append(f"{k} = {v:.6g} < {lo:.6g}")
        if hi is not None and v > hi:
            out.append(f"{k} = {v:.6g} > {hi:.6g}")
    return out


def optimize(cfg: Config | str | Path, study: Study | LoadCaseStudy | None = None,
             sensitivity: bool = True) -> Optimization | LoadCaseOptimization:
    """Solve the config's design problem with IPOPT and re-simulate the result.

    The objective, limits, bounds and start come from ``cfg.optimize``. A failed solve
    does not raise: :attr:`Optimization.success` is ``False`` and ``status`` says why.
    The optimum is checked on half the step; with ``scenario.dt: auto`` a check that
    misses ``scenario.tol`` halves the step and solves again from the coarse optimum
    (at most :data:`MAX_REFINEMENTS` times). ``Optimization.baseline.study.step`` says
    what was done and how accurate every metric is.

    A config with ``scenarios:`` is solved over all its load cases at once and returns a
    :class:`LoadCaseOptimization`. With ``sensitivity`` (default) the optimum's
    derivatives with respect to the config's numbers and its active limits come too.
    """
    if study is None:
        study = make_study(_as_config(cfg))
    if isinstance(study, LoadCaseStudy):
        return optimize_loadcases(study, sensitivity)
    base = study.evaluate(study.cfg.vehicle.design)
    sol = study.optimize(base)
    step = study.check(sol.design, "optimum")
    while (step.auto and sol.success and step.worst > step.tol
           and step.refinements < MAX_REFINEMENTS):
        step = dataclasses.replace(step, dt=study.dt / 2, refinements=step.refinements + 1)
        study = Study(study.cfg, study.threads, dt=step.dt, step=step)
        base = study.evaluate(study.cfg.vehicle.design)
        sol = study.optimize(base, start=sol.design)  # warm: from the coarse optimum
        step = study.check(sol.design, "optimum")
    sens = _sensitivity(study, sol, base.metrics) if sensitivity and sol.success else None
    return optimization(study, base, sol, sens)


def _sensitivity(study: Study | LoadCaseStudy, sol: Solution, f_norm: dict[str, float]
                 ) -> dict | None:
    """The optimum's sensitivities, or ``None`` with a warning where the KKT system at
    the solution is singular (a degenerate active set: the optimum is not a smooth
    function of the numbers there)."""
    try:
        return sensitivities(study.problem(), sol, study.cfg, study.cfg.optimize.weights,
                             f_norm)
    except RuntimeError as exc:
        study.warn(f"no sensitivities: the KKT system at the optimum is singular "
                              f"({str(exc).splitlines()[-1][:80]})")
        return None


def optimize_loadcases(study: LoadCaseStudy, sensitivity: bool = True) -> LoadCaseOptimization:
    """Solve a load-case study's joint problem and re-simulate the result in every
    scenario. The optimum is checked on half of each scenario's step; a scenario with
    ``dt: auto`` whose check misses ``tol`` gets half the step and the joint problem is
    solved again from the optimum (at most :data:`MAX_REFINEMENTS` times)."""
    base = study.baseline()
    sol = study.optimize(base)
    for _ in range(MAX_REFINEMENTS):
        reports = study.check(sol.design, "optimum")
        coarse = {n: r for n, r in reports.items()
                  if r.auto and sol.success and r.worst > r.tol}
        if not coarse:
            break
        steps = {**reports, **{n: dataclasses.replace(r, dt=r.dt / 2,
                                                      refinements=r.refinements + 1)
                               for n, r in coarse.items()}}
        study = LoadCaseStudy(study.cfg, study.threads, steps=steps)
        base = study.baseline()
        sol = study.optimize(base, start=sol.design)  # warm: from the coarse optimum
    opt = study.evaluate(sol.design)
    viol = [f"{n}: {v}" for n, st in study.studies.items()
            for v in violations(st, opt.scenarios[n].metrics)]
    sens = _sensitivity(study, sol, base.metrics) if sensitivity and sol.success else None
    per = {n: e.metrics for n, e in base.scenarios.items()}
    return LoadCaseOptimization(
        design_baseline=base.design, design=opt.design,
        baseline={n: _simulation(st, base.scenarios[n]) for n, st in study.studies.items()},
        optimum={n: _simulation(st, opt.scenarios[n]) for n, st in study.studies.items()},
        aggregate_baseline=base.metrics, aggregate=opt.metrics,
        J_baseline=study.objective(base.metrics, base.metrics, scenarios=per),
        J=study.objective(opt.metrics, base.metrics,
                          scenarios={n: e.metrics for n, e in opt.scenarios.items()}),
        success=sol.success, status=sol.status, active=sol.active, violated=viol,
        solution=sol, sensitivity=sens, study=study)


#: Grid halvings :func:`optimize` may make after an optimum fails the accuracy check.
MAX_REFINEMENTS = 3


def optimization(study: Study, base: Evaluation, sol: Solution,
                 sensitivity: dict | None = None) -> Optimization:
    """Package a solve: re-simulate its design (the forward simulator is the judge)."""
    opt = study.evaluate(sol.design)
    return Optimization(
        baseline=_simulation(study, base), optimum=_simulation(study, opt),
        J_baseline=study.objective(base.metrics, base.metrics),
        J=study.objective(opt.metrics, base.metrics), success=sol.success, status=sol.status,
        active=sol.active, violated=violations(study, opt.metrics), solution=sol,
        sensitivity=sensitivity)


def with_default_sweep(cfg: Config) -> Config:
    """The config, with the default sweep (``a_rms, l_rms, d_max``) if it has none."""
    return cfg if cfg.pareto is not None else dataclasses.replace(cfg, pareto=ParetoConfig())


def pareto(cfg: Config | str | Path, journal: str | Path | None = None, *, workers: int = 1,
           dask: str | None = None, resume: bool = False, quiet: bool = True,
           study: Study | None = None) -> ParetoRun:
    """Run the config's Pareto sweep (the default sweep if it has no ``pareto:``).

    Parameters
    ----------
    journal : path, optional
        Where finished points are journalled (for ``resume``); default a temporary file.
    workers : int
        Worker processes (1: this process).
    dask : str, optional
        A Dask scheduler address or ``local``.
    resume : bool
        Keep the journal's finished points.
    quiet : bool
        No progress line.
    """
    import contextlib
    import tempfile

    from halfcar_opt.study.sweep import SweepContext, run_sweep

    cfg = with_default_sweep(_as_config(cfg))
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError("workers", f"must be an integer >= 1, got {workers!r}")
    study = (study if study is not None and study.cfg.pareto == cfg.pareto
             else make_study(cfg))
    base = study.evaluate(cfg.vehicle.design)
    # every worker solves on the study's grids: their steps are given, not chosen again
    if isinstance(study, Study):
        fixed = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario,
                                                                      dt=study.dt))
    else:
        fixed = dataclasses.replace(cfg, scenarios=tuple(
            dataclasses.replace(sc, dt=study.studies[sc.name].dt) for sc in cfg.scenarios))
    SweepContext.prime(study, base, fixed)
    t0 = time.perf_counter()
    place = (contextlib.nullcontext(str(Path(journal).parent)) if journal is not None
             else tempfile.TemporaryDirectory())  # a journal of the caller's, or a throwaway
    with place as tmp:
        path = Path(journal) if journal is not None else Path(tmp) / "journal.jsonl"
        res = run_sweep(fixed, path, workers=workers, dask=dask, resume=resume, quiet=quiet)
    obj = tuple(cfg.pareto.objectives)
    ref = None if cfg.pareto.reference is None else [cfg.pareto.reference[k] for k in obj]
    front = make_front(res.records, obj, np.array([res.utopia[k] for k in obj]),
                       np.array([res.nadir[k] for k in obj]), ref)
    return ParetoRun(objectives=obj, X=front.X, F=front.F, records=res.records, front=front,
                     baseline=(_simulation(study, base) if isinstance(study, Study)
                               else base), wall_s=time.perf_counter() - t0,
                     utopia=res.utopia, nadir=res.nadir, anchors=res.anchors)
