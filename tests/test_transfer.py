"""A solution's multipliers carried onto the same problem on another grid
(:mod:`halfcar_opt.nlp.transfer`): exact onto the same grid, close to the new grid's own
on a finer one, and a warm start that takes fewer iterations to the same optimum."""


import numpy as np
import pytest
from conftest import config_dict, linear_car

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.nlp import transfer
from halfcar_opt.nlp.transfer import multipliers, path_rows
from halfcar_opt.numerics.accuracy import StepReport
from halfcar_opt.numerics.integrate import INTERIOR
from halfcar_opt.study.study import Study


def _config():
    # the linear car (no smoothing) with a floor in use beside the peaks, so that every
    # kind of path row is carried
    d = linear_car(config_dict("avalon"))
    d.pop("pareto", None)
    d["optimize"]["constraints"]["min_tyre_load"] = {"min": -1e5}
    return config_from_dict(d, name="transfer")


def _study(cfg, dt):
    return Study(cfg, steps={cfg.name: StepReport(dt=dt, auto=True, tol=cfg.scenario.tol)})


def _problem(st):
    o = st.cfg.optimize
    prob = st.problem(tuple(o.weights))
    kw = {"weights": o.weights, "f_norm": st.baseline().metrics, "limits": {},
          "bounds": o.bounds, "w0": st.initial_guess(prob, o.start or st.cfg.design),
          "scenario_limits": st.scenario_limits}
    return prob, kw


def _solved(st):
    prob, kw = _problem(st)
    return prob, prob.solve(**kw), kw


@pytest.fixture(scope="module")
def coarse():
    cfg = _config()
    st = _study(cfg, 0.01)
    prob, sol, _ = _solved(st)
    assert sol.success, sol.status
    return cfg, prob, sol


