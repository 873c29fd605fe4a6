"""The accuracy-controlled grid and the lean NLP: the automatic step meets its tolerance
against an independent adaptive reference, peaks are right between samples on a coarse
step, a coarse optimum is refined, and the screened NLP finds the full NLP's optimum."""

import dataclasses

import numpy as np
import pytest
from conftest import CONFIGS, config_dict, linear_car, one
from reference import Reference

import halfcar_opt as hc
from halfcar_opt.config.config import config_from_dict, load_config
from halfcar_opt.model.metrics import metric_set, metrics_from_samples
from halfcar_opt.nlp.problem import DesignProblem
from halfcar_opt.numerics.accuracy import LADDER, RUNS_KEPT, SAFETY, StepReport, choose_step
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

USED = ("a_rms", "l_rms", "d_max")
PEAKS = ("d_max", "peak_zdd", "peak_thetadd", "min_tyre_load")


def _rel(ours, ref, name, static):
    scale = static if name == "min_tyre_load" else abs(ref[name])
    return abs(ours[name] - ref[name]) / scale


@pytest.mark.parametrize("name", ["avalon_paper", "avalon", "sldemo"])  # sldemo: a step road
def test_auto_step_meets_tol_against_the_adaptive_reference(name):
    cfg = load_config(CONFIGS / f"{name}.yaml")
    assert cfg.scenario.dt == "auto"
    st = Study(cfg)
    p = design_vector(cfg.vehicle.design)
    ref = Reference(cfg).metrics(p)
    ours = st.metrics(p)
    static = min(st.model.static_tyre_load)
    for k in USED:
        assert _rel(ours, ref, k, static) <= cfg.scenario.tol, (k, one(st).dt)
        # and the estimate the report gives is no smaller than the error it estimates
        assert one(st).step.errors[k] >= 0.5 * _rel(ours, ref, k, static) or \
            _rel(ours, ref, k, static) < 1e-7, k
    assert one(st).dt >= 0.005  # coarser than the old fixed 1 ms: that is the point


class _PowerLaw:
    """A ladder whose one metric's estimated error is ``C h^q`` (its ``errors``)."""

    def __init__(self, C: float, q: float) -> None:
        self.C, self.q, self.tried = C, q, []

    def errors(self, h, p, names):
        self.tried.append(h)
        return {"d_max": self.C * h**self.q}


@pytest.mark.parametrize("q", [2.0, 3.3, 4.0, 5.0])
@pytest.mark.parametrize("C_at_5ms", [1.1e-4, 3e-4, 5e-3, 0.3])
def test_the_step_search_finds_the_coarsest_rung_that_meets_tol(q, C_at_5ms):
    # errors that follow a power law in h, from second order (a sampled peak) to fifth:
    # the search ends on a rung that meets tol, with every coarser rung above
    # SAFETY tol (the margin for the optimum's check), in a few trials (each predicts
    # the next from fourth order, never more than a halving down)
    tol = 1e-4
    lad = _PowerLaw(C_at_5ms / 0.005**q, q)
    rep = choose_step(lad, np.zeros(4), ("d_max",), tol, largest=0.02)
    if lad.C * LADDER[-1] ** q > tol:  # none meets tol: the finest, reported as missing it
        assert rep.dt == LADDER[-1] and rep.errors["d_max"] > tol
    else:
        assert rep.errors["d_max"] == lad.C * rep.dt**q <= tol
        assert all(lad.C * h**q > SAFETY * tol for h in LADDER if h > rep.dt)
    assert len(set(lad.tried)) == len(lad.tried) <= 8


