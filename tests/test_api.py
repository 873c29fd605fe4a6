"""The Python API: the same numbers as the command line, validation on every entry, and
an example script that runs."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import CONFIGS, REPO

import halfcar_opt as hc
from halfcar_opt.cli import main
from halfcar_opt.model.metrics import metric_names


@pytest.fixture(scope="module")
def coarse_cfg():
    cfg = hc.load_config(CONFIGS / "avalon_paper.yaml")
    return dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=0.005))


def test_simulate_gives_the_command_lines_metrics_with_units(tmp_path):
    sim = hc.simulate(CONFIGS / "sldemo.yaml")
    assert main(["simulate", str(CONFIGS / "sldemo.yaml"), "--out", str(tmp_path / "b"),
                 "--quiet"]) == 0
    written = json.loads((tmp_path / "b" / "baseline" / "metrics.json").read_text())
    assert sim.metrics == pytest.approx(written["metrics"], rel=1e-12)
    # sldemo is the rigid model: no wheel to fly, so no airborne time
    assert sim.units["a_rms"] == "m/s^2" and set(sim.metrics) == set(metric_names(())) - {
        "t_air", "zeta_hop_f", "zeta_hop_r"}
    assert set(sim.series) == set(sim.series_units)
    assert sim.series_units["T_f"] == "N" and len(sim.series["t"]) == len(sim.series["zdd"])
    # the series are the run the metrics come from
    d = np.max(np.abs(np.concatenate([sim.series["d_f"], sim.series["d_r"]])))
    assert d == pytest.approx(sim.metrics["d_max"], rel=1e-12)


def test_optimize_reports_status_and_a_re_simulated_optimum(coarse_cfg):
    opt = hc.optimize(coarse_cfg)
    assert opt.success and opt.status == "Solve_Succeeded" and not opt.violated
    assert opt.J_baseline == pytest.approx(1.0)  # weights 1/3 each, normalised by p0
    assert opt.J < opt.J_baseline
    # the objective is the one formula over the re-simulated metrics
    w = coarse_cfg.optimize.weights
    J = sum(wk * opt.optimum.metrics[k] / opt.baseline.metrics[k] for k, wk in w.items())
    assert opt.J == pytest.approx(J, rel=1e-12)
    assert opt.J == pytest.approx(opt.solution.J, rel=1e-6)  # and it matches the NLP's


def test_a_design_to_simulate_is_checked(coarse_cfg):
    with pytest.raises(hc.ConfigError, match=r"^design\.Cf: must be >= 0, got -100"):
        hc.simulate(coarse_cfg, design={"Cf": -100.0})
    with pytest.raises(hc.ConfigError, match=r"^design\.Kx: unknown"):
        hc.simulate(coarse_cfg, design={"Kx": 1.0})
    # outside the optimiser's box is fine for a simulation
    soft = hc.simulate(coarse_cfg, design={"Kf": 10000.0})
    assert soft.design["Kf"] == 10000.0


def test_a_config_edited_in_python_is_validated(coarse_cfg):
    bad = dataclasses.replace(coarse_cfg, vehicle=dataclasses.replace(coarse_cfg.vehicle,
                                                                      mass=-5.0))
    with pytest.raises(hc.ConfigError, match=r"^vehicle\.mass: must be > 0"):
        hc.simulate(bad)
    with pytest.raises(hc.ConfigError, match=r"^vehicle\.mass: must be > 0"):
        hc.optimize(bad)
    with pytest.raises(hc.ConfigError, match=r"^workers: must be an integer >= 1"):
        hc.pareto(coarse_cfg, workers=0)


def test_the_example_script_runs():
    r = subprocess.run([sys.executable, str(REPO / "examples" / "api_example.py"), "--dt",
                        "0.005"], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "IPOPT Solve_Succeeded" in r.stdout and "refused: design.Cf" in r.stdout
