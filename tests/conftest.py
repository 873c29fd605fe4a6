from pathlib import Path

import yaml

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
