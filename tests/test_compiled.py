"""Compiled kernels (numerics/compiled.py) of the simulators and of the NLP's derivatives:
the same bits as the interpreter, an on-disk cache keyed by the code, and the
interpreter wherever compiling is off."""

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import config_dict, one

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.nlp.derivatives import TAGS, _local
from halfcar_opt.numerics import compiled as C
from halfcar_opt.numerics.events import EventSimulator
from halfcar_opt.numerics.integrate import Simulator, _base_kernels, make_grid
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

pytestmark = pytest.mark.skipif(C.compiler() is None, reason="no C compiler")


def _real_seated():
    # the real car's parts (every switch of the exact simulator) and a seat's filters
    d = config_dict("avalon")
    d["seats"] = [{"name": "driver", "x": -0.12}]
    d.pop("pareto")
    d["scenario"]["dt"] = 0.003
    cfg = config_from_dict(d)
    sc = one(Study(cfg))
    return cfg, sc, make_grid(sc.road, cfg.scenario.T, 0.003)


def test_compiled_kernels_give_the_interpreters_bits(tmp_path, monkeypatch):
    monkeypatch.setenv("HALFCAR_OPT_CACHE", str(tmp_path))
    cfg, sc, grid = _real_seated()
    model = sc.model
    p = design_vector(cfg.vehicle.design) * np.array([0.8, 1.1, 1.3, 0.7])
    monkeypatch.setenv("HALFCAR_OPT_CACHE", "off")
    plain = Simulator(model, grid)
    assert not plain.compiled
    a = plain.run(p)
    monkeypatch.setenv("HALFCAR_OPT_CACHE", str(tmp_path))
    for f in _base_kernels(model):  # compile now (a run would compile in the background)
        C.compiled(f, wait=True)
    for f in _base_kernels(model):  # one file per kernel, named by its code's hash
        assert len(list(tmp_path.glob(f"{f.name()}-*.so"))) >= 1, f.name()
    fast = Simulator(model, grid)
    assert fast.compiled
    b = fast.run(p)
    for k in ("x", "q", "s_samples", "design_values"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    # the exact simulator, which re-grids on every switch, too
    ev = EventSimulator(model, sc.road, grid).run(p)
    monkeypatch.setenv("HALFCAR_OPT_CACHE", "off")
    model.cache.clear()
    ev0 = EventSimulator(model, sc.road, grid).run(p)
    assert np.array_equal(ev.x, ev0.x) and np.array_equal(ev.q, ev0.q)


def test_a_kernel_is_cached_quick_first_then_at_o2_which_later_functions_load(tmp_path):
    # -O1 first, for every kernel asked for, so that a short run leaves them compiled;
    # then -O2 (an IPOPT iteration 14 % cheaper), and a function built after that loads
    # it, with the same bits. In a fresh process (none of this process's queued
    # kernels), whose compiler is a stand-in that logs its level and runs the real one.
    import os
    import subprocess
    import sys

    log = tmp_path / "cc.log"
    cc = tmp_path / "cc"
    cc.write_text(f'#!/bin/sh\necho "$1" >> {log}\nexec {C.compiler()} "$@"\n')
    cc.chmod(0o755)
    script = """
import sys
import casadi as ca, numpy as np
from halfcar_opt.numerics import compiled as C
x = ca.MX.sym("x", 3)
f = ca.Function("f", [x], [ca.sin(x) * ca.exp(x[0]) + x[1] ** 3])
g = ca.Function("g", [x], [ca.cos(x) / (1 + x[2] ** 2)])
fresh, level = sys.argv[1] == "fresh", int(sys.argv[2])
assert (C.compiled(f) is f) == fresh  # not cached: queued, and the interpreter serves
C.compiled(g)
for jobs in C._jobs:
    jobs.join()
assert C.pending() == []
again = ca.Function.deserialize(f.serialize())  # a later build of the same function
fast = C.compiled(again)
assert fast is not again and C._level[id(again)] == level, C._level
u = np.random.default_rng(5).uniform(-2, 2, 3)
assert np.array_equal(np.array(f(u)), np.array(fast(u)))
print("ok")
"""

    def run(o2: str, cache: str, *args: str) -> list[str]:
        log.write_text("")
        env = {**os.environ, "CC": str(cc), "HALFCAR_OPT_CACHE": str(tmp_path / cache),
               "HALFCAR_OPT_O2": o2}
        out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True,
                             text=True, env=env, timeout=120)
        assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
        return log.read_text().split()

    assert run("on", "a", "fresh", "1") == ["-O1", "-O1", "-O2", "-O2"]
    assert len(list((tmp_path / "a").glob("*.O2.so"))) == 2
    assert len(list((tmp_path / "a").glob("*.so"))) == 4
    # HALFCAR_OPT_O2=off (the test suite's): -O1 only; what is cached at -O2 still loads
    assert run("off", "b", "fresh", "0") == ["-O1", "-O1"]
    assert len(list((tmp_path / "b").glob("*.so"))) == 2
    assert run("off", "a", "cached", "1") == []


