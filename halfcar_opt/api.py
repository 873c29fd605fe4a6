"""The Python API: a study's computations as functions that return result data.

    >>> import halfcar_opt as hc
    >>> cfg = hc.load_config("configs/avalon_paper.yaml")
    >>> run = hc.simulate(cfg)                      # DesignRun: the vehicle's own design
    >>> run.metrics["a_rms"], run.units["a_rms"]    # (1.1231..., 'm/s^2')
    >>> opt = hc.optimize(cfg)                      # IPOPT; opt.optimum is re-simulated
    >>> opt.optimum.design, opt.J, opt.status
    >>> opt.optimum.series["zdd"]                   # numpy array; .series_units["zdd"]

A study is S >= 1 scenarios. Every result holds each scenario's simulation under
``scenarios`` (``run.scenarios["laden_15kmh"].series``); with one scenario the
conveniences ``series``, ``modes``, ``accuracy`` ... are that scenario's.

Every function validates its config exactly as the command line does (a config made with
``dataclasses.replace`` included) and raises :class:`ConfigError` naming the key path. The
command line (:mod:`halfcar_opt.commands`) writes its bundles from these same objects.
"""

from __future__ import annotations

import dataclasses
import multiprocessing.process
import sys
from collections.abc import Callable
from pathlib import Path

from halfcar_opt.config.config import Config, ConfigError, ParetoConfig, load_config, validate
from halfcar_opt.names import RATIO_NAMES
from halfcar_opt.numerics import compiled
from halfcar_opt.numerics.checks import check_step
from halfcar_opt.study import optimum
from halfcar_opt.study.background import GUARD, Sweep
from halfcar_opt.study.results import DesignRun, Optimization, ParetoRun, Simulation, design_run
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study
from halfcar_opt.study.sweep import PointSolver

__all__ = ["ConfigError", "DesignRun", "Optimization", "ParetoRun", "Simulation", "Study",
           "load_config", "optimize", "pareto", "simulate", "start_pareto", "warm"]


def _not_in_a_starting_worker() -> None:
    """Stop a worker process that is re-importing an unguarded script: it would run the
    script's studies again and then fail to start its own workers. One line, exit 1; the
    sweep in the parent then says what to do (:data:`GUARD`)."""
    if getattr(multiprocessing.process.current_process(), "_inheriting", False):
        print(f"halfcar-opt: a sweep's worker is re-importing an unguarded script: {GUARD}",
              file=sys.stderr, flush=True)
        raise SystemExit(1)


def _study(cfg: Config | str | Path, study: Study | None, threads: int | None = None
           ) -> Study:
    _not_in_a_starting_worker()
    if study is not None:
        return study
    return Study(load_config(cfg) if isinstance(cfg, str | Path) else validate(cfg), threads)


def design_of(cfg: Config, design: dict[str, float] | None) -> dict[str, float]:
    """A full design: the vehicle's, with ``design``'s entries over it, checked as the
    config's own ``vehicle.Kf`` ... are.

    Raises
    ------
    ConfigError
        ``design.<name>``: an unknown name or a bad value.
    """
    design = dict(design or {})
    names = tuple(cfg.design)  # Rf, Rr too where the rebound ratios are design variables
    for k in design:
        if k not in names:
            raise ConfigError(f"design.{k}", f"unknown, expected one of {', '.join(names)}")
    ratios = {k: design.pop(k) for k in RATIO_NAMES if k in design}
    for k, r in ratios.items():
        if isinstance(r, bool) or not isinstance(r, int | float) or not r > 0:
            raise ConfigError(f"design.{k}", f"a rebound ratio must be a number > 0, got {r!r}")
    # a design to simulate need not lie in the optimiser's box: pin the start (which
    # does) so that only the values themselves are checked
    opt = dataclasses.replace(cfg.optimize, start=cfg.optimize.start or cfg.design)
    try:
        vehicle = validate(dataclasses.replace(
            cfg, vehicle=dataclasses.replace(cfg.vehicle, **design), optimize=opt)).vehicle
    except ConfigError as exc:
        raise ConfigError(exc.path.replace("vehicle.", "design.", 1), exc.reason) from None
    return {**vehicle.design, **{k: float(ratios.get(k, v)) for k, v in cfg.design.items()
                                 if k in RATIO_NAMES}}


def simulate(cfg: Config | str | Path, design: dict[str, float] | None = None,
             study: Study | None = None) -> DesignRun:
    """Simulate a design (default: the vehicle's own) in every scenario of the config.

    Parameters
    ----------
    cfg : Config or path
        A config (validated here) or the path of a YAML config.
    design : dict, optional
        Some or all of ``Kf, Kr, Cf, Cr`` (per corner, N/m and N s/m) over the vehicle's.
    study : Study, optional
        A study of ``cfg`` already built (to reuse its models and grids).

    Raises
    ------
    ConfigError
        ``design.<name>``: a bad value; ``design``: a design whose fastest mode the
        study's RK4 step cannot integrate (a design outside the box the step was chosen
        for), with the step it would need.
    """
    study = _study(cfg, study)
    design = design_of(study.cfg, design)
    p = design_vector(design)
    for sc in study.scenarios.values():  # the step was chosen for the box, not for this
        try:
            sc.warnings += check_step(sc.model, sc.dt, float(sc.grid.h.max()), [p],
                                      "this design")
        except ConfigError as exc:
            raise ConfigError("design", f"the study's step {exc.reason} (or keep the "
                              "design inside optimize.bounds)") from None
    study.estimate_error(design, "simulated design")
    return design_run(study, study.evaluate(design))


