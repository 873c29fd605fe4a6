"""The dampers' rebound ratios ``Rf, Rr`` as design variables (docs/model.md, "Where the
real car is not linear"): the optimum against a grid search polished by Nelder-Mead on
the exact simulator, a design's ratios against the event-located reference with the
same ratios in the config, the result names, bad keys."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import config_dict
from reference import Reference
from scipy.optimize import minimize

from halfcar_opt import api
from halfcar_opt.config.config import ConfigError, config_from_dict
from halfcar_opt.model.metrics import objective_value
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study


def ratio_car() -> dict:
    """The Avalon (tyre model, linear tyre: no wheel lifts, so the exact simulator's only
    switches are the dampers') with asymmetric dampers, over the hump at 1 s; the springs
    and damper means held within 1e-4 of the vehicle's, the ratios free in [1, 4], no
    limits: J over (Rf, Rr) alone, which a grid can search."""
    d = config_dict("avalon")
    for k in ("pareto", "bump_stops"):
        d.pop(k, None)
    d["vehicle"] = {k: v for k, v in d["vehicle"].items() if k != "contact_length"}
    d["vehicle"]["contact"] = "linear"
    d["dampers"] = {"front": {"rebound_ratio": 2.5}, "rear": {"rebound_ratio": 2.5}}
    d["scenario"] = {"T": 4.0, "dt": 0.004, "tol": 1e-4}
    d["road"] = {**d["road"], "t_start": 1.0}
    d["moment"] = {"M0": 0.0}
    v = d["vehicle"]
    box = {k: [v[k] * (1 - 1e-4), v[k] * (1 + 1e-4)] for k in ("Kf", "Kr", "Cf", "Cr")}
    d["optimize"] = {"bounds": {**box, "Rf": [1.0, 4.0], "Rr": [1.0, 4.0]},
                     "constraints": {"d_max": None, "static_defl_f": None,
                                     "static_defl_r": None}}
    return d


@pytest.fixture(scope="module")
def ratios():
    cfg = config_from_dict(ratio_car())
    st = Study(cfg)
    return cfg, st, api.optimize(cfg, study=st)


def test_the_optimal_ratios_match_a_polished_grid_search(ratios):
    cfg, st, opt = ratios
    assert opt.success and tuple(opt.optimum.design) == ("Kf", "Kr", "Cf", "Cr", "Rf", "Rr")
    p = design_vector(opt.optimum.design)
    base = st.baseline().metrics

    def J(r: np.ndarray) -> float:  # the exact simulator's J, springs and means the NLP's
        return objective_value(st.metrics(np.r_[p[:4], r]), cfg.optimize.weights, base)

    g = np.linspace(1.0, 4.0, 5)
    grid = np.array([[J(np.array([a, b])) for b in g] for a in g])
    i, j = np.unravel_index(grid.argmin(), grid.shape)
    # the simplex starts at half the grid's spacing around its best node (106 of the
    # exact simulator's runs where scipy's default simplex and fatol 1e-9 took 173, to the
    # same ratios within 1e-5)
    x0 = np.array([g[i], g[j]])
    step = np.where(x0 < 2.5, 0.375, -0.375)  # into the box
    ref = minimize(J, x0, method="Nelder-Mead", bounds=[(1.0, 4.0)] * 2,
                   options={"xatol": 1e-3, "fatol": 1e-8,
                            "initial_simplex": x0 + np.vstack([np.zeros(2), np.diag(step)])})
    # the ratios are interior here, and the optimum is where the front's and the rear's
    # deflection peaks trade (a kink of J in Rr): the NLP's epigraph finds it exactly, the
    # polished search to its simplex size
    assert 1.0 < ref.x[0] < 4.0 and 1.0 < ref.x[1] < 4.0
    assert p[4:] == pytest.approx(ref.x, abs=3e-3)
    # the NLP's optimum is no worse than the search's, to the smoothing and grid error
    # that the accuracy control keeps below tol
    assert J(p[4:]) <= ref.fun * (1 + cfg.scenario.tol)
    assert J(p[4:]) < grid.min()
    # the reported J is the exact simulator's at the optimum's design
    assert opt.J == pytest.approx(objective_value(st.metrics(p), cfg.optimize.weights, base),
                                  rel=1e-12)


def test_a_designs_ratios_are_the_cars_ratios():
    # Rf, Rr of a design set the dampers as the config's rebound_ratio does: the same
    # simulator's metrics to round-off, and the integrals against the event-located
    # reference of that config (the peaks there agree to their samples' spacing only)
    d = ratio_car()
    cfg = config_from_dict(copy.deepcopy(d))
    got = Study(cfg).metrics(np.r_[design_vector(cfg.vehicle.design), 1.6, 3.2])
    d["dampers"] = {"front": {"rebound_ratio": 1.6}, "rear": {"rebound_ratio": 3.2}}
    del d["optimize"]["bounds"]["Rf"], d["optimize"]["bounds"]["Rr"]
    fixed = config_from_dict(d)
    p = design_vector(fixed.vehicle.design)
    same = Study(fixed).metrics(p)
    for k in ("a_rms", "l_rms", "d_max", "peak_zdd", "min_tyre_load"):
        assert got[k] == pytest.approx(same[k], rel=1e-12), k
    want = Reference(fixed).metrics(p)
    for k in ("a_rms", "l_rms", "rms_defl"):
        assert got[k] == pytest.approx(want[k], rel=2e-5), k


def test_the_baseline_carries_the_vehicles_ratios():
    cfg = config_from_dict(ratio_car())
    assert cfg.design["Rf"] == cfg.design["Rr"] == 2.5
    d = ratio_car()
    del d["dampers"]  # symmetric dampers: the baseline's ratios are 1
    assert config_from_dict(d).design["Rf"] == 1.0


@pytest.mark.parametrize("edit, path", [
    (lambda d: d["optimize"]["bounds"].pop("Rr"), "optimize.bounds.Rr"),
    (lambda d: d["optimize"]["bounds"].update(Rf=[0.0, 3.0]), "optimize.bounds.Rf"),
    (lambda d: d["optimize"]["bounds"].update(Rf=[3.0, 4.0]), "dampers.front.rebound_ratio"),
    (lambda d: d["optimize"]["bounds"].update(Rx=[1.0, 2.0]), "optimize.bounds"),
    (lambda d: d["optimize"].update(start={"Rr": 5.0}), "optimize.start.Rr"),
    (lambda d: d.update(scenarios=[{"name": "a", "dampers": {"rear": {"rebound_ratio": 2.0}}}]),
     "scenarios[0].dampers.rear.rebound_ratio"),
])
def test_bad_ratio_keys_are_refused_with_their_key_path(edit, path):
    d = ratio_car()
    edit(d)
    with pytest.raises(ConfigError) as e:
        config_from_dict(d)
    assert e.value.path == path


def test_a_ratio_is_a_design_name_only_where_it_is_free():
    d = ratio_car()
    del d["optimize"]["bounds"]["Rf"], d["optimize"]["bounds"]["Rr"]
    cfg = config_from_dict(d)
    assert "Rf" not in cfg.design
    with pytest.raises(ConfigError) as e:
        api.design_of(cfg, {"Rf": 2.0})
    assert e.value.path == "design.Rf"
    free = config_from_dict(ratio_car())
    with pytest.raises(ConfigError) as e:
        api.design_of(free, {"Rr": -1.0})
    assert e.value.path == "design.Rr"
    assert api.design_of(free, {"Rr": 3.0})["Rr"] == 3.0
