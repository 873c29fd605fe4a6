"""The bundle of a load-case study (``halfcar-opt CONFIG`` on a config with scenarios).

``<output>/<name>/`` holds:

* ``summary.json``: the aggregate objective at the baseline and the optimum, each
  scenario's metrics at both (``scenarios: {name: {baseline, optimum}}``), the active
  limits by scenario, the solver's statistics, each scenario's step and estimated error,
  and the sensitivities of the optimum;
* ``scenarios.csv``: one row per scenario and design (its payload, mass, CG, speed and
  every metric), the table to read first;
* ``sensitivity.csv`` and ``sensitivity.png``: how far each number and each active limit
  moves the optimal design and ``J``;
* ``scenarios.png``: the metrics per scenario, baseline against optimum, limits drawn;
* ``optimum.yaml``, ``convergence.png``;
* one folder per scenario with both runs' time series and the comparison figures;
* ``pareto/`` when the config sweeps (the axes are the aggregates).
"""

from __future__ import annotations

import sys
from pathlib import Path

from halfcar_opt import api
from halfcar_opt.commands import (
    _meta,
    _say,
    _say_front,
    _warn,
    accuracy_line,
    bundle_with_sweep,
    compare_figures,
    destination,
    metric_table,
    reported,
    statistics_section,
    write_sensitivity,
)
from halfcar_opt.config.config import Config
from halfcar_opt.names import DESIGN_NAMES
from halfcar_opt.output import plots
from halfcar_opt.output.bundle import write_json, write_table, write_timeseries, write_yaml
from halfcar_opt.study.loadcase import LoadCaseStudy

#: The metrics drawn per scenario (the default objective, the travel and the tyre's floor).
DRAWN = ("a_rms", "l_rms", "d_max", "min_tyre_load")


def _scenario_rows(o: api.LoadCaseOptimization) -> list[dict]:
    rows = []
    for spec in o.study.specs:
        st = o.study.studies[spec.name]
        v = st.cfg.vehicle
        for design, sims in (("baseline", o.baseline), ("optimum", o.optimum)):
            sim = sims[spec.name]
            rows.append({"scenario": spec.name, "design": design,
                         "payload": spec.payload or "", "mass_kg": v.mass, "Lf_m": v.Lf,
                         "Lr_m": v.Lr, "Iyy_kgm2": v.Iyy, "speed_kmh": spec.road.speed * 3.6,
                         "road": spec.road.kind, "weight": float(o.study.weights[
                             o.study.names.index(spec.name)]),
                         **sim.design, **sim.metrics})
    return rows


def summary(o: api.LoadCaseOptimization, meta: dict) -> dict:
    """``summary.json`` of a load-case study."""
    study, sol = o.study, o.solution
    prob = study.problem()
    key = "optimum" if o.success else "last_iterate"
    J_base = study.scenario_J({n: s.metrics for n, s in o.baseline.items()})
    J_opt = study.scenario_J({n: s.metrics for n, s in o.optimum.items()})
    scen = {}
    for spec, b in zip(study.specs, prob.blocks, strict=True):
        st = study.studies[spec.name]
        scen[spec.name] = {
            "payload": spec.payload, "weight": float(study.weights[study.names.index(
                spec.name)]), "vehicle": {k: getattr(st.cfg.vehicle, k)
                                          for k in ("mass", "Iyy", "Lf", "Lr")},
            "road": {"kind": spec.road.kind, "speed": spec.road.speed,
                     "height": spec.road.height, "class": spec.road.iso_class},
            "moment": {"M0": spec.moment.M0, "t_on": spec.moment.t_on},
            "T": spec.T, "limits": st.limits,
            "baseline": {"metrics": o.baseline[spec.name].metrics,
                         "static": o.baseline[spec.name].static,
                         "J": J_base[spec.name]},
            key: {"metrics": o.optimum[spec.name].metrics, "J": J_opt[spec.name]},
            "accuracy": o.optimum[spec.name].accuracy,
            **statistics_section(st, {"baseline": o.baseline[spec.name].evaluation,
                                      key: o.optimum[spec.name].evaluation}),
            "grid": {"rk4_steps": st.grid.N, "dt": st.dt, "shooting_intervals": b.K,
                     "intervals_with_peak_rows": len(b.full)}}
    return {
        "result": "optimal" if o.success else f"failed: {o.status}",
        "aggregate": study.cfg.optimize.aggregate,
        "baseline": {"design": o.design_baseline, "J": o.J_baseline,
                     "aggregate": o.aggregate_baseline},
        key: {"design": o.design, "J": o.J, "aggregate": o.aggregate},
        "scenarios": scen,
        "active": o.active, "violated": o.violated,
        "solver": {**sol.stats, "J_nlp": sol.J, "variables": prob.n_var,
                   "constraints": prob.n_con, "blocks": len(prob.blocks)},
        "sensitivity": o.sensitivity,
        "warnings": study.warnings,
        "problem": {"weights": study.cfg.optimize.weights,
                    "normalised_by": "each metric by the vehicle's own value in each scenario",
                    "bounds": study.cfg.optimize.bounds},
        **meta}


