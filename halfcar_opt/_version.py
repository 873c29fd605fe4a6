"""The installed package's version (read once, with nothing else of the package loaded)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("halfcar-opt")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
