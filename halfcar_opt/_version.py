"""The package's version: the one place it is written (``pyproject.toml`` reads it from
here), so that no process pays for :mod:`importlib.metadata` (about 35 ms) to learn it."""

__version__ = "0.2.0"
