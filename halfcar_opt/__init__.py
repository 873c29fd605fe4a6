"""halfcar-opt: choose a half-car's passive springs and dampers by optimal control.

The Python API (:mod:`halfcar_opt.api`)::

    import halfcar_opt as hc
    cfg = hc.load_config("configs/avalon_paper.yaml")
    run = hc.simulate(cfg)        # DesignRun: metrics, series with units, modes
    opt = hc.optimize(cfg)        # Optimization: baseline, optimum, J, IPOPT status
    front = hc.pareto(cfg)        # ParetoRun: X, F, hypervolume, knee
    cases = hc.optimize("configs/avalon_loadcases.yaml")  # the same, per load case
    ride = hc.optimize("configs/avalon_ride.yaml")  # ISO 2631-1 seats, ISO 8608 roads

The package is layered; each layer imports only those below it::

    names, errors, interrupt      the vocabulary: design and metric names, units, errors
    config/                       YAML -> frozen, validated dataclasses
    model/                        vehicle, road, seats and ISO 2631-1 weightings, metrics
    numerics/                     grid and RK4, exact stationary statistics, step control
    nlp/                          shooting blocks, the NLP and its row layout, sensitivities
    study/                        scenarios, the one study over 1..S of them, Pareto sweeps
    output/                       bundles, figures, terminal tables (from result data)
    api -> commands -> cli        the Python API, the CLI's commands, argument parsing

The API's names load on first use (:pep:`562`), so ``import halfcar_opt.cli`` parses its
arguments before CasADi is imported. Figures (matplotlib) load only when a bundle is
written.
"""

import os

from halfcar_opt._version import __version__

# MUMPS's BLAS (CasADi's OpenBLAS, loaded with IPOPT) on one thread: the fronts of the
# banded shooting KKT matrix are small, and its idle threads spin on the cores that
# evaluate the intervals (measured on configs/avalon.yaml: IPOPT's system time 0.87 s ->
# 0.13 s, the function evaluations 0.67 s -> 0.47 s); one thread also sums in one order,
# so a run gives the same bits every time. A value the user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: Public name -> the module that defines it (imported on first access).
_EXPORTS = {
    "Optimization": "halfcar_opt.api", "ParetoRun": "halfcar_opt.api",
    "Simulation": "halfcar_opt.api", "DesignRun": "halfcar_opt.api", "Study": "halfcar_opt.api",
    "optimize": "halfcar_opt.api", "pareto": "halfcar_opt.api", "simulate": "halfcar_opt.api",
    "warm": "halfcar_opt.api", "start_pareto": "halfcar_opt.api",
    "Config": "halfcar_opt.config.config", "PayloadItem": "halfcar_opt.config.config",
    "RoadConfig": "halfcar_opt.config.config", "ScenarioSpec": "halfcar_opt.config.config",
    "SeatConfig": "halfcar_opt.config.config", "load_config": "halfcar_opt.config.config",
    "Limit": "halfcar_opt.config.config",
    "validate": "halfcar_opt.config.config", "ConfigError": "halfcar_opt.config.schema",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    """Load a public name's module on first access (keeps ``import halfcar_opt`` light)."""
    if name not in _EXPORTS:
        raise AttributeError(f"module 'halfcar_opt' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
