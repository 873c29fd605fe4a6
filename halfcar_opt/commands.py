"""What each CLI command does: compute through :mod:`halfcar_opt.api`, then write one
bundle and its figures.

Each command writes its own bundle, whole (:func:`halfcar_opt.output.bundle.bundle`):
``run`` -> ``<output>/<name>/``, ``simulate`` -> ``<output>/<name>-simulate/``,
``pareto`` -> ``<output>/<name>-pareto/``, so a bundle never mixes two runs. The
destination is checked before any work: a folder of the user's is never replaced.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_opt import api
from halfcar_opt.config.config import Config, config_to_dict
from halfcar_opt.names import DESIGN_NAMES, DESIGN_UNITS, is_metric, metric_info
from halfcar_opt.output import plots
from halfcar_opt.output.bundle import (
    check_destination,
    provenance,
    write_bundle,
    write_json,
    write_table,
    write_timeseries,
    write_yaml,
)
from halfcar_opt.study.pareto import pairs
from halfcar_opt.study.scenario import Study

REPORTED = ("a_rms", "l_rms", "d_max", "peak_zdd", "peak_thetadd", "min_tyre_load",
            "static_defl_f", "static_defl_r", "f_bounce", "f_pitch")


def reported(cfg: Config) -> tuple[str, ...]:
    """The metrics a terminal table shows: :data:`REPORTED`, then those the config's
    objective uses (say the ISO 2631-1 ones)."""
    used = [k for k, w in cfg.optimize.weights.items() if w > 0]
    return tuple(dict.fromkeys((*REPORTED, *used)))


#: Bundle folder of each command, after the study name.
SUFFIX = {"run": "", "simulate": "-simulate", "pareto": "-pareto"}


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        print(text, flush=True)


def _warn(warnings: list[str]) -> None:
    for w in warnings:
        print(f"halfcar-opt: warning: {w}", file=sys.stderr, flush=True)


def destination(cfg: Config, out: Path | None, command: str) -> Path:
    """The bundle folder of ``command``, checked (refused with exit 2 if not ours)."""
    dest = out if out is not None else Path(cfg.output, cfg.name + SUFFIX[command])
    return check_destination(dest)


def journal_path(dest: Path) -> Path:
    """Where a sweep journals its finished points while it runs: beside the bundle."""
    return dest.parent / f"{dest.name}.journal.jsonl"


def _meta(cfg: Config, command: str) -> dict:
    return {**provenance(cfg), "command": command}


def hump_window(study: Study) -> tuple[float, float] | None:
    """Time window (s) around the road event, for zoomed figures."""
    k = study.road.kinks(study.cfg.scenario.T)
    k = k[k != study.cfg.moment.t_on] if study.cfg.moment.M0 else k
    if not len(k):
        return None
    return max(0.0, k[0] - 0.3), min(study.cfg.scenario.T, k[-1] + 1.5)


def _d_limit(study: Study) -> float | None:
    return study.limits.get("d_max", (None, None))[1]


def write_evaluation(folder: Path, sim: api.Simulation, meta: dict, csv_every: int,
                     label: str, figures: list[plots.Job]) -> None:
    """One design's files: ``timeseries.csv``, ``metrics.json``; its figures join
    ``figures`` (drawn by the caller, all at once)."""
    study, ev = sim.study, sim.evaluation
    cols = sim.columns
    write_timeseries(folder / "timeseries.csv", study.thin(cols, csv_every))
    write_json(folder / "metrics.json", {
        "design": ev.design, "metrics": ev.metrics, "static": ev.static, "modes": ev.modes,
        "units": {"design": DESIGN_UNITS, "metrics": {k: metric_info(k).unit for k in ev.metrics}},
        "grid": {"intervals": study.grid.N, "dt": study.dt,
                 "dt_longest": float(study.grid.h.max())},
        "accuracy": sim.accuracy, **statistics_section(study, {label: ev}),
        "warnings": sim.warnings, **meta})
    title = f"{study.cfg.name}, {label}: {plots.design_label(ev.design)}"
    runs = {label: cols}
    static = study.model.static_tyre_load
    figures += [(plots.inputs, (cols, study.cfg.name), folder / "inputs.png"),
                (plots.wheel_forces, (runs, static, title), folder / "wheel_forces.png"),
                (plots.body_rates, (runs, title), folder / "body_rates.png"),
                (plots.deflections, (runs, _d_limit(study), title), folder / "deflections.png"),
                (plots.body_acceleration, (runs, title), folder / "body_acceleration.png")]
    for seat in study.model.filtered[:1]:  # the first seat: the one the metrics name
        figures.append((plots.seat_acceleration, (runs, seat, title),
                        folder / "seat_acceleration.png"))
    win = hump_window(study)
    if win is not None:
        figures.append((plots.zoomed, (plots.wheel_forces, *win, runs, static, title),
                        folder / "wheel_forces_zoom.png"))


def metric_table(columns: dict[str, dict[str, float]], names: tuple[str, ...],
                 change: bool = False) -> str:
    """A small text table: one row per design variable / metric, one column per run.

    With ``change``, a last column gives the change from the first run to the last (%).
    """
    heads = list(columns)
    lines = [f"{'':24s}" + "".join(f"{h:>14s}" for h in heads)
             + (f"{'change':>10s}" if change else "")]
    for n in names:
        unit = DESIGN_UNITS.get(n) or (metric_info(n).unit if is_metric(n) else "-")
        row = [columns[h].get(n) for h in heads]
        cells = "".join(f"{v:14.5g}" if v is not None else f"{'-':>14s}" for v in row)
        if change and row[0] and row[-1] is not None:
            cells += f"{100 * (row[-1] - row[0]) / abs(row[0]):+9.1f}%"
        lines.append(f"{n + ' [' + unit + ']':24s}{cells}")
    return "\n".join(lines)


def simulate(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1) -> int:
    """``halfcar-opt simulate``: the vehicle's own design -> ``<output>/<name>-simulate/``."""
    dest = destination(cfg, out, "simulate")
    sims = api.simulate(cfg)
    sims = sims if isinstance(sims, dict) else {"baseline": sims}  # load cases: one each
    for sim in sims.values():
        _warn(sim.warnings)
    meta = _meta(cfg, "simulate")

    def fill(d: Path) -> None:
        figures: list[plots.Job] = []
        for n, sim in sims.items():
            (d / n).mkdir()
            write_evaluation(d / n, sim, meta, csv_every, "baseline", figures)
        plots.render(figures)

    write_bundle(dest, fill, meta)
    for n, sim in sims.items():
        _say(quiet, f"{cfg.name}{'' if n == 'baseline' else ', load case ' + n}: {cfg.model} "
             f"model, {sim.study.grid.N} RK4 steps")
        _say(quiet, accuracy_line(sim.accuracy))
        _say(quiet, metric_table({"baseline": {**sim.design, **sim.metrics}},
                                 DESIGN_NAMES + reported(cfg)))
    _say(quiet, f"wrote {dest}")
    return 0


