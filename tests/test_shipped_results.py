"""The shipped results/ are what the README's command writes from the shipped configs."""

import csv
import json

import pytest
from conftest import CONFIGS, REPO

from halfcar_opt.config.config import config_to_dict, load_config
from halfcar_opt.study.study import Study

SHIPPED = ["avalon", "avalon_paper", "sldemo"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_bundle_is_whole_and_made_from_the_shipped_config(name):
    folder = REPO / "results" / name
    man = json.loads((folder / "manifest.json").read_text())
    assert man["tool"] == "halfcar-opt" and man["command"] == "run"
    listed = {p.relative_to(folder).as_posix() for p in folder.rglob("*")} - {"manifest.json"}
    assert set(man["files"]) == listed  # nothing missing, nothing added
    summary = json.loads((folder / "summary.json").read_text())
    cfg = load_config(CONFIGS / f"{name}.yaml")
    assert summary["config"] == json.loads(json.dumps(config_to_dict(cfg)))
    assert summary["result"] == "optimal"
    # the documented command writes every row of the series (--csv-every 1), on the
    # step that dt: auto chooses today
    st = Study(cfg)
    assert summary["accuracy"]["dt"] == st.dt and summary["accuracy"]["meets_tol"]
    with open(folder / "baseline" / "timeseries.csv", newline="") as fh:
        rows = sum(1 for _ in csv.reader(fh)) - 1
    assert rows == len(st.timeseries(st.evaluate(cfg.vehicle.design))["t"][1])
    assert (folder / "pareto").is_dir() == (cfg.pareto is not None)


def test_no_shipped_text_points_outside_the_repository():
    texts = [REPO / "README.md", *REPO.glob("docs/*.md"), *REPO.glob("halfcar_opt/*.py"),
             *REPO.glob("examples/*.py"), *REPO.glob("configs/*.yaml")]
    for path in texts:
        body = path.read_text()
        assert "../" + "shared" not in body and "MODEL" + ".md" not in body, path


@pytest.mark.parametrize("name", ["avalon_loadcases", "avalon_ride", "avalon_ride_cg"])
def test_shipped_load_case_bundle_is_whole_and_made_from_its_config(name):
    folder = REPO / "results" / name
    man = json.loads((folder / "manifest.json").read_text())
    assert man["tool"] == "halfcar-opt" and man["command"] == "run"
    listed = {p.relative_to(folder).as_posix() for p in folder.rglob("*")} - {"manifest.json"}
    assert set(man["files"]) == listed
    summary = json.loads((folder / "summary.json").read_text())
    cfg = load_config(CONFIGS / f"{name}.yaml")
    assert summary["config"] == json.loads(json.dumps(config_to_dict(cfg)))
    assert summary["result"] == "optimal"
    assert set(summary["scenarios"]) == {sc.name for sc in cfg.scenarios}
    for name, sc in summary["scenarios"].items():
        assert sc["accuracy"]["meets_tol"], name
        assert {"baseline", "optimum"} <= set(sc)
        assert (folder / name / "timeseries_optimum.csv").is_file()
    with open(folder / "scenarios.csv", newline="") as fh:
        assert sum(1 for _ in csv.DictReader(fh)) == 2 * len(cfg.scenarios)
    assert summary["sensitivity"]["kkt"]["relative_residual"] < 1e-8
    for sc in cfg.scenarios:  # a random road's exact RMS values, and the run's beside them
        got = summary["scenarios"][sc.name].get("statistics")
        assert (got is not None) == (sc.road.kind == "iso8608"), sc.name
        for run in (got or {}).get("runs", {}).values():
            # the fade-in holds back ~ (5/8) fade / (v T) of the mean square (6 % of the
            # RMS here) and a 10 s record is a small sample: a loose bound, but a wrong
            # PSD level or band would be off by a factor
            for k, v in run.items():
                assert -0.15 < v["difference"] < 0.05, (sc.name, k)
    assert (folder / "pareto").is_dir() == (cfg.pareto is not None)
