"""The optimiser converges to the true optimum: consistency, multi-start, grid search,
first-order conditions, refinement, and the failure paths.

CI runs these on the shipped problems with a coarser step where a test needs many
solves or simulations (the NLP and simulator share one discretisation at any step, so
what is checked does not depend on it); the ``slow`` marker runs them at full size.
"""

import dataclasses
import itertools

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, config_dict, one

from halfcar_opt.cli import main
from halfcar_opt.config.config import load_config
from halfcar_opt.model.metrics import metric_set, metrics_from_samples, objective_value
from halfcar_opt.names import DESIGN_NAMES
from halfcar_opt.study.optimum import solve
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

STARTS = [(0.1, 0.1, 0.1, 0.1), (0.9, 0.9, 0.9, 0.9), (0.1, 0.9, 0.9, 0.1),
          (0.9, 0.1, 0.1, 0.9), (0.5, 0.5, 0.5, 0.5), (0.3, 0.7, 0.2, 0.8)]


def study_at(name, dt=None):
    cfg = load_config(CONFIGS / f"{name}.yaml")
    if dt is not None:
        cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=dt))
    return Study(cfg)


def solved(study):
    base = study.evaluate(study.cfg.vehicle.design)
    return base, study.optimize()


@pytest.fixture(scope="module")
def coarse():
    """The Avalon paper problem on the 20 ms step that dt: auto chooses for it (its error
    estimate is 5e-6), solved once."""
    st = study_at("avalon_paper", 0.02)
    base, sol = solved(st)
    return st, base, sol


def feasible(study, metrics, p):
    lim = study.scenario_limits[0]
    o = study.cfg.optimize
    inside = all(o.bounds[k][0] <= v <= o.bounds[k][1] for k, v in zip(DESIGN_NAMES, p,
                                                                         strict=True))
    return inside and all((lo is None or metrics[k] >= lo) and (hi is None or metrics[k] <= hi)
                          for k, (lo, hi) in lim.items())


@pytest.mark.parametrize("name", ["avalon_paper", "avalon"])
def test_success_and_resimulation_reproduces_the_nlp(name):
    # the whole pipeline once (solve, check, refine while the optimum misses tol); its
    # final NLP is checked against its own discretisation, then against the exact run
    opt, st2 = solve(study_at(name), sensitivity=False)
    sol, st = opt.solution, st2
    base = st.evaluate(st.cfg.vehicle.design)
    assert sol.success, sol.status
    p = design_vector(sol.design)
    sc = one(st)
    tr = sc.nlp_simulator.run(p)
    same = metrics_from_samples(metric_set(sc.nlp_simulator.model), tr.q, tr.s_samples,
                                tr.design_values, st.cfg.scenario.T)
    # the NLP's own discretisation (the smoothed parts on its grid), gaps closed to
    # IPOPT's tolerance
    J = objective_value(same, st.cfg.optimize.weights, base.metrics)
    assert J == pytest.approx(sol.J, rel=1e-6)
    for k, v in sol.metrics.items():
        assert same[k] == pytest.approx(v, rel=1e-6), k
    assert feasible(st, same, p)
    # the exact simulator (every switch on a node): the homotopy shrinks the smoothing
    # until the NLP's metrics at its optimum are the exact ones within tol
    resim, nlp = st2.metrics(design_vector(opt.optimum.design)), opt.solution.metrics
    rep = one(st2).step
    for k, v in nlp.items():
        assert resim[k] == pytest.approx(v, rel=st.cfg.scenario.tol, abs=1e-12), k
    assert rep.smoothing_worst <= rep.tol or one(st2).delta == 0.0
    # docs/model.md: over a hump, softer is better until the static-deflection limit stops it
    assert "static_defl_f <= 0.15" in sol.active and "static_defl_r <= 0.15" in sol.active
    assert sol.J < 1.0