@pytest.mark.parametrize(("dt", "errors", "grid", "refined"), [
    (0.005, 1e-5, 2.87e-4, 0.002),    # the load cases' 25 km/h case: a switch in a step
    (0.005, 4e-4, 0.0, 0.0015),       # the step's own error, second order: 1.77 ms
    (0.005, 5e-5, 1.06e-4, 0.003),    # barely over: one rung finer (3.4 ms predicted)
    (0.0015909, 2e-4, 0.0, 0.00075),  # off the ladder (a random road's): onto it
    (5e-5, 2e-4, 0.0, 2.5e-5),        # below the ladder: halved
])
def test_a_refinement_goes_to_the_rung_its_error_predicts(dt, errors, grid, refined):
    # the step after an optimum missed tol: dt (0.5 tol / err)^(1/2), err the step's
    # own error or (where the NLP's grid is the larger part) the NLP-vs-exact difference;
    # the coarsest rung below that, and at least one rung finer than dt
    from halfcar_opt.study.optimum import refined_step

    r = StepReport(dt=dt, auto=True, tol=1e-4, errors={"d_max": errors},
                   smoothing={"d_max": grid} if grid else {},
                   smoothing_parts={"width": 1e-5, "grid": grid} if grid else {})
    assert refined_step(r) == refined


@pytest.mark.parametrize(("name", "dt"), [("avalon", 0.005), ("avalon_paper", 0.02)])
def test_peaks_between_samples_match_the_reference_on_a_coarse_step(name, dt):
    # peaks are sampled on each step's Hermite interpolant, not only at the nodes: on
    # these steps node samples alone missed d_max by 0.2 % (tyre, 5 ms)
    # (on the linear car: the real car's peaks are checked against the reference at 2 ms
    # in tests/test_parts.py)
    cfg = config_from_dict(linear_car(config_dict(name)), name=name)
    cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=dt))
    st = Study(cfg)
    p = design_vector(cfg.vehicle.design)
    ref, ours = Reference(cfg).metrics(p), st.metrics(p)
    for k in PEAKS:
        assert _rel(ours, ref, k, min(st.model.static_tyre_load)) < 1e-4, k


def test_a_coarse_optimum_is_refined_until_it_meets_tol():
    # the refinement of the step (the real car's own refinement, of its smoothing, is
    # tests/test_parts.py's): on the linear car, whose two solves agree to IPOPT's tol
    cfg = config_from_dict(linear_car(config_dict("avalon")))
    coarse = Study(cfg, steps={cfg.name: StepReport(dt=0.02, auto=True, tol=cfg.scenario.tol)})
    forced = hc.optimize(cfg, study=coarse)
    acc = forced.optimum.accuracy
    assert acc["refinements"] >= 1 and acc["dt"] < 0.02 and acc["meets_tol"]
    normal = hc.optimize(cfg)
    assert forced.success and normal.success
    assert forced.J == pytest.approx(normal.J, rel=2 * cfg.scenario.tol)


def test_an_explicit_step_is_kept_checked_and_reported():
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=0.01))
    sim = hc.simulate(cfg)
    acc = sim.accuracy
    assert acc["dt"] == 0.01 and not acc["auto"] and acc["refinements"] == 0
    assert set(acc["estimated_error"]) == set(USED) and acc["meets_tol"]


@pytest.fixture(scope="module")
def tyre_study():
    # the screening of peak rows, on the linear car: with the parts the fixed-grid NLP's
    # J(p) has ripples of the size of its kink error (a stage point crossing a switch),
    # so two solves agree to that (~1e-4), not to IPOPT's 1e-8
    cfg = config_from_dict(linear_car(config_dict("avalon")))
    st = Study(cfg)
    return st, st.evaluate(cfg.vehicle.design)


def _solve_with_rows(st, base, rows_at):
    prob = st.problem()
    full = DesignProblem([prob.blocks[0].rebuilt(rows_at)], prob.ipopt_options, prob.threads)
    st._problem = full
    p = design_vector(st.cfg.vehicle.design)
    return st.solve(full, weights=st.cfg.optimize.weights, f_norm=base.metrics,
                    limits={}, bounds=st.cfg.optimize.bounds,
                    w0=full.initial_guess(one(st).nlp_simulator.run(p), p))


def test_screened_nlp_finds_the_full_nlps_optimum(tyre_study):
    st, base = tyre_study
    screened = st.optimize()
    assert 0 < screened.intervals_with_rows < st.problem().blocks[0].K  # only near the peak
    full = _solve_with_rows(st, base, np.ones(st.problem().blocks[0].K, dtype=bool))
    assert screened.success and full.success
    assert screened.J == pytest.approx(full.J, rel=1e-8)
    np.testing.assert_allclose(design_vector(screened.design), design_vector(full.design),
                               rtol=1e-6)


