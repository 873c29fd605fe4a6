"""Result objects: plain values, series and the resolved config, nothing live.

A :class:`Simulation` is one design in one scenario; a :class:`DesignRun` is one design in
every scenario of a study, with its aggregate metrics and ``J``; an
:class:`Optimization` holds the baseline's and the optimum's runs and the solver's
record. Writers and figures (:mod:`halfcar_opt.output`) read only these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from halfcar_opt.config.config import Config, ScenarioSpec
from halfcar_opt.names import DESIGN_UNITS, design_names, metric_info
from halfcar_opt.nlp.problem import Solution
from halfcar_opt.study.pareto import ParetoFront
from halfcar_opt.study.scenario import Limits, Scenario, ScenarioRun
from halfcar_opt.study.study import Evaluation, Study
from halfcar_opt.study.views import frequency_data, spring_rows


@dataclass(frozen=True)
class Simulation:
    """One design simulated over one scenario.

    Attributes
    ----------
    scenario : str
        The scenario's name (a config without ``scenarios:``: the study's name).
    design : dict
        ``{Kf, Kr, Cf, Cr}`` per corner (N/m, N s/m).
    metrics : dict
        Every metric by its result-file name (SI; units in :attr:`units`).
    static : dict
        Static axle loads (N).
    modes : dict
        Damped modes of the linearised model, ``{name: {f_Hz, zeta}}``.
    series : dict of str to ndarray
        Time histories: ``t`` (s), states, road inputs, outputs, at every grid node and
        every interior sample of every step.
    series_units : dict of str to str
        The unit of each series.
    warnings : list of str
        Physics warnings about the scenario (coarse step, unsettled horizon).
    accuracy : dict
        The step and how it was chosen, and the estimated relative discretisation error
        of every metric in use (:meth:`halfcar_opt.numerics.accuracy.StepReport.as_dict`).
    time_domain : dict
        With exact stationary statistics: the run's own estimates of those metrics.
    info : dict
        What the figures and tables need of the scenario: its limits, the static tyre
        loads, the first seat, the road's kinks and event window, the grid, the load
        case's vehicle and road, the statistics' method, the frequency responses
        (:func:`~halfcar_opt.study.views.frequency_data`) and the springs' table.
    """

    scenario: str
    design: dict[str, float]
    metrics: dict[str, float]
    static: dict[str, float]
    modes: dict[str, dict[str, float]]
    series: dict[str, np.ndarray] = field(repr=False)
    series_units: dict[str, str] = field(repr=False)
    warnings: list[str]
    accuracy: dict
    time_domain: dict[str, float] = field(default_factory=dict, repr=False)
    info: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def columns(self) -> dict[str, tuple[str, np.ndarray]]:
        """The series as ``{name: (unit, values)}``, the form of the figures and CSVs."""
        return {k: (self.series_units[k], v) for k, v in self.series.items()}

    @property
    def units(self) -> dict[str, str]:
        """Units of :attr:`design` and :attr:`metrics` entries."""
        return {**DESIGN_UNITS, **{k: metric_info(k).unit for k in self.metrics}}

    @property
    def limits(self) -> Limits:
        """The scenario's metric limits, ``{name: (min, max)}``."""
        return self.info["limits"]

    def to_pandas(self) -> Any:
        """The series as a ``pandas.DataFrame`` indexed by time, columns ``name [unit]``
        (needs pandas, which halfcar-opt does not itself depend on)."""
        import pandas as pd

        cols = {f"{k} [{self.series_units[k]}]": v for k, v in self.series.items() if k != "t"}
        return pd.DataFrame(cols, index=pd.Index(self.series["t"], name="t [s]"))


