import os
from pathlib import Path

import yaml

# The suite's processes (and the commands they start) compile their kernels at -O1 only:
# the -O2 builds of every kernel they ask for took a fifth of the suite's time (238 s
# against 194 s), more than they save it (numerics/compiled.py, compile_levels).
# tests/test_compiled.py turns it on where it tests the -O2 builds.
os.environ.setdefault("HALFCAR_OPT_O2", "off")

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"

# Figures are matplotlib.figure.Figure objects (no pyplot, no global figure registry):
# nothing to select or close between tests.


def config_dict(name: str) -> dict:
    """A shipped config as a plain dict, to modify in a test."""
    return yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())


def one(study):
    """The one scenario of a study of a config without ``scenarios:``."""
    (sc,) = study.scenarios.values()
    return sc


def linear_car(d: dict) -> dict:
    """A config dict's car without its non-linear parts (the linear tyre, symmetric
    linear dampers, no stops, point contact), for tests of the linear machinery: exact
    stationary statistics, closed forms."""
    d = {k: v for k, v in d.items() if k not in ("dampers", "bump_stops")}
    d["vehicle"] = {**d["vehicle"], "contact_length": 0.0}
    if d.get("model") == "tyre":
        d["vehicle"]["contact"] = "linear"
    else:
        d["vehicle"].pop("contact", None)
    return d
