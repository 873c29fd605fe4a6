"""The physics checks refuse exactly what RK4 cannot do and what misses the event."""

import dataclasses

import numpy as np
import pytest
from conftest import CONFIGS, config_dict

from halfcar_opt import ConfigError, load_config
from halfcar_opt.config.config import config_from_dict
from halfcar_opt.model.road import road_input
from halfcar_opt.model.vehicle import build_model
from halfcar_opt.numerics.checks import largest_stable_step, rk4_stable_radius, settling_time
from halfcar_opt.numerics.integrate import Simulator, make_grid
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study


def test_rk4_stability_region_meets_its_textbook_extent():
    # |1 + z + z^2/2 + z^3/6 + z^4/24| = 1 at z = -2.7853 (real axis) and z = 2 sqrt(2) i
    assert rk4_stable_radius(-1 + 0j) == pytest.approx(2.785293563, abs=1e-8)
    assert rk4_stable_radius(1j) == pytest.approx(2 * np.sqrt(2), abs=1e-8)


@pytest.mark.parametrize("name", ["avalon", "avalon_paper"])
def test_reported_step_limit_is_where_the_free_response_starts_to_grow(name):
    # a free response on a uniform grid (no road, no moment): just below the limit it
    # decays, just above it the fastest mode grows by |R(h lambda)| > 1 per step
    d = config_dict(name)
    d["road"]["t_start"] = 1e4
    d["moment"] = {"M0": 0.0, "t_on": 0.0}
    cfg = config_from_dict(d)
    model = build_model(cfg.vehicle, cfg.model)
    p = design_vector(cfg.vehicle.design)
    h_max, _ = largest_stable_step(model, [p])
    x0 = np.full(model.nx, 1e-3)
    growth = {}
    for f in (0.97, 1.03):
        h = f * h_max
        grid = make_grid(road_input(cfg), 3000 * h, h)
        assert np.allclose(grid.h, h)
        x = Simulator(model, grid).run(p, x0).x
        growth[f] = np.max(np.abs(x[:, -1])) / np.max(np.abs(x0))
    assert growth[0.97] < 1.0
    assert growth[1.03] > 1e3


def test_a_horizon_too_short_to_settle_is_a_warning_kept_in_the_study():
    cfg = load_config(CONFIGS / "avalon.yaml")
    short = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, T=7.5))
    w = Study(short).warnings
    # the rear tyre's footprint leaves the hump at 6.929 s (a = 0.09 m after its axle)
    assert len(w) == 1 and w[0].startswith("scenario.T: 7.5 s leaves 0.571 s")
    assert Study(cfg).warnings == []  # the shipped horizon lets the response settle


def test_settling_time_is_four_time_constants_of_the_slowest_mode():
    # a symmetric car (Lf = Lr, equal axles) decouples: heave m z'' = -4K z - 4C z' decays
    # at 2C/m, pitch Iyy th'' = -4K L^2 th - 4C L^2 th' at 2C L^2/Iyy (both underdamped here)
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    m, Iyy, L, K, C = 1500.0, 2400.0, 1.4, 30000.0, 1500.0
    v = dataclasses.replace(cfg.vehicle, mass=m, Iyy=Iyy, Lf=L, Lr=L, Kf=K, Kr=K, Cf=C, Cr=C)
    model = build_model(v, "rigid")
    t, f = settling_time(model, design_vector(v.design))
    heave, pitch = 2 * C / m, 2 * C * L**2 / Iyy
    assert t == pytest.approx(4 / min(heave, pitch), rel=1e-12)
    slow = min((heave, 4 * K / m), (pitch, 4 * K * L**2 / Iyy))  # (decay, wn^2)
    assert f == pytest.approx(np.sqrt(slow[1] - slow[0] ** 2) / (2 * np.pi), rel=1e-12)


def test_a_config_changed_in_python_is_validated_like_a_file():
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    bad = dataclasses.replace(cfg, vehicle=dataclasses.replace(cfg.vehicle, mass=-5))
    with pytest.raises(ConfigError, match=r"^vehicle\.mass: must be > 0, got -5$"):
        Study(bad)
    typo = dataclasses.replace(cfg, road=dataclasses.replace(cfg.road, kind="hmp"))
    with pytest.raises(ConfigError, match=r"^road\.kind: unknown 'hmp'"):
        Study(typo)
