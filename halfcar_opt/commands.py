"""What each CLI command does: compute through :mod:`halfcar_opt.api`, then write one
bundle (:mod:`halfcar_opt.output`) and print its summary.

Each command writes its own bundle, whole (:func:`halfcar_opt.output.bundle.bundle`):
``run`` -> ``<output>/<name>/``, ``simulate`` -> ``<output>/<name>-simulate/``,
``pareto`` -> ``<output>/<name>-pareto/``, so a bundle never mixes two runs. The
destination is checked before any work: a folder of the user's is never replaced.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

from halfcar_opt import api
from halfcar_opt.config.config import Config, ConfigError
from halfcar_opt.model.parts import switches
from halfcar_opt.names import design_names
from halfcar_opt.numerics import compiled
from halfcar_opt.output.bundle import check_destination, provenance, write_bundle
from halfcar_opt.output.drawing import Drawer, Job, drawing
from halfcar_opt.output.pareto_bundle import write_pareto
from halfcar_opt.output.report import page_template, write_report
from halfcar_opt.output.study_bundle import write_optimization, write_runs
from halfcar_opt.output.terminal import (
    StatusLine,
    accuracy_line,
    front_lines,
    metric_table,
    modes_line,
    reported,
    say,
    warn,
)
from halfcar_opt.study import optimum
from halfcar_opt.study.background import Sweep
from halfcar_opt.study.results import Optimization, ParetoRun
from halfcar_opt.study.study import Study

#: Bundle folder of each command, after the study name.
SUFFIX = {"run": "", "simulate": "-simulate", "pareto": "-pareto"}


def destination(cfg: Config, out: Path | None, command: str) -> Path:
    """The bundle folder of ``command``, checked (refused with exit 2 if not ours)."""
    if out is not None:
        return check_destination(out)
    try:  # the default folder: the refusal names the config's key, not an option
        return check_destination(Path(cfg.output, cfg.name + SUFFIX[command]))
    except ConfigError as exc:
        raise ConfigError("output", f"{exc.reason} (the default bundle folder "
                          "<output>/<name>; give --out DIR to write elsewhere)") from None


def journal_path(dest: Path) -> Path:
    """Where a sweep journals its finished points while it runs: beside the bundle."""
    return dest.parent / f"{dest.name}.journal.jsonl"


def _meta(cfg: Config, command: str) -> dict:
    return {**provenance(cfg), "command": command}


def _write(dest: Path, meta: dict, fill: Callable[[Path, list[Job]], None],
           drawer: Drawer | None) -> None:
    """The bundle, whole: ``fill``'s files, then every figure drawn at once (on
    ``drawer``, or on drawing processes forked now)."""
    def inner(d: Path) -> None:
        figures: list[Job] = []
        fill(d, figures)
        with drawing(figures, drawer):
            page = page_template()  # compiled while the figures are drawn
        write_report(d, page)  # from the files just written: what `halfcar-opt report` rebuilds

    write_bundle(dest, inner, meta)


def _tables(o: Optimization, quiet: bool) -> None:
    label = "optimum" if o.success else "last iterate"
    names = (*design_names(o.baseline.design), *reported(o.config))
    for n in o.optimum.scenarios:
        base, opt = o.baseline.scenarios[n], o.optimum.scenarios[n]
        if o.relative:
            say(quiet, f"--- load case {n}")
        cols = {"baseline": {**base.design, **base.metrics},
                label: {**opt.design, **opt.metrics}}
        if not o.relative:  # one plain scenario: its J is the study's
            cols["baseline"]["J"], cols[label]["J"] = o.J_baseline, o.J
        say(quiet, metric_table(cols, names + (() if o.relative else ("J",)), change=True))
        say(quiet, accuracy_line(opt.accuracy))
        say(quiet, modes_line(label, opt.modes, opt.metrics))
    if o.relative:
        say(quiet, f"J ({o.config.optimize.aggregate}): {o.J_baseline:.6g} -> {o.J:.6g}")


def run(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1,
        workers: int | None = None, dask: str | None = None, resume: bool = False,
        drawer: Drawer | None = None) -> int:
    """``halfcar-opt CONFIG``: baseline, optimum, re-simulation, and the sweep if the
    config has a ``pareto:`` section -> ``<output>/<name>/``; the figures are drawn on
    ``drawer`` (:class:`~halfcar_opt.output.drawing.Drawer`, default forked to draw)."""
    status = StatusLine(quiet)
    try:
        return _run(cfg, out, quiet, csv_every, workers, dask, resume, status, drawer)
    finally:
        status.done()  # the terminal's line is cleared, whatever ends the run


def _run(cfg: Config, out: Path | None, quiet: bool, csv_every: int, workers: int | None,
         dask: str | None, resume: bool, status: StatusLine, drawer: Drawer | None) -> int:
    dest = destination(cfg, out, "run")
    status.phase("building the scenarios and choosing the step")
    # a car without switching parts rarely has its step refined at the optimum: its
    # sweep starts beside the optimum, on the grids the optimum is solved on, and the
    # cores are the sweep's workers' (the study evaluates on one thread)
    beside = cfg.pareto is not None and not switches(cfg)
    # IPOPT's iterations on a terminal only: the callback costs a little per iteration
    study = Study(cfg, threads=1 if beside else None,
                  progress=status.iteration if status.live else None)
    steps = ", ".join(f"{n} {sc.grid.N} x {sc.dt * 1e3:g} ms"
                      for n, sc in study.scenarios.items())
    sc = study.scenarios[study.names[0]]
    free = ", ".join(cfg.design)
    what = (f"{len(study.names)} load cases ({steps}); optimising {free} "
            f"for the {cfg.optimize.aggregate}" if study.relative else
            f"{sc.grid.N} RK4 steps of {sc.dt * 1e3:g} ms; optimising {free}")
    status.done()
    say(quiet, f"{cfg.name}: {cfg.model} model, {what} ...")
    journal = journal_path(dest)
    workers = workers or os.cpu_count() or 1

    def sweep(on: Study, now: bool = False) -> Sweep:  # now: in a thread, beside the optimum
        return api.start_pareto(cfg, journal, workers=workers, dask=dask, resume=resume,
                                quiet=quiet, study=on, beside=now)

    running: Sweep | None = None  # the sweep, while it may still be running
    grids: Study | None = None  # ... and the study whose grids it solves on
    swept: ParetoRun | None = None

    def early(refined: Study) -> None:
        """A switching car's sweep starts beside its refined optimum, on its grids (a
        sweep on grids that a further refinement leaves behind is stopped)."""
        nonlocal running, grids
        if cfg.pareto is None or beside or (workers < 2 and dask is None):
            return
        if running is not None:
            running.cancel(discard=True)
        running, grids = sweep(refined, now=True), refined

    def fill(d: Path, figures: list[Job]) -> None:
        nonlocal swept
        write_optimization(d, o, meta, csv_every, figures)
        if running is None:
            return
        with drawing(figures[:], drawer):  # the optimum's figures, while the sweep ends
            running.show()
            swept = running.result()
        figures.clear()
        (d / "pareto").mkdir()
        write_pareto(d / "pareto", swept, journal, meta, figures)

    try:  # whatever stops the run stops its sweep (its journal keeps the finished points)
        if beside:
            running, grids = sweep(study, now=True), study
        o, solved = optimum.solve(study, phase=status.phase, refined=early)  # refined steps
        status.done()
        warn(o.warnings)
        if running is not None and (solved is not grids or not o.success):
            running.cancel(discard=True)  # not the optimum's grids (or no optimum): not swept
            running = None
        meta = _meta(cfg, "run")
        if running is None and cfg.pareto is not None and o.success:
            running = sweep(solved)  # the sweep solves on the optimum's steps
        if running is None:
            status.phase("writing the bundle and drawing its figures")
        _write(dest, meta, fill, drawer)
    except BaseException:
        if running is not None:
            running.cancel()
        raise
    status.done()
    if swept is not None:
        journal.unlink(missing_ok=True)  # the bundle holds its copy
    _tables(o, quiet)
    sol = o.solution
    say(quiet, f"IPOPT: {sol.status}, {sol.iterations} iterations, build {sol.build_s:.1f} s, "
        f"solve {sol.solve_s:.1f} s; active: {', '.join(sol.active) or 'none'}")
    if o.sensitivity is not None and o.relative:
        top = max(o.sensitivity["parameters"],
                  key=lambda e: max(abs(v) / o.design[k] for k, v in e["design"].items()))
        moved = ", ".join(f"{k} {v:+.4g}" for k, v in top["design"].items())
        say(quiet, f"moves the optimum most: {top['name']} {top['per_label']}: {moved}")
    if swept is not None:
        for line in front_lines(swept):
            say(quiet, line)
    say(quiet, f"wrote {dest}")
    if not o.success:
        why = " (the limits cannot all be met)" if "Infeasible" in o.status else ""
        print(f"halfcar-opt: optimisation failed: IPOPT status {o.status}{why}"
              + (f"; last iterate violates {'; '.join(o.violated)}" if o.violated else ""),
              file=sys.stderr)
        return 1
    return 0


def simulate(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1,
             drawer: Drawer | None = None) -> int:
    """``halfcar-opt simulate``: the vehicle's own design -> ``<output>/<name>-simulate/``
    (the figures on ``drawer``, as :func:`run`)."""
    dest = destination(cfg, out, "simulate")
    study = Study(cfg)
    run = api.simulate(cfg, study=study)
    warn(study.warnings)
    meta = _meta(cfg, "simulate")
    _write(dest, meta, lambda d, figures: write_runs(d, {"baseline": run}, study.relative,
                                                     cfg, meta, csv_every, figures), drawer)
    for n, sim in run.scenarios.items():
        say(quiet, f"{cfg.name}{', load case ' + n if study.relative else ''}: {cfg.model} "
            f"model, {sim.info['grid']['intervals']} RK4 steps")
        say(quiet, accuracy_line(sim.accuracy))
        say(quiet, metric_table({"baseline": {**sim.design, **sim.metrics}},
                                design_names(sim.design) + reported(cfg)))
    say(quiet, f"wrote {dest}")
    return 0


def pareto(cfg: Config, out: Path | None, quiet: bool = False, workers: int | None = None,
           dask: str | None = None, resume: bool = False, drawer: Drawer | None = None) -> int:
    """``halfcar-opt pareto``: the sweep alone -> ``<output>/<name>-pareto/`` (the
    figures on ``drawer``, as :func:`run`)."""
    dest = destination(cfg, out, "pareto")
    t0 = time.perf_counter()
    workers = workers or os.cpu_count() or 1
    study = Study(api.with_default_sweep(cfg), api.sweep_threads(workers, dask))
    warn(study.warnings)
    journal = journal_path(dest)
    prun = api.pareto(study.cfg, journal, workers=workers, dask=dask, resume=resume,
                      quiet=quiet, study=study)
    meta = _meta(study.cfg, "pareto")
    _write(dest, meta, lambda d, figures: write_pareto(d, prun, journal, meta, figures),
           drawer)
    journal.unlink(missing_ok=True)  # the bundle holds its copy
    for line in front_lines(prun):
        say(quiet, line)
    say(quiet, f"wrote {dest} ({time.perf_counter() - t0:.0f} s)")
    return 0


def compile_note(config: str, quiet: bool = False) -> None:
    """After a command: name the kernels it ran interpreted that the background compiler
    has not finished (:func:`~halfcar_opt.numerics.compiled.pending`), which the next run
    would run interpreted again, and the command that compiles them now."""
    left = compiled.pending()
    if left:
        say(quiet, f"note: {len(left)} kernel{'s' * (len(left) > 1)} ran interpreted and "
            f"{'are' if len(left) > 1 else 'is'} not compiled yet "
            f"({', '.join(left)}): this run was slower than a compiled one; "
            f"'halfcar-opt warm {config}' compiles them now, for every later run")


def warm(cfg: Config, quiet: bool = False) -> int:
    """``halfcar-opt warm CONFIG``: compile the study's kernels now (:func:`api.warm`);
    ``quiet`` prints the summary only."""
    t0 = time.perf_counter()
    got = api.warm(cfg, lambda text: say(quiet, "  " + text))
    if got["cache"] is None or got["compiler"] is None:
        say(False, "warm: nothing to compile: " + (
            "compilation is off (HALFCAR_OPT_CACHE=off)" if got["cache"] is None
            else "no C compiler"))
        return 0
    say(False, f"warm: {got['compiled']} kernels compiled, {got['cached']} already in the "
        f"cache, {got['too_large']} too large to compile, {got['failed']} failed "
        f"({time.perf_counter() - t0:.0f} s); cache {got['cache']}")
    return 0
