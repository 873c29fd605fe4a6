"""A study's set-up and forward evaluations: config -> model, road, grid, simulator.

Everything here is data in, data out; writing files and drawing figures happen later
(:mod:`halfcar_opt.results`, :mod:`halfcar_opt.plots`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Config
from .integrate import Grid, Simulator, Trajectory, make_grid
from .metrics import metrics_from_samples, modal_analysis, static_quantities
from .names import DESIGN_NAMES
from .road import RoadInput, road_input
from .vehicle import INPUT_NAMES, OUTPUT_NAMES, HalfCarModel, build_model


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
        Static axle loads (N) and spring deflections (m).
    modes : dict
        Damped modes of the linearised model: ``{name: {f_Hz, zeta}}``.
    trajectory : Trajectory
        The time histories.
    """

    design: dict[str, float]
    metrics: dict[str, float]
    static: dict[str, float]
    modes: dict[str, dict[str, float]]
    trajectory: Trajectory


class Study:
    """The model, inputs, grid and simulator of one config, built once.

    Parameters
    ----------
    cfg : Config
        A validated config.
    """

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.model: HalfCarModel = build_model(cfg.vehicle, cfg.model)
        self.road: RoadInput = road_input(cfg)
        self.grid: Grid = make_grid(self.road, cfg.scenario.T, cfg.scenario.dt)
        self.simulator = Simulator(self.model, self.grid)

    def metrics(self, p: np.ndarray) -> dict[str, float]:
        """All metrics of design ``p`` by forward simulation (cheap: no modal analysis)."""
        tr = self.simulator.run(p)
        return metrics_from_samples(tr.q, tr.s_samples, tr.design_values, self.cfg.scenario.T)

    def evaluate(self, design: dict[str, float]) -> Evaluation:
        """Simulate a design and collect metrics, static quantities and modes."""
        p = design_vector(design)
        tr = self.simulator.run(p)
        met = metrics_from_samples(tr.q, tr.s_samples, tr.design_values, self.cfg.scenario.T)
        return Evaluation(design=design_dict(p), metrics=met,
                          static=static_quantities(self.model, design_dict(p)),
                          modes=modal_analysis(self.model, p), trajectory=tr)

    def timeseries(self, ev: Evaluation) -> dict[str, tuple[str, np.ndarray]]:
        """Columns for ``timeseries.csv`` and the figures: ``{name: (unit, values)}``.

        Inputs and outputs at a node are right-hand limits (the last node: left).
        """
        tr, g = ev.trajectory, self.grid
        cols: dict[str, tuple[str, np.ndarray]] = {"t": ("s", tr.t)}
        for i, (name, unit) in enumerate(zip(self.model.state_names, self.model.state_units,
                                             strict=True)):
            cols[name] = (unit, tr.x[i])
        u = np.hstack([g.u_start, g.u_end[:, -1:]])
        for i, (name, unit) in enumerate(INPUT_NAMES):
            cols[name] = (unit, u[i])
        y = tr.y_nodes
        for i, (name, unit) in enumerate(OUTPUT_NAMES):
            cols[name] = (unit, y[i])
        return cols