def test_a_peak_outside_the_screened_rows_is_found_and_the_solve_repeated(tyre_study):
    st, base = tyre_study
    K = st.problem().blocks[0].K
    wrong = np.zeros(K, dtype=bool)
    wrong[0] = True  # rows only where nothing happens: the NLP's d_max bound is blind
    sol = _solve_with_rows(st, base, wrong)
    assert sol.screen_rounds >= 1 and sol.success
    tr = one(st).nlp_simulator.run(design_vector(sol.design))  # the NLP's discretisation
    d_max = metrics_from_samples(metric_set(one(st).nlp_simulator.model), tr.q, tr.s_samples,
                                 tr.design_values, st.cfg.scenario.T)["d_max"]
    assert d_max == pytest.approx(sol.metrics["d_max"], rel=1e-7)  # no sample above S
    ref = st.optimize()
    assert sol.J == pytest.approx(ref.J, rel=1e-8)


def test_a_rebuild_carries_each_rows_multiplier_to_the_same_row(tyre_study):
    # the warm repeat after a missed peak moves each row's multiplier to where that row
    # sits in the rebuilt NLP: a row is the same function there, so carrying the old
    # rows' values must give the new rows' values, and the rows only the rebuild has
    # (the path rows of the intervals that gain them) get 0
    st, base = tyre_study
    prob = st.problem()  # as another test left it: screen anew
    old = DesignProblem([prob.blocks[0].rebuilt()], prob.ipopt_options, prob.threads)
    b = old.blocks[0]
    more = b.rows_at.copy()
    more[np.flatnonzero(~b.rows_at)[::3]] = True  # every third interval without rows
    new = old.rebuilt([more])
    p = design_vector(st.cfg.vehicle.design) * np.array([1.2, 0.9, 0.7, 1.3])
    w = new.initial_guess(one(st).nlp_simulator.run(p), p)  # gaps closed, S at the peaks
    w += 1e-3 * np.sin(np.arange(len(w)))  # and not: every row takes its own value
    c = new.coefficients(st.cfg.optimize.weights, base.metrics).ravel(order="F")
    g_old = np.array(old.solver.get_function("nlp_g")(w, c)).ravel()
    g_new = np.array(new.solver.get_function("nlp_g")(w, c)).ravel()
    carried = new.carried(old, g_old)
    gained = (more & ~b.rows_at).sum() * (b.ng_int - b.nw)
    assert 0 < gained == np.count_nonzero(carried == 0.0) == new.n_con - old.n_con
    kept = carried != 0.0
    np.testing.assert_array_equal(carried[kept], g_new[kept])


def test_a_ladder_reuses_a_runs_metrics_without_sharing_them():
    # the same run asked for again (an optimum's result, its smoothing check, its error
    # estimate) is simulated once; each caller gets its own dict (scenario.metrics adds
    # the stationary values to it), and another design or step is another run
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    sc = one(Study(cfg))
    lad, p = sc.ladder, design_vector(cfg.vehicle.design) * 0.9  # not run yet
    runs = []
    sim = lad.simulator(sc.dt)
    real_run = sim.run
    sim.run = lambda q: runs.append(1) or real_run(q)
    first = lad.metrics(sc.dt, p)
    first["a_rms"] = -1.0  # a caller's change stays its own
    again = lad.metrics(sc.dt, p)
    assert len(runs) == 1 and again["a_rms"] > 0
    tr = real_run(p)
    fresh = metrics_from_samples(metric_set(sc.model), tr.q, tr.s_samples, tr.design_values,
                                 cfg.scenario.T)
    assert again == fresh  # the same bits as a run of its own
    other = lad.metrics(sc.dt, p * 1.1)
    assert len(runs) == 2 and other["a_rms"] != again["a_rms"]
    for k in range(RUNS_KEPT + 1):  # bounded: the oldest run is dropped
        lad.metrics(sc.dt, p * (1.2 + 0.01 * k))
    lad.metrics(sc.dt, p)
    assert len(runs) == 2 + RUNS_KEPT + 2
