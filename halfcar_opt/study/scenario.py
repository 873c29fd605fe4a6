"""One scenario (load case) of a study, built once: its model, road, grid, step and simulator.

Everything here is data in, data out: a :class:`Scenario` simulates designs and builds its
shooting block; the study (:mod:`halfcar_opt.study.study`) combines one or more of them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from halfcar_opt.config.config import Config, OptimizeConfig, ParetoConfig, comfort_seats
from halfcar_opt.model.metrics import (
    metric_set,
    metrics_from_samples,
    modal_analysis,
    needed_filters,
    static_loads,
)
from halfcar_opt.model.modes import ZETA_METRICS
from halfcar_opt.model.parts import parts_of
from halfcar_opt.model.road import RoadInput, make_profile, road_input
from halfcar_opt.model.vehicle import HalfCarModel, build_model, lean_model
from halfcar_opt.names import DESIGN_NAMES, design_names
from halfcar_opt.nlp.derivatives import compilable_steps
from halfcar_opt.nlp.problem import ShootingBlock
from halfcar_opt.numerics.accuracy import LADDER, Ladder, StepReport, choose_step
from halfcar_opt.numerics.checks import (
    LONGEST_STEP,
    box_corners,
    check_fade,
    check_horizon,
    check_run_size,
    check_step,
    largest_stable_step,
    with_fade,
)
from halfcar_opt.numerics.integrate import Grid, Simulator, Trajectory
from halfcar_opt.numerics.stationary import Stationary

#: The parts' first smoothing width in the NLP (dimensionless, :data:`~halfcar_opt.
#: model.parts.WIDTH_SCALES`). The smoothing keeps each law's area, so it moves a
#: metric by O(delta^2): below 1e-5 on the Avalon over the hump at 1e-2, where the
#: NLP's grid (a switch inside a step) costs more; where the check at the optimum
#: finds the width's part above tol/2, the homotopy shrinks it.
DELTA0 = 1e-2

def nonlinear_reason(model: HalfCarModel, tr: Trajectory) -> str | None:
    """Why a run is outside the linear range that exact stationary statistics need
    (docs/model.md): asymmetric or knee dampers, a wheel that lifts off, a bump stop
    reached; ``None`` if it is inside."""
    st, sw = model.parts.structure, tr.switches or {}
    if st.asymmetric or st.knee:
        return "the dampers are asymmetric or have a knee"
    if any(len(v) for k, v in sw.items() if k.startswith("tyre_")):
        return "a wheel lifts off"
    if any(len(v) for k, v in sw.items() if k.startswith("stop_")):
        return "a bump stop is reached"
    return None


#: ``{name: (min, max)}`` limits on metrics, ``None`` for no bound.
Limits = dict[str, tuple[float | None, float | None]]


def design_vector(design: dict[str, float]) -> np.ndarray:
    """``{Kf, Kr, Cf, Cr[, Rf, Rr]}`` -> ``p`` in :func:`~halfcar_opt.names.design_names`
    order."""
    return np.array([float(design[k]) for k in design_names(design)])


def design_dict(p: np.ndarray) -> dict[str, float]:
    """``p`` -> ``{Kf, Kr, Cf, Cr[, Rf, Rr]}`` (plain floats)."""
    p = np.asarray(p, dtype=float).ravel()
    return {k: float(v) for k, v in zip(design_names(p), p, strict=True)}


def metrics_in_use(o: OptimizeConfig, constraints: list[dict], pareto: ParetoConfig | None
                   ) -> tuple[str, ...]:
    """The metrics an objective, limits and a sweep use, in that order: those with a
    positive weight in ``o``, the names of every limit set in ``constraints``, the sweep's
    objectives. The one definition of "the metrics in use" (a scenario's step is chosen
    for them; the NLP carries them)."""
    names = [k for k, w in o.weights.items() if w > 0]
    for c in constraints:
        names += list(c)
    if pareto is not None:
        names += list(pareto.objectives)
    return tuple(dict.fromkeys(names))


@dataclass(frozen=True)
class ScenarioRun:
    """A design simulated over one scenario, with all its metrics.

    Attributes
    ----------
    design : dict
        ``{Kf, Kr, Cf, Cr}`` per corner (N/m, N s/m).
    metrics : dict
        Every metric of the scenario's model, SI.
    static : dict
        Static axle loads (N); the static deflections are in ``metrics``.
    modes : dict
        Damped modes of the linearised model: ``{name: {f_Hz, zeta, shape, ...}}``
        (:func:`~halfcar_opt.model.modes.modal_analysis`).
    trajectory : Trajectory
        The time histories.
    time_domain : dict
        With exact stationary statistics: the time-domain estimates of the metrics taken
        from them (the run over the realisation), to compare.
    notes : list of str
        What the reader must know about these metrics (a run outside the linear range
        where exact statistics were asked).
    """

    design: dict[str, float]
    metrics: dict[str, float]
    static: dict[str, float]
    modes: dict[str, dict[str, float]]
    trajectory: Trajectory = field(repr=False)
    time_domain: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


class Scenario:
    """The model, inputs, grid and simulator of one scenario, built once.

    Parameters
    ----------
    cfg : Config
        A validated single-scenario config (a load case: :func:`~halfcar_opt.config.config.
        scenario_configs`).
    name : str
        The scenario's name (for messages and result files).
    metrics : tuple of str
        The metrics in use here (:func:`metrics_in_use`): the automatic step is chosen
        for them, and the optimum's error is estimated for them.
    dt : float, optional
        Use this RK4 step (s) instead of ``scenario.dt`` (or its automatic choice): the
        refinement of an optimum that missed ``tol`` builds its scenario so.
    step : StepReport, optional
        The report to carry on with such a ``dt`` (how the step came about).
    model : HalfCarModel, optional
        The model, already built (a load case: the study's model with the laden vehicle's
        numbers, :meth:`HalfCarModel.with_vehicle`).

    Raises
    ------
    ConfigError
        A step RK4 cannot take, a horizon that misses the event.
    """

    def __init__(self, cfg: Config, name: str, metrics: tuple[str, ...],
                 dt: float | None = None, step: StepReport | None = None,
                 model: HalfCarModel | None = None) -> None:
        self.cfg, self.name, self.used_metrics = cfg, name, tuple(metrics)
        self.model: HalfCarModel = model or build_model(cfg.vehicle, cfg.model,
                                                         comfort_seats(cfg),
                                                         parts=parts_of(cfg))
        cfg = self.cfg = with_fade(cfg, self.model)  # a random road's default fade-in
        self.road: RoadInput = road_input(cfg)
        #: The exact stationary statistics of a random road (``statistics: exact``): the
        #: RMS metrics come from them, the peaks and the VDV from the run.
        exact = cfg.road.kind == "iso8608" and cfg.road.statistics == "exact"
        self.stationary: Stationary | None = (
            Stationary(self.model, cfg.road, contact_length=cfg.vehicle.contact_length or 0.0)
            if exact else None)
        T, p0 = cfg.scenario.T, design_vector(cfg.design)
        self.ladder = Ladder(self.model, self.road, T)
        #: Physics warnings about the scenario (coarse step, unsettled horizon), one line each.
        self.warnings: list[str] = check_horizon(self.model, self.road, T, p0)
        self.warnings += check_fade(self.model, cfg.road, p0)
        auto = cfg.scenario.dt == "auto"
        # the size, before anything of it is allocated (auto: at the ladder's longest step)
        first = LADDER[0] if auto and dt is None else float(dt or cfg.scenario.dt)
        check_run_size(int(T / first), cfg.road)
        #: Why the RMS metrics come from the run although ``statistics: exact`` was asked
        #: (a part outside its linear range), else ``None``.
        self.statistics_note: str | None = None
        if self.stationary is not None and self.model.parts.structure.any:
            probe = min(first, self.road.max_step)  # coarse: only whether a part switches
            check_run_size(int(T / probe), cfg.road)
            why = nonlinear_reason(self.model, self.ladder.simulator(float(probe)).run(p0))
            if why:
                self.stationary = None
                self.statistics_note = (f"road.statistics: exact holds for a linear car "
                                        f"only; {why} for the vehicle's design, so the RMS "
                                        f"metrics come from the run")
                self.warnings.append(self.statistics_note)
        if dt is None and auto:
            # stable for every design the optimiser may visit, then as coarse as tol allows
            corners = box_corners(cfg.optimize.bounds, DESIGN_NAMES)
            h_stable, _ = largest_stable_step(self.model, [*corners, p0])
            start = design_vector(cfg.optimize.start or cfg.design)
            step = choose_step(self.ladder, start, self._timed(self.used_metrics),
                               cfg.scenario.tol, h_stable / LONGEST_STEP, self.road.max_step)
            dt = step.dt
            check_run_size(int(T / dt), cfg.road)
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
        self._nlp_sims: dict = {}
        #: The smoothing width of the parts in the NLP (dimensionless, :data:`~halfcar_opt.
        #: model.parts.WIDTH_SCALES`); the homotopy of :mod:`~halfcar_opt.study.optimum`
        #: shrinks it. Without switching parts it is 0 (the model is smooth).
        self.delta: float = 0.0
        if self.model.active_switches():
            self.delta = (self.step.delta if self.step.delta is not None
                          else DELTA0)
            self.step.delta = self.delta
        self.nlp_simulator: Simulator = self.nlp_model(())[1]
        self._box_checked = auto  # an automatic step is stable over the whole box

    @property
    def limits(self) -> Limits:
        """This scenario's metric limits as ``{name: (min, max)}`` (metric units)."""
        return {k: (v.min, v.max) for k, v in self.cfg.optimize.constraints.items()}

    @property
    def sprung_weight(self) -> tuple[float, float]:
        """The sprung weight on each axle (N), for the static start."""
        return self.model.sprung_weight

    def estimate_error(self, design: dict[str, float], label: str) -> StepReport:
        """Estimate the discretisation error of every metric in use at ``design`` (a run
        at half the step) and record it in :attr:`step` as checked at ``label``."""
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

    def lean_model(self, metrics: tuple[str, ...]) -> HalfCarModel:
        """The scenario's model with only the comfort filters ``metrics`` read, at the
        parts' smoothing width."""
        return lean_model(self.model, *needed_filters(self.model, metrics)).with_width(
            self.delta)

    def nlp_model(self, metrics: tuple[str, ...]) -> tuple[HalfCarModel, Simulator]:
        """The model an NLP over ``metrics`` needs and its simulator on this grid: the
        scenario's model with only the comfort filters those metrics read (a filter the
        report alone needs is 8 states at every node of the NLP for nothing)."""
        m = self.lean_model(metrics)
        key = (m.filtered, m.pitch_filter, self.delta)
        if key not in self._nlp_sims:
            self._nlp_sims[key] = Simulator(m, self.grid)
        return m, self._nlp_sims[key]

    def block(self, metrics: tuple[str, ...]) -> ShootingBlock:
        """This scenario's shooting block for ``metrics`` (scaled by a simulation of the
        vehicle's own design), on :meth:`nlp_model`; :attr:`nlp_simulator` becomes its
        simulator. A block without shooting (exact stationary and design metrics alone)
        is built on :meth:`lean_model` with no simulator and no run."""
        shoots = metric_set(self.model).shoots(metrics, self.exact)
        if shoots and not self._box_checked:  # the optimiser may visit the whole box
            self.warnings += check_step(
                self.model, self.dt, float(self.grid.h.max()),
                box_corners(self.cfg.optimize.bounds, DESIGN_NAMES),
                "the design box (optimize.bounds)")
            self._box_checked = True
        p0 = design_vector(self.cfg.design)
        if shoots:  # a block without shooting needs neither a simulator nor a run
            model, self.nlp_simulator = self.nlp_model(metrics)
        else:
            model = self.lean_model(metrics)
        # the scenario's own exact statistics: the block's model differs from it only in
        # filter states (and smoothing widths), which the linear car's form does not read
        st = self.stationary
        steps = self.cfg.optimize.shooting_steps
        auto = steps == "auto"  # built on one step first: that measures the kernels' size
        block = ShootingBlock(model, self.grid, self.cfg.scenario.T, metrics,
                              self.nlp_simulator.run(p0) if shoots else None, p0,
                              1 if auto else steps,
                              name=self.name, stationary=st, speed=self.cfg.road.speed)
        most = compilable_steps(block) if auto else 1
        return block.rebuilt(steps=most) if most != 1 else block

    def metrics(self, p: np.ndarray) -> dict[str, float]:
        """All metrics of design ``p`` by forward simulation (cheap: no modal analysis);
        with exact statistics, the RMS metrics are the stationary ones."""
        out = self.ladder.metrics(self.dt, p)
        if self.stationary is not None:
            out.update(self.stationary.metrics(p))
        return out

    def nlp_grid_metrics(self, p: np.ndarray) -> dict[str, float]:
        """Every metric of ``p`` on the NLP's grid with the exact laws (width 0): what the
        NLP's discretisation gives without the smoothing."""
        tr = Simulator(self.model.with_width(0.0), self.grid).run(p)
        out = metrics_from_samples(metric_set(self.model), tr.q, tr.s_samples,
                                   tr.design_values, self.cfg.scenario.T)
        if self.stationary is not None:
            out.update(self.stationary.metrics(p))
        return out

    def evaluate(self, design: dict[str, float]) -> ScenarioRun:
        """Simulate a design and collect metrics, static quantities and modes."""
        p = design_vector(design)
        tr = self.simulator.run(p)
        met = metrics_from_samples(metric_set(self.model), tr.q, tr.s_samples,
                                   tr.design_values, self.cfg.scenario.T)
        timed, notes = {}, []
        why = nonlinear_reason(self.model, tr) if self.stationary is not None else None
        if why:  # the frequency response does not hold for this run: the run's values
            notes.append(f"RMS metrics from the run, not the exact statistics: {why}")
        elif self.stationary is not None:
            exact = self.stationary.metrics(p)
            timed = {k: met[k] for k in exact}
            met.update(exact)
        modes = modal_analysis(self.model, p)
        for k, mode in ZETA_METRICS.items():  # the NLP's branch against the eigen-analysis
            if k in met and mode in modes and abs(met[k] - modes[mode]["zeta"]) > 1e-6:
                notes.append(f"{k} = {met[k]:.6g} follows the vehicle's own {mode} mode, "
                             f"which here has mixed with another (the eigen-analysis names "
                             f"a mode of zeta {modes[mode]['zeta']:.6g} {mode})")
        return ScenarioRun(design=design_dict(p), metrics=met, static=static_loads(self.model),
                           modes=modes, trajectory=tr, time_domain=timed, notes=notes)

    def columns(self, run: ScenarioRun) -> dict[str, tuple[str, np.ndarray]]:
        """Columns for ``timeseries.csv`` and the figures: ``{name: (unit, values)}``.

        One row at every grid node and at every interior sample point of every step
        (:meth:`Simulator.dense`): the samples the peak metrics are taken from. Inputs and
        outputs at a node are right-hand limits (the last node: left).
        """
        t, x, u, y = self.simulator.dense(run.trajectory, design_vector(run.design))
        cols: dict[str, tuple[str, np.ndarray]] = {"t": ("s", t)}
        m = self.model
        for names, units, values in ((m.state_names, m.state_units, x),
                                     (m.input_names, m.input_units, u),
                                     (m.output_names, m.output_units, y)):
            cols.update({n: (un, v) for n, un, v in zip(names, units, values, strict=True)})
        return cols

    def point_road(self, t: np.ndarray) -> np.ndarray | None:
        """The profile itself under each axle at ``t`` (rows ``h_f, h_r``, m), where the
        tyre sees it through a footprint (``None``: point contact, the input is it)."""
        if not self.model.parts.contact_length:
            return None
        point = dataclasses.replace(self.road, profile=make_profile(self.cfg.road))
        return point.evaluate(t)[[0, 2]]

    def event_window(self) -> tuple[float, float] | None:
        """Time window (s) around the road event, for zoomed figures (``None``: no event,
        as on a random road, which is all event)."""
        if self.cfg.road.kind == "iso8608":
            return None
        k = self.road.kinks(self.cfg.scenario.T)
        k = k[k != self.cfg.moment.t_on] if self.cfg.moment.M0 else k
        if not len(k):
            return None
        return max(0.0, k[0] - 0.3), min(self.cfg.scenario.T, k[-1] + 1.5)

    def statistics(self) -> dict | None:
        """How the exact stationary statistics were computed (``None``: no such metrics)."""
        st = self.stationary
        if st is None:
            return None
        return {"method": "exact stationary (frequency response x ISO 8608 PSD over the band)",
                "metrics": list(st.names), "band_cycles_per_m": list(st.road.band),
                "frequency_nodes": len(st.n), "panels_per_decade": st.per_decade}
