"""The command line writes complete bundles, only complete ones, and only where nothing of
the user's can be lost; each subcommand has its own options and help."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, config_dict

from halfcar_opt.cli import main
from halfcar_opt.config.config import config_from_dict
from halfcar_opt.output.bundle import MANIFEST, bundle, read_timeseries
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

FIGURES = {"inputs.png", "compare_wheel_forces.png", "compare_body_rates.png",
           "compare_deflections.png", "compare_body_acceleration.png",
           "compare_wheel_forces_zoom.png"}


def _write(tmp_path, d, name="c.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(d))
    return path


def _tree(folder):
    """Every file below ``folder`` with its bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_simulate_writes_the_baseline_bundle(tmp_path, capsys):
    out = tmp_path / "bundle"
    assert main(["simulate", str(CONFIGS / "avalon.yaml"), "--out", str(out)]) == 0
    assert "a_rms" in capsys.readouterr().out
    assert {p.name for p in (out / "baseline").iterdir()} == {
        "timeseries.csv", "metrics.json", "frequency_response.csv"}
    assert FIGURES <= {p.name for p in out.iterdir()}  # the scenario's figures
    assert {"report.html", "dampers.csv", "springs.csv"} <= {p.name for p in out.iterdir()}
    meta = json.loads((out / "baseline" / "metrics.json").read_text())
    assert set(meta["design"]) == {"Kf", "Kr", "Cf", "Cr"}
    assert {"a_rms", "l_rms", "d_max", "peak_zdd", "min_tyre_load"} <= set(meta["metrics"])
    assert meta["config"]["model"] == "tyre" and meta["version"]
    ts = read_timeseries(out / "baseline" / "timeseries.csv")
    assert {"t", "z", "z_uf", "h_f", "h_r", "zdd", "T_f", "d_r"} <= set(ts)
    # the CSV carries the simulated run: its peak deflection is the reported d_max
    d = np.max(np.abs(np.concatenate([ts["d_f"], ts["d_r"]])))
    assert d == pytest.approx(meta["metrics"]["d_max"], rel=1e-8)
    # the manifest lists exactly what the bundle holds
    man = json.loads((out / MANIFEST).read_text())
    assert man["tool"] == "halfcar-opt" and man["command"] == "simulate"
    listed = {p.relative_to(out).as_posix() for p in out.rglob("*")} - {MANIFEST}
    assert set(man["files"]) == listed


def test_failed_write_leaves_the_old_bundle_whole(tmp_path):
    dest = tmp_path / "b"
    with bundle(dest) as d:
        (d / "a.txt").write_text("old")
    with pytest.raises(RuntimeError), bundle(dest) as d:
        (d / "a.txt").write_text("new, half-written")
        raise RuntimeError("disk full")
    assert (dest / "a.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["b"]


def _user_folder(tmp_path):
    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "precious.txt").write_text("keep")
    return mine


def _bundle_with_extra(tmp_path):
    b = tmp_path / "ours"
    with bundle(b) as d:
        (d / "a.txt").write_text("ours")
    (b / "notes.txt").write_text("the user's")
    return b


def _inside_bundle(tmp_path):
    b = tmp_path / "outer"
    with bundle(b) as d:
        (d / "sub").mkdir()
    return b / "sub" / "new"


def _a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("keep")
    return f


REFUSED = [
    (_user_folder, "is not a halfcar-opt bundle"),
    (_bundle_with_extra, "holds 'notes.txt', which halfcar-opt did not write"),
    (_inside_bundle, "bundles do not nest"),
    (_a_file, "exists and is not a folder"),
    (lambda tmp: _a_file(tmp) / "below", "cannot write in"),
    (lambda tmp: tmp, "the working folder"),
]


