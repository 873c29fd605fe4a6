"""What each CLI command does: run the study, then write its bundle and figures.

This is the one module that knows every stage; the stages themselves know nothing of it.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import plots
from .config import Config, ParetoConfig, config_to_dict
from .names import DESIGN_NAMES, DESIGN_UNITS, METRICS
from .pareto import ParetoFront, make_front, pairs
from .problem import Solution
from .results import (
    provenance,
    write_bundle,
    write_json,
    write_table,
    write_timeseries,
    write_yaml,
)
from .study import Evaluation, Study
from .sweep import SweepResult, prime, run_sweep

REPORTED = ("a_rms", "l_rms", "d_max", "peak_zdd", "peak_thetadd", "min_tyre_load",
            "static_defl_f", "static_defl_r", "f_bounce", "f_pitch")


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        print(text, flush=True)


def _default_dest(cfg: Config, out: Path | None, *parts: str) -> Path:
    return out if out is not None else Path(cfg.output, cfg.name, *parts)


def hump_window(study: Study) -> tuple[float, float] | None:
    """Time window (s) around the road event, for zoomed figures."""
    k = study.road.kinks(study.cfg.scenario.T)
    k = k[k != study.cfg.moment.t_on] if study.cfg.moment.M0 else k
    if not len(k):
        return None
    return max(0.0, k[0] - 0.3), min(study.cfg.scenario.T, k[-1] + 1.5)


def write_evaluation(folder: Path, study: Study, ev: Evaluation, meta: dict,
                     csv_every: int = 1) -> None:
    """One design's files: ``timeseries.csv``, ``metrics.json`` and its figures."""
    cols = study.timeseries(ev)
    write_timeseries(folder / "timeseries.csv",
                     cols if csv_every == 1 else study.timeseries(ev, csv_every))
    write_json(folder / "metrics.json", {
        "design": ev.design, "metrics": ev.metrics, "static": ev.static, "modes": ev.modes,
        "units": {"design": DESIGN_UNITS, "metrics": {k: METRICS[k].unit for k in ev.metrics}},
        "grid": {"intervals": study.grid.N, "dt_nominal": study.cfg.scenario.dt}, **meta})
    d_lim = study.limits.get("d_max", (None, None))[1]
    runs = {"run": cols}
    plots.save(plots.inputs(cols), folder / "inputs.png")
    plots.save(plots.wheel_forces(runs), folder / "wheel_forces.png")
    plots.save(plots.body_rates(runs), folder / "body_rates.png")
    plots.save(plots.deflections(runs, d_lim), folder / "deflections.png")
    plots.save(plots.body_acceleration(runs), folder / "body_acceleration.png")
    win = hump_window(study)
    if win is not None:
        plots.save(plots.zoom(plots.wheel_forces(runs), *win), folder / "wheel_forces_zoom.png")


def metric_table(columns: dict[str, dict[str, float]], names: tuple[str, ...],
                 change: bool = False) -> str:
    """A small text table: one row per design variable / metric, one column per run.

    With ``change``, a last column gives the change from the first run to the last (%).
    """
    heads = list(columns)
    lines = [f"{'':24s}" + "".join(f"{h:>14s}" for h in heads)
             + (f"{'change':>10s}" if change else "")]
    for n in names:
        unit = DESIGN_UNITS.get(n) or (METRICS[n].unit if n in METRICS else "-")
        row = [columns[h].get(n) for h in heads]
        cells = "".join(f"{v:14.5g}" if v is not None else f"{'-':>14s}" for v in row)
        if change and row[0] and row[-1] is not None:
            cells += f"{100 * (row[-1] - row[0]) / abs(row[0]):+9.1f}%"
        lines.append(f"{n + ' [' + unit + ']':24s}{cells}")
    return "\n".join(lines)