def test_path_rows_describe_the_interval_function(coarse):
    # each row the interval function returns, at a simulated run, is what path_rows says
    # it is: the signal's sample of that kind, at that step and point, from the
    # simulator's own samples (starts, ends, interior points), with its sign and scale
    cfg, prob, sol = coarse
    (b,) = prob.blocks
    keys, at, scale = path_rows(b)
    assert {k[0] for k in keys} == set(b.peaks) | set(b.floors) and b.floors
    st = Study(cfg, steps={cfg.name: StepReport(dt=0.01, auto=True, tol=cfg.scenario.tol)})
    p = np.array(list(sol.design.values()))
    tr = st.scenarios[cfg.name].nlp_simulator.run(p)
    W = st.initial_guess(prob, sol.design).reshape(b.K + 1, b.nw).T
    U, H, v = (np.array(a) for a in b.data())
    N, M = b.grid.N, b.steps
    ss, se, si = np.split(tr.s_samples, [N, 2 * N], axis=1)
    times = transfer._times(b, at)
    S = W[b.layout.s] * b.w_scale[b.layout.s]
    checked = 0
    for k in b.full[:: max(1, len(b.full) // 6)]:
        rows = np.array(b.interval_functions[0](W[:, k], W[:, k + 1], U[:, k], H[:, k], v,
                                                b._scales)[1]).ravel()
        for i, ((name, sign, r, kind), (j, c)) in enumerate(zip(keys, at, strict=True)):
            n = b.k0 + M * k + int(j)
            if n >= N:  # a padded step after the grid's end
                continue
            row = b.ms.signal_rows[name].start + r
            if kind == transfer.MID:
                x = si[row, len(INTERIOR) * n + INTERIOR.index(c)]
            else:
                x = (ss if kind == transfer.START else se)[row, n]
            peak = S[b.peaks.index(name)] if sign < 2 else 0.0
            want = {0: peak - x, 1: peak + x, 2: x}[sign] / scale[i]
            assert rows[i] == pytest.approx(want, rel=1e-9, abs=1e-9), (name, sign, kind)
            assert times[k, i] == pytest.approx(b.grid.t[n] + c * b.grid.h[n], abs=1e-12)
            checked += 1
    assert checked > 1000


def test_onto_the_same_grid_every_multiplier_is_its_own(coarse):
    # each gap at its own node, each path row onto itself (the same time, signal, sign
    # and kind of sample), the other rows as they are: any slip of an index shows here
    cfg, prob, sol = coarse
    again, _, _ = _solved(_study(cfg, 0.01))  # a new problem on the same grid
    assert again.n_con == prob.n_con
    lam_g, lam_x = multipliers(again, prob, sol)
    np.testing.assert_allclose(lam_g, sol.lam_g, rtol=1e-12, atol=0)
    (b,) = prob.blocks
    nodes = lam_x.reshape(b.K + 1, b.nw)
    want = sol.lam_x.reshape(b.K + 1, b.nw)
    np.testing.assert_allclose(nodes[[0, -1]], want[[0, -1]], rtol=1e-14, atol=0)
    assert not nodes[1:-1].any()


def test_onto_a_finer_grid_they_start_the_solve_near_its_optimum(coarse):
    cfg, prob, sol = coarse
    st = _study(cfg, 0.005)
    fine, own, kw = _solved(st)  # the finer grid's own solve, from the design alone
    lam_g, lam_x = multipliers(fine, prob, sol)
    # the gaps' multipliers discretise one costate, the path rows' one impulse: on the
    # finer grid they are its own to a few per cent (O(dt) interpolation and sample moves)
    rows = fine.rows.find("interval", cfg.name).rows
    err = np.linalg.norm(lam_g[rows] - own.lam_g[rows]) / np.linalg.norm(own.lam_g[rows])
    assert err < 0.1
    warm = fine.solve(**{**kw, "w0": st.initial_guess(fine, sol.design)},
                      lam_g0=lam_g, lam_x0=lam_x)
    assert warm.success and own.success
    assert warm.iterations < own.iterations
    np.testing.assert_allclose([warm.design[k] for k in own.design], list(own.design.values()),
                               rtol=1e-7)


def test_a_refinement_starts_from_the_coarse_optimum_primal_dual(monkeypatch):
    # optimum.solve's refined solve is the warm start above, from the coarse solution
    # and the problem it solved
    import halfcar_opt.study.study as study_module
    from halfcar_opt.study import optimum

    calls = []

    def spy(new, old, sol):
        calls.append((new, old, sol))
        return multipliers(new, old, sol)

    monkeypatch.setattr(study_module, "multipliers", spy)
    cfg = _config()
    st = _study(cfg, 0.01)
    opt, fine = optimum.solve(st, sensitivity=False)
    assert opt.success and opt.optimum.accuracy["refinements"] == len(calls) >= 1
    new, old, sol = calls[0]
    assert old.blocks[0].grid.N < new.blocks[0].grid.N and sol.success
    assert new is fine.problem() and opt.solution.iterations < sol.iterations


def test_a_warm_solve_the_penalty_line_search_fails_is_solved_again_with_the_filter(
        coarse, monkeypatch):
    # the warm start's line search (problem.WARM_LINE_SEARCH) made to fail (one
    # iteration allowed): the solve goes on with the filter from the same warm point,
    # to the filter's own warm solution, and reports the iterations of both
    from halfcar_opt.nlp import problem as problem_module

    cfg, prob, sol = coarse
    st = _study(cfg, 0.005)
    fine, kw = _problem(st)
    lam_g, lam_x = multipliers(fine, prob, sol)
    warm_kw = {**kw, "w0": st.initial_guess(fine, sol.design), "lam_g0": lam_g,
               "lam_x0": lam_x}
    monkeypatch.setattr(problem_module, "WARM_LINE_SEARCH",
                        {"line_search_method": "cg-penalty", "max_iter": 1})
    both = fine.solve(**warm_kw)  # its warm solvers are built now, on the first
    assert fine._warm(False) is not fine._warm(True)
    monkeypatch.setattr(problem_module, "WARM_LINE_SEARCH", {})
    plain, _ = _problem(_study(cfg, 0.005))
    alone = plain.solve(**warm_kw)  # the filter only, from the same point
    assert both.success and alone.success
    assert both.iterations == alone.iterations + 1
    np.testing.assert_array_equal(both.w, alone.w)


def test_a_config_that_chooses_its_line_search_keeps_it_for_warm_starts():
    d = linear_car(config_dict("avalon"))
    d.pop("pareto", None)
    d["optimize"]["ipopt"] = {"line_search_method": "filter"}
    st = _study(config_from_dict(d, name="transfer"), 0.01)
    prob = st.problem(tuple(st.cfg.optimize.weights))
    assert prob._warm(True) is prob._warm(False)  # one warm solver: the config's
