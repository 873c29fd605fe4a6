"""``report.html``: one self-contained page per bundle, built from the bundle's own files
(``summary.json``, ``metrics.json``, ``pareto.json``, the CSVs and the figures), so that
``halfcar-opt report BUNDLE`` rebuilds it from a bundle alone. The figures are linked
relative to the bundle folder: the page opens from there in any browser, offline.

What it shows: what was solved (model and parts, scenarios, objective, limits, step and
its estimated error), the designs baseline vs optimum with their changes, the active
limits and what each is worth (the KKT sensitivities), the modes and the ride rules, the
warnings, every figure, and for a sweep the front, its knee and its designs.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from halfcar_opt.config.schema import ConfigError
from halfcar_opt.names import DESIGN_UNITS, design_names, is_metric, metric_info
from halfcar_opt.output.bundle import MANIFEST, read_manifest, write_json
from halfcar_opt.output.result_plots import SHOWN
from halfcar_opt.study.views import ride_rules

if TYPE_CHECKING:  # imported where a page is written
    import jinja2

#: Captions of the figures by file name (a name not listed gets its own stem).
CAPTIONS: dict[str, str] = {
    "scenarios.png": "each metric per scenario, baseline vs optimum, limits drawn",
    "convergence.png": "IPOPT's iterations: objective and infeasibilities",
    "sensitivity.png": "how each number and each active limit moves the optimum",
    "inputs.png": "the road under each axle and the pitch moment",
    "inputs_zoom.png": "the road event as the tyre sees it (footprint)",
    "compare_body_acceleration.png": "body heave and pitch acceleration",
    "compare_body_rates.png": "body bounce and pitch rates",
    "compare_wheel_forces.png": "tyre load of each axle, static level and lift-off",
    "compare_deflections.png": "suspension deflection of each axle, limit and stop gap",
    "compare_seat_acceleration.png": "acceleration at the first seat, unweighted and Wk",
    "frequency_response.png": "frequency responses of the linearised car, modes marked",
    "modes.png": "mode shapes of the optimum",
    "dampers.png": "damper force against suspension speed, knee marked",
    "front_designs.png": "the design along the Pareto front",
    "front_parallel.png": "the front in parallel coordinates",
}
#: The metrics of the design table (then those the objective and the limits use).
TABLE_METRICS = ("a_rms", "l_rms", "d_max", "peak_zdd", "min_tyre_load", "t_air",
                 "static_defl_f", "static_defl_r", "zeta_bounce", "zeta_pitch",
                 "f_ride_f", "f_ride_r", "olley_ratio")


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def _read_csv(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _unit(name: str, relative: bool = False) -> str:
    if name in DESIGN_UNITS:
        return DESIGN_UNITS[name]
    if name == "J":
        return "-"
    return "-" if relative else (metric_info(name).unit if is_metric(name) else "")


def _figures(folder: Path, root: Path) -> list[dict[str, str]]:
    """The PNGs directly in ``folder``, in a reader's order, as links from ``root``."""
    order = {name: i for i, name in enumerate(CAPTIONS)}

    def rank(p: Path) -> tuple[int, str]:  # a zoom right after its figure
        return order.get(p.name.replace("_zoom", ""), len(order)), p.name

    return [{"src": p.relative_to(root).as_posix(),
             "caption": CAPTIONS.get(p.name, p.stem.replace("_", " "))
             + (" (zoom on the event)" if "_zoom" in p.name else "")}
            for p in sorted(folder.glob("*.png"), key=rank)]


def _design_rows(base: dict, opt: dict | None, relative: bool, names: list[str]) -> list:
    rows = []
    for k in names:
        b = base.get(k)
        o = None if opt is None else opt.get(k)
        if b is None and o is None:
            continue
        ch = (100 * (o - b) / abs(b) if (o is not None and b) else None)
        rows.append({"name": k, "unit": _unit(k, relative and k not in DESIGN_UNITS),
                     "base": b, "opt": o, "change": ch})
    return rows


