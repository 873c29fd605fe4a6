"""Sensitivities of an optimum from the KKT system, against finite differences of re-solves.

Each re-solve keeps the original normalisers (the objective's meaning), as the KKT
derivative does. The differences are central with a step of 1e-3 of the number: the
active set holds over it (a larger step can cross a change of active set, where the
derivative is one-sided), and IPOPT's tolerance of 1e-9 makes their noise ~1e-6.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.names import DESIGN_NAMES
from halfcar_opt.nlp.sensitivity import parameters, perturbed, sensitivities
from halfcar_opt.study.study import Study
from tests.test_loadcases import BASE, FULL

REL = 0.01  # the acceptance: 1 %
FD_STEP = 1e-3


def _close(kkt: dict, fd: dict, what: str) -> None:
    # 1 % of the largest change; a change below 1e-3 N/m (N s/m) is none (the designs are
    # 1e3-1e5, solved to 1e-9 relative)
    scale = max(REL * max(abs(v) for v in fd.values()), 1e-3)
    for k in fd:
        assert kkt[k] == pytest.approx(fd[k], rel=REL, abs=scale), f"{what} {k}"


def _check(results: dict, solve, cfg, params) -> None:
    by = {p["name"]: p for p in results["parameters"]}
    for par in params:
        d = FD_STEP * abs(par.value)
        up, dn = solve(perturbed(cfg, par.name, d)), solve(perturbed(cfg, par.name, -d))
        assert up.success and dn.success
        fd = {k: (up.design[k] - dn.design[k]) / (2 * d) * par.per for k in DESIGN_NAMES}
        _close(by[par.name]["design"], fd, par.name)
        fdJ = (up.J - dn.J) / (2 * d) * par.per
        assert by[par.name]["J"] == pytest.approx(fdJ, rel=REL, abs=1e-9), par.name


@pytest.fixture(scope="module")
def loadcases():
    d = copy.deepcopy(BASE)
    d["payloads"] = {"full": FULL}
    d["moment"] = {"M0": 133.0, "t_on": 0.5}
    d["scenarios"] = [{"name": "slow", "road": {"speed": 2.78}},
                      {"name": "fast", "payload": "full", "road": {"speed": 5.0},
                       "constraints": {"d_max": {"max": 0.07}}}]
    cfg = config_from_dict(d)
    lc = Study(cfg)
    sol = lc.optimize()
    assert sol.success
    res = sensitivities(lc.problem(), sol, cfg, cfg.optimize.weights, lc.baseline().metrics)
    return cfg, lc, sol, res


def test_load_case_sensitivities_match_finite_differences_of_re_solves(loadcases):
    cfg, lc, _sol, res = loadcases
    names = {p.name for p in parameters(cfg)}
    assert {"vehicle.mass", "payloads.full", "scenarios.fast.road.speed",
            "scenarios.slow.road.height", "scenarios.fast.moment.M0"} <= names
    assert "fast: d_max" in [x["name"] for x in res["limits"]]
    assert res["kkt"]["relative_residual"] < 1e-8

    def solve(c):
        return Study(c, baseline=lc.baseline()).optimize()

    # one number of each kind the data maps move differently: the body (every block's
    # numbers), a payload (one block's), a speed (the grid's steps), a hump height (the
    # inputs), a moment (the inputs after t_on); the others share these code paths
    kinds = {"vehicle.mass", "payloads.full", "scenarios.fast.road.speed",
             "scenarios.slow.road.height", "scenarios.fast.moment.M0"}
    _check(res, solve, cfg, [p for p in parameters(cfg) if p.name in kinds])


def test_limit_sensitivity_matches_a_re_solve_with_the_limit_moved(loadcases):
    cfg, lc, _sol, res = loadcases
    lim = next(x for x in res["limits"] if x["name"] == "fast: d_max")
    d = FD_STEP * lim["value"]
    out = []
    for sgn in (1, -1):
        c = copy.deepcopy(cfg)
        scs = list(c.scenarios)
        fast = scs[1]
        cons = dict(fast.constraints)
        cons["d_max"] = type(cons["d_max"])(max=lim["value"] + sgn * d)
        scs[1] = dataclasses.replace(fast, constraints=cons)
        out.append(Study(dataclasses.replace(c, scenarios=tuple(scs)),
                                 baseline=lc.baseline()).optimize())
    fd = {k: (out[0].design[k] - out[1].design[k]) / (2 * d) * lim["per"] for k in DESIGN_NAMES}
    _close(lim["design"], fd, "fast: d_max")
    assert lim["J"] == pytest.approx((out[0].J - out[1].J) / (2 * d) * lim["per"], rel=REL)
    assert lim["J"] < 0  # relaxing an active limit can only help


def test_single_scenario_sensitivities_match_finite_differences():
    cfg = config_from_dict(copy.deepcopy(BASE))
    st = Study(cfg)
    base = st.evaluate(cfg.vehicle.design)
    sol = st.optimize()
    res = sensitivities(st.problem(), sol, cfg, cfg.optimize.weights, base.metrics)
    assert np.isfinite([p["J"] for p in res["parameters"]]).all()
    # the normalisers are held (the original vehicle's metrics), as the KKT derivative holds them
    _check(res, lambda c: Study(c, baseline=base).optimize(), cfg,
           [p for p in parameters(cfg) if p.name in ("vehicle.mass", "road.speed")])
