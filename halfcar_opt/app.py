"""What each CLI command does: run the study, then write its bundle and figures.

This is the one module that knows every stage; the stages themselves know nothing of it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from . import plots
from .config import Config
from .names import DESIGN_NAMES, DESIGN_UNITS, METRICS
from .results import provenance, write_bundle, write_json, write_timeseries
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


def metric_table(columns: dict[str, dict[str, float]], names: tuple[str, ...]) -> str:
    """A small text table: one row per design variable / metric, one column per run."""
    heads = list(columns)
    lines = [f"{'':24s}" + "".join(f"{h:>14s}" for h in heads)]
    for n in names:
        unit = DESIGN_UNITS.get(n) or METRICS[n].unit
        row = [columns[h].get(n) for h in heads]
        cells = "".join(f"{v:14.5g}" if v is not None else f"{'-':>14s}" for v in row)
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


COMMANDS: dict[str, Callable[..., int]] = {"run": simulate, "simulate": simulate}
