"""Road and step keys: the profile's own checks, ISO 8608 classes, the step against the
horizon, a measured table's length against the drive."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_opt.config.schema import ConfigError, as_number, choice
from halfcar_opt.config.sections import (
    ISO8608_CLASSES,
    ISO8608_DEFAULTS,
    ROAD_KINDS,
    STATISTICS,
    RoadConfig,
)


def validate_road(r: RoadConfig, base: Path | None, at: str = "road") -> RoadConfig:
    choice(r.kind, ROAD_KINDS, f"{at}.kind")
    iso = ("iso_class", "Gd0", *ISO8608_DEFAULTS)
    needs = {"circular_hump": ("length", "height"), "cosine_hump": ("length", "height"),
             "step": ("height",), "table": ("file",), "iso8608": ()}[r.kind]
    allowed = {"circular_hump": needs, "cosine_hump": needs, "step": ("height", "ramp"),
               "table": ("file",), "iso8608": iso}[r.kind]
    for key in ("length", "height", "ramp", "file", *iso):
        val = getattr(r, key)
        if key in needs and val is None:
            raise ConfigError(f"{at}.{key}", f"missing required key for kind {r.kind}")
        if key not in allowed and val is not None:
            raise ConfigError(f"{at}.{key}", f"not used by kind {r.kind} "
                              f"(it takes {', '.join(allowed)})")
    if r.kind.endswith("hump"):
        if not r.height > 0:
            raise ConfigError(f"{at}.height", f"must be > 0 for a hump, got {r.height:g}")
        if r.kind == "circular_hump" and r.height > r.length / 2:
            raise ConfigError(f"{at}.height", f"a circular hump is at most a half circle: "
                              f"height <= length/2 = {r.length / 2:g}, got {r.height:g}")
    if r.kind == "step":
        if r.height == 0:
            raise ConfigError(f"{at}.height", "must be non-zero for a step")
        if r.ramp is None:
            r = replace(r, ramp=0.05)
    if r.kind == "table":
        p = Path(r.file)
        if not p.is_absolute() and base is not None:
            p = base / p
        if not p.is_file():
            raise ConfigError(f"{at}.file", f"no such file {str(p)!r}")
        r = replace(r, file=str(p.resolve()))
    if r.kind == "iso8608":
        r = _validate_iso8608(r, at)
    return r


def _validate_iso8608(r: RoadConfig, at: str) -> RoadConfig:
    if (r.iso_class is None) == (r.Gd0 is None):
        raise ConfigError(f"{at}.iso_class", "give the class (A-H) or Gd0, one of them")
    if r.iso_class is not None and r.iso_class not in ISO8608_CLASSES:
        raise ConfigError(f"{at}.iso_class", f"unknown {r.iso_class!r}, expected one of "
                          f"{', '.join(ISO8608_CLASSES)}")
    r = replace(r, **{k: v for k, v in ISO8608_DEFAULTS.items() if getattr(r, k) is None})
    choice(r.statistics, STATISTICS, f"{at}.statistics")
    lo, hi = r.band
    if not lo < hi:
        raise ConfigError(f"{at}.band", f"need lower < upper, got [{lo:g}, {hi:g}]")
    if r.components > MAX_COMPONENTS:
        raise ConfigError(f"{at}.components", f"{r.components} is more than {MAX_COMPONENTS}: "
                          "a run needs about band x length (1 km over 0.011-2.83 cycles/m: "
                          "2800) not to recur, and every further one costs a multiply-add "
                          "per sample")
    return r


def road_repeat_length(r: RoadConfig) -> float:
    """Distance (m) after which a random road's sum of sinusoids, spaced ``dn`` apart,
    recurs (``1/dn``: every component's phase has moved on by the same angle)."""
    lo, hi = r.band
    return r.components / (hi - lo)


#: Most sinusoids of a random road's realisation (its arrays and its cost per sample).
MAX_COMPONENTS = 100_000
#: Most RK4 steps of one scenario: every step keeps its states, inputs, outputs and 5
#: samples of the metrics' signals (~5 kB), and the NLP a node per 10 steps.
MAX_STEPS = 1_000_000


def check_step_key(dt: Any, T: float, at: str) -> Any:
    """A step key (``<at>.dt``): ``auto`` or a step in s, no longer than the horizon."""
    if dt == "auto":
        return dt
    if isinstance(dt, str):  # PyYAML reads 1e-3 as a string: the loader's number rule
        try:
            dt = as_number(dt, f"{at}.dt")
        except ConfigError:
            raise ConfigError(f"{at}.dt", f"expected a step in s or 'auto', got "
                              f"{dt!r}") from None
    if isinstance(dt, bool) or not isinstance(dt, int | float):
        raise ConfigError(f"{at}.dt", f"expected a step in s or 'auto', got {dt!r}")
    dt = float(dt)
    if not dt > 0:
        raise ConfigError(f"{at}.dt", f"must be > 0, got {dt:g}")
    if dt > T:
        raise ConfigError(f"{at}.dt", f"step {dt:g} s exceeds the horizon T = {T:g} s")
    if T / dt > MAX_STEPS:
        raise ConfigError(f"{at}.dt", f"{dt:g} s makes {T / dt:.3g} steps over T = {T:g} s, "
                          f"more than {MAX_STEPS:.0e} (about 5 kB each in memory); take a "
                          "longer step or a shorter horizon")
    return dt


def check_repeat(r: RoadConfig, T: float, wheelbase: float, at: str) -> None:
    """A random road must not repeat within the distance a run covers."""
    if r.kind != "iso8608":
        return
    covered = r.speed * max(T - r.t_start, 0.0) + wheelbase
    if road_repeat_length(r) < covered:
        need = int(np.ceil(covered * (r.band[1] - r.band[0])))
        raise ConfigError(f"{at}.components", f"the realisation recurs after "
                          f"{road_repeat_length(r):.0f} m but the run covers {covered:.0f} m; "
                          f"use components >= {need}")