@pytest.mark.parametrize(("make", "reason"), REFUSED, ids=[r[1][:24] for r in REFUSED])
@pytest.mark.parametrize("command", ["simulate", "run", "pareto"])
def test_out_refuses_anything_not_ours_and_loses_nothing(tmp_path, monkeypatch, capsys,
                                                         make, reason, command):
    monkeypatch.chdir(tmp_path)
    dest = make(tmp_path)
    before = _tree(tmp_path)
    rc = main([command, str(CONFIGS / "sldemo.yaml"), "--out", str(dest), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith("halfcar-opt: error: --out: ") and reason in err, err
    assert len(err.splitlines()) == 1
    assert _tree(tmp_path) == before  # not a byte changed, nothing added


def test_out_dot_is_refused_from_a_fresh_process(tmp_path):
    r = subprocess.run([sys.executable, "-m", "halfcar_opt.cli", "simulate",
                        str(CONFIGS / "sldemo.yaml"), "--out", "."], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []  # no .tmp-* left behind


def test_a_bundle_of_ours_is_replaced_whole(tmp_path):
    out = tmp_path / "b"
    cfg = str(CONFIGS / "sldemo.yaml")
    assert main(["simulate", cfg, "--out", str(out), "--quiet"]) == 0
    first = json.loads((out / MANIFEST).read_text())["created"]
    (out / "inputs.png").unlink()  # the user may remove our files
    assert main(["simulate", cfg, "--out", str(out), "--quiet"]) == 0
    assert (out / "inputs.png").exists()
    assert json.loads((out / MANIFEST).read_text())["created"] >= first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no .old-*, no .tmp-*


def test_commands_write_separate_bundles_that_never_mix(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    d = config_dict("avalon_paper")
    d["scenario"]["dt"] = 0.005
    d["name"] = "st"
    cfg = str(_write(tmp_path, d))
    assert main([cfg, "--quiet"]) == 0
    run = _tree(tmp_path / "results" / "st")
    assert "summary.json" in run and "compare_deflections.png" in run
    assert main(["simulate", cfg, "--quiet"]) == 0
    assert _tree(tmp_path / "results" / "st") == run  # the run's bundle is untouched
    sim = _tree(tmp_path / "results" / "st-simulate")
    assert "summary.json" not in sim and "baseline/timeseries.csv" in sim


def test_measured_table_profile_reproduces_the_circular_hump(tmp_path):
    s = np.linspace(0.0, 0.9, 91)  # 1 cm knots
    R = 1.0625
    h = np.sqrt(R**2 - (s - 0.45) ** 2) - (R - 0.1)
    h[[0, -1]] = 0.0
    table = tmp_path / "hump.csv"
    table.write_text("s,h\n" + "\n".join(f"{a:.12g},{b:.12g}" for a, b in zip(s, h, strict=True)))
    d = config_dict("avalon_paper")
    p = design_vector(config_from_dict(d).vehicle.design)
    arc = Study(config_from_dict(d)).metrics(p)
    d["road"] = {"kind": "table", "file": "hump.csv", "speed": d["road"]["speed"],
                 "t_start": 6.0}
    tab = Study(config_from_dict(d, base=tmp_path)).metrics(p)
    # 1 cm chords of a 1.06 m arc: slope error <= ds / (2R) ~ 0.5 %
    for k in ("a_rms", "l_rms", "d_max"):
        assert tab[k] == pytest.approx(arc[k], rel=0.02), k


def test_malformed_table_is_a_config_error(tmp_path, capsys):
    (tmp_path / "bad.csv").write_text("s,h\n0,0\n0.5,abc\n")
    d = config_dict("avalon_paper")
    d["road"] = {"kind": "table", "file": "bad.csv", "speed": 4.0, "t_start": 1.0}
    assert main(["simulate", str(_write(tmp_path, d)), "--out", str(tmp_path / "o")]) == 2
    assert "road.file:" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


BAD_OPTIONS = [
    (["pareto", "--workers", "0"], "--workers: must be >= 1, got 0"),
    (["pareto", "--workers", "-2"], "--workers: must be >= 1, got -2"),
    (["run", "--workers", "two"], "--workers: expected a whole number"),
    (["run", "--csv-every", "0"], "--csv-every: must be >= 1, got 0"),
    (["simulate", "--csv-every", "-3"], "--csv-every: must be >= 1, got -3"),
    (["simulate", "--resume"], "unrecognized arguments: --resume"),
    (["simulate", "--dask", "local"], "unrecognized arguments: --dask"),
    (["pareto", "--csv-every", "5"], "unrecognized arguments: --csv-every"),
]


@pytest.mark.parametrize(("args", "message"), BAD_OPTIONS,
                         ids=[" ".join(a) for a, _ in BAD_OPTIONS])
def test_bad_option_is_one_line_and_exit_2(tmp_path, args, message):
    cmd, *opts = args
    r = subprocess.run([sys.executable, "-m", "halfcar_opt.cli", cmd,
                        str(CONFIGS / "sldemo.yaml"), *opts], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert list(tmp_path.iterdir()) == []


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "halfcar_opt.cli", *args],
                          capture_output=True, text=True)


def test_each_subcommand_has_its_own_help_with_exit_codes_and_config_docs():
    helps = {c: _cli(c, "--help").stdout for c in ("run", "simulate", "pareto")}
    assert len(set(helps.values())) == 3
    for text in helps.values():
        assert "exit codes" in text and "130" in text and "Config reference" in text
    assert "[--resume]" in helps["pareto"] and "[--resume]" not in helps["simulate"]
    assert "[--csv-every N]" in helps["simulate"] and "--csv-every" not in helps["pareto"]
    from halfcar_opt import __version__

    assert _cli("--version").stdout.strip() == f"halfcar-opt {__version__}"


def test_empty_config_says_the_file_is_empty(tmp_path):
    (tmp_path / "empty.yaml").write_text("# nothing yet\n")
    r = _cli(str(tmp_path / "empty.yaml"))
    assert r.returncode == 2 and "empty.yaml: the file is empty" in r.stderr


def test_importing_the_package_and_its_plots_leaves_matplotlib_alone():
    code = ("import matplotlib; b = matplotlib.get_backend(); import halfcar_opt.output.plots, "
            "halfcar_opt.commands; assert matplotlib.get_backend() == b, b; "
            "import sys; assert 'matplotlib.pyplot' not in sys.modules")
    env = {**os.environ, "MPLBACKEND": "svg"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr


def test_a_refused_run_leaves_no_folder_behind(tmp_path, monkeypatch, capsys):
    # the default bundle goes to results/<name>/: a run refused for bad input (here a
    # step RK4 cannot take) must not have created results/ first
    monkeypatch.chdir(tmp_path)
    d = config_dict("avalon")
    d["scenario"]["dt"] = 0.05
    cfg = _write(tmp_path, d)
    assert main([str(cfg)]) == 2
    assert "scenario.dt" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml"]


def test_main_restores_the_callers_signal_handlers(tmp_path):
    import signal

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    assert main(["simulate", str(CONFIGS / "sldemo.yaml"), "--out", str(tmp_path / "b"),
                 "--quiet"]) == 0
    assert {s: signal.getsignal(s) for s in before} == before
