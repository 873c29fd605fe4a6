"""The shipped results/ are what the README's command writes from the shipped configs."""

import csv
import json

import pytest
from conftest import CONFIGS, REPO

from halfcar_opt.config.config import config_to_dict, load_config
from halfcar_opt.numerics.accuracy import LADDER, StepReport
from halfcar_opt.output.study_bundle import thin
from halfcar_opt.study.results import design_run
from halfcar_opt.study.study import Study

SHIPPED = ["avalon", "avalon_paper", "sldemo", "avalon_loadcases", "avalon_ride",
           "avalon_ride_cg"]
#: Together the shipped bundles stay small enough for a repository to carry.
MAX_MB = 25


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
    names = [sc.name for sc in cfg.scenarios] if cfg.scenarios else [cfg.name]
    assert list(summary["scenarios"]) == names
    for n in names:
        sc = summary["scenarios"][n]
        assert sc["accuracy"]["meets_tol"], n
        sub = folder / n if cfg.scenarios else folder
        for design in ("baseline", "optimum"):
            assert (sub / design / "timeseries.csv").is_file() and \
                (sub / design / "metrics.json").is_file(), (n, design)
        assert (sub / "compare_deflections.png").is_file()
    with open(folder / "scenarios.csv", newline="") as fh:
        assert sum(1 for _ in csv.DictReader(fh)) == 2 * len(names)
    assert summary["sensitivity"]["kkt"]["relative_residual"] < 1e-8
    assert (folder / "pareto").is_dir() == (cfg.pareto is not None)
    for sc in cfg.scenarios or ():  # a random road's exact RMS values, and the run's beside them
        got = summary["scenarios"][sc.name].get("statistics")
        assert (got is not None) == (sc.road.kind == "iso8608"), sc.name
        for run in (got or {}).get("runs", {}).values():
            # the fade-in holds back ~ (5/8) fade / (v T) of the mean square (6 % of the
            # RMS here) and a 10 s record is a small sample: a loose bound, but a wrong
            # PSD level or band would be off by a factor
            for k, v in run.items():
                assert -0.15 < v["difference"] < 0.05, (sc.name, k)


@pytest.mark.parametrize("name", ["avalon", "avalon_paper", "sldemo"])
def test_shipped_series_are_what_the_config_writes(name):
    # the documented command writes the rows series_interval keeps (with the kinks and
    # each column's extremes), on the step that dt: auto chooses today
    cfg = load_config(CONFIGS / f"{name}.yaml")
    summary = json.loads((REPO / "results" / name / "summary.json").read_text())
    acc = summary["accuracy"]
    # the step dt: auto chooses today, refined (each time to a finer rung of the ladder)
    # after the optimum's check
    auto = Study(cfg).scenarios[cfg.name].dt
    if acc["refinements"]:
        assert acc["dt"] in LADDER and acc["dt"] < auto
    else:
        assert acc["dt"] == auto
    st = Study(cfg, steps={cfg.name: StepReport(dt=acc["dt"], auto=True, tol=cfg.scenario.tol)})
    with open(REPO / "results" / name / "baseline" / "timeseries.csv", newline="") as fh:
        rows = sum(1 for _ in csv.reader(fh)) - 1
    sim = design_run(st, st.baseline()).only
    assert rows == len(thin(sim, 1, cfg.series_interval)["t"][1])


def test_shipped_results_are_small():
    size = sum(p.stat().st_size for p in (REPO / "results").rglob("*") if p.is_file())
    assert size < MAX_MB * 1e6, f"{size / 1e6:.1f} MB"


def test_no_shipped_text_points_outside_the_repository():
    texts = [REPO / "README.md", *REPO.glob("docs/*.md"), *REPO.glob("halfcar_opt/**/*.py"),
             *REPO.glob("examples/*.py"), *REPO.glob("configs/*.yaml")]
    for path in texts:
        body = path.read_text()
        assert "../" + "shared" not in body and "MODEL" + ".md" not in body, path
