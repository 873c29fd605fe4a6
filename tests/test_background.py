"""A sweep beside the optimum (:mod:`halfcar_opt.study.background`): the same front as a
sweep after it, stopped cleanly, and swept again when the optimum moves to other grids."""

import json
import multiprocessing
import os
import subprocess
import sys
import time

import pytest
import yaml
from test_pareto import assert_same_records, sweep_config

from halfcar_opt import api, commands
from halfcar_opt.config.config import config_to_dict
from halfcar_opt.study import optimum
from halfcar_opt.study.study import Study
from halfcar_opt.study.sweep import PointSolver, run_sweep


@pytest.fixture(scope="module")
def after(tmp_path_factory):
    """A sweep of a car without switching parts, solved after its optimum, one worker."""
    cfg = sweep_config(("a_rms", "d_max"), points=4)
    return cfg, run_sweep(PointSolver(Study(cfg)), tmp_path_factory.mktemp("j") / "j.jsonl",
                          quiet=True)


#: A process that runs no thread but its own: without the kernel cache, no background
#: compiler (a cold cache, as on a new machine, has one running, and a process with
#: another thread spawns its workers instead of forking them).
ONE_THREAD = {**os.environ, "HALFCAR_OPT_CACHE": "off"}


def _lines(path):
    if not path.exists():  # not yet started
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def test_a_sweep_beside_the_optimum_gives_the_front_swept_after_it(after, tmp_path):
    cfg, serial = after
    study = Study(cfg)
    assert not study.switching  # the run command starts such a sweep beside its optimum
    sweep = api.start_pareto(cfg, tmp_path / "j.jsonl", workers=2, study=study, beside=True)
    o, solved = optimum.solve(study, sensitivity=False)  # in this thread, meanwhile
    assert o.success and solved is study
    assert_same_records(serial.records, sweep.result().records)


def test_workers_forked_from_the_command_give_the_front_of_their_own_set_up(after, tmp_path):
    # the command line forks its workers with its own study and NLP (a process with one
    # thread); a script's pool here, beside pytest's threads, spawns workers that build
    # their own: the same points either way
    cfg, serial = after
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(config_to_dict(cfg)))
    got = subprocess.run([sys.executable, "-m", "halfcar_opt.cli", "pareto", str(path),
                          "--workers", "2", "--quiet", "--out", str(tmp_path / "p")],
                         capture_output=True, text=True, env=ONE_THREAD)
    assert got.returncode == 0, got.stderr
    # bit for bit: the same NLP, whichever process built it
    assert_same_records(serial.records, _lines(tmp_path / "p" / "pareto_points.jsonl")[1:],
                        rtol=0)


def test_a_cancelled_sweep_stops_its_workers_and_discards_only_its_own_journal(tmp_path):
    cfg = sweep_config(("a_rms", "d_max"), points=4, dt=0.005)  # solves of some length
    path = tmp_path / "j.jsonl"
    sweep = api.start_pareto(cfg, path, workers=2, beside=True)
    t0 = time.time()
    while len(_lines(path)) < 2:  # the head and a finished point
        assert time.time() - t0 < 120 and sweep._thread.is_alive(), sweep._exc
        time.sleep(0.05)
    workers = multiprocessing.active_children()
    assert len(workers) >= 2
    sweep.cancel()
    assert not sweep._thread.is_alive()
    assert not any(p.is_alive() for p in workers)
    assert isinstance(sweep._exc, KeyboardInterrupt)  # stopped as an interrupt stops it
    recs = _lines(path)[1:]
    assert recs and all(r["success"] for r in recs)  # only finished points
    # a resumed journal is the user's: kept; one this sweep started: discarded
    resumed = api.start_pareto(cfg, path, workers=2, resume=True, beside=True)
    resumed.cancel(discard=True)
    assert len(_lines(path)) >= 1 + len(recs)
    fresh = api.start_pareto(cfg, path, workers=2, beside=True)
    fresh.cancel(discard=True)
    assert not path.exists()


