"""Accuracy control of the grid: the discretisation error of every metric, estimated by
step doubling, and the RK4 step chosen for a tolerance (``scenario.dt: auto``).

The error of a metric on a step ``h`` is estimated from the same run at ``h/2``:
``err(h) ~ |m(h) - m(h/2)| * 2^q / (2^q - 1)``. The integrals converge at ``q = 4``,
the sampled peaks at ``q >= 2`` (a peak between two samples), so the bound takes
``q = 2`` (the factor 4/3), which is safe for both. Errors are relative to the metric's
own size, except the smallest tyre load, which may cross zero: it is relative to the
static tyre load.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from halfcar_opt.model.metrics import DESIGN, metric_set, metrics_from_samples
from halfcar_opt.model.parts import WIDTH_SCALES
from halfcar_opt.model.road import RoadInput
from halfcar_opt.model.vehicle import HalfCarModel
from halfcar_opt.numerics.events import EventSimulator
from halfcar_opt.numerics.integrate import Simulator, make_grid

#: Step-doubling factor 2^q / (2^q - 1) for the slowest-converging metrics (q = 2).
DOUBLING = 4 / 3
#: The ladder of steps (s) that ``dt: auto`` chooses from, coarsest first: rungs 1.25-1.5x
#: apart, so that the step chosen is within that factor of the coarsest that meets the
#: tolerance (a ladder of halvings wastes up to 2x: the ride study's hump misses at 5 ms
#: by 10 % and meets it at 4 ms with 3x to spare).
LADDER = (0.02, 0.015, 0.01, 0.0075, 0.005, 0.004, 0.003, 0.0025, 0.002, 0.0015, 0.00125,
          0.001, 0.00075, 0.0005, 0.0004, 0.0003, 0.00025, 0.0002, 0.00015, 0.0001)
#: After a step ``h`` that misses ``tol`` by ``err``, the next one tried is the ladder's
#: coarsest below ``h (SAFETY tol / err)^(1/ORDER)`` (fourth order, the integrals') or
#: ``h/2``, whichever is coarser; the trials step on down from it. A rung skipped on
#: the way is tried again only if it is predicted within ``SAFETY tol``: the error is
#: estimated at the start, and a step that meets ``tol`` only just there fails the
#: optimum's check elsewhere in the box, which refines it and solves again (measured on
#: the load cases: 7.5 ms at 0.93 tol, then refined by halving to 3.75 ms, where 5 ms held).
SAFETY, ORDER = 0.5, 4


@dataclass
class StepReport:
    """How the step was chosen and how accurate the metrics are on it.

    Attributes
    ----------
    dt : float
        The step (s) of the grid in use.
    auto : bool
        Chosen by :func:`choose_step` (``dt: auto``) or given in the config.
    tol : float
        Relative error asked for every metric in use.
    trials : list of dict
        Each step tried: ``{dt, worst: metric, error}`` (auto only).
    errors : dict
        Estimated relative error of each metric at the design last checked.
    checked_at : str
        Which design ``errors`` belong to (``start`` or ``optimum``).
    refinements : int
        Grid halvings after a solve whose optimum failed the check.
    delta : float, optional
        The smoothing width of the parts in the NLP (dimensionless; ``None``: the
        scenario's first, or no parts that switch).
    smoothing : dict
        The check of the smoothed NLP against the exact simulator at the optimum:
        ``{metric: relative difference}`` (:func:`smoothing_check`).
    smoothing_parts : dict
        That difference's worst part due to the width (the NLP's grid at width 0 against
        the width) and due to the NLP's grid (a switch inside a step, against the exact
        simulator): ``{"width": ..., "grid": ...}``.
    shrinks : int
        Times the width was divided by :data:`SHRINK` after the check failed.
    """

    dt: float
    auto: bool
    tol: float
    trials: list[dict] = field(default_factory=list)
    errors: dict[str, float] = field(default_factory=dict)
    checked_at: str = "start"
    refinements: int = 0
    delta: float | None = None
    smoothing: dict[str, float] = field(default_factory=dict)
    smoothing_parts: dict[str, float] = field(default_factory=dict)
    shrinks: int = 0

    @property
    def smoothing_worst(self) -> float:
        """The largest NLP-vs-exact difference of the check (0 if none)."""
        return max(self.smoothing.values(), default=0.0)

    @property
    def worst(self) -> float:
        """The largest estimated relative error (0 if none was estimated)."""
        return max(self.errors.values(), default=0.0)

    def as_dict(self) -> dict:
        """For result files."""
        return {"dt": self.dt, "auto": self.auto, "tol": self.tol, "trials": self.trials,
                "estimated_error": self.errors, "checked_at": self.checked_at,
                "worst_error": self.worst, "meets_tol": self.worst <= self.tol,
                "refinements": self.refinements, "smoothing": self.smoothing_dict()}

    def smoothing_dict(self) -> dict | None:
        """The smoothing's record for result files (``None``: no parts that switch)."""
        if self.delta is None:
            return None
        return {"delta": self.delta, "widths": widths(self.delta),
                "nlp_vs_exact": self.smoothing, "worst": self.smoothing_worst,
                "worst_due_to_width": self.smoothing_parts.get("width"),
                "worst_due_to_nlp_grid": self.smoothing_parts.get("grid"),
                "meets_tol": self.smoothing_worst <= self.tol, "shrinks": self.shrinks,
                "sensitivities": "of the smoothed NLP at this width"}


