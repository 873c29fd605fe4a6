"""What each CLI command does: run the study, then write its bundle and figures.

This is the one module that knows every stage; the stages themselves know nothing of it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from . import plots
from .config import Config
from .names import DESIGN_NAMES, DESIGN_UNITS, METRICS
from .problem import Solution
from .results import provenance, write_bundle, write_json, write_timeseries, write_yaml
from .study import Evaluation, Study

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


def write_evaluation(folder: Path, study: Study, ev: Evaluation, meta: dict) -> None:
    """One design's files: ``timeseries.csv``, ``metrics.json`` and its figures."""
    cols = study.timeseries(ev)
    write_timeseries(folder / "timeseries.csv", cols)
    write_json(folder / "metrics.json", {
        "design": ev.design, "metrics": ev.metrics, "static": ev.static, "modes": ev.modes,
        "units": {"design": DESIGN_UNITS, "metrics": {k: METRICS[k].unit for k in ev.metrics}},
        "grid": {"intervals": study.grid.N, "dt_nominal": study.cfg.scenario.dt}, **meta})
    d_lim = study.cfg.optimize.constraints.get("d_max")
    runs = {"run": cols}
    plots.save(plots.inputs(cols), folder / "inputs.png")
    plots.save(plots.wheel_forces(runs), folder / "wheel_forces.png")
    plots.save(plots.body_rates(runs), folder / "body_rates.png")
    plots.save(plots.deflections(runs, d_lim.max if d_lim else None), folder / "deflections.png")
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


def simulate(cfg: Config, out: Path | None, quiet: bool = False) -> int:
    """``halfcar-opt simulate``: the vehicle's own design -> ``<out>/<name>/baseline/``."""
    study = Study(cfg)
    ev = study.evaluate(cfg.vehicle.design)
    dest = _default_dest(cfg, out, "baseline")
    write_bundle(dest, lambda d: write_evaluation(d, study, ev, provenance(cfg)))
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
                       opt: Evaluation, meta: dict) -> None:
    """The main job's bundle: summary, optimum fragment, both runs, overlays, convergence."""
    write_json(folder / "summary.json", optimization_summary(study, base, sol, opt, meta))
    state = "optimum" if sol.success else f"LAST ITERATE of a FAILED solve ({sol.status})"
    write_yaml(folder / "optimum.yaml", {"vehicle": opt.design},
               header=f"# {study.cfg.name}: {state}, halfcar-opt {meta['version']}.\n"
               "# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.")
    for name, ev in (("baseline", base), ("optimum", opt)):
        (folder / name).mkdir()
        write_evaluation(folder / name, study, ev, meta)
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


def run(cfg: Config, out: Path | None, quiet: bool = False) -> int:
    """``halfcar-opt CONFIG``: baseline, optimum, re-simulation -> ``<out>/<name>/``."""
    study = Study(cfg)
    base = study.evaluate(cfg.vehicle.design)
    _say(quiet, f"{cfg.name}: {cfg.model} model, {study.grid.N} RK4 steps; optimising "
         f"{', '.join(DESIGN_NAMES)} ...")
    sol = study.optimize(base)
    opt = study.evaluate(sol.design)  # the forward simulator re-scores the optimum
    dest = _default_dest(cfg, out)
    meta = provenance(cfg)
    write_bundle(dest, lambda d: write_optimization(d, study, base, sol, opt, meta))
    J = {"J": 1.0}
    cols = {"baseline": {**base.design, **base.metrics, **J},
            "optimum" if sol.success else "last iterate":
            {**opt.design, **opt.metrics, "J": study.objective(opt.metrics, base.metrics)}}
    _say(quiet, metric_table(cols, (*DESIGN_NAMES, *REPORTED, "J"), change=True))
    _say(quiet, f"IPOPT: {sol.status}, {sol.iterations} iterations, build {sol.build_s:.1f} s, "
         f"solve {sol.solve_s:.1f} s; active: {', '.join(sol.active) or 'none'}")
    _say(quiet, f"wrote {dest}")
    if not sol.success:
        unmet = violations(study, opt)
        why = " (the limits cannot all be met)" if "Infeasible" in sol.status else ""
        print(f"halfcar-opt: optimisation failed: IPOPT status {sol.status}{why}"
              + (f"; last iterate violates {'; '.join(unmet)}" if unmet else ""),
              file=sys.stderr)
        return 1
    return 0


COMMANDS: dict[str, Callable[..., int]] = {"run": run, "simulate": simulate}