def test_a_run_whose_optimum_moves_to_other_grids_sweeps_again_on_them(
        after, tmp_path, monkeypatch, capsys):
    cfg, serial = after
    real = optimum.solve
    early = []

    def moved(study, **kw):  # what a refinement returns: another study (here equal)
        o, _ = real(study, **kw)
        early.append(study)
        return o, Study(study.pinned())

    started, real_start = [], api.start_pareto

    def start(*args, **kw):
        started.append((kw["beside"], real_start(*args, **kw)))
        return started[-1][1]

    monkeypatch.setattr(commands.optimum, "solve", moved)
    monkeypatch.setattr(commands.api, "start_pareto", start)
    out = tmp_path / "run"
    assert commands.run(cfg, out, quiet=True, workers=2) == 0
    # the optimum was solved beside the first sweep, which was stopped; the second ran
    # on the study the optimum returned, after it
    assert len(early) == 1 and [b for b, _ in started] == [True, False]
    assert started[0][1].stop.is_set() and not started[1][1].stop.is_set()
    # its journal went with it: the second sweep started one of its own, unwarned
    assert "interrupted sweep" not in capsys.readouterr().err
    assert_same_records(serial.records, _lines(out / "pareto" / "pareto_points.jsonl")[1:])
    assert not (tmp_path / "run.journal.jsonl").exists()


def test_a_switching_cars_sweep_starts_beside_its_refined_optimum(after, tmp_path, monkeypatch):
    """A car with switching parts refines its optimum's step: its sweep starts on each
    refinement's grids as they are built, beside that refinement's solve; one that a
    further refinement leaves behind is stopped, and the last one gives the front."""
    cfg, serial = after
    real = optimum.solve
    studies = []

    def refining(study, refined=None, **kw):  # two refinements, to equal grids here
        for _ in range(2):
            studies.append(Study(study.pinned()))
            refined(studies[-1])
        o, _ = real(studies[-1], **kw)
        return o, studies[-1]

    started, real_start = [], api.start_pareto

    def start(*args, **kw):
        started.append((kw["beside"], kw["study"], real_start(*args, **kw)))
        return started[-1][2]

    monkeypatch.setattr(commands, "switches", lambda _: True)  # no sweep before the optimum
    monkeypatch.setattr(commands.optimum, "solve", refining)
    monkeypatch.setattr(commands.api, "start_pareto", start)
    out = tmp_path / "run"
    assert commands.run(cfg, out, quiet=True, workers=2) == 0
    assert [(b, st) for b, st, _ in started] == [(True, studies[0]), (True, studies[1])]
    assert started[0][2].stop.is_set() and not started[1][2].stop.is_set()
    assert_same_records(serial.records, _lines(out / "pareto" / "pareto_points.jsonl")[1:])
    assert not (tmp_path / "run.journal.jsonl").exists()


LEFT = """\
import json, multiprocessing, sys
from halfcar_opt import api
from halfcar_opt.config.config import load_config
from halfcar_opt.errors import SweepError

cfg = load_config(sys.argv[1])
path = sys.argv[2]
open(path, "w").write(json.dumps({"tool": "halfcar-opt", "sweep": "another"}) + "\\n")
sweep = api.start_pareto(cfg, path, workers=2, resume=True, beside=True)
forked = sweep.forked
try:
    sweep.result()
except SweepError as exc:
    print("refused:", exc)
print("forked", forked, "left", len(multiprocessing.active_children()))
"""


def test_a_sweep_beside_that_cannot_resume_its_journal_leaves_no_worker(after, tmp_path):
    # its workers are forked before its thread opens the journal; a journal of another
    # sweep stops it there, and the workers go with it (a one-thread process: forked)
    cfg, _ = after
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(config_to_dict(cfg)))
    script = tmp_path / "left.py"
    script.write_text(LEFT)
    got = subprocess.run([sys.executable, str(script), str(path), str(tmp_path / "j.jsonl")],
                         capture_output=True, text=True, timeout=300, env=ONE_THREAD)
    assert got.returncode == 0, got.stderr
    assert "refused:" in got.stdout and "journal of another sweep" in got.stdout
    assert "forked True left 0" in got.stdout, got.stdout


def test_a_sweep_on_worker_processes_solves_on_one_thread_each(after):
    # each worker has a core: the study the workers inherit evaluates on one thread
    # (on the same grids as the study handed in); a sweep in this process keeps it
    cfg, _ = after
    study = Study(cfg)  # the default: the NLP evaluates on two threads
    on_workers = api.start_pareto(cfg, workers=2, study=study)
    here = api.start_pareto(cfg, workers=1, study=study)
    try:
        local = on_workers.local
        assert local.study.threads == 1 and local.prob.threads == 1
        assert local.study.steps == study.steps and local.base is study.baseline()
        assert here.local.study is study
        assert here.local.prob.threads == min(2, os.cpu_count() or 1)
    finally:
        on_workers.cancel()
        here.cancel()
