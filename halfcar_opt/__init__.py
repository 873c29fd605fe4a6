"""halfcar-opt: choose a half-car's passive springs and dampers by optimal control.

The package is a pipeline with one module per stage::

    config -> vehicle + road -> integrate -> metrics -> problem -> pareto -> results -> plots

and a thin command line (:mod:`halfcar_opt.cli`) that strings them together.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("halfcar-opt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
