"""The figures' processes: the same files as drawn here, errors raised in the caller, no
matplotlib in the computing process, and no drawer left behind."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from halfcar_opt.output import drawing, plots

FORKS = sys.platform.startswith("linux") and (os.cpu_count() or 1) > 1


def _figure(seed: int):
    t = np.linspace(0.0, 1.0, 200)
    y = np.sin(2 * np.pi * (seed + 1) * t)
    return plots.deflections({"baseline": {"t": ("s", t), "d_f": ("m", y),
                                            "d_r": ("m", -y)}}, 0.5)


def _pid_figure(folder: str):
    """A figure that says which process drew it (a file named by its pid)."""
    Path(folder, str(os.getpid())).touch()
    return _figure(0)


def _broken_figure():
    raise ValueError("no such panel")


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _wait_dead(pids: list[int], timeout: float = 10.0) -> list[int]:
    t0 = time.time()
    while time.time() - t0 < timeout and any(map(_alive, pids)):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def test_drawn_by_the_drawer_byte_for_byte_as_here(tmp_path):
    jobs = [(_figure, (k,), tmp_path / f"fig{k}.png") for k in range(4)]
    with drawing.Drawer() as d:
        d.draw(jobs)
        d.draw(jobs[:2])  # the server takes bundle after bundle
    for k in range(4):
        drawing.save(_figure(k), tmp_path / "here.png")
        assert (tmp_path / f"fig{k}.png").read_bytes() == (tmp_path / "here.png").read_bytes()


def test_drawing_waits_on_exit_and_a_failing_body_ends_the_drawers(tmp_path):
    jobs = [(_figure, (k,), tmp_path / f"fig{k}.png") for k in range(3)]
    with drawing.Drawer() as d:
        with drawing.drawing(jobs, d):
            pass  # a run's other work goes here while the drawers draw
        assert sorted(p.name for p in tmp_path.iterdir()) == [j[2].name for j in jobs]
        with pytest.raises(RuntimeError, match="body"), drawing.drawing(jobs, d):
            raise RuntimeError("the body failed")
        assert d.server is None  # ended, not waited for
        (tmp_path / "fig0.png").unlink()
        d.draw(jobs[:1])  # and what comes next is drawn here
        assert (tmp_path / "fig0.png").is_file()


def test_a_figure_that_fails_raises_in_the_caller(tmp_path):
    jobs = [(_figure, (0,), tmp_path / "a.png"), (_broken_figure, (), tmp_path / "b.png")]
    with drawing.Drawer() as d, pytest.raises(ValueError, match="no such panel"):
        d.draw(jobs)


def test_the_computing_process_never_imports_matplotlib():
    # every module a command computes and writes with (the figure modules too): matplotlib
    # is loaded by the drawing processes, beside the computation, not on its path
    code = ("import sys, halfcar_opt.cli, halfcar_opt.commands, halfcar_opt.api; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('matplotlib', 'PIL')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.skipif(not FORKS, reason="forks drawers on Linux with 2 cores")
def test_the_drawers_end_with_the_drawer_closed_or_aborted(tmp_path):
    for abort in (False, True):
        folder = tmp_path / f"abort{abort}"
        folder.mkdir()
        d = drawing.Drawer()
        server = d.server.pid
        d.draw([(_pid_figure, (str(folder),), folder / f"{k}.png") for k in range(6)])
        drawers = [int(p.name) for p in folder.iterdir() if p.suffix != ".png"]
        assert drawers and server not in drawers and os.getpid() not in drawers
        d.close(abort=abort)
        assert _wait_dead([server, *drawers]) == []


@pytest.mark.skipif(not FORKS, reason="forks drawers on Linux with 2 cores")
def test_a_drawer_aborted_as_it_starts_ends_by_sigterm_under_the_clis_handlers():
    # the CLI's SIGTERM handler raises KeyboardInterrupt; a server that inherited it
    # could be caught by it before its own handlers are set (and survived SIGTERM):
    # it is forked with the signals blocked, so SIGTERM's default action ends it
    from halfcar_opt import interrupt

    with interrupt.installed():
        for _ in range(3):
            d = drawing.Drawer()
            server = d.server
            d.close(abort=True)
            assert server.exitcode == -15  # SIGTERM, not the SIGKILL that follows a miss