def test_without_a_cache_or_a_compiler_the_interpreter_serves(monkeypatch):
    monkeypatch.setenv("HALFCAR_OPT_CACHE", "off")
    cfg, sc, grid = _real_seated()
    model = sc.model
    before = C.USED["interpreted"]
    sim = Simulator(model, grid)
    sim.run(design_vector(cfg.vehicle.design))
    assert not sim.compiled and C.USED["interpreted"] == before + 1
    assert C.report()["interpreted_because"].startswith("compilation off")
    monkeypatch.setenv("HALFCAR_OPT_CACHE", "/nonexistent-but-never-written")
    monkeypatch.setattr(C, "compiler", lambda: None)
    f = _base_kernels(model)[0]
    assert C.compiled(f) is f
    assert C.report()["interpreted_because"].startswith("no C compiler")


def test_compiled_nlp_derivatives_give_the_interpreters_bits(tmp_path, monkeypatch):
    # one RK4 step per shooting interval: small kernels, compiled in seconds
    d = config_dict("avalon_paper")
    d["optimize"]["shooting_steps"] = 1
    cfg = config_from_dict(d)
    monkeypatch.setenv("HALFCAR_OPT_CACHE", "off")
    plain = Study(cfg).problem()
    before = dict(C.USED)
    monkeypatch.setenv("HALFCAR_OPT_CACHE", str(tmp_path))
    for b in plain.blocks:
        for fun in b.interval_functions:
            for f, tag in zip(_local(fun, b.model.cache), TAGS, strict=True):
                C.compiled(f, fun, tag, wait=True)
    fast = Study(cfg).problem()
    assert C.USED["nlp_compiled"] == before["nlp_compiled"] + 1
    rng = np.random.default_rng(3)
    x = 1 + 0.1 * rng.standard_normal(fast.n_var)
    c = rng.random(fast._nlp["p"].numel())
    lam = rng.standard_normal(fast.n_con)
    for name, args in (("nlp_jac_g", (x, c)), ("nlp_hess_l", (x, c, 0.7, lam))):
        a = plain.solver.get_function(name)(*args)
        b = fast.solver.get_function(name)(*args)
        for A, B in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple)
                        else (b,), strict=True):
            assert np.array_equal(np.array(A), np.array(B)), name


