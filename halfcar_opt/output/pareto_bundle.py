"""The files of a Pareto sweep (``pareto/`` in a bundle, or a ``-pareto`` bundle):
``pareto.csv`` (every point), ``pareto.json`` (the front, its anchors and knee), the point
journal, and the front's figures."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from halfcar_opt.config.config import config_to_dict
from halfcar_opt.output import plots, result_plots
from halfcar_opt.output.bundle import write_json, write_table
from halfcar_opt.output.drawing import Job
from halfcar_opt.study.pareto import pairs
from halfcar_opt.study.results import ParetoRun


def _point_row(rec: dict, objectives: tuple[str, ...], on_front: bool) -> dict:
    row = {"id": rec["id"], "kind": rec["kind"], "status": rec["status"],
           "success": rec["success"], "on_front": on_front, "iterations": rec["iterations"],
           "time_s": rec["time_s"], "warm_start": rec["warm"], **rec["design"],
           **rec["metrics"]}
    for k in objectives:
        row[f"eps_{k}"] = rec["limits"].get(k, "")
        row[f"w_{k}"] = rec["weights"].get(k, 0.0)
    return row


def axis_labels(prun: ParetoRun) -> list[str]:
    """The front's axis labels: the metrics, or with load cases their aggregates."""
    cfg = prun.config
    if prun.baseline.relative:
        return [result_plots.aggregate_axis(k, cfg.optimize.aggregate) for k in prun.objectives]
    return [plots.metric_axis(k) for k in prun.objectives]


def write_pareto(folder: Path, prun: ParetoRun, journal: Path, meta: dict,
                 figures: list[Job]) -> None:
    """``pareto.csv``, ``pareto.json``, the point journal; the front's figures join
    ``figures``."""
    cfg, front, obj = prun.config, prun.front, prun.objectives
    on = set(front.ids)
    write_table(folder / "pareto.csv", [_point_row(r, obj, r["id"] in on)
                                         for r in prun.records])
    shutil.copyfile(journal, folder / "pareto_points.jsonl")
    by_id = {r["id"]: r for r in prun.records}
    kid = front.ids[front.knee] if front.knee >= 0 else None
    base = prun.baseline.metrics
    labels = axis_labels(prun)
    write_json(folder / "pareto.json", {
        "objectives": list(obj), "method": cfg.pareto.method,
        "metrics_are": "relative (load-case aggregates)" if prun.baseline.relative else "SI",
        "axes": labels,
        "front": {"ids": front.ids, "X": front.X, "F": front.F,
                  "designs": [by_id[i]["design"] for i in front.ids]},
        "anchors": {a: _anchor(by_id[a], obj) for a in prun.anchors},
        "knee": None if kid is None else {"id": kid, "design": by_id[kid]["design"],
                                          "metrics": by_id[kid]["metrics"]},
        "hypervolume": front.hypervolume, "reference": front.reference,
        "utopia": front.utopia, "nadir": front.nadir,
        "baseline": {"design": prun.baseline.design, "F": [base[k] for k in obj]},
        "points": {"total": len(prun.records),
                   "success": sum(r["success"] for r in prun.records),
                   "on_front": len(front.ids)},
        "time_s": {"wall": prun.wall_s, "solves": sum(r["time_s"] for r in prun.records)},
        "settings": config_to_dict(cfg.pareto), **meta})
    F_all = np.array([[r["metrics"][k] for k in obj] for r in prun.records if r["success"]])
    bF = np.array([base[k] for k in obj])
    for a, b in pairs(obj):
        i, j = obj.index(a), obj.index(b)
        figures.append((result_plots.pareto_pair, (F_all, front.F, obj, i, j, bF, front.knee,
                                            cfg.name, labels), folder / f"front_{a}_{b}.png"))
    if len(obj) == 3:
        figures.append((result_plots.pareto_parallel, (front.F, obj, bF, front.knee, cfg.name,
                                                labels), folder / "front_parallel.png"))
    figures.append((result_plots.pareto_designs, (front.X, front.F, obj[0], front.knee,
                                           cfg.optimize.bounds, cfg.name, labels[0],
                                           spring_floors(prun)),
                    folder / "front_designs.png"))


def _anchor(rec: dict, obj: tuple[str, ...]) -> dict:
    """An anchor's design and objectives, and its first stage's (the minimum of its own
    objective before the others were minimised with it held)."""
    out = {"design": rec["design"], "F": [rec["metrics"][k] for k in obj]}
    if "first_stage" in rec:
        first = rec["first_stage"]
        out["first_stage"] = {"design": first["design"],
                              "F": [first["metrics"][k] for k in obj]}
    return out


def spring_floors(prun: ParetoRun) -> dict[str, float]:
    """Per spring, the stiffness below which some scenario breaks its static-deflection
    limit: ``W / (2 d_max)``, the axle's sprung weight read off the baseline's own static
    deflection ``W / (2 K0)``."""
    out: dict[str, float] = {}
    for sim in prun.baseline.scenarios.values():
        for k, m in (("Kf", "static_defl_f"), ("Kr", "static_defl_r")):
            hi = sim.limits.get(m, (None, None))[1]
            if hi and m in sim.metrics:
                W = 2 * sim.design[k] * sim.metrics[m]
                out[k] = max(out.get(k, 0.0), W / (2 * hi))
    return out