def _multistart(st, base):
    o = st.cfg.optimize
    sols = []
    for fr in STARTS:
        start = {k: o.bounds[k][0] + f * (o.bounds[k][1] - o.bounds[k][0])
                 for k, f in zip(DESIGN_NAMES, fr, strict=True)}
        sols.append(st.optimize(start=start))
    assert all(s.success for s in sols), [s.status for s in sols]
    J = np.array([s.J for s in sols])
    P = np.array([design_vector(s.design) for s in sols])
    assert np.max(np.abs(J / J[0] - 1)) < 1e-6, J
    assert np.max(np.abs(P / P[0] - 1)) < 1e-3, P


def test_multistart_reaches_one_optimum(coarse):
    st, base, _ = coarse
    _multistart(st, base)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["avalon_paper", "avalon"])
def test_multistart_reaches_one_optimum_full(name):
    st = study_at(name)
    _multistart(st, st.evaluate(st.cfg.vehicle.design))


def _grid_check(st, base, sol, n=6):
    o = st.cfg.optimize
    axes = [np.linspace(*o.bounds[k], n) for k in DESIGN_NAMES]
    best = np.inf
    for p in itertools.product(*axes):
        m = st.metrics(np.array(p))
        if feasible(st, m, p):
            best = min(best, objective_value(m, st.cfg.optimize.weights, base.metrics))
    assert np.isfinite(best)
    assert sol.J <= best + 1e-9


def test_optimum_beats_every_feasible_point_of_a_6x6x6x6_grid(coarse):
    _grid_check(*coarse)


@pytest.mark.slow
def test_optimum_beats_the_grid_full_tyre_model():
    st = study_at("avalon")
    _grid_check(st, *solved(st))


def test_nlp_gradient_matches_finite_differences_of_the_simulation(coarse):
    st, base, _ = coarse
    prob = st.problem()
    p = design_vector(st.cfg.vehicle.design)  # strictly inside every limit
    fixed = {k: (v, v) for k, v in st.cfg.vehicle.design.items()}
    sol = prob.solve(weights=st.cfg.optimize.weights, f_norm=base.metrics, limits={},
                     scenario_limits=st.scenario_limits, bounds=fixed,
                     w0=prob.initial_guess(one(st).nlp_simulator.run(p), p))
    assert sol.success
    b = prob.blocks[0]
    ip = b.nx + b.nq
    # with p fixed by bounds, their multipliers are -dJ/dp (sensitivity of the optimum)
    grad_nlp = -sol.lam_x[ip:ip + 4] / b.p_ref
    grad_fd = []
    for i in range(4):
        e = np.zeros(4)
        e[i] = 1e-4 * p[i]
        Jp = objective_value(st.metrics(p + e), st.cfg.optimize.weights, base.metrics)
        Jm = objective_value(st.metrics(p - e), st.cfg.optimize.weights, base.metrics)
        grad_fd.append((Jp - Jm) / (2 * e[i]))
    np.testing.assert_allclose(grad_nlp, grad_fd, rtol=1e-5)


def test_no_small_feasible_step_improves_the_optimum(coarse):
    st, base, sol = coarse
    p = design_vector(sol.design)
    J0 = objective_value(st.metrics(p), st.cfg.optimize.weights, base.metrics)
    moved = 0
    for i, sign in itertools.product(range(4), (1, -1)):
        q = p.copy()
        q[i] *= 1 + sign * 1e-3
        m = st.metrics(q)
        if not feasible(st, m, q):
            continue
        moved += 1
        J = objective_value(m, st.cfg.optimize.weights, base.metrics)
        assert J >= J0 - 1e-10, (DESIGN_NAMES[i], sign)
    assert moved >= 6  # only the two spring directions into the active limits are barred


def _refinement(name, dt):
    a = design_vector(solved(study_at(name, dt))[1].design)
    b = design_vector(solved(study_at(name, dt / 2))[1].design)
    np.testing.assert_allclose(b, a, rtol=5e-3)


