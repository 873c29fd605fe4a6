"""Drawing figures into PNG files, and the processes that draw them.

matplotlib is for the drawing processes, not for the process that computes: importing
it and drawing the first text (its fonts) take about 1 s, a third of a short run. The
figure modules import it only inside their functions (:func:`figure`), so a process that
merely collects figure jobs never loads it; a :class:`Drawer` forked when a command
starts loads it and warms its fonts on the other core while the command computes, and
then draws the jobs side by side.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.process
import os
import signal
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from halfcar_opt.interrupt import STOP_SIGNALS, worker_init

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from PIL import Image

#: Colours of a saved figure's palette: a plot has a few line colours and their
#: anti-aliased blends, so 128 keep it as drawn, and the file is 3-4x smaller than RGBA.
PALETTE = 128
#: Saved figures' resolution (dots per inch).
DPI = 120
#: Seconds (plus 2 per figure) to wait for the drawing processes before drawing here.
RENDER_TIMEOUT = 30.0
#: Figures (by file name) that take several times a time history's drawing: many panels,
#: many curves.
DEAR = ("frequency_response", "sensitivity", "scenarios", "pareto", "modes", "dampers")
#: A figure to draw: the function that builds it, its arguments, and the PNG to write.
Job = tuple[Callable[..., "Figure"], tuple, Path]


def figure(**kwargs: Any) -> Figure:
    """A new :class:`matplotlib.figure.Figure` (object API: no backend, no global
    state); matplotlib is imported at the first call, not with the figure modules."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def palette_png(image: Image.Image) -> Image.Image:
    """A rendered figure as a palette image of at most :data:`PALETTE` colours: the fast
    octree (a tenth of median cut's time, and it keeps a figure's few pure colours
    exactly), no dithering (the nearest colour keeps lines and text crisp, and
    compresses)."""
    from PIL import Image

    return image.convert("RGB").quantize(PALETTE, method=Image.Quantize.FASTOCTREE,
                                         dither=Image.Dither.NONE)