def test_auto_shooting_steps_are_the_most_whose_hessian_compiles(monkeypatch):
    # optimize.shooting_steps: auto (the default) takes the most RK4 steps per interval,
    # up to 10, whose interval Hessian stays within MAX_SOURCE of C; measured here by
    # generating that code at the chosen count and at one more step
    monkeypatch.setenv("HALFCAR_OPT_CACHE", "off")  # the model decides, not the machine
    d = config_dict("avalon")
    d.pop("pareto")
    cfg = config_from_dict(d)
    assert cfg.optimize.shooting_steps == "auto"
    (b,) = Study(cfg).problem().blocks
    size = {m: max(map(C.code_size, _local(b.interval_for(m)[0], b.model.cache)))
            for m in (b.steps, b.steps + 1)}  # the largest kernel, Jacobian or Hessian
    assert 1 <= b.steps < 10
    assert size[b.steps] <= C.MAX_SOURCE < size[b.steps + 1], size
    # the rigid car's kernels are small: the cap of 10 steps
    (rigid,) = Study(config_from_dict(config_dict("avalon_paper"))).problem().blocks
    assert rigid.steps == 10


def test_the_step_count_is_measured_once_then_read_from_the_cache(tmp_path, monkeypatch):
    # the measurement generates C (1 s for the rigid car's three counts; 3 s for the ride
    # study's interval functions, in the run and again in each sweep worker): its answer
    # is kept in the kernel cache under a hash of what it depends on, and read there by
    # the next process; an entry that is unreadable or not a count it can be is measured
    # again and rewritten
    from halfcar_opt.nlp import derivatives as D

    monkeypatch.setenv("HALFCAR_OPT_CACHE", "off")
    (b,) = Study(config_from_dict(config_dict("avalon_paper"))).problem().blocks
    measured = []

    def counting(fun):
        measured.append(fun.name())
        return C.code_size(fun)

    monkeypatch.setattr(D, "code_size", counting)
    monkeypatch.setenv("HALFCAR_OPT_CACHE", str(tmp_path))
    monkeypatch.setattr(D, "_STEPS", {})  # a new process
    assert D.compilable_steps(b) == b.steps == 10 and measured
    (memo,) = tmp_path.glob("steps-*.txt")
    assert memo.read_text() == "10\n"
    for entry, again in (("10\n", False), ("11\n", True), ("ten", True)):
        memo.write_text(entry)
        measured.clear()
        monkeypatch.setattr(D, "_STEPS", {})
        assert D.compilable_steps(b) == 10
        assert bool(measured) == again, entry
        assert memo.read_text() == "10\n"
    # compilation off: nothing is written, and the count is measured
    monkeypatch.setenv("HALFCAR_OPT_CACHE", "off")
    memo.unlink()
    measured.clear()
    monkeypatch.setattr(D, "_STEPS", {})
    assert D.compilable_steps(b) == 10 and measured
    assert not list(tmp_path.iterdir())


def test_warm_compiles_a_studys_kernels_now_and_a_run_then_uses_them(tmp_path):
    # `halfcar-opt warm CONFIG` in a fresh cache: every kernel the study asks for is
    # compiled before it exits (none is left to the background), a second warm finds
    # them all cached, and a run on that cache runs compiled from its first call
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    import yaml
    from conftest import CONFIGS

    # the user's default: -O2 on (the suite's processes compile at -O1 only)
    env = {**os.environ, "HALFCAR_OPT_CACHE": str(tmp_path / "cache"), "HALFCAR_OPT_O2": "on"}

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "halfcar_opt.cli", *args],
                              capture_output=True, text=True, env=env, cwd=tmp_path)

    # sldemo's study with one RK4 step per shooting interval: the same kernels, small
    # (its 10-step interval Hessian took most of this test's 35 s to compile)
    d = yaml.safe_load((CONFIGS / "sldemo.yaml").read_text())
    d.setdefault("optimize", {})["shooting_steps"] = 1
    cfg = str(tmp_path / "sldemo.yaml")
    Path(cfg).write_text(yaml.safe_dump(d))
    first = cli("warm", cfg)
    assert first.returncode == 0, first.stderr
    summary = first.stdout.strip().splitlines()[-1]
    n = int(summary.split()[1])
    assert n >= 5 and f"{n} kernels compiled" in summary and "0 failed" in summary
    # each kernel at the last level only (a run loads that one; the quicker build
    # first is for runs, which must not wait)
    assert len(list((tmp_path / "cache").glob(f"*.{C.LEVELS[-1][1:]}.so"))) == n
    second = cli("warm", cfg, "--quiet")
    assert second.returncode == 0
    assert second.stdout.strip().startswith(f"warm: 0 kernels compiled, {n} already")
    env["HALFCAR_OPT_O2"] = "off"  # -O1 only: what is cached at -O2 serves, nothing to do
    third = cli("warm", cfg, "--quiet")
    assert third.stdout.strip().startswith(f"warm: 0 kernels compiled, {n} already")
    env["HALFCAR_OPT_O2"] = "on"
    assert cli("run", cfg, "--out", str(tmp_path / "b"), "--quiet").returncode == 0
    kernels = json.loads((tmp_path / "b" / "summary.json").read_text())["kernels"]
    assert kernels["interpreted_because"] is None
    assert kernels["simulator_runs"]["interpreted"] == 0 < kernels["simulator_runs"][
        "compiled"]
    assert kernels["nlp_derivatives"]["interpreted"] == 0 < kernels["nlp_derivatives"][
        "compiled"]
    assert not (tmp_path / "results").exists()  # warm writes nothing but the cache


