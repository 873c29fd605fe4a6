from pathlib import Path

import matplotlib
import pytest
import yaml

matplotlib.use("Agg")

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def config_dict(name: str) -> dict:
    """A shipped config as a plain dict, to modify in a test."""
    return yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())