def simulate(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1,
             **_sweep_opts) -> int:
    """``halfcar-opt simulate``: the vehicle's own design -> ``<out>/<name>/baseline/``."""
    study = Study(cfg)
    ev = study.evaluate(cfg.vehicle.design)
    dest = _default_dest(cfg, out, "baseline")
    write_bundle(dest, lambda d: write_evaluation(d, study, ev, provenance(cfg), csv_every))
    _say(quiet, f"{cfg.name}: {cfg.model} model, {study.grid.N} RK4 steps")
    _say(quiet, metric_table({"baseline": {**ev.design, **ev.metrics}},
                             DESIGN_NAMES + REPORTED))
    _say(quiet, f"wrote {dest}")
    return 0


def _pct(before: dict[str, float], after: dict[str, float]) -> dict[str, float | None]:
    return {k: (100 * (after[k] - v) / abs(v) if v else None) for k, v in before.items()}


def violations(study: Study, ev: Evaluation) -> list[str]:
    """The config's metric limits that a simulated design does not meet."""
    out = []
    for k, (lo, hi) in study.limits.items():
        v = ev.metrics[k]
        if lo is not None and v < lo:
            out.append(f"{k} = {v:.6g} < {lo:.6g}")
        if hi is not None and v > hi:
            out.append(f"{k} = {v:.6g} > {hi:.6g}")
    return out


def optimization_summary(study: Study, base: Evaluation, sol: Solution, opt: Evaluation,
                         meta: dict) -> dict:
    """``summary.json``: baseline and optimum (or last iterate), solver, active limits."""
    J_base = study.objective(base.metrics, base.metrics)
    J_opt = study.objective(opt.metrics, base.metrics)
    prob = study.problem()
    key = "optimum" if sol.success else "last_iterate"
    return {
        "result": "optimal" if sol.success else f"failed: {sol.status}",
        "baseline": {"design": base.design, "metrics": base.metrics, "J": J_base},
        key: {"design": opt.design, "metrics": opt.metrics, "J": J_opt},
        "change_pct": {"design": _pct(base.design, opt.design),
                       "metrics": _pct(base.metrics, opt.metrics)},
        "solver": {**sol.stats, "J_nlp": sol.J, "metrics_nlp": sol.metrics,
                   "variables": prob.n_var, "constraints": prob.n_con,
                   "shooting_intervals": prob.K, "rk4_steps": study.grid.N,
                   "steps_per_interval": prob.steps},
        "active": sol.active,
        "violated": violations(study, opt),
        "problem": {"weights": study.cfg.optimize.weights,
                    "normalised_by": {k: base.metrics[k] for k in study.cfg.optimize.weights},
                    "limits": study.limits, "bounds": study.cfg.optimize.bounds},
        **meta}


def write_optimization(folder: Path, study: Study, base: Evaluation, sol: Solution,
                       opt: Evaluation, meta: dict, csv_every: int = 1) -> None:
    """The main job's bundle: summary, optimum fragment, both runs, overlays, convergence."""
    write_json(folder / "summary.json", optimization_summary(study, base, sol, opt, meta))
    state = "optimum" if sol.success else f"LAST ITERATE of a FAILED solve ({sol.status})"
    write_yaml(folder / "optimum.yaml", {"vehicle": opt.design},
               header=f"# {study.cfg.name}: {state}, halfcar-opt {meta['version']}.\n"
               "# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.")
    for name, ev in (("baseline", base), ("optimum", opt)):
        (folder / name).mkdir()
        write_evaluation(folder / name, study, ev, meta, csv_every)
    runs = {"baseline": study.timeseries(base), "optimum": study.timeseries(opt)}
    d_lim = study.limits.get("d_max", (None, None))[1]
    plots.save(plots.body_acceleration(runs), folder / "compare_body_acceleration.png")
    plots.save(plots.wheel_forces(runs), folder / "compare_wheel_forces.png")
    plots.save(plots.deflections(runs, d_lim), folder / "compare_deflections.png")
    win = hump_window(study)
    if win is not None:
        for name, fig in (("body_acceleration", plots.body_acceleration(runs)),
                          ("deflections", plots.deflections(runs, d_lim))):
            plots.save(plots.zoom(fig, *win), folder / f"compare_{name}_zoom.png")
    if sol.history["obj"]:
        plots.save(plots.convergence(sol.history), folder / "convergence.png")