#: The factor the smoothing width shrinks by when the optimum's check misses ``tol``.
SHRINK = 10.0
#: Metrics left out of the smoothing check: the airborne time's NLP value is an RK4
#: quadrature of an indicator (first order in the step whatever the width); its limit
#: is judged on the exact run.
UNCHECKED = ("t_air",)


def widths(delta: float) -> dict[str, str]:
    """The parts' smoothing widths at ``delta`` in their own units, for result files."""
    return {part: f"{delta * scale:g} {unit}" for part, (scale, unit) in WIDTH_SCALES.items()}


def smoothing_check(nlp: dict[str, float], exact: dict[str, float],
                    model: HalfCarModel) -> dict[str, float]:
    """The relative difference of each metric the NLP computed (``nlp``) from the exact
    simulator's value at the same design and step (design metrics are the same)."""
    return {k: float(abs(v - exact[k]) / error_scale(k, exact[k], model))
            for k, v in nlp.items() if k not in DESIGN and k not in UNCHECKED
            and k in exact}


#: The airborne time's error is relative to at least this (s): a wheel that flies for
#: microseconds is not a result to a relative tolerance.
T_AIR_SCALE = 0.01


def error_scale(name: str, value: float, model: HalfCarModel) -> float:
    """What a metric's error is relative to: its own size, the static tyre load (the
    smallest tyre load, which may be 0) or :data:`T_AIR_SCALE` (the airborne time)."""
    if name == "min_tyre_load":
        return min(model.static_tyre_load)
    if name == "t_air":
        return max(abs(value), T_AIR_SCALE)
    return max(abs(value), 1e-300)


#: Runs whose metrics a :class:`Ladder` keeps.
RUNS_KEPT = 16


