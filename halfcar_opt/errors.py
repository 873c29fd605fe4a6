"""Errors that end a run, besides :class:`halfcar_opt.config.schema.ConfigError` (bad input).

Kept in a module that imports nothing, so the command line can name them before it
imports the heavy stages.
"""


class SweepError(RuntimeError):
    """A sweep cannot go on (an anchor failed, or the journal is from another sweep)."""