def accuracy_line(acc: dict) -> str:
    """One line: the step, how it was chosen, the worst estimated metric error."""
    how = f"auto for tol {acc['tol']:g}" if acc["auto"] else "from the config"
    if acc["refinements"]:
        how += f", refined {acc['refinements']}x after the optimum's check"
    err = acc["estimated_error"]
    worst = max(err, key=err.get) if err else None
    est = (f"estimated error {err[worst]:.1e} ({worst}) at the {acc['checked_at']}"
           if worst else "no grid-dependent metric")
    flag = "" if acc["meets_tol"] else f"  ABOVE tol {acc['tol']:g}"
    return f"grid: dt {acc['dt'] * 1e3:g} ms ({how}); {est}{flag}"


def _pct(before: dict[str, float], after: dict[str, float]) -> dict[str, float | None]:
    return {k: (100 * (after[k] - v) / abs(v) if v else None) for k, v in before.items()}


def statistics_section(study: Study, evs: dict) -> dict:
    """With exact stationary statistics: how the RMS metrics were computed and, per run,
    the time-domain estimates beside the exact values (their relative difference is the
    realisation's statistical error plus its fade-in)."""
    st = study.stationary
    if st is None:
        return {}
    runs = {}
    for label, ev in evs.items():
        runs[label] = {k: {"exact": ev.metrics[k], "time_domain": t,
                           "difference": (t - ev.metrics[k]) / ev.metrics[k]
                           if ev.metrics[k] else None} for k, t in ev.time_domain.items()}
    return {"statistics": {
        "method": "exact stationary (frequency response x ISO 8608 PSD over the band)",
        "metrics": list(st.names), "band_cycles_per_m": list(st.road.band),
        "frequency_nodes": len(st.n), "panels_per_decade": st.per_decade,
        "runs": runs}}


