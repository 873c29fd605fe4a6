"""Bad input stops with one line naming the key path, exit code 2, and writes nothing."""

import subprocess
import sys

import pytest
import yaml
from conftest import CONFIGS, config_dict

from halfcar_opt.cli import main
from halfcar_opt.config.config import ConfigError, config_from_dict, load_config


@pytest.mark.parametrize("name", ["avalon", "avalon_paper", "sldemo"])
def test_shipped_configs_load(name):
    cfg = load_config(CONFIGS / f"{name}.yaml")
    assert cfg.name == name


def test_avalon_configs_carry_model_md_default_problem():
    for name in ("avalon", "avalon_paper"):
        o = load_config(CONFIGS / f"{name}.yaml").optimize
        assert o.weights == pytest.approx({"a_rms": 1 / 3, "l_rms": 1 / 3, "d_max": 1 / 3})
        assert o.bounds == {"Kf": (15000, 80000), "Kr": (15000, 80000),
                            "Cf": (500, 8000), "Cr": (500, 8000)}
        assert {k: (v.min, v.max) for k, v in o.constraints.items()} == {
            "d_max": (None, 0.10), "static_defl_f": (None, 0.15), "static_defl_r": (None, 0.15)}


def _set(d, path, value):
    *head, last = path.split(".")
    for k in head:
        d = d[k]
    if value is _DELETE:
        del d[last]
    else:
        d[last] = value


_DELETE = object()

BAD = [
    ("vehicle.mass", -5, "vehicle.mass: must be > 0, got -5"),
    ("road.kind", "hmp", "road.kind: unknown 'hmp', expected one of circular_hump, cosine_hump, "
     "step, table"),
    ("vehicle.masss", 1, "vehicle.masss: unknown key, expected one of mass, Iyy,"),
    ("vehicle.Iyy", _DELETE, "vehicle.Iyy: missing required key"),
    ("vehicle.Kf", "stiff", "vehicle.Kf: expected a number, got str 'stiff'"),
    ("vehicle.Cf", True, "vehicle.Cf: expected a number, got bool True"),
    ("vehicle.Cr", -1.0, "vehicle.Cr: must be >= 0, got -1"),
    ("vehicle.kt", _DELETE, "vehicle.kt: missing required key for model tyre"),
    ("model", "quarter", "model: unknown 'quarter', expected one of rigid, tyre"),
    ("road.height", 0.6, "road.height: a circular hump is at most a half circle"),
    ("road.ramp", 0.1, "road.ramp: not used by kind circular_hump"),
    ("scenario.dt", 20.0, "scenario.dt: step 20 s exceeds the horizon T = 10 s"),
    ("scenario.T", ".inf", "scenario.T: expected a number"),
    ("optimize.weights", {"a_rms": -1}, "optimize.weights.a_rms: must be >= 0, got -1"),
    ("optimize.weights", {"comfort": 1}, "optimize.weights: unknown 'comfort', expected one of"),
    ("optimize.bounds", {"Kf": [9, 1]}, "optimize.bounds.Kf: need 0 < lower < upper"),
    ("optimize.bounds", {"Kf": [1]}, "optimize.bounds.Kf: expected a list of 2 values, got 1"),
    ("optimize.constraints", {"d_max": {}}, "optimize.constraints.d_max: give min, max or both"),
    ("optimize.constraints", {"d_max": {"max": 0.1, "maxx": 1}},
     "optimize.constraints.d_max.maxx: unknown key, expected one of min, max"),
    ("optimize.bounds", {"Kf": [40000, 80000]}, "vehicle.Kf: 36400 outside optimize.bounds.Kf"),
    ("optimize.shooting_steps", 0, "optimize.shooting_steps: expected 'auto' or a whole "
     "number >= 1, got 0"),
    ("optimize.shooting_steps", 2.5, "optimize.shooting_steps: expected 'auto' or a whole "
     "number >= 1, got 2.5"),
    ("optimize.shooting_steps", "max", "optimize.shooting_steps: expected 'auto' or a whole"),
    # physically impossible: RK4 cannot take the step (the 11.5 Hz wheel hop), or the
    # horizon ends before the rear axle has crossed the hump (6.907 s, and the tyre's
    # footprint its half-length a = 0.09 m later: 6.929 s)
    ("scenario.dt", 0.05, "scenario.dt: 0.05 s is beyond RK4's stability limit for the "
     "vehicle's design"),
    ("scenario.dt", 0.02, "scenario.dt: 0.02 s is beyond RK4's stability limit for the "
     "design box"),
    ("scenario.T", 5.0, "scenario.T: the horizon 5 s ends before the last input event at "
     "6.929 s"),
    ("scenario.T", 6.1, "scenario.T: the horizon 6.1 s ends before the last input event"),
]


@pytest.mark.parametrize(("path", "value", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_value_names_key_path_and_reason(tmp_path, capsys, path, value, message):
    d = config_dict("avalon")
    _set(d, path, value)
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(d))
    out = tmp_path / "out"
    assert main([str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("halfcar-opt: error: " + message), err
    assert len(err.splitlines()) == 1
    assert not out.exists()


def test_rigid_model_step_limit_names_the_largest_usable_step(tmp_path, capsys):
    d = config_dict("avalon_paper")
    d["scenario"]["dt"] = 0.3  # once "improved J by 94.7 %" on meaningless numbers
    out = tmp_path / "out"
    assert main([str(_write(tmp_path, d)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "scenario.dt: 0.3 s is beyond RK4's stability limit" in err and "use dt <=" in err
    assert not out.exists()


def _write(tmp_path, d):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump(d))
    return cfg


def test_yaml_scientific_notation_is_a_number():
    d = config_dict("avalon_paper")
    d["scenario"]["dt"] = "1e-3"  # how PyYAML reads an unquoted 1e-3
    assert config_from_dict(d).scenario.dt == 1e-3


def test_step_ramp_defaults_and_table_file_must_exist(tmp_path):
    d = config_dict("sldemo")
    del d["road"]["ramp"]
    assert config_from_dict(d).road.ramp == 0.05
    d["road"] = {"kind": "table", "file": "missing.csv", "speed": 5.0}
    with pytest.raises(ConfigError, match=r"road.file: no such file"):
        config_from_dict(d, base=tmp_path)


def test_broken_yaml_and_missing_file_exit_2_without_traceback(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("vehicle: [1, 2\n")
    for arg in (str(bad), str(tmp_path / "nope.yaml")):
        r = subprocess.run([sys.executable, "-m", "halfcar_opt.cli", arg],
                           capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode == 2
        assert "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