class Ladder:
    """Simulators of one model and road on several steps, built on first use."""

    def __init__(self, model: HalfCarModel, road: RoadInput, T: float) -> None:
        self.model, self.road, self.T = model, road, T
        self._sims: dict[float, Simulator] = {}
        #: The metrics of the last runs by ``(dt, design)``: a study asks for the same run
        #: again (an optimum's result, its smoothing check and its error estimate; the
        #: step choice's half step is its next trial), and a run gives the same bits
        #: each time. Small: an entry is a dict of floats.
        self._runs: OrderedDict[tuple[float, bytes], dict[str, float]] = OrderedDict()

    def simulator(self, dt: float) -> Simulator | EventSimulator:
        """The exact simulator on step ``dt`` (built once): with parts that switch, the
        one that puts every switch on a node."""
        if dt not in self._sims:
            grid = make_grid(self.road, self.T, dt)
            self._sims[dt] = (EventSimulator(self.model, self.road, grid)
                              if self.model.active_switches() else Simulator(self.model, grid))
        return self._sims[dt]

    def metrics(self, dt: float, p: np.ndarray) -> dict[str, float]:
        """Every metric of design ``p`` on step ``dt`` (a new dict each call)."""
        key = (float(dt), np.asarray(p, dtype=float).tobytes())
        if key not in self._runs:
            tr = self.simulator(dt).run(p)
            self._runs[key] = metrics_from_samples(metric_set(self.model), tr.q,
                                                   tr.s_samples, tr.design_values, self.T)
            if len(self._runs) > RUNS_KEPT:
                self._runs.popitem(last=False)
        self._runs.move_to_end(key)
        return dict(self._runs[key])

    def errors(self, dt: float, p: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
        """Estimated relative discretisation error of each of ``names`` on step ``dt``
        (design metrics, which need no grid, have none; with none of the run's, no run)."""
        names = tuple(k for k in names if k not in DESIGN)
        if not names:  # say, exact stationary and design metrics alone
            return {}
        a, b = self.metrics(dt, p), self.metrics(dt / 2, p)
        return {k: float(DOUBLING * abs(a[k] - b[k]) / error_scale(k, b[k], self.model))
                for k in names}


def choose_step(ladder: Ladder, p: np.ndarray, names: tuple[str, ...], tol: float,
                largest: float, resolving: float = np.inf) -> StepReport:
    """A coarse step of :data:`LADDER` (no larger than ``largest``) on which every
    metric of ``names`` is estimated within ``tol`` at design ``p``: from the coarsest,
    each miss predicts the next step to try (:data:`SAFETY`, :data:`ORDER`).

    ``resolving`` is the longest step that resolves the input (a random road's highest
    frequency); where it is the binding limit it is tried first itself, so that a
    1.99 ms bound does not fall through the ladder's 2 ms rung to 1 ms.

    Falls back to the finest step of the ladder when none meets ``tol`` (the report
    says so).
    """
    steps = [h for h in LADDER if h <= min(largest, resolving)] or [min(largest, resolving)]
    if resolving < largest and resolving not in steps and resolving < LADDER[0]:
        steps.insert(0, resolving)
    report = StepReport(dt=steps[-1], auto=True, tol=tol)

    def trial(h: float) -> float:
        """Try ``h``: 0 if it meets ``tol``, else the step its error predicts."""
        err = ladder.errors(h, p, names)
        worst = max(err, key=err.get) if err else ""
        report.trials.append({"dt": h, "worst": worst, "error": err.get(worst, 0.0)})
        report.dt, report.errors = h, err
        if not err or err[worst] <= tol:
            return 0.0
        return h * (SAFETY * tol / err[worst]) ** (1 / ORDER)

    h, failed = steps[0], None
    while guess := trial(h):
        finer = [s for s in steps if s < h]
        if not finer:
            return report  # none meets tol: the finest, and the report says so
        failed = h, report.trials[-1]["error"]
        # never more than a halving at once, so that a prediction that is pessimistic
        # (a metric converging faster than fourth order) does not skip far
        h = next((s for s in finer if s <= max(guess, h / 2)), finer[-1])
    e = report.trials[-1]["error"]
    if failed is None or e <= 0.0:
        return report
    # the prediction may have skipped rungs that meet tol: the order seen between the
    # last miss and the pass says which, and those are tried, coarser while they meet it
    good, q = (report.dt, report.errors), np.log(failed[1] / e) / np.log(failed[0] / h)
    for s in sorted(s for s in steps if h < s < failed[0]):
        if e * (s / h) ** q > SAFETY * tol or trial(s):
            break
        good = report.dt, report.errors
    report.dt, report.errors = good
    return report