def optimization_summary(o: api.Optimization, meta: dict) -> dict:
    """``summary.json``: baseline and optimum (or last iterate), solver, active limits."""
    study, sol = o.baseline.study, o.solution
    base, opt = o.baseline, o.optimum
    prob = study.problem()
    key = "optimum" if o.success else "last_iterate"
    return {
        "result": "optimal" if o.success else f"failed: {o.status}",
        "baseline": {"design": base.design, "metrics": base.metrics, "J": o.J_baseline},
        key: {"design": opt.design, "metrics": opt.metrics, "J": o.J},
        "change_pct": {"design": _pct(base.design, opt.design),
                       "metrics": _pct(base.metrics, opt.metrics)},
        "solver": {**sol.stats, "J_nlp": sol.J, "metrics_nlp": sol.metrics,
                   "variables": prob.n_var, "constraints": prob.n_con,
                   "shooting_intervals": prob.K, "rk4_steps": study.grid.N,
                   "steps_per_interval": prob.steps, "dt": study.dt,
                   "dt_longest": float(study.grid.h.max())},
        "accuracy": o.optimum.accuracy,
        **statistics_section(study, {"baseline": base.evaluation, key: opt.evaluation}),
        "active": o.active,
        "violated": o.violated,
        "sensitivity": o.sensitivity,
        "warnings": study.warnings,
        "problem": {"weights": study.cfg.optimize.weights,
                    "normalised_by": {k: base.metrics[k] for k in study.cfg.optimize.weights},
                    "limits": study.limits, "bounds": study.cfg.optimize.bounds},
        **meta}


def _sensitivity_rows(sens: dict) -> list[dict]:
    rows = []
    for kind in ("parameters", "limits"):
        for e in sens[kind]:
            rows.append({"kind": kind[:-1], "name": e["name"], "value": e["value"],
                         "unit": e["unit"], "change": e["per_label"], "per": e["per"],
                         **{f"d{k}": e["design"][k] for k in DESIGN_NAMES}, "dJ": e["J"]})
    return rows


def write_sensitivity(folder: Path, sens: dict | None, title: str,
                      figures: list[plots.Job]) -> None:
    """``sensitivity.csv`` and (joining ``figures``) ``sensitivity.png``, if there are
    sensitivities (a successful solve with a regular KKT system)."""
    if sens is None:
        return
    write_table(folder / "sensitivity.csv", _sensitivity_rows(sens))
    figures.append((plots.sensitivity_bars, (sens["parameters"] + sens["limits"], title),
                    folder / "sensitivity.png"))


def compare_figures(folder: Path, study: Study, base: api.Simulation, opt: api.Simulation,
                    title: str, figures: list[plots.Job]) -> None:
    """Baseline against optimum (``compare_*.png``): body accelerations, tyre loads,
    deflections, and zooms on the road event; they join ``figures``."""
    runs = {"baseline": base.columns, "optimum": opt.columns}
    d_lim, static = _d_limit(study), study.model.static_tyre_load
    figures += [
        (plots.body_acceleration, (runs, title), folder / "compare_body_acceleration.png"),
        (plots.wheel_forces, (runs, static, title), folder / "compare_wheel_forces.png"),
        (plots.deflections, (runs, d_lim, title), folder / "compare_deflections.png")]
    for seat in study.model.filtered[:1]:
        figures.append((plots.seat_acceleration, (runs, seat, title),
                        folder / "compare_seat_acceleration.png"))
    win = hump_window(study)
    if win is not None:
        figures += [(plots.zoomed, (plots.body_acceleration, *win, runs, title),
                     folder / "compare_body_acceleration_zoom.png"),
                    (plots.zoomed, (plots.deflections, *win, runs, d_lim, title),
                     folder / "compare_deflections_zoom.png")]


def write_optimization(folder: Path, o: api.Optimization, meta: dict, csv_every: int,
                       figures: list[plots.Job]) -> None:
    """The main job's bundle: summary, optimum fragment, both runs, overlays, convergence;
    the figures join ``figures``."""
    study = o.baseline.study
    write_json(folder / "summary.json", optimization_summary(o, meta))
    state = "optimum" if o.success else f"LAST ITERATE of a FAILED solve ({o.status})"
    write_yaml(folder / "optimum.yaml", {"vehicle": o.optimum.design},
               header=f"# {study.cfg.name}: {state}, halfcar-opt {meta['version']}.\n"
               "# Per-corner springs (N/m) and dampers (N s/m); merge into a config's vehicle:.")
    label = "optimum" if o.success else "last iterate"
    for name, sim, lab in (("baseline", o.baseline, "baseline"), ("optimum", o.optimum, label)):
        (folder / name).mkdir()
        write_evaluation(folder / name, sim, meta, csv_every, lab, figures)
    title = (f"{study.cfg.name}: baseline {plots.design_label(o.baseline.design)}\n"
             f"optimum {plots.design_label(o.optimum.design)}")
    compare_figures(folder, study, o.baseline, o.optimum, title, figures)
    if o.solution.history["obj"]:
        figures.append((plots.convergence, (o.solution.history, f"{study.cfg.name}: "
                                            f"{o.status}"), folder / "convergence.png"))
    write_sensitivity(folder, o.sensitivity, f"{study.cfg.name}: optimum "
                      f"{plots.design_label(o.optimum.design)}", figures)