@dataclass(frozen=True)
class DesignRun:
    """One design in every scenario of a study.

    Attributes
    ----------
    design : dict
        ``{Kf, Kr, Cf, Cr}`` per corner (N/m, N s/m).
    metrics : dict
        The aggregate of each metric over the scenarios (with load cases: each
        scenario's value over the vehicle's own there; with one plain scenario, its
        metrics in SI).
    J : float
        The objective (``optimize.weights``) of the design.
    scenarios : dict of str to Simulation
        Each scenario's forward simulation.
    relative : bool
        Load cases: :attr:`metrics` are relative to the vehicle's own (else SI).
    scenario_J : dict of str to float
        Each scenario's own ``J_s = sum_i w_i f_i^s / f_i^s(p0)`` (what the worst case
        takes the largest of).

    With one scenario, :attr:`series`, :attr:`modes`, :attr:`static`, :attr:`accuracy`
    and :attr:`warnings` are that scenario's.
    """

    design: dict[str, float]
    metrics: dict[str, float]
    J: float
    scenarios: dict[str, Simulation] = field(repr=False)
    relative: bool = False
    scenario_J: dict[str, float] = field(default_factory=dict, repr=False)

    @property
    def only(self) -> Simulation:
        """The simulation of a one-scenario study."""
        if len(self.scenarios) != 1:
            raise ValueError(f"{len(self.scenarios)} scenarios ({', '.join(self.scenarios)}):"
                             " pick one from .scenarios[name]")
        return next(iter(self.scenarios.values()))

    series = property(lambda self: self.only.series, doc="The one scenario's series.")
    series_units = property(lambda self: self.only.series_units, doc="Their units.")
    columns = property(lambda self: self.only.columns, doc="``{name: (unit, values)}``.")
    modes = property(lambda self: self.only.modes, doc="The one scenario's modes.")
    static = property(lambda self: self.only.static, doc="Its static axle loads (N).")
    accuracy = property(lambda self: self.only.accuracy, doc="Its step and error estimate.")
    warnings = property(lambda self: self.only.warnings, doc="Its warnings.")
    to_pandas = property(lambda self: self.only.to_pandas, doc="Its series as a DataFrame.")

    @property
    def units(self) -> dict[str, str]:
        """Units of :attr:`design` and :attr:`metrics` entries (load cases: ``-``)."""
        return {**DESIGN_UNITS, **{k: "-" if self.relative else metric_info(k).unit
                                   for k in self.metrics}}


@dataclass(frozen=True)
class Optimization:
    """The optimum of a study's design problem, against the vehicle's own design.

    Attributes
    ----------
    config : Config
        The resolved config.
    relative : bool
        Load cases: the aggregate metrics are relative to the vehicle's own (else SI).
    baseline, optimum : DesignRun
        The vehicle's design and the returned design, both by forward simulation (on a
        failed solve, ``optimum`` is the last iterate: check :attr:`success`).
    J_baseline, J : float
        The objective of each.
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
    sensitivity : dict or None
        The derivatives of the optimal design and of ``J`` with respect to the config's
        numbers and the active limits; ``None`` after a failed solve or when not asked.
    problem : dict
        The NLP's size (variables, rows, intervals per scenario).
    warnings : list of str
        The study's warnings.
    """

    config: Config = field(repr=False)
    relative: bool
    baseline: DesignRun
    optimum: DesignRun
    success: bool
    status: str
    active: list[str]
    violated: list[str]
    solution: Solution = field(repr=False)
    sensitivity: dict | None = field(default=None, repr=False)
    problem: dict = field(default_factory=dict, repr=False)
    warnings: list[str] = field(default_factory=list, repr=False)

    @property
    def J_baseline(self) -> float:
        """The objective of the vehicle's design."""
        return self.baseline.J

    @property
    def J(self) -> float:
        """The objective of the returned design."""
        return self.optimum.J

    @property
    def design(self) -> dict[str, float]:
        """The returned design (per corner)."""
        return self.optimum.design


