"""The NLP's Jacobian and Hessian assembled interval by interval (nlp/derivatives.py) are
CasADi's own automatic derivatives of the same NLP: the same sparsity, the same values
to rounding, on every kind of problem (rigid and tyre models, the real car's smoothed
parts, seats with their filters, several blocks with ties and aggregates, the worst
case's epigraph, a block of exact statistics without shooting)."""

import casadi as ca
import numpy as np
import pytest
from conftest import config_dict, linear_car

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.study.study import Study


def _paper():
    return config_dict("avalon_paper")


def _real_seated():
    d = config_dict("avalon")
    d["seats"] = [{"name": "driver", "x": -0.12}]
    d["optimize"]["weights"] = {"a_wz": 0.5, "vdv": 0.2, "d_max": 0.3}
    d["scenario"]["dt"] = 0.005  # the car's own step (the filters are integrated exactly)
    # the hump, both wheels' lift-off and the moment in 3.5 s (not 10): the derivatives'
    # structure is the same on a shorter horizon, and CasADi's own take a third the time
    d["scenario"]["T"], d["road"]["t_start"], d["moment"]["t_on"] = 3.5, 1.0, 0.5
    return d


def _two_cases(aggregate):
    d = _paper()
    d["scenarios"] = [{"name": "slow", "road": {"speed": 10 / 3.6}},
                      {"name": "fast", "road": {"speed": 20 / 3.6}}]
    d["optimize"]["aggregate"] = aggregate
    d["optimize"]["constraints"]["a_rms"] = {"max": 0.99}
    return d


def _exact_statistics():
    d = linear_car(config_dict("avalon"))
    d["moment"] = {"M0": 0.0, "t_on": 0.0}
    d["road"] = {"kind": "iso8608", "class": "B", "speed": 20.0, "fade": 10.0}
    d["scenario"] = {"T": 3.0, "dt": "auto"}
    d["optimize"]["weights"] = {"a_rms": 0.5, "l_rms": 0.5}
    d["optimize"]["constraints"] = {"d_max": None, "static_defl_f": {"max": 0.15}}
    return d


CASES = {"rigid": _paper, "real_car_seated": _real_seated,
         "weighted_sum": lambda: _two_cases("weighted_sum"),
         "worst_case": lambda: _two_cases("worst_case"), "exact_statistics": _exact_statistics}


@pytest.mark.parametrize("case", list(CASES))
def test_assembled_derivatives_are_casadis_own(case):
    d = CASES[case]()
    d.pop("pareto", None)
    prob = Study(config_from_dict(d)).problem()
    # the reference: CasADi's own derivatives of the whole NLP (the exact statistics from
    # their definition, not from the design kernels' derivatives)
    ref = {k: v for k, v in prob.expressions(kernels=False).items() if k in ("x", "p", "f", "g")}
    auto = ca.nlpsol("auto", "ipopt", ref, {"ipopt": {"print_level": 0, "sb": "yes"},
                                            "print_time": False})
    ours = prob.solver
    rng = np.random.default_rng(7)
    x = 1 + 0.1 * rng.standard_normal(prob.n_var)
    c = rng.random(prob._nlp["p"].numel())
    lam = rng.standard_normal(prob.n_con)
    for name, args in (("nlp_jac_g", (x, c)), ("nlp_hess_l", (x, c, 0.7, lam))):
        a, b = auto.get_function(name)(*args), ours.get_function(name)(*args)
        a, b = (a if isinstance(a, tuple) else (a,)), (b if isinstance(b, tuple) else (b,))
        for A, B in zip(a, b, strict=True):
            A, B = ca.DM(A), ca.DM(B)
            assert A.shape == B.shape, name
            assert A.sparsity() == B.sparsity(), name  # IPOPT sees the same structure
            scale = max(float(ca.norm_inf(A)), 1.0)
            assert float(ca.norm_inf(A - B)) <= 1e-12 * scale, name