def _sweep(cfg: Config, dest: Path, study: Study, quiet: bool, workers: int | None,
           dask: str | None, resume: bool) -> tuple[api.ParetoRun, Path]:
    journal = journal_path(dest)
    prun = api.pareto(cfg, journal, workers=workers or os.cpu_count() or 1, dask=dask,
                      resume=resume, quiet=quiet, study=study)
    return prun, journal


def bundle_with_sweep(cfg: Config, dest: Path, study: Any, ok: bool, meta: dict,
                      write_main: Callable[[Path, list[plots.Job]], None], quiet: bool,
                      workers: int | None, dask: str | None, resume: bool
                      ) -> tuple[api.ParetoRun, Path] | None:
    """Run the config's sweep (if it has one and the optimum succeeded), then write the
    bundle whole: ``write_main``'s files, ``pareto/``, every figure. Returns the sweep."""
    swept = None
    if cfg.pareto is not None and ok:
        swept = _sweep(cfg, dest, study, quiet, workers, dask, resume)

    def fill(d: Path) -> None:
        figures: list[plots.Job] = []
        write_main(d, figures)
        if swept is not None:
            (d / "pareto").mkdir()
            write_pareto(d / "pareto", cfg, swept[0], swept[1], meta, figures)
        plots.render(figures)

    write_bundle(dest, fill, meta)
    if swept is not None:
        swept[1].unlink(missing_ok=True)  # the bundle holds its copy
    return swept


def run(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1,
        workers: int | None = None, dask: str | None = None, resume: bool = False) -> int:
    """``halfcar-opt CONFIG``: baseline, optimum, re-simulation, and the sweep if the
    config has a ``pareto:`` section -> ``<output>/<name>/``; over its load cases if it
    lists scenarios (:mod:`halfcar_opt.output.loadcase_bundle`)."""
    if cfg.scenarios:
        from halfcar_opt.output import loadcase_bundle

        return loadcase_bundle.run(cfg, out, quiet, csv_every, workers, dask, resume)
    dest = destination(cfg, out, "run")
    study = Study(cfg)
    _say(quiet, f"{cfg.name}: {cfg.model} model, {study.grid.N} RK4 steps of "
         f"{study.dt * 1e3:g} ms; optimising {', '.join(DESIGN_NAMES)} ...")
    o = api.optimize(cfg, study=study)
    study = o.baseline.study  # the refined one, if the optimum's check halved the step
    _warn(study.warnings)
    meta = _meta(cfg, "run")
    swept = bundle_with_sweep(
        cfg, dest, study, o.success, meta,
        lambda d, figures: write_optimization(d, o, meta, csv_every, figures),
        quiet, workers, dask, resume)
    label = "optimum" if o.success else "last iterate"
    cols = {"baseline": {**o.baseline.design, **o.baseline.metrics, "J": o.J_baseline},
            label: {**o.optimum.design, **o.optimum.metrics, "J": o.J}}
    _say(quiet, metric_table(cols, (*DESIGN_NAMES, *reported(cfg), "J"), change=True))
    sol = o.solution
    _say(quiet, f"IPOPT: {sol.status}, {sol.iterations} iterations, build {sol.build_s:.1f} s, "
         f"solve {sol.solve_s:.1f} s; active: {', '.join(sol.active) or 'none'}")
    _say(quiet, accuracy_line(o.optimum.accuracy))
    if swept is not None:
        _say_front(quiet, swept[0])
    _say(quiet, f"wrote {dest}")
    if not o.success:
        why = " (the limits cannot all be met)" if "Infeasible" in o.status else ""
        print(f"halfcar-opt: optimisation failed: IPOPT status {o.status}{why}"
              + (f"; last iterate violates {'; '.join(o.violated)}" if o.violated else ""),
              file=sys.stderr)
        return 1
    return 0


def _point_row(rec: dict, objectives: tuple[str, ...], on_front: bool) -> dict:
    row = {"id": rec["id"], "kind": rec["kind"], "status": rec["status"],
           "success": rec["success"], "on_front": on_front, "iterations": rec["iterations"],
           "time_s": rec["time_s"], "warm_start": rec["warm"], **rec["design"],
           **rec["metrics"]}
    for k in objectives:
        row[f"eps_{k}"] = rec["limits"].get(k, "")
        row[f"w_{k}"] = rec["weights"].get(k, 0.0)
    return row