def _pixels(fig: Figure) -> Image.Image:
    """The figure drawn on an Agg canvas at :data:`DPI`, as an RGBA image."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    fig.set_dpi(DPI)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba())


def save(fig: Figure, path: Path) -> Path:
    """Save a figure as PNG (:data:`DPI`, :func:`palette_png`); the figure is garbage
    once unreferenced. Drawn on an Agg canvas and quantised from its pixels: no RGBA PNG
    is encoded and decoded on the way (that round trip took more time than drawing)."""
    # zlib's level 6: a figure 18 % larger than level 9 makes it, at a sixth of the time
    # (6 ms against 38 ms, measured; level 9 took a fifth of a time history's drawing)
    palette_png(_pixels(fig)).save(path, format="png", compress_level=6)
    return path


def warm() -> None:
    """Import matplotlib and draw one small figure with text, lines and a legend, so
    that the fonts and the text layout are loaded before the first real figure (the
    first figure of a process took 0.3 s more than the same figure drawn again)."""
    fig = figure(figsize=(2.0, 1.5))
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="warm [-]")
    ax.set_title("warm-up\nsubtitle", fontsize=10)
    ax.legend(fontsize=8)
    palette_png(_pixels(fig))


def _render(job: Job) -> None:
    fn, args, path = job
    save(fn(*args), path)


def _serve(conn: Connection, parent: int, processes: int) -> None:
    """The drawing server, a process forked by :class:`Drawer`: it ignores the CLI's
    signals and dies with the parent (:func:`~halfcar_opt.interrupt.worker_init`),
    warms matplotlib (:func:`warm`) and forks its ``processes`` drawers from that warm
    state, then draws each list of jobs it is sent and answers ``None`` or the error."""
    worker_init(parent)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)  # our own handlers now
    warm()
    pool = multiprocessing.get_context("fork").Pool(
        processes, initializer=worker_init, initargs=(os.getpid(),))
    while True:
        try:
            jobs = conn.recv()
        except EOFError:  # the parent is gone
            break
        if jobs is None:
            break
        try:
            pool.map(_render, jobs, chunksize=1)
            conn.send(None)
        except Exception as exc:  # the parent raises it
            conn.send(exc)
    pool.close()
    pool.join()


class Drawer:
    """The figures' processes: a server forked at once, which imports matplotlib and
    warms its fonts while this process computes, then draws every figure of a bundle on
    its drawers side by side (:meth:`draw`). A context manager; leaving it on an
    exception (an interrupt) terminates them, and they die with this process anyway.

    Drawing text and lines is matplotlib's pure-Python work, so threads would not help.
    Fork it before the command's work: matplotlib is then imported once, beside the
    work, and no drawer holds a copy of a solver's state. Where fork is not available,
    or with one core, :meth:`draw` draws here, one figure after the other.

    Parameters
    ----------
    processes : int, optional
        Drawing processes (default 2, at most the cores).
    """

    def __init__(self, processes: int | None = None) -> None:
        n = min(processes or 2, os.cpu_count() or 1)
        self.pending: list[Job] = []  # submitted, not yet waited for
        self.sent = False  # ... and sent to the server
        self.server: multiprocessing.process.BaseProcess | None = None
        if n > 1 and "fork" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("fork")
            self.conn, theirs = ctx.Pipe()
            self.server = ctx.Process(target=_serve, args=(theirs, os.getpid(), n),
                                      name="halfcar-opt drawing")  # it forks its drawers
            # forked with SIGINT and SIGTERM blocked: neither reaches the server before it
            # has its own handlers (the CLI's would run in it), and one sent meanwhile
            # waits here for this process's handlers
            before = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
            try:
                self.server.start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, before)
            theirs.close()

    def submit(self, jobs: list[Job]) -> None:
        """Start drawing ``jobs`` on the drawers and return at once; :meth:`wait` ends it
        (one list of jobs at a time)."""
        # the dearest first, so that no process is left drawing one of them alone at the end
        self.pending = sorted(jobs, key=lambda job: not job[2].stem.startswith(DEAR))
        self.sent = False
        if self.server is not None and len(jobs) > 1:
            try:
                self.conn.send(self.pending)
                self.sent = True
            except OSError:  # the server is gone: drawn here by wait
                self.close(abort=True)

    def wait(self) -> None:
        """Wait for the figures of :meth:`submit` (drawn here if no drawer answers); a
        failure in any is raised here."""
        jobs, self.pending = self.pending, []
        if self.sent:
            self.sent = False
            lost = object()  # no answer: the server is gone or stuck
            try:
                # a forked child can in rare cases inherit a lock another thread held:
                # never wait on it for long, draw here instead
                answered = self.conn.poll(RENDER_TIMEOUT + 2 * len(jobs))
                error = self.conn.recv() if answered else lost
            except (EOFError, OSError):
                error = lost
            if error is None:
                return
            if error is not lost:
                raise error
            self.close(abort=True)
        for job in jobs:
            _render(job)

    def draw(self, jobs: list[Job]) -> None:
        """Draw and save every figure of ``jobs``; a failure in any is raised here."""
        self.submit(jobs)
        self.wait()

    def close(self, abort: bool = False) -> None:
        """End the processes: once idle, or at once with ``abort``."""
        if self.server is not None:
            if not abort:
                with contextlib.suppress(OSError):
                    self.conn.send(None)
                self.server.join(RENDER_TIMEOUT)
            if self.server.is_alive():
                self.server.terminate()  # its drawers die with it
                self.server.join(1.0)
            if self.server.is_alive():  # stuck where SIGTERM's handler cannot run
                self.server.kill()
                self.server.join()
            self.conn.close()
            self.server = None

    def __enter__(self) -> Drawer:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(abort=kind is not None)


@contextlib.contextmanager
def drawing(jobs: list[Job], drawer: Drawer | None = None) -> Iterator[None]:
    """Draw every figure of ``jobs`` while the body runs, on ``drawer``'s processes or on
    a drawer forked now for them (:class:`Drawer`): submitted on entry, waited for on
    exit. A body that raises ends the drawers (nothing half-drawn is waited for)."""
    if drawer is None:
        with Drawer(min(2, len(jobs)) or 1) as here, drawing(jobs, here):
            yield
        return
    drawer.submit(jobs)
    try:
        yield
    except BaseException:
        drawer.close(abort=True)
        raise
    drawer.wait()


def render(jobs: list[Job], drawer: Drawer | None = None) -> None:
    """Draw every figure of ``jobs`` (:func:`drawing` with nothing to do meanwhile)."""
    with drawing(jobs, drawer):
        pass