def run(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1,
        **sweep_opts) -> int:
    """``halfcar-opt CONFIG``: baseline, optimum, re-simulation, and the sweep if the
    config has a ``pareto:`` section -> ``<out>/<name>/``."""
    study = Study(cfg)
    base = study.evaluate(cfg.vehicle.design)
    _say(quiet, f"{cfg.name}: {cfg.model} model, {study.grid.N} RK4 steps; optimising "
         f"{', '.join(DESIGN_NAMES)} ...")
    sol = study.optimize(base)
    opt = study.evaluate(sol.design)  # the forward simulator re-scores the optimum
    dest = _default_dest(cfg, out)
    meta = provenance(cfg)
    swept = None
    if cfg.pareto is not None and sol.success:
        prime(study, base)
        swept = run_pareto(cfg, dest / "pareto", sweep_opts, quiet)

    def fill(d: Path) -> None:
        write_optimization(d, study, base, sol, opt, meta, csv_every)
        if swept is not None:
            (d / "pareto").mkdir()
            result, front, journal, wall = swept
            write_pareto(d / "pareto", cfg, base.metrics, result, front, journal, meta, wall)

    write_bundle(dest, fill)
    J = {"J": 1.0}
    cols = {"baseline": {**base.design, **base.metrics, **J},
            "optimum" if sol.success else "last iterate":
            {**opt.design, **opt.metrics, "J": study.objective(opt.metrics, base.metrics)}}
    _say(quiet, metric_table(cols, (*DESIGN_NAMES, *REPORTED, "J"), change=True))
    _say(quiet, f"IPOPT: {sol.status}, {sol.iterations} iterations, build {sol.build_s:.1f} s, "
         f"solve {sol.solve_s:.1f} s; active: {', '.join(sol.active) or 'none'}")
    if swept is not None:
        _say_front(quiet, swept[1], swept[0])
    _say(quiet, f"wrote {dest}")
    if not sol.success:
        unmet = violations(study, opt)
        why = " (the limits cannot all be met)" if "Infeasible" in sol.status else ""
        print(f"halfcar-opt: optimisation failed: IPOPT status {sol.status}{why}"
              + (f"; last iterate violates {'; '.join(unmet)}" if unmet else ""),
              file=sys.stderr)
        return 1
    return 0


def with_default_sweep(cfg: Config) -> Config:
    """The config, with the default sweep (MODEL.md's three metrics) if it has none."""
    return cfg if cfg.pareto is not None else dataclasses.replace(cfg, pareto=ParetoConfig())


def pareto_front(cfg: Config, result: SweepResult) -> ParetoFront:
    """The front of a finished sweep."""
    obj = tuple(cfg.pareto.objectives)
    u = np.array([result.utopia[k] for k in obj])
    n = np.array([result.nadir[k] for k in obj])
    ref = None if cfg.pareto.reference is None else [cfg.pareto.reference[k] for k in obj]
    return make_front(result.records, obj, u, n, ref)


def _point_row(rec: dict, objectives: tuple[str, ...], on_front: bool) -> dict:
    row = {"id": rec["id"], "kind": rec["kind"], "status": rec["status"],
           "success": rec["success"], "on_front": on_front, "iterations": rec["iterations"],
           "time_s": rec["time_s"], "warm_start": rec["warm"], **rec["design"],
           **{k: rec["metrics"][k] for k in METRICS}}
    for k in objectives:
        row[f"eps_{k}"] = rec["limits"].get(k, "")
        row[f"w_{k}"] = rec["weights"].get(k, 0.0)
    return row