def optimize(cfg: Config | str | Path, study: Study | None = None,
             sensitivity: bool = True) -> Optimization:
    """Solve the config's design problem with IPOPT and re-simulate the result.

    The objective, limits, bounds and start come from ``cfg.optimize``; a config with
    ``scenarios:`` is solved over all its load cases at once. A failed solve does not
    raise: :attr:`Optimization.success` is ``False`` and ``status`` says why. The optimum
    is checked on half the step; with ``dt: auto`` a check that misses ``tol`` refines the
    step (to the ladder's rung its error predicts, at least one rung finer) and solves
    again from the coarse optimum (at most
    :data:`~halfcar_opt.study.optimum.MAX_REFINEMENTS` times). With ``sensitivity``
    (default) the optimum's derivatives with respect to the config's numbers and its
    active limits come too.
    """
    return optimum.solve(_study(cfg, study), sensitivity)[0]


def with_default_sweep(cfg: Config) -> Config:
    """The config, with the default sweep (``a_rms, l_rms, d_max``) if it has none."""
    return cfg if cfg.pareto is not None else dataclasses.replace(cfg, pareto=ParetoConfig())


def pareto(cfg: Config | str | Path, journal: str | Path | None = None, *, workers: int = 1,
           dask: str | None = None, resume: bool = False, quiet: bool = True,
           study: Study | None = None) -> ParetoRun:
    """Run the config's Pareto sweep (the default sweep if it has no ``pareto:``).

    The worker count and the executor never change the result: the chains of solves are
    fixed by the plan, and every process solves on the same study (the same scenarios,
    steps and NLP).

    Parameters
    ----------
    journal : path, optional
        Where finished points are journalled (for ``resume``); default a temporary file.
    workers : int
        Worker processes (1: this process).
    dask : str, optional
        A Dask scheduler address or ``local``.
    resume : bool
        Keep the journal's finished points.
    quiet : bool
        No progress line.
    study : Study, optional
        A study of the config already built (its steps are kept: a refined study sweeps
        on its refined grids).
    """
    return start_pareto(cfg, journal, workers=workers, dask=dask, resume=resume,
                        quiet=quiet, study=study).result()


def sweep_threads(workers: int, dask: str | None) -> int | None:
    """The threads a sweep's study evaluates on: one where the points are solved on
    worker processes, each with a core (forked workers with the optimum's two threads
    each swept the main job in 34.4 s, against 32.4 s), else ``None`` (the default)."""
    return 1 if workers > 1 or dask is not None else None


def start_pareto(cfg: Config | str | Path, journal: str | Path | None = None, *,
                 workers: int = 1, dask: str | None = None, resume: bool = False,
                 quiet: bool = True, study: Study | None = None, beside: bool = False
                 ) -> Sweep:
    """:func:`pareto` as a handle (:class:`~halfcar_opt.study.background.Sweep`): with
    ``beside`` (and more than one worker) the sweep starts now in a thread, and this
    thread may meanwhile solve the same study's optimum; ``.result()`` waits for the
    front, ``.cancel()`` stops it. The parameters are :func:`pareto`'s."""
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError("workers", f"must be an integer >= 1, got {workers!r}")
    threads = sweep_threads(workers, dask)
    study = _study(cfg, study, threads)
    threads = threads or study.threads
    if study.cfg.pareto is None:
        study = Study(with_default_sweep(study.cfg), threads, steps=study.steps)
    elif threads != study.threads:
        study = Study(study.cfg, threads, study.baseline(), steps=study.steps)
    # every worker solves on this study's grids: their steps are given, not chosen again
    local = PointSolver(study, study.pinned())
    return Sweep(local, None if journal is None else Path(journal), workers=workers,
                 dask=dask, resume=resume, quiet=quiet, beside=beside)


def warm(cfg: Config | str | Path, say: Callable[[str], None] | None = None) -> dict:
    """Compile, now and in this process, every kernel a study of ``cfg`` runs on (its
    simulators, its NLP's interval derivatives, its sweep's NLP)
    into the kernel cache (:mod:`~halfcar_opt.numerics.compiled`). A run compiles them
    in the background, and one that ends first runs interpreted: after ``warm`` the
    first run is as fast as a later one. Nothing is written but the cache.

    Parameters
    ----------
    cfg : Config or path
        A config (validated here) or the path of a YAML config.
    say : callable, optional
        Told each kernel as it is compiled.

    Returns
    -------
    dict
        ``compiled``, ``cached`` (already in the cache), ``too_large``, ``failed``
        (counts), ``cache`` (its folder, ``None`` where compilation is off) and
        ``compiler``.
    """
    where = {"cache": None if compiled.cache_dir() is None else str(compiled.cache_dir()),
             "compiler": compiled.compiler()}
    if where["cache"] is None or where["compiler"] is None:  # nothing to build it for
        load_config(cfg) if isinstance(cfg, str | Path) else validate(cfg)  # checked all the same
        return {"compiled": 0, "cached": 0, "too_large": 0, "failed": 0, **where}
    study = _study(cfg, None)
    study.baseline()
    study.problem()  # the optimum's NLP (its kernels are asked for as it is built)
    if study.cfg.pareto is not None:
        study.problem(tuple(study.cfg.pareto.objectives))
    return {**compiled.compile_queued(say), **where}