def _limit_words(e: dict, design: dict[str, float]) -> str:
    """An active limit's worth in words: raising its bound by 1 % (which relaxes a ``max``
    and tightens a ``min``) changes J and moves the design variables the sensitivity
    figure shows (:data:`~halfcar_opt.output.result_plots.SHOWN` of their value)."""
    moves = ", ".join(f"{k} {v:+.4g} {DESIGN_UNITS.get(k, '')}".rstrip()
                      for k, v in e["design"].items() if abs(v) >= SHOWN * abs(design[k]))
    return (f"raising the bound of {e['name']} by 1 % ({e['per']:.3g} {e['unit']}) changes "
            f"J by {e['J']:+.4g}" + (f" and moves {moves}" if moves else ""))


def _scenario(folder: Path, root: Path, name: str, entry: dict | None,
              relative: bool) -> dict:
    """One scenario's part of the page: its figures, modes and rules, accuracy."""
    sub = folder if not relative else folder / name
    runs = {}
    for label in ("baseline", "optimum", "last_iterate"):
        m = _read_json(sub / label / "metrics.json")
        if m is not None:
            runs[label.replace("_", " ")] = m
    judged = {label: ride_rules(r["metrics"]) for label, r in runs.items()}
    first = next(iter(judged.values()), [])
    rules = [{**rule, "judged": [judged[label][i] for label in judged]}
             for i, rule in enumerate(first)]
    table: dict[tuple, list] = {}
    speeds: list[str] = []
    for r in _read_csv(sub / "dampers.csv"):
        table.setdefault((r["design"], r["axle"], r["direction"]), []).append(
            float(r["force_per_damper_N"]))
        speeds += [r["speed_m_per_s"]] if r["speed_m_per_s"] not in speeds else []
    return {"name": name, "entry": entry or {}, "runs": runs, "rules": rules,
            "figures": _figures(sub, root) if relative else [],
            "damper_table": [{"design": d, "axle": a, "direction": w, "forces": f}
                             for (d, a, w), f in table.items()],
            "damper_speeds": speeds, "springs": _read_csv(sub / "springs.csv")}


def _pareto(folder: Path, root: Path) -> dict | None:
    data = _read_json(folder / "pareto.json")
    if data is None:
        return None
    rows = [r for r in _read_csv(folder / "pareto.csv") if r.get("on_front") == "True"]
    obj = data["objectives"]
    names = list(design_names(data["front"]["designs"][0])) if data["front"]["designs"] \
        else []
    return {"data": data, "figures": _figures(folder, root), "objectives": obj,
            "names": names, "rows": [{"id": r["id"], "kind": r["kind"],
                                      "knee": data["knee"] is not None
                                      and r["id"] == data["knee"]["id"],
                                      **{k: float(r[k]) for k in (*names, *obj)}}
                                     for r in rows]}


