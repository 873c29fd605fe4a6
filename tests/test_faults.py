"""Interrupts and kills, with real processes and signals: exit 130 with one line, a journal
that holds only finished points, a resume that completes the sweep, no orphan workers."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import config_dict

CLI = [sys.executable, "-m", "halfcar_opt.cli"]
#: The drawing processes a CLI command forks (a server and its 2 drawers, with 2 cores).
DRAWING = 3 if (os.cpu_count() or 1) > 1 else 0


def _config(tmp_path: Path, name: str, pareto: bool = True, dt: float = 0.005) -> Path:
    d = config_dict("avalon_paper")
    d["scenario"]["dt"] = dt  # the same problem on a fixed grid: solves of known cost
    d["name"] = name
    if pareto:
        d["pareto"] = {"objectives": ["a_rms", "d_max"], "points": 8}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def _journal_lines(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def _wait_for_points(journal: Path, n: int, proc: subprocess.Popen, timeout: float = 180):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if len(_journal_lines(journal)) >= 1 + n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("the sweep journalled too few points")


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid``: its workers, its drawing server and the server's
    drawers."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parents[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
    out, frontier = [], [pid]
    while frontier:
        frontier = [p for p, pp in parents.items() if pp in frontier]
        out += frontier
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited; only its parent has not reaped it


def _wait_dead(pids: list[int], timeout: float = 10.0) -> list[int]:
    t0 = time.time()
    while time.time() - t0 < timeout and any(map(_alive, pids)):
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigint_of_a_one_worker_default_sweep_exits_130_and_resumes(tmp_path):
    # a config without a pareto: section: 'pareto' runs the default sweep (25 points)
    cfg = _config(tmp_path, "dflt", pareto=False, dt=0.02)  # 28 points: the auto step
    out, journal = tmp_path / "dflt", tmp_path / "dflt.journal.jsonl"
    cmd = [*CLI, "pareto", str(cfg), "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_points(journal, 5, proc)  # the anchors and two points: inside the chains
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    last = [x for x in err.splitlines() if x.strip()][-1]
    assert last.startswith("halfcar-opt: interrupted") and "KeyboardInterrupt" not in err
    assert "WARNING" not in err  # CasADi's report of the interrupt is not shown
    # the progress lines name their phase, and the elapsed time runs on across phases
    prog = [x for x in err.splitlines() if x.startswith("pareto ")]
    assert any(x.startswith("pareto anchors") for x in prog)
    assert any(x.startswith("pareto points") for x in prog)
    elapsed = [int(x.split(" s elapsed")[0].rsplit(" ", 1)[1]) for x in prog]
    assert elapsed == sorted(elapsed)
    recs = _journal_lines(journal)[1:]
    # an interrupted point is not a failed point: only finished solves are journalled
    assert recs and all(r["success"] for r in recs), [r["status"] for r in recs]
    assert not out.exists()
    done = subprocess.run([*cmd, "--resume", "--quiet"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    pj = json.loads((out / "pareto.json").read_text())
    assert pj["objectives"] == ["a_rms", "l_rms", "d_max"] and pj["settings"]["points"] == 25
    assert pj["points"]["total"] == pj["points"]["success"] == 28  # 5 rows x 5 + 3 anchors
    # every point solved once: the finished ones were kept, the interrupted one redone
    # (a polish re-solve appends a second line marked polished_from)
    ids = [r["id"] for r in _journal_lines(out / "pareto_points.jsonl")[1:]
           if "polished_from" not in r]
    assert sorted(ids) == sorted(set(ids)) and len(ids) == 28
    assert not journal.exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_to_the_process_group_stops_workers_with_one_clean_line(tmp_path):
    cfg = _config(tmp_path, "grp")
    journal = tmp_path / "grp.journal.jsonl"
    proc = subprocess.Popen([*CLI, "pareto", str(cfg), "--workers", "2", "--quiet", "--out",
                             str(tmp_path / "grp")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_points(journal, 1, proc)
    kids = _children(proc.pid)
    assert len(kids) >= 2 + DRAWING  # the workers (and the drawing server, its drawers)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.strip().splitlines() == ["halfcar-opt: interrupted; finished bundles are "
                                        "intact (a sweep continues with --resume)"], err
    assert _wait_dead(kids) == []
    assert all(r["success"] for r in _journal_lines(journal)[1:])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_while_a_run_sweeps_beside_its_optimum_stops_all_and_resumes(tmp_path):
    # a car without switching parts: 'run' starts the sweep's workers beside the optimum
    cfg = _config(tmp_path, "bes", dt=0.01)
    out, journal = tmp_path / "bes", tmp_path / "bes.journal.jsonl"
    cmd = [*CLI, str(cfg), "--workers", "2", "--quiet", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    t0 = time.time()
    while len(kids := _children(proc.pid)) < 2 + DRAWING:  # the sweep's workers are up
        assert proc.poll() is None and time.time() - t0 < 120, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.strip().splitlines() == ["halfcar-opt: interrupted; finished bundles are "
                                        "intact (a sweep continues with --resume)"], err
    assert _wait_dead(kids) == []
    assert not out.exists()
    assert all(r["success"] for r in _journal_lines(journal)[1:])
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    pj = json.loads((out / "pareto" / "pareto.json").read_text())
    assert pj["points"]["total"] == pj["points"]["success"] == 10  # 8 points + 2 anchors
    assert not journal.exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_exits_130(tmp_path):
    cfg = _config(tmp_path, "term")
    journal = tmp_path / "term.journal.jsonl"
    proc = subprocess.Popen([*CLI, "pareto", str(cfg), "--workers", "2", "--quiet", "--out",
                             str(tmp_path / "term")], stderr=subprocess.PIPE, text=True)
    _wait_for_points(journal, 1, proc)
    kids = _children(proc.pid)
    proc.terminate()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err
    assert _wait_dead(kids) == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_a_killed_parent(tmp_path):
    cfg = _config(tmp_path, "kill")
    journal = tmp_path / "kill.journal.jsonl"
    proc = subprocess.Popen([*CLI, "pareto", str(cfg), "--workers", "2", "--quiet", "--out",
                             str(tmp_path / "kill")], stderr=subprocess.DEVNULL)
    _wait_for_points(journal, 1, proc)
    kids = _children(proc.pid)
    assert len(kids) >= 2 + DRAWING  # the workers (and the drawing server, its drawers)
    proc.kill()  # SIGKILL: no handler runs in the parent
    proc.wait()
    assert _wait_dead(kids) == [], "orphaned workers still running"