def _dead(pid: int) -> bool:
    """Whether ``pid`` is gone or a zombie (killed, not yet reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[-1][0] in "ZX"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not Path("/proc").exists(), reason="reads /proc")
def test_no_compiler_process_outlives_the_run(tmp_path):
    # a compiler driver runs its own children (cc1, as, ld): stopping the run must kill
    # them too, not the driver alone (cc1 went on for minutes after the run had ended).
    # A stand-in driver: a shell whose child sleeps, as cc1 compiles
    child = tmp_path / "child.pid"
    cc = tmp_path / "cc"
    cc.write_text(f"#!/bin/sh\nsleep 120 &\necho $! > {child}\nwait\n")
    cc.chmod(0o755)
    t = threading.Thread(target=C._build, args=(str(cc), "int x;", tmp_path / "k.so"),
                         daemon=True)
    t.start()
    for _ in range(500):
        if child.exists() and child.read_text().strip():
            break
        time.sleep(0.01)
    pid = int(child.read_text())
    assert not _dead(pid)
    C._stop()
    t.join(10)
    for _ in range(200):
        if _dead(pid):
            break
        time.sleep(0.01)
    assert _dead(pid), "the compiler's child outlived the run"
    assert not (tmp_path / "k.so").exists()


def test_a_run_names_the_kernels_it_left_uncompiled_and_how_to_compile_them(tmp_path):
    # a compiler that never finishes (as one starved on a busy machine): the run ends
    # with its kernels interpreted and not in the cache, and says so once, with the
    # command that compiles them; the names are those its summary gives
    import json
    import os
    import subprocess
    import sys

    from conftest import CONFIGS

    cc = tmp_path / "cc"
    cc.write_text("#!/bin/sh\nsleep 60\n")
    cc.chmod(0o755)
    env = {**os.environ, "HALFCAR_OPT_CACHE": str(tmp_path / "cache"), "CC": str(cc)}
    cfg = str(CONFIGS / "sldemo.yaml")
    out = subprocess.run([sys.executable, "-m", "halfcar_opt.cli", "simulate", cfg, "--out",
                          str(tmp_path / "b")], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    notes = [x for x in out.stdout.splitlines() if x.startswith("note: ")]
    assert len(notes) == 1 and f"'halfcar-opt warm {cfg}' compiles them now" in notes[0]
    named = set(notes[0].split("(", 1)[1].split(")", 1)[0].split(", "))
    why = json.loads((tmp_path / "b" / "baseline" / "metrics.json").read_text())[
        "kernels"]["interpreted_because"]
    assert named and named == set(why.rsplit(": ", 1)[1].split(", "))
    assert not list((tmp_path / "cache").glob("*.so"))
