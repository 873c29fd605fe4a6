"""What a new user meets: scripts that start workers, designs the study's step cannot
take, sizes that will not fit, payloads off the body, warnings that name their load case,
both spellings of a seat metric, sensitivities that a random road does not have, and the
command line's small refusals."""

import copy
import json
import os
import subprocess
import sys
import textwrap

import pytest
import yaml
from conftest import CONFIGS, REPO, config_dict
from test_loadcases import BASE, FULL

import halfcar_opt as hc
from halfcar_opt.cli import main
from halfcar_opt.config.config import config_from_dict
from halfcar_opt.study.study import Study

SCRIPT = """\
import dataclasses
import threading
import halfcar_opt as hc
from halfcar_opt.config.config import ParetoConfig

{thread}
{guard}
    cfg = hc.load_config({config!r})
    cfg = dataclasses.replace(cfg, pareto=ParetoConfig(objectives=("a_rms", "d_max"),
                                                       points=2))
    print("a_rms", hc.simulate(cfg).metrics["a_rms"])
    print("hypervolume", hc.pareto(cfg, workers=2).hypervolume)
"""


#: A thread of the script's own (a GUI's, a server's): the sweep's workers are then
#: spawned, not forked (:class:`~halfcar_opt.study.executors.WorkerPool`).
THREAD = "threading.Thread(target=threading.Event().wait, daemon=True).start()"


def test_an_unguarded_script_that_spawns_sweep_workers_stops_at_once(tmp_path):
    # the README's API block saved as a script without its guard, in a process with a
    # thread of its own: the spawned workers re-import it, run its studies again and
    # cannot start their own; that must stop at once, saying why (the guarded block
    # itself runs in test_the_readme_api_block_runs_...)
    path = tmp_path / "script.py"
    path.write_text(SCRIPT.format(thread=THREAD, guard="if True:",
                                  config=str(CONFIGS / "avalon_paper.yaml")))
    r = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 1
    assert "SweepError" in r.stderr and '__name__ == "__main__"' in r.stderr
    assert r.stdout.count("a_rms") == 1  # the workers stopped before any study
    assert "BrokenProcessPool" not in r.stderr