def write_pareto(folder: Path, cfg: Config, prun: api.ParetoRun, journal: Path,
                 meta: dict, figures: list[plots.Job]) -> None:
    """``pareto.csv``, ``pareto.json``, the point journal; the front's figures join
    ``figures``."""
    front, obj = prun.front, prun.objectives
    on = set(front.ids)
    write_table(folder / "pareto.csv", [_point_row(r, obj, r["id"] in on)
                                         for r in prun.records])
    shutil.copyfile(journal, folder / "pareto_points.jsonl")
    by_id = {r["id"]: r for r in prun.records}
    kid = front.ids[front.knee] if front.knee >= 0 else None
    base = prun.baseline.metrics
    labels = ([plots.aggregate_axis(k, cfg.optimize.aggregate) for k in obj]
              if cfg.scenarios else [plots.metric_axis(k) for k in obj])
    write_json(folder / "pareto.json", {
        "objectives": list(obj), "method": cfg.pareto.method,
        "axes": labels if cfg.scenarios else None,
        "front": {"ids": front.ids, "X": front.X, "F": front.F,
                  "designs": [by_id[i]["design"] for i in front.ids]},
        "anchors": {a: {"design": by_id[a]["design"],
                        "F": [by_id[a]["metrics"][k] for k in obj]} for a in prun.anchors},
        "knee": None if kid is None else {"id": kid, "design": by_id[kid]["design"],
                                          "metrics": by_id[kid]["metrics"]},
        "hypervolume": front.hypervolume, "reference": front.reference,
        "utopia": front.utopia, "nadir": front.nadir,
        "baseline": {"design": cfg.vehicle.design, "F": [base[k] for k in obj]},
        "points": {"total": len(prun.records),
                   "success": sum(r["success"] for r in prun.records),
                   "on_front": len(front.ids)},
        "time_s": {"wall": prun.wall_s, "solves": sum(r["time_s"] for r in prun.records)},
        "settings": config_to_dict(cfg.pareto), **meta})
    F_all = np.array([[r["metrics"][k] for k in obj] for r in prun.records if r["success"]])
    bF = np.array([base[k] for k in obj])
    for a, b in pairs(obj):
        i, j = obj.index(a), obj.index(b)
        figures.append((plots.pareto_pair, (F_all, front.F, obj, i, j, bF, front.knee,
                                            cfg.name, labels), folder / f"front_{a}_{b}.png"))
    if len(obj) == 3:
        figures.append((plots.pareto_parallel, (front.F, obj, bF, front.knee, cfg.name,
                                                labels), folder / "front_parallel.png"))
    figures.append((plots.pareto_designs, (front.X, front.F, obj[0], front.knee,
                                           cfg.optimize.bounds, cfg.name, labels[0]),
                    folder / "front_designs.png"))


def _say_front(quiet: bool, prun: api.ParetoRun) -> None:
    front = prun.front
    ok = sum(r["success"] for r in prun.records)
    _say(quiet, f"Pareto: {len(prun.records)} points ({ok} solved), {len(front.ids)} on the "
         f"front; hypervolume {front.hypervolume:.6g} against {np.round(front.reference, 6)}")
    if front.knee >= 0:
        k = dict(zip(DESIGN_NAMES, front.X[front.knee], strict=True))
        f = dict(zip(front.objectives, front.F[front.knee], strict=True))
        _say(quiet, "knee (balanced design): " + ", ".join(f"{n} {v:.5g}" for n, v in
                                                             {**k, **f}.items()))


def pareto(cfg: Config, out: Path | None, quiet: bool = False, workers: int | None = None,
           dask: str | None = None, resume: bool = False) -> int:
    """``halfcar-opt pareto``: the sweep alone -> ``<output>/<name>-pareto/``."""
    dest = destination(cfg, out, "pareto")
    cfg = api.with_default_sweep(cfg)
    t0 = time.perf_counter()
    study = Study(cfg)
    _warn(study.warnings)
    prun, journal = _sweep(cfg, dest, study, quiet, workers, dask, resume)
    meta = _meta(cfg, "pareto")
    def fill(d: Path) -> None:
        figures: list[plots.Job] = []
        write_pareto(d, cfg, prun, journal, meta, figures)
        plots.render(figures)

    write_bundle(dest, fill, meta)
    journal.unlink(missing_ok=True)  # the bundle holds its copy
    _say_front(quiet, prun)
    _say(quiet, f"wrote {dest} ({time.perf_counter() - t0:.0f} s)")
    return 0
