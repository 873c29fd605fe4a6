"""The command line writes complete bundles, and only complete ones."""

import json

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, config_dict

from halfcar_opt.cli import main
from halfcar_opt.config import config_from_dict
from halfcar_opt.results import bundle, read_timeseries
from halfcar_opt.study import Study, design_vector

FIGURES = {"inputs.png", "wheel_forces.png", "body_rates.png", "deflections.png",
           "body_acceleration.png", "wheel_forces_zoom.png"}


def test_simulate_writes_the_baseline_bundle(tmp_path, capsys):
    out = tmp_path / "bundle"
    assert main(["simulate", str(CONFIGS / "avalon.yaml"), "--out", str(out)]) == 0
    assert "a_rms" in capsys.readouterr().out
    files = {p.name for p in out.iterdir()}
    assert FIGURES | {"timeseries.csv", "metrics.json"} <= files
    meta = json.loads((out / "metrics.json").read_text())
    assert set(meta["design"]) == {"Kf", "Kr", "Cf", "Cr"}
    assert {"a_rms", "l_rms", "d_max", "peak_zdd", "min_tyre_load"} <= set(meta["metrics"])
    assert meta["config"]["model"] == "tyre" and meta["version"]
    ts = read_timeseries(out / "timeseries.csv")
    assert {"t", "z", "z_uf", "h_f", "h_r", "zdd", "T_f", "d_r"} <= set(ts)
    # the CSV carries the simulated run: its peak deflection is the reported d_max
    d = np.max(np.abs(np.concatenate([ts["d_f"], ts["d_r"]])))
    assert d == pytest.approx(meta["metrics"]["d_max"], rel=1e-8)


def test_failed_write_leaves_the_old_bundle_whole(tmp_path):
    dest = tmp_path / "b"
    with bundle(dest) as d:
        (d / "a.txt").write_text("old")
    with pytest.raises(RuntimeError), bundle(dest) as d:
        (d / "a.txt").write_text("new, half-written")
        raise RuntimeError("disk full")
    assert (dest / "a.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["b"]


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
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(d))
    assert main(["simulate", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "road.file:" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