def test_an_unguarded_script_with_one_thread_forks_its_workers_and_runs(tmp_path):
    # forked workers inherit the script's study and import nothing: no guard needed. One
    # thread: without the kernel cache no background compiler runs (with a cold cache it
    # does, and the workers are spawned: the guard is needed, as the README says)
    path = tmp_path / "script.py"
    path.write_text(SCRIPT.format(thread="", guard="if True:",
                                  config=str(CONFIGS / "avalon_paper.yaml")))
    r = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=300,
                       env={**os.environ, "HALFCAR_OPT_CACHE": "off"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("a_rms") == 1 and "hypervolume" in r.stdout


@pytest.mark.parametrize("Kf", [1e7, 1e9])
def test_a_design_the_step_cannot_take_is_refused(Kf):
    # the paper car's automatic step (20 ms) is stable over the design box; a spring of
    # 1e7 N/m per corner puts the heave mode at 25 Hz, which RK4 cannot take at 20 ms
    with pytest.raises(hc.ConfigError) as err:
        hc.simulate(CONFIGS / "avalon_paper.yaml", design={"Kf": Kf})
    assert err.value.path == "design" and "stability limit" in err.value.reason
    ok = hc.simulate(CONFIGS / "avalon_paper.yaml", design={"Kf": 90000.0})  # inside
    assert 0 < ok.metrics["a_rms"] < 10


#: Runs the CLI (its arguments after ``--``) and, on the way out, writes the peak resident
#: memory of its own address space (``VmHWM``, which starts afresh at ``exec``) to the
#: file named first. A child's ``ru_maxrss`` would not do: Linux carries the forking
#: parent's peak into it, so a test process that had grown (the suite on one process)
#: made a light child look heavy.
_HWM = ("import atexit, re, runpy, sys\n"
        "out = sys.argv.pop(1)\n"
        "def hwm():\n"
        "    kb = re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1)\n"
        "    open(out, 'w').write(kb)\n"
        "atexit.register(hwm)\n"
        "sys.argv = ['halfcar-opt', *sys.argv[2:]]\n"
        "runpy.run_module('halfcar_opt.cli', run_name='__main__')\n")


def _peak_rss_mb_of(args, tmp_path):
    """Run the CLI with ``args``; its exit code, stderr and its own peak memory (MB)."""
    hwm = tmp_path / "hwm.kb"
    r = subprocess.run([sys.executable, "-c", _HWM, str(hwm), "--", *args],
                       capture_output=True, text=True)
    return r, int(hwm.read_text()) / 1024


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(("key", "path"), [("components", "road.components"),
                                           ("T", "scenario.T")])
def test_a_run_too_big_to_fit_is_refused_before_it_allocates(tmp_path, key, path):
    if key == "components":  # once used all 24 GB until the kernel stopped it
        d = config_dict("avalon_ride")
        d.pop("scenarios")
        d.pop("pareto")
        d["road"] = {"kind": "iso8608", "class": "B", "speed": 22.2, "seed": 0,
                     "components": 1_000_000_000}
    else:  # 8 h over the hump: 1.4e6 steps even at the automatic step's longest, 20 ms
        d = config_dict("avalon_paper")
        d["scenario"] = {"T": 28800.0, "dt": "auto"}
    cfg = tmp_path / "big.yaml"
    cfg.write_text(yaml.safe_dump(d))
    r, mb = _peak_rss_mb_of(["simulate", str(cfg), "--out", str(tmp_path / "out")], tmp_path)
    assert r.returncode == 2 and r.stderr.startswith(f"halfcar-opt: error: {path}:"), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    # the interpreter, numpy, CasADi and the model's functions (400-480 MB); the run
    # itself would take gigabytes
    assert mb < 600
    assert not (tmp_path / "out").exists()


def test_a_payload_off_the_body_is_refused():
    d = copy.deepcopy(BASE)
    d["payloads"] = {"laden": [*FULL, {"name": "far", "mass": 10.0, "x": -20.0}]}
    with pytest.raises(hc.ConfigError) as err:
        config_from_dict(d)
    assert err.value.path == "payloads.laden[2].x" and "off the body" in err.value.reason


def test_a_load_case_warning_names_its_key_path_and_case():
    d = copy.deepcopy(BASE)
    d["payloads"] = {"full": FULL}
    d["scenarios"] = [{"name": "slow", "road": {"speed": 2.78}},
                      {"name": "short", "T": 2.6}]  # the rear axle leaves at ~2.1 s
    w = Study(config_from_dict(d)).warnings
    assert any(x.startswith("scenarios[1].T: ") and x.endswith("(load case short)")
               for x in w), w


def test_the_first_seats_metric_takes_both_spellings():
    d = config_dict("avalon_ride")
    d["optimize"]["weights"] = {"a_wz@driver": 1.0, "l_rms": 1.0}
    d["pareto"]["objectives"] = ["a_wz@driver", "l_rms"]
    cfg = config_from_dict(d)
    assert cfg.optimize.weights == {"a_wz": 1.0, "l_rms": 1.0}
    assert cfg.pareto.objectives == ("a_wz", "l_rms")
    d["optimize"]["weights"] = {"a_rms@driver": 1.0}  # the unweighted one keeps its name
    assert config_from_dict(d).optimize.weights == {"a_rms@driver": 1.0}


def test_a_random_roads_speed_sensitivity_is_refused_with_the_reason():
    # d_max on a random road is the largest of one realisation's samples: at another speed
    # the window covers other bumps, so no derivative in the speed describes a re-solve
    d = copy.deepcopy(BASE)
    d["model"] = "tyre"
    d["vehicle"].update(muf=40.0, mur=35.0, kt=200000.0)
    d["road"] = {"kind": "iso8608", "class": "C", "speed": 15.0, "seed": 1, "fade": 30.0}
    d["scenario"] = {"T": 4.0, "dt": "auto"}
    d["optimize"] = {"weights": {"a_rms": 1.0, "d_max": 0.5},
                     "constraints": {"d_max": None}}
    o = hc.optimize(config_from_dict(d))
    assert o.success
    refused = {r["name"]: r["reason"] for r in o.sensitivity["refused"]}
    assert "road.speed" in refused and "realisation" in refused["road.speed"]
    assert "road.speed" not in {p["name"] for p in o.sensitivity["parameters"]}
    assert {"vehicle.mass", "vehicle.kt"} <= {p["name"] for p in o.sensitivity["parameters"]}


def test_a_misspelt_command_is_an_unknown_command(capsys):
    assert main(["simlate", str(CONFIGS / "avalon.yaml")]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'simlate'" in err and "'simulate'" in err


def test_a_refused_default_folder_names_the_config_key(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results" / "avalon_paper").mkdir(parents=True)
    (tmp_path / "results" / "avalon_paper" / "mine.txt").write_text("notes")
    assert main([str(CONFIGS / "avalon_paper.yaml"), "--quiet"]) == 2
    assert (tmp_path / "results" / "avalon_paper" / "mine.txt").read_text() == "notes"


def test_a_plain_rerun_says_it_discards_an_interrupted_journal(tmp_path, capsys):
    d = config_dict("avalon_paper")
    d["pareto"] = {"objectives": ["a_rms", "d_max"], "points": 2}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(d))
    journal = tmp_path / "out.journal.jsonl"
    journal.write_text(json.dumps({"tool": "halfcar-opt", "sweep": "old"}) + "\n"
                       + json.dumps({"id": "anchor-a_rms"}) + "\n")
    assert main(["pareto", str(path), "--out", str(tmp_path / "out"), "--quiet",
                 "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert "holds 1 points of an interrupted sweep" in err and "--resume" in err


def test_the_readme_api_block_runs_as_a_script(tmp_path):
    text = (REPO / "README.md").read_text()
    block = text.split("## Python API", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    block = block.replace('"configs/', f'"{CONFIGS}/')
    script = tmp_path / "api_block.py"
    script.write_text(textwrap.dedent(block))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
