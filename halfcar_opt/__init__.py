"""halfcar-opt: choose a half-car's passive springs and dampers by optimal control.

The Python API (:mod:`halfcar_opt.api`)::

    import halfcar_opt as hc
    cfg = hc.load_config("configs/avalon_paper.yaml")
    sim = hc.simulate(cfg)        # Simulation: metrics, series with units, modes
    opt = hc.optimize(cfg)        # Optimization: baseline, optimum, J, IPOPT status
    front = hc.pareto(cfg)        # ParetoRun: X, F, hypervolume, knee
    cases = hc.optimize("configs/avalon_loadcases.yaml")  # LoadCaseOptimization
    ride = hc.optimize("configs/avalon_ride.yaml")  # ISO 2631-1 seats, ISO 8608 roads

The package is a pipeline with one module per stage::

    config -> vehicle (+ iso2631 filters) + road -> integrate -> metrics
           -> stationary (exact statistics) -> problem -> study / loadcase
           -> sensitivity, sweep -> api -> app, loadcase_bundle

and a thin command line (:mod:`halfcar_opt.cli`). Figures (matplotlib) load only when
a bundle is written.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("halfcar-opt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

# bound after the submodules load: the function pareto, not the module of that name
from .api import (
    LoadCaseOptimization,
    Optimization,
    ParetoRun,
    Simulation,
    optimize,
    pareto,
    simulate,
)
from .config import (
    Config,
    PayloadItem,
    RoadConfig,
    ScenarioSpec,
    SeatConfig,
    load_config,
    validate,
)
from .schema import ConfigError

__all__ = ["Config", "ConfigError", "LoadCaseOptimization", "Optimization", "ParetoRun",
           "PayloadItem", "RoadConfig", "ScenarioSpec", "SeatConfig", "Simulation",
           "__version__", "load_config", "optimize", "pareto", "simulate", "validate"]