def report_context(folder: Path) -> dict:
    """Everything the page shows, read from the bundle's files."""
    folder = Path(folder)
    summary = _read_json(folder / "summary.json")
    pareto = _pareto(folder / "pareto", folder) or _pareto(folder, folder)
    relative = bool(summary and summary["metrics_are"] != "SI")
    if summary is not None:
        cfg = summary["config"]
        key = "optimum" if "optimum" in summary else "last_iterate"
        base, opt = summary["baseline"], summary[key]
        scen = {n: _scenario(folder, folder, n, e, relative)
                for n, e in summary["scenarios"].items()}
    else:  # a simulate bundle (each scenario's metrics.json) or a sweep's alone
        cfg, key, opt = None, None, None
        subs = [folder] if (folder / "baseline").is_dir() else sorted(
            p for p in folder.iterdir() if (p / "baseline").is_dir())
        relative = bool(subs) and subs != [folder]
        scen = {p.name if relative else "study": _scenario(folder, folder, p.name, None,
                                                            relative) for p in subs}
        first = next(iter(scen.values()))["runs"].get("baseline", {}) if scen else {}
        if pareto is not None and not first:  # the sweep's baseline
            first = {"design": pareto["data"]["baseline"]["design"], "metrics": {}}
        base = {"design": first.get("design", {}), "metrics": first.get("metrics", {})}
    names = list(design_names(base["design"])) if base.get("design") else []
    used = list((cfg or {}).get("optimize", {}).get("weights", {}))
    limited = list((cfg or {}).get("optimize", {}).get("constraints", {}) or {})
    mets = [k for k in dict.fromkeys([*TABLE_METRICS, *used, *limited])
            if k in base.get("metrics", {})]
    sens = (summary or {}).get("sensitivity") or {}
    # the provenance: the manifest once written, before that the files' own copy of it
    meta = (_read_json(folder / "manifest.json") or summary or (pareto or {}).get("data")
            or next(iter(next(iter(scen.values()))["runs"].values()), {}))
    metric_rows = _design_rows(base["metrics"], opt and opt["metrics"], relative, mets)
    if opt:
        metric_rows += _design_rows({"J": base["J"]}, {"J": opt["J"]}, False, ["J"])
    smoothed = any((e.get("entry") or {}).get("accuracy", {}).get("smoothing")
                   for e in scen.values())
    cfg_name = (cfg or (pareto or {}).get("data", {}).get("config") or {}).get("name")
    top = _figures(folder, folder)
    if pareto is not None:  # a sweep's own bundle: its figures are in its section
        top = [f for f in top if f not in pareto["figures"]]
    return {
        "title": cfg_name or folder.name, "manifest": meta, "summary": summary,
        "smoothed": smoothed,
        "config": cfg, "key": key, "relative": relative,
        "design_rows": _design_rows(base["design"], opt and opt["design"], False, names),
        "metric_rows": metric_rows,
        "limits": [{**e, "words": _limit_words(e, opt["design"])}
                   for e in sens.get("limits", [])],
        "parameters": sens.get("parameters", []), "scenarios": scen,
        "top_figures": top, "pareto": pareto,
        "warnings": (summary or {}).get("warnings", []),
    }


def page_template() -> jinja2.Template:
    """The page's template, compiled (jinja2's parse and code generation: 0.1 s, which a
    run spends while its figures are drawn)."""
    import jinja2  # only where a page is written

    env = jinja2.Environment(loader=jinja2.PackageLoader("halfcar_opt.output", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _num
    return env.get_template("report.html.j2")


def render_report(folder: Path, page: jinja2.Template | None = None) -> str:
    """The page's HTML for the bundle in ``folder`` (``page``: :func:`page_template`'s,
    compiled now if not given)."""
    return (page if page is not None else page_template()).render(**report_context(folder))


def _num(x: Any, digits: int = 5) -> str:
    """A number for a table: ``digits`` significant figures, a dash for none."""
    if x is None or x == "":
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | float):
        return f"{x:.{digits}g}"
    return str(x)


def write_report(folder: Path, page: jinja2.Template | None = None) -> Path:
    """Write ``report.html`` into the bundle ``folder`` and return its path (``page``: as
    :func:`render_report`)."""
    path = Path(folder) / "report.html"
    path.write_text(render_report(folder, page), encoding="utf-8")
    return path


def rebuild_report(folder: Path, quiet: bool = False) -> int:
    """``halfcar-opt report BUNDLE``: rewrite ``report.html`` of a bundle of ours from its
    files, and list it in the manifest (a bundle written before reports had none).

    Raises
    ------
    ConfigError
        ``BUNDLE``: not a bundle halfcar-opt wrote (nothing is written).
    """
    folder = Path(folder)
    man = read_manifest(folder)
    if man is None:
        raise ConfigError("BUNDLE", f"{folder} is not a halfcar-opt bundle (no {MANIFEST} "
                          "of ours); nothing written")
    path = write_report(folder)
    if "report.html" not in man["files"]:
        man["files"] = sorted([*man["files"], "report.html"])
        write_json(folder / MANIFEST, man)
    if not quiet:
        print(f"wrote {path}")
    return 0