def write_pareto(folder: Path, cfg: Config, base: dict[str, float], result: SweepResult,
                 front: ParetoFront, journal: Path, meta: dict, wall_s: float) -> None:
    """``pareto.csv``, ``pareto.json``, the point journal and the front's figures."""
    obj = front.objectives
    on = set(front.ids)
    write_table(folder / "pareto.csv", [_point_row(r, obj, r["id"] in on)
                                         for r in result.records])
    shutil.copyfile(journal, folder / "pareto_points.jsonl")
    by_id = {r["id"]: r for r in result.records}
    kid = front.ids[front.knee] if front.knee >= 0 else None
    write_json(folder / "pareto.json", {
        "objectives": list(obj), "method": cfg.pareto.method,
        "front": {"ids": front.ids, "X": front.X, "F": front.F,
                  "designs": [by_id[i]["design"] for i in front.ids]},
        "anchors": {a: {"design": by_id[a]["design"],
                        "F": [by_id[a]["metrics"][k] for k in obj]} for a in result.anchors},
        "knee": None if kid is None else {"id": kid, "design": by_id[kid]["design"],
                                          "metrics": by_id[kid]["metrics"]},
        "hypervolume": front.hypervolume, "reference": front.reference,
        "utopia": front.utopia, "nadir": front.nadir,
        "baseline": {"design": cfg.vehicle.design, "F": [base[k] for k in obj]},
        "points": {"total": len(result.records),
                   "success": sum(r["success"] for r in result.records),
                   "on_front": len(front.ids)},
        "time_s": {"wall": wall_s, "solves": sum(r["time_s"] for r in result.records)},
        "settings": config_to_dict(cfg.pareto), **meta})
    F_all = np.array([[r["metrics"][k] for k in obj] for r in result.records if r["success"]])
    bF = np.array([base[k] for k in obj])
    units = {k: METRICS[k].unit for k in obj}
    for a, b in pairs(obj):
        i, j = obj.index(a), obj.index(b)
        plots.save(plots.pareto_pair(F_all, front.F, obj, i, j, bF, front.knee, units),
                   folder / f"front_{a}_{b}.png")
    if len(obj) == 3:
        plots.save(plots.pareto_3d(front.F, obj, bF, front.knee, units), folder / "front_3d.png")
    plots.save(plots.pareto_designs(front.X, front.F, obj[0], front.knee, units),
               folder / "front_designs.png")


def run_pareto(cfg: Config, dest: Path, sweep_opts: dict, quiet: bool
               ) -> tuple[SweepResult, ParetoFront, Path, float]:
    """Run the sweep of ``cfg`` for the folder ``dest`` (its journal sits beside it)."""
    journal = dest.parent / f".{dest.name}-journal.jsonl"
    t0 = time.perf_counter()
    result = run_sweep(cfg, journal, workers=sweep_opts.get("workers") or os.cpu_count() or 1,
                       dask=sweep_opts.get("dask"), resume=sweep_opts.get("resume", False),
                       quiet=quiet)
    return result, pareto_front(cfg, result), journal, time.perf_counter() - t0


def _say_front(quiet: bool, front: ParetoFront, result: SweepResult) -> None:
    ok = sum(r["success"] for r in result.records)
    _say(quiet, f"Pareto: {len(result.records)} points ({ok} solved), {len(front.ids)} on the "
         f"front; hypervolume {front.hypervolume:.6g} against {np.round(front.reference, 6)}")
    if front.knee >= 0:
        k = dict(zip(DESIGN_NAMES, front.X[front.knee], strict=True))
        f = dict(zip(front.objectives, front.F[front.knee], strict=True))
        _say(quiet, "knee (balanced design): " + ", ".join(f"{n} {v:.5g}" for n, v in
                                                             {**k, **f}.items()))


def pareto(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1,
           **sweep_opts) -> int:
    """``halfcar-opt pareto``: the sweep alone -> ``<out>/<name>/pareto/``."""
    cfg = with_default_sweep(cfg)
    study = Study(cfg)
    base = study.evaluate(cfg.vehicle.design)
    prime(study, base)
    dest = _default_dest(cfg, out, "pareto")
    result, front, journal, wall = run_pareto(cfg, dest, sweep_opts, quiet)
    meta = provenance(cfg)
    write_bundle(dest, lambda d: write_pareto(d, cfg, base.metrics, result, front, journal,
                                              meta, wall))
    journal.unlink(missing_ok=True)
    _say_front(quiet, front, result)
    _say(quiet, f"wrote {dest}")
    return 0


COMMANDS: dict[str, Callable[..., int]] = {"run": run, "simulate": simulate, "pareto": pareto}