def write(folder: Path, o: api.LoadCaseOptimization, meta: dict, csv_every: int,
          figures: list[plots.Job]) -> None:
    """The load-case bundle's files; its figures join ``figures``."""
    study, name = o.study, o.study.cfg.name
    write_json(folder / "summary.json", summary(o, meta))
    write_table(folder / "scenarios.csv", _scenario_rows(o))
    state = "optimum" if o.success else f"LAST ITERATE of a FAILED solve ({o.status})"
    write_yaml(folder / "optimum.yaml", {"vehicle": o.design},
               header=f"# {name}: {state} over {len(study.names)} load cases, halfcar-opt "
               f"{meta['version']}.\n# Per-corner springs (N/m) and dampers (N s/m); merge "
               "into a config's vehicle:.")
    values = {d: {n: sims[n].metrics for n in study.names}
              for d, sims in (("baseline", o.baseline), ("optimum", o.optimum))}
    limits = {n: st.limits for n, st in study.studies.items()}
    used = tuple(k for k, w in study.cfg.optimize.weights.items() if w > 0)
    drawn = tuple(dict.fromkeys((*used, *DRAWN)))
    figures.append((plots.scenario_bars, (values, drawn, limits, name),
                    folder / "scenarios.png"))
    write_sensitivity(folder, o.sensitivity, f"{name}: optimum {plots.design_label(o.design)}",
                      figures)
    if o.solution.history["obj"]:
        figures.append((plots.convergence, (o.solution.history, f"{name}: {o.status}"),
                        folder / "convergence.png"))
    label = "optimum" if o.success else "last iterate"
    for n, st in study.studies.items():
        sub = folder / n
        sub.mkdir()
        base, opt = o.baseline[n], o.optimum[n]
        write_timeseries(sub / "timeseries_baseline.csv", st.thin(base.columns, csv_every))
        write_timeseries(sub / "timeseries_optimum.csv", st.thin(opt.columns, csv_every))
        title = (f"{name}, load case {n}: baseline {plots.design_label(base.design)}\n"
                 f"{label} {plots.design_label(opt.design)}")
        compare_figures(sub, st, base, opt, title, figures)


def run(cfg: Config, out: Path | None, quiet: bool = False, csv_every: int = 1,
        workers: int | None = None, dask: str | None = None, resume: bool = False) -> int:
    """``halfcar-opt CONFIG`` for a config with scenarios -> ``<output>/<name>/``."""
    dest = destination(cfg, out, "run")
    study = LoadCaseStudy(cfg)
    steps = ", ".join(f"{n} {st.grid.N} x {st.dt * 1e3:g} ms" for n, st in study.studies.items())
    _say(quiet, f"{cfg.name}: {cfg.model} model, {len(study.names)} load cases ({steps}); "
         f"optimising {', '.join(DESIGN_NAMES)} for the {cfg.optimize.aggregate} ...")
    o = api.optimize(cfg, study=study)
    study = o.study  # the refined one, if a scenario's check halved its step
    _warn(study.warnings)
    meta = _meta(cfg, "run")
    swept = bundle_with_sweep(cfg, dest, study, o.success, meta,
                              lambda d, figures: write(d, o, meta, csv_every, figures),
                              quiet, workers, dask, resume)
    label = "optimum" if o.success else "last iterate"
    for n in study.names:
        cols = {"baseline": {**o.design_baseline, **o.baseline[n].metrics},
                label: {**o.design, **o.optimum[n].metrics}}
        _say(quiet, f"--- load case {n}")
        _say(quiet, metric_table(cols, (*DESIGN_NAMES, *reported(study.cfg)), change=True))
        _say(quiet, accuracy_line(o.optimum[n].accuracy))
    sol = o.solution
    _say(quiet, f"J ({cfg.optimize.aggregate}): {o.J_baseline:.6g} -> {o.J:.6g}")
    _say(quiet, f"IPOPT: {sol.status}, {sol.iterations} iterations, build {sol.build_s:.1f} s, "
         f"solve {sol.solve_s:.1f} s; active: {', '.join(sol.active) or 'none'}")
    if o.sensitivity is not None:
        top = max(o.sensitivity["parameters"],
                  key=lambda e: max(abs(v) / o.design[k] for k, v in e["design"].items()))
        moved = ", ".join(f"{k} {v:+.4g}" for k, v in top["design"].items())
        _say(quiet, f"moves the optimum most: {top['name']} {top['per_label']}: {moved}")
    if swept is not None:
        _say_front(quiet, swept[0])
    _say(quiet, f"wrote {dest}")
    if not o.success:
        print(f"halfcar-opt: optimisation failed: IPOPT status {o.status}"
              + (f"; last iterate violates {'; '.join(o.violated)}" if o.violated else ""),
              file=sys.stderr)
        return 1
    return 0