def test_halving_dt_moves_the_optimum_less_than_half_a_percent():
    _refinement("avalon_paper", 0.005)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["avalon_paper", "avalon"])
def test_halving_dt_full(name):
    _refinement(name, 0.001)


def _write(tmp_path, d):
    path = tmp_path / "case.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_impossible_deflection_limit_is_reported_infeasible(tmp_path, capsys):
    d = config_dict("avalon_paper")
    d["scenario"]["dt"] = 0.005
    d["optimize"]["constraints"]["d_max"] = {"max": 0.001}
    out = tmp_path / "out"
    assert main([str(_write(tmp_path, d)), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "Infeasible" in err and "cannot all be met" in err
    summary = yaml.safe_load((out / "summary.json").read_text())
    assert summary["result"].startswith("failed: Infeasible")
    assert "last_iterate" in summary and "optimum" not in summary


def test_iteration_limit_is_reported_with_ipopt_status(tmp_path, capsys):
    d = config_dict("avalon_paper")
    d["scenario"]["dt"] = 0.005
    d["optimize"]["ipopt"] = {"max_iter": 2}
    out = tmp_path / "out"
    assert main([str(_write(tmp_path, d)), "--out", str(out)]) == 1
    assert "Maximum_Iterations_Exceeded" in capsys.readouterr().err
    summary = yaml.safe_load((out / "summary.json").read_text())
    assert summary["solver"]["status"] == "Maximum_Iterations_Exceeded"
    assert summary["solver"]["iterations"] == 2


def test_tyre_load_floor_is_met_and_binds(coarse):
    # the unconstrained optimum dips to about -3.9 kN (lift-off); a -2 kN floor must bind
    st, _, sol = coarse
    assert sol.metrics.get("min_tyre_load") is None  # a floor has no value row
    free = st.metrics(design_vector(sol.design))["min_tyre_load"]
    floor = -2000.0
    assert free < floor
    limited = st.optimize(limits={"min_tyre_load": (floor, None)})
    assert limited.success, limited.status
    m = st.metrics(design_vector(limited.design))
    assert m["min_tyre_load"] >= floor * (1 + 1e-7)
    assert m["min_tyre_load"] == pytest.approx(floor, rel=1e-5)  # the floor is active
    assert limited.J > sol.J  # a binding limit costs objective


def test_shooting_interval_length_does_not_change_the_optimum(coarse):
    # the intervals unroll the simulator's own RK4 steps: 1, 3 or 10 steps per interval
    # is one discretisation, so the optimum agrees to IPOPT's tolerance
    st, _, sol = coarse
    for steps in (1, 3):
        cfg = dataclasses.replace(st.cfg, optimize=dataclasses.replace(st.cfg.optimize,
                                                                       shooting_steps=steps))
        other = solved(Study(cfg))[1]
        assert other.success, other.status
        assert other.J == pytest.approx(sol.J, rel=1e-8)
        np.testing.assert_allclose(design_vector(other.design), design_vector(sol.design),
                                   rtol=1e-5)


def test_a_peak_acceleration_limit_binds_on_both_one_sided_samples(coarse):
    # peak_zdd jumps at the kinks (the road velocity does): the NLP bounds it at both
    # one-sided limits of every node, exactly as the simulator samples it
    st, _, sol = coarse
    free = st.metrics(design_vector(sol.design))["peak_zdd"]
    cap = 0.9 * free
    capped = st.optimize(limits={"peak_zdd": (None, cap)})
    assert capped.success, capped.status
    m = st.metrics(design_vector(capped.design))
    assert m["peak_zdd"] == pytest.approx(cap, rel=1e-6)  # met and active
    assert any(a.startswith("peak_zdd <=") for a in capped.active)
    assert capped.metrics["peak_zdd"] == pytest.approx(m["peak_zdd"], rel=1e-6)
    assert capped.J > sol.J