def simulation(sc: Scenario, run: ScenarioRun, spec: ScenarioSpec, weight: float = 1.0
               ) -> Simulation:
    """One scenario's run as data: its series and what its figures and tables need
    (``spec`` and ``weight``: the load case and its share of the aggregate)."""
    cols = sc.columns(run)
    v = sc.cfg.vehicle
    info = {"limits": sc.limits, "static_tyre_load": tuple(sc.model.static_tyre_load),
            "seat": (sc.model.filtered[:1] or (None,))[0],
            "kinks": sc.road.kinks(sc.cfg.scenario.T), "window": sc.event_window(),
            "grid": {"intervals": sc.grid.N, "dt": sc.dt, "dt_longest": float(sc.grid.h.max())},
            "vehicle": {k: getattr(v, k) for k in ("mass", "Iyy", "Lf", "Lr")},
            "road": sc.cfg.road, "moment": sc.cfg.moment, "T": sc.cfg.scenario.T,
            "statistics": sc.statistics(), "name": sc.cfg.name,
            "payload": spec.payload, "weight": float(weight), "parts": sc.model.parts,
            "road_point": sc.point_road(cols["t"][1]), "switches": run.trajectory.switches,
            "frequency": frequency_data(sc, run.design), "springs": spring_rows(sc, run.design)}
    return Simulation(scenario=sc.name, design=run.design, metrics=run.metrics,
                      static=run.static, modes=run.modes,
                      series={k: v for k, (_, v) in cols.items()},
                      series_units={k: u for k, (u, _) in cols.items()},
                      warnings=list(sc.warnings) + list(run.notes),
                      accuracy=sc.step.as_dict(), time_domain=dict(run.time_domain), info=info)


def design_run(study: Study, ev: Evaluation) -> DesignRun:
    """An evaluation of every scenario as data, with its ``J``."""
    return DesignRun(design=ev.design, metrics=ev.metrics, J=study.J(ev),
                     scenarios={n: simulation(sc, ev.scenarios[n], spec, w)
                                for (n, sc), spec, w in zip(study.scenarios.items(), study.specs,
                                                            study.scenario_weights, strict=True)},
                     relative=study.relative,
                     scenario_J=study.scenario_J({n: r.metrics for n, r in ev.scenarios.items()}))


@dataclass(frozen=True)
class ParetoRun:
    """A Pareto sweep: every point's record and the front.

    Attributes
    ----------
    objectives : tuple of str
        The swept metrics (with load cases: their aggregates).
    X, F : ndarray
        Designs ``(n, 4)`` (``Kf, Kr, Cf, Cr``) and objective values ``(n, m)`` of the
        front's points.
    records : list of dict
        Every solve (anchors, sweep points): id, status, design, metrics, limits.
    front : ParetoFront
        Hypervolume, reference point, utopia, nadir, knee.
    baseline : DesignRun
        The vehicle's own design (over load cases: its aggregates are the front's axes).
    wall_s : float
        Wall time of the sweep (s).
    utopia, nadir : dict
        The anchors' best and worst value of each objective.
    anchors : list of str
        The anchors' record ids.
    """

    objectives: tuple[str, ...]
    X: np.ndarray = field(repr=False)
    F: np.ndarray = field(repr=False)
    records: list[dict] = field(repr=False)
    front: ParetoFront = field(repr=False)
    baseline: DesignRun
    wall_s: float
    utopia: dict[str, float]
    nadir: dict[str, float]
    anchors: list[str]
    config: Config = field(repr=False)

    @property
    def hypervolume(self) -> float:
        """The front's hypervolume against :attr:`reference`."""
        return self.front.hypervolume

    @property
    def reference(self) -> np.ndarray:
        """The hypervolume's reference point."""
        return self.front.reference

    @property
    def knee(self) -> dict[str, float] | None:
        """The knee (the balanced design): its design and objective values, or ``None``."""
        if self.front.knee < 0:
            return None
        x = self.X[self.front.knee]
        return {**dict(zip(design_names(x), map(float, x), strict=True)),
                **dict(zip(self.objectives, map(float, self.F[self.front.knee]), strict=True))}
