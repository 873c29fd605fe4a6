"""The files of a study's bundle, written from result data (:mod:`halfcar_opt.study.results`).

One layout for every study, whatever its number of scenarios::

    summary.json        the aggregate baseline and optimum (one plain scenario: its
                        metrics in SI), each scenario's metrics, step and error, the
                        solver, the active limits, the sensitivities, the config
    scenarios.csv       one row per scenario and design: load case, vehicle, road, metrics
    scenarios.png       the metrics per scenario, baseline vs optimum, limits drawn
    optimum.yaml        the design to merge into a config's ``vehicle:`` (``dampers:``)
    sensitivity.csv/png, convergence.png
    <scenario>/         per scenario (one plain scenario: the bundle folder itself):
        baseline/, optimum/   timeseries.csv, frequency_response.csv and metrics.json
                              of each design
        compare_*.png, inputs.png   the designs' time histories overlaid
        frequency_response.png, modes.png   the linearised car: responses, mode shapes
        dampers.csv, springs.csv    forces at the test speeds; rates and deflections
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from halfcar_opt.config.config import Config
from halfcar_opt.names import DESIGN_NAMES, DESIGN_UNITS, metric_info
from halfcar_opt.output import part_plots, plots, result_plots, view_plots
from halfcar_opt.output.bundle import write_json, write_table, write_timeseries, write_yaml
from halfcar_opt.output.drawing import Job
from halfcar_opt.study.results import DesignRun, Optimization, Simulation
from halfcar_opt.study.views import damper_rows, ride_rules

#: The metrics drawn per scenario (the default objective, the travel and the tyre's floor).
DRAWN = ("a_rms", "l_rms", "d_max", "min_tyre_load")


def thin(sim: Simulation, every: int = 1, interval: float | None = None
         ) -> dict[str, tuple[str, np.ndarray]]:
    """A run's columns for ``timeseries.csv``: every ``every``-th row, or with
    ``interval`` (s) the first sample at or after each multiple of it; always the road's
    kinks, each column's largest and smallest sample (where the peak metrics sit) and the
    last row. ``every == 1`` without ``interval``: every sample."""
    cols = sim.columns
    if every <= 1 and interval is None:
        return cols
    t = cols["t"][1]
    keep = np.zeros(len(t), dtype=bool)
    keep[::max(every, 1)] = interval is None
    if interval is not None:
        bins = np.floor(t / interval + 1e-9)
        keep[np.flatnonzero(np.diff(bins, prepend=-1.0))] = True
    keep[-1] = True
    keep |= np.isin(t, sim.info["kinks"])
    for _, v in cols.values():
        keep[np.argmax(v)] = keep[np.argmin(v)] = True
    return {k: (u, v[keep]) for k, (u, v) in cols.items()}


def _pct(before: dict[str, float], after: dict[str, float]) -> dict[str, float | None]:
    return {k: (100 * (after[k] - v) / abs(v) if v else None) for k, v in before.items()
            if k in after}


def statistics_section(sims: dict[str, Simulation]) -> dict:
    """With exact stationary statistics: how the RMS metrics were computed and, per run,
    the time-domain estimates beside the exact values (their relative difference is the
    realisation's statistical error plus its fade-in)."""
    first = next(iter(sims.values()))
    if first.info["statistics"] is None:
        return {}
    runs = {}
    for label, sim in sims.items():
        runs[label] = {k: {"exact": sim.metrics[k], "time_domain": t,
                           "difference": (t - sim.metrics[k]) / sim.metrics[k]
                           if sim.metrics[k] else None} for k, t in sim.time_domain.items()}
    return {"statistics": {**first.info["statistics"], "runs": runs}}


def least_accurate(sims: dict[str, Simulation]) -> dict:
    """The step report of the scenario whose estimated error is largest against its
    ``tol`` (with its name): the study's accuracy is its least accurate scenario's."""
    def ratio(s: Simulation) -> float:
        err = s.accuracy["estimated_error"]
        return max(err.values(), default=0.0) / s.accuracy["tol"]
    worst = max(sims.values(), key=ratio)
    return {**worst.accuracy, "scenario": worst.scenario}


def _scenario_entry(base: Simulation, opt: Simulation, key: str, J: tuple[float, float]
                    ) -> dict:
    """A scenario's part of ``summary.json``: its load case, limits, both designs'
    metrics and ``J_s``, its step and error, its grid."""
    i = base.info
    r = i["road"]
    return {"payload": i["payload"], "weight": i["weight"], "vehicle": i["vehicle"],
            "road": {"kind": r.kind, "speed": r.speed, "height": r.height,
                     "class": r.iso_class, "fade": r.fade},
            "moment": {"M0": i["moment"].M0, "t_on": i["moment"].t_on}, "T": i["T"],
            "limits": i["limits"],
            "baseline": {"metrics": base.metrics, "static": base.static, "J": J[0],
                         "modes": base.modes, "ride_rules": ride_rules(base.metrics)},
            key: {"metrics": opt.metrics, "J": J[1], "modes": opt.modes,
                  "ride_rules": ride_rules(opt.metrics)}, "accuracy": opt.accuracy,
            **statistics_section({"baseline": base, key: opt}),
            "grid": i["grid"]}


def summary(o: Optimization, meta: dict) -> dict:
    """``summary.json``: the aggregate at the baseline and the optimum (or last iterate),
    each scenario's, the solver, the active limits, the sensitivities."""
    base, opt, sol = o.baseline, o.optimum, o.solution
    key = "optimum" if o.success else "last_iterate"
    cfg = o.config
    return {
        "result": "optimal" if o.success else f"failed: {o.status}",
        "metrics_are": ("relative: each scenario's value over the vehicle's own there, "
                        f"combined by {cfg.optimize.aggregate}") if o.relative else "SI",
        "baseline": {"design": base.design, "metrics": base.metrics, "J": base.J},
        key: {"design": opt.design, "metrics": opt.metrics, "J": opt.J},
        "change_pct": {"design": _pct(base.design, opt.design),
                       "metrics": _pct(base.metrics, opt.metrics)},
        "scenarios": {n: _scenario_entry(base.scenarios[n], opt.scenarios[n], key,
                                         (base.scenario_J[n], opt.scenario_J[n]))
                      for n in base.scenarios},
        "accuracy": least_accurate(opt.scenarios),
        "active": o.active, "violated": o.violated,
        "solver": {**sol.stats, "J_nlp": sol.J, "metrics_nlp": sol.metrics, **o.problem},
        "sensitivity": o.sensitivity, "warnings": o.warnings,
        "problem": {"weights": cfg.optimize.weights,
                    "aggregate": cfg.optimize.aggregate if o.relative else None,
                    "normalised_by": "each metric by the vehicle's own value in each scenario"
                    if o.relative else {k: base.metrics[k] for k in cfg.optimize.weights},
                    "bounds": cfg.optimize.bounds},
        **meta}


def scenario_rows(runs: dict[str, DesignRun]) -> list[dict]:
    """``scenarios.csv``: one row per scenario and design."""
    rows = []
    first = next(iter(runs.values()))
    for n in first.scenarios:
        for label, run in runs.items():
            sim = run.scenarios[n]
            i, v = sim.info, sim.info["vehicle"]
            rows.append({"scenario": n, "design": label, "payload": i["payload"] or "",
                         "mass_kg": v["mass"], "Lf_m": v["Lf"], "Lr_m": v["Lr"],
                         "Iyy_kgm2": v["Iyy"], "speed_kmh": i["road"].speed * 3.6,
                         "road": i["road"].kind, "weight": i["weight"], **sim.design,
                         **sim.metrics})
    return rows


def write_run(folder: Path, sim: Simulation, meta: dict, every: int,
              interval: float | None, label: str) -> None:
    """One design in one scenario: ``timeseries.csv`` (:func:`thin`) and ``metrics.json``."""
    folder.mkdir()
    write_timeseries(folder / "timeseries.csv", thin(sim, every, interval))
    fr = sim.info["frequency"]
    write_timeseries(folder / "frequency_response.csv", {
        "f": ("Hz", fr["f"]), **{f"|{k}|": (u, v) for k, (u, v) in fr["responses"].items()}})
    write_json(folder / "metrics.json", {
        "design": sim.design, "metrics": sim.metrics, "static": sim.static,
        "modes": sim.modes,
        "units": {"design": DESIGN_UNITS, "metrics": {k: metric_info(k).unit
                                                      for k in sim.metrics}},
        "grid": sim.info["grid"], "accuracy": sim.accuracy,
        **statistics_section({label: sim}), "warnings": sim.warnings, **meta})


def scenario_figures(folder: Path, sims: dict[str, Simulation], title: str,
                     figures: list[Job]) -> None:
    """One scenario's designs overlaid (``compare_*.png``, ``inputs.png``): body and seat
    accelerations, body rates, tyre loads, deflections, and zooms on the road event."""
    first = next(iter(sims.values()))
    runs = {label: s.columns for label, s in sims.items()}
    i = first.info
    d_lim, static = i["limits"].get("d_max", (None, None))[1], i["static_tyre_load"]
    parts = i["parts"]
    air = {label: s.info["switches"] for label, s in sims.items()}
    gaps = tuple(s[0] if s is not None else None for s in parts.stops)
    figures += [
        (plots.inputs, (first.columns, title, i["road_point"]), folder / "inputs.png"),
        (plots.body_acceleration, (runs, title), folder / "compare_body_acceleration.png"),
        (plots.body_rates, (runs, title), folder / "compare_body_rates.png"),
        (plots.wheel_forces, (runs, static, title, air), folder / "compare_wheel_forces.png"),
        (plots.deflections, (runs, d_lim, title, gaps), folder / "compare_deflections.png")]
    m = i["moment"]
    road_kinks = [k for k in i["kinks"] if not (m.M0 and k == m.t_on)]
    if i["road_point"] is not None and road_kinks:  # the footprint at the event
        t0 = float(road_kinks[0])
        figures.append((plots.zoomed, (plots.inputs, t0 - 0.05, t0 + 0.4, first.columns,
                                       title, i["road_point"]), folder / "inputs_zoom.png"))
    designs = {k: s.design for k, s in sims.items()}
    if parts.structure.asymmetric or parts.structure.knee:
        figures.append((part_plots.damper_curves, (designs, parts, title),
                        folder / "dampers.png"))
    last = list(sims)[-1]  # the optimum (or the one design simulated)
    figures += [(view_plots.frequency_responses, ({k: s.info["frequency"] for k, s in
                                                  sims.items()},
                                                 {k: s.modes for k, s in sims.items()}, title),
                 folder / "frequency_response.png"),
                (view_plots.mode_shapes, (sims[last].modes, i["vehicle"]["Lf"],
                                          i["vehicle"]["Lr"], f"{last}: {title}"),
                 folder / "modes.png")]
    write_table(folder / "dampers.csv", [r for k, d in designs.items()
                                         for r in damper_rows(parts, d, k)])
    write_table(folder / "springs.csv", [{"design": k, **r} for k, s in sims.items()
                                         for r in s.info["springs"]])
    if i["seat"] is not None:  # the first seat: the one the metrics name
        figures.append((plots.seat_acceleration, (runs, i["seat"], title),
                        folder / "compare_seat_acceleration.png"))
    if i["window"] is not None:
        win = i["window"]
        figures += [(plots.zoomed, (plots.body_acceleration, *win, runs, title),
                     folder / "compare_body_acceleration_zoom.png"),
                    (plots.zoomed, (plots.wheel_forces, *win, runs, static, title, air),
                     folder / "compare_wheel_forces_zoom.png"),
                    (plots.zoomed, (plots.deflections, *win, runs, d_lim, title, gaps),
                     folder / "compare_deflections_zoom.png")]


def scenario_folder(folder: Path, name: str, one: bool) -> Path:
    """Where a scenario's files go: the bundle itself for one plain scenario."""
    if one:
        return folder
    (folder / name).mkdir()
    return folder / name


def write_runs(folder: Path, runs: dict[str, DesignRun], relative: bool, cfg: Config,
               meta: dict, every: int, figures: list[Job]) -> None:
    """Every scenario's runs of ``runs`` (``{label: DesignRun}``) and their figures."""
    first = next(iter(runs.values()))
    for n in first.scenarios:
        sub = scenario_folder(folder, n, not relative)
        sims = {label: run.scenarios[n] for label, run in runs.items()}
        for label, sim in sims.items():
            write_run(sub / label.replace(" ", "_"), sim, meta, every, cfg.series_interval,
                      label)
        case = f", load case {n}" if relative else ""
        title = "\n".join(f"{label} {plots.design_label(s.design)}" for label, s in
                          sims.items())
        scenario_figures(sub, sims, f"{cfg.name}{case}: {title}", figures)


def write_sensitivity(folder: Path, sens: dict | None, opt: DesignRun, title: str,
                      figures: list[Job]) -> None:
    """``sensitivity.csv`` and ``sensitivity.png``, if there are sensitivities."""
    if sens is None:
        return
    rows = []
    for kind in ("parameters", "limits"):
        for e in sens[kind]:
            rows.append({"kind": kind[:-1], "name": e["name"], "value": e["value"],
                         "unit": e["unit"], "change": e["per_label"], "per": e["per"],
                         **{f"d{k}": dv for k, dv in e["design"].items()}, "dJ": e["J"]})
    write_table(folder / "sensitivity.csv", rows)
    figures.append((result_plots.sensitivity_bars, (sens["parameters"] + sens["limits"],
                                             opt.design, opt.J, title),
                    folder / "sensitivity.png"))


def write_optimization(folder: Path, o: Optimization, meta: dict, every: int,
                       figures: list[Job]) -> None:
    """The main job's bundle; its figures join ``figures`` (drawn by the caller)."""
    name = o.config.name
    write_json(folder / "summary.json", summary(o, meta))
    label = "optimum" if o.success else "last iterate"
    runs = {"baseline": o.baseline, label: o.optimum}
    write_table(folder / "scenarios.csv", scenario_rows(runs))
    state = "optimum" if o.success else f"LAST ITERATE of a FAILED solve ({o.status})"
    cases = f" over {len(o.optimum.scenarios)} load cases" if o.relative else ""
    d = o.optimum.design
    frag: dict = {"vehicle": {k: d[k] for k in DESIGN_NAMES}}
    if "Rf" in d:  # the rebound ratios are the dampers' keys
        frag["dampers"] = {"front": {"rebound_ratio": d["Rf"]},
                           "rear": {"rebound_ratio": d["Rr"]}}
    write_yaml(folder / "optimum.yaml", frag,
               header=f"# {name}: {state}{cases}, halfcar-opt {meta['version']}.\n"
               "# Per-corner springs (N/m) and dampers (N s/m); merge into a config's "
               "vehicle: (and the rebound ratios into its dampers:).")
    values = {d: {n: s.metrics for n, s in run.scenarios.items()}
              for d, run in (("baseline", o.baseline), ("optimum", o.optimum))}
    limits = {n: s.limits for n, s in o.optimum.scenarios.items()}
    used = tuple(k for k, w in o.config.optimize.weights.items() if w > 0)
    limited = tuple(k for lim in limits.values() for k in lim)  # a binding limit has a panel
    figures.append((result_plots.scenario_bars, (values, tuple(dict.fromkeys((*used, *DRAWN,
                                                                       *limited))),
                                          limits, name), folder / "scenarios.png"))
    write_runs(folder, runs, o.relative, o.config, meta, every, figures)
    if o.solution.history["obj"]:
        figures.append((plots.convergence, (o.solution.history, f"{name}: {o.status}"),
                        folder / "convergence.png"))
    write_sensitivity(folder, o.sensitivity, o.optimum, f"{name}: optimum "
                      f"{plots.design_label(o.optimum.design)}", figures)
