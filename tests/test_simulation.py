"""The forward simulator against exact solutions, an adaptive reference and theory."""

import dataclasses

import casadi as ca
import numpy as np
import pytest
from conftest import CONFIGS, config_dict, one
from reference import Reference
from scipy.linalg import expm

from halfcar_opt.config.config import config_from_dict, load_config
from halfcar_opt.model.metrics import DESIGN, design_metrics, metric_names, modal_analysis
from halfcar_opt.model.road import CircularHump, road_input
from halfcar_opt.model.vehicle import build_model
from halfcar_opt.numerics.integrate import Simulator, grid_times, make_grid
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

CASES = ["avalon_paper", "avalon", "sldemo"]
#: Every metric the package reports (a model without seats), each computed independently.
COMPARED = list(metric_names(()))


def _quiet(name, **scenario):
    """The simulator of a config whose road and moment never act inside the window.

    Built from the stages directly: a :class:`Study` refuses such a config (its horizon
    misses the event), which is right for a study and beside the point here.
    """
    d = config_dict(name)
    d["road"]["t_start"] = 1e3
    d["moment"] = {"M0": 0.0, "t_on": 0.0}
    d["scenario"].update(scenario)
    cfg = config_from_dict(d)
    model = build_model(cfg.vehicle, cfg.model)
    grid = make_grid(road_input(cfg), cfg.scenario.T, cfg.scenario.dt)
    return cfg, model, Simulator(model, grid)


@pytest.mark.parametrize(("name", "dts"), [("avalon_paper", (0.02, 0.01, 0.005)),
                                         ("avalon", (0.004, 0.002, 0.001))])
def test_rk4_global_error_falls_16x_when_dt_halves(name, dts):
    # free response from an initial offset: exact solution expm(A t) x0 of the linear model;
    # the tyre model's 11 Hz wheel hop needs smaller steps to be in the asymptotic range
    errors = []
    for dt in dts:
        cfg, model, sim = _quiet(name, T=2.0, dt=dt)
        p = design_vector(cfg.vehicle.design)
        x0 = np.zeros(model.nx)
        x0[0], x0[2] = 0.02, 0.01
        tr = sim.run(p, x0)
        x = ca.SX.sym("x", model.nx)
        ode = model.ode(x, model.params(p), np.zeros(5))
        A = np.array(ca.Function("A", [x], [ca.jacobian(ode, x)])(
            np.zeros(model.nx)))
        exact = np.column_stack([expm(A * t) @ x0 for t in tr.t])
        errors.append(np.max(np.abs(tr.x - exact)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # RK4 is 4th order: ratio 2^4 = 16 in the asymptotic range
    assert np.all((ratios > 14) & (ratios < 18)), ratios


def _agree(cfg, rel=1e-3):
    ref = Reference(cfg).metrics(design_vector(cfg.vehicle.design))
    ours = Study(cfg).metrics(design_vector(cfg.vehicle.design))
    assert set(ref) == set(ours)
    for k in (k for k in COMPARED if k in ref):
        assert ours[k] == pytest.approx(ref[k], rel=rel), k


@pytest.mark.parametrize("name", CASES)
def test_every_metric_agrees_with_adaptive_reference(name):
    # docs/model.md asks for 0.5 %; measured at 1 ms: 1e-10 (rigid) to 4e-5 (tyre peaks)
    _agree(load_config(CONFIGS / f"{name}.yaml"))


def test_cosine_hump_agrees_with_adaptive_reference():
    # slope continuous, curvature jumps at the ends: the grid still lands on them
    d = config_dict("avalon")
    d["road"] = {"kind": "cosine_hump", "length": 3.0, "height": 0.08,
                 "speed": 8.0, "t_start": 5.0}
    _agree(config_from_dict(d))


def test_tyre_damping_agrees_with_adaptive_reference():
    # ct != 0: the road velocity reaches the wheel through the tyre damper too
    d = config_dict("avalon")
    d["vehicle"]["ct"] = 150.0
    cfg = config_from_dict(d)
    _agree(cfg)
    undamped = Study(config_from_dict(config_dict("avalon"))).metrics(
        design_vector(cfg.vehicle.design))
    assert Study(cfg).metrics(design_vector(cfg.vehicle.design))["l_rms"] != undamped["l_rms"]


@pytest.mark.parametrize("name", ["avalon_paper", "avalon"])
def test_aligned_grid_keeps_fourth_order_at_coarse_steps(name):
    # docs/model.md: with the grid on the kinks and one-sided road values, a 5 ms step stays
    # close to the reference on the integral metrics (not aligned it is ~1 % off)
    cfg = load_config(CONFIGS / f"{name}.yaml")
    cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, dt=0.005))
    ref = Reference(cfg).metrics(design_vector(cfg.vehicle.design))
    ours = Study(cfg).metrics(design_vector(cfg.vehicle.design))
    for k in ("a_rms", "l_rms"):
        assert ours[k] == pytest.approx(ref[k], rel=1e-4), k


@pytest.mark.parametrize("name", ["avalon_paper", "avalon"])
def test_at_rest_without_input_stays_at_rest(name):
    cfg, _, sim = _quiet(name, T=10.0, dt=0.005)
    tr = sim.run(design_vector(cfg.vehicle.design))
    assert np.all(tr.x == 0.0)
    assert np.all(tr.q == 0.0)


def test_natural_frequencies_of_a_decoupled_vehicle_match_closed_forms():
    d = config_dict("avalon_paper")
    v = d["vehicle"]
    # decoupled: Kf Lf = Kr Lr and Cf Lf = Cr Lr, so bounce and pitch are separate 1-DOF
    v["Kr"] = v["Kf"] * v["Lf"] / v["Lr"]
    v["Cr"] = v["Cf"] * v["Lf"] / v["Lr"]
    cfg = config_from_dict(d)
    model = build_model(cfg.vehicle, "rigid")
    p = design_vector(cfg.vehicle.design)
    kb = 2 * (v["Kf"] + v["Kr"])
    kp = 2 * (v["Kf"] * v["Lf"] ** 2 + v["Kr"] * v["Lr"] ** 2)
    cb = 2 * (v["Cf"] + v["Cr"])
    cp = 2 * (v["Cf"] * v["Lf"] ** 2 + v["Cr"] * v["Lr"] ** 2)
    fb, fp = np.sqrt(kb / v["mass"]) / (2 * np.pi), np.sqrt(kp / v["Iyy"]) / (2 * np.pi)
    dm = dict(zip(DESIGN, np.array(design_metrics(model)(model.params(p))).ravel(),
                  strict=True))
    assert dm["f_bounce"] == pytest.approx(fb, rel=1e-12)
    assert dm["f_pitch"] == pytest.approx(fp, rel=1e-12)
    modes = modal_analysis(model, p)
    # a damped 1-DOF oscillator: |lambda| = omega_n, zeta = c / (2 sqrt(k m))
    assert modes["bounce"]["f_Hz"] == pytest.approx(fb, rel=1e-9)
    assert modes["pitch"]["f_Hz"] == pytest.approx(fp, rel=1e-9)
    assert modes["bounce"]["zeta"] == pytest.approx(cb / (2 * np.sqrt(kb * v["mass"])), rel=1e-9)
    assert modes["pitch"]["zeta"] == pytest.approx(cp / (2 * np.sqrt(kp * v["Iyy"])), rel=1e-9)


def test_tyre_model_has_wheel_hop_modes_near_the_unsprung_frequency():
    cfg = load_config(CONFIGS / "avalon.yaml")
    v = cfg.vehicle
    modes = modal_analysis(build_model(v, "tyre"), design_vector(v.design))
    # an axle on its suspension and tyre springs with the body held still
    f_hop = np.sqrt((v.Kf + v.kt) / v.muf) / (2 * np.pi)
    assert modes["wheel_hop_front"]["f_Hz"] == pytest.approx(f_hop, rel=0.1)


def test_simulated_rear_axle_meets_the_hump_a_wheelbase_later():
    # docs/model.md: the rear axle follows 0.691 s later at 15 km/h; read off the simulated run
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    st = Study(cfg)
    cols = one(st).columns(one(st).evaluate(cfg.vehicle.design))
    t, hf, hr = cols["t"][1], cols["h_f"][1], cols["h_r"][1]
    # the road velocity (right-hand limit) jumps at the very node each axle meets the hump
    t_f, t_r = t[np.argmax(cols["hd_f"][1] != 0)], t[np.argmax(cols["hd_r"][1] != 0)]
    assert t_f == pytest.approx(6.0, abs=1e-12)
    assert t_r - t_f == pytest.approx(0.6912, abs=1e-4)
    # the crest (0.1 m) passes each axle 0.108 s after it meets the hump
    assert t[np.argmax(hr)] - t[np.argmax(hf)] == pytest.approx(0.6912, abs=one(st).dt)
    assert hr.max() == pytest.approx(0.1, abs=1e-5)


def test_circular_hump_geometry_matches_model_md():
    hump = CircularHump(np.array([0.0, 0.9]), 0.9, 0.1)
    assert hump.radius == pytest.approx(1.0625, abs=1e-12)
    h, slope = hump(np.array([0.0, 0.45, 0.9]))
    np.testing.assert_allclose(h, [0.0, 0.1, 0.0], atol=1e-12)
    assert slope[0] == pytest.approx(0.4675, abs=1e-4)
    assert np.degrees(np.arctan(slope[0])) == pytest.approx(25.06, abs=0.01)
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    assert 0.9 / cfg.road.speed == pytest.approx(0.216, abs=1e-12)
    # the road velocity jumps by 2 * 0.4675 * v = 1.95 m/s at entry
    u = road_input(cfg).evaluate(np.array([6.0, 6.0]), np.array([5.999, 6.001]))
    assert u[1, 1] - u[1, 0] == pytest.approx(1.948, abs=1e-3)


def test_grid_lands_on_every_kink_and_steps_stay_near_dt():
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    road = road_input(cfg)
    g = make_grid(road, cfg.scenario.T, 0.001)
    for k in road.kinks(cfg.scenario.T):
        assert np.min(np.abs(g.t - k)) == 0.0
    assert g.h.min() >= 0.001 / 3 - 1e-15
    assert g.h.max() <= 0.001 * 4 / 3 + 1e-15
    t = grid_times(1.0, 0.1, np.array([0.55, 0.501]))
    assert 0.55 in t and 0.501 in t and 0.5 not in t


def test_one_sided_inputs_on_each_step():
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    g = make_grid(road_input(cfg), cfg.scenario.T, 0.001)
    k = int(np.flatnonzero(g.t == 6.0)[0])
    # the step ending at hump entry sees the flat road; the one starting there the arc
    assert g.u_end[1, k - 1] == 0.0
    assert g.u_start[1, k] == pytest.approx(0.4675 * cfg.road.speed, abs=1e-3)


def test_simulator_reuses_its_build_for_other_designs():
    # one build serves many designs: a call leaves nothing behind for the next, and a
    # reused build gives bit for bit what a fresh one gives
    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    st = Study(cfg)
    p = design_vector(cfg.vehicle.design)
    q = p * np.array([1.2, 1.2, 0.5, 0.5])
    a, b, a2 = st.metrics(p), st.metrics(q), st.metrics(p)
    assert a == a2
    assert b == Study(cfg).metrics(q)
    assert b["a_rms"] != a["a_rms"]


def test_a_run_rolled_out_in_pieces_is_the_run_in_one_piece(monkeypatch):
    # a long run is rolled out in pieces of CHUNK steps (CasADi builds one long mapaccum
    # slowly); each piece starts where the last ended, so the numbers are the same bits
    import halfcar_opt.numerics.integrate as integrate

    cfg = load_config(CONFIGS / "avalon_paper.yaml")
    model = build_model(cfg.vehicle, cfg.model)
    grid = make_grid(road_input(cfg), cfg.scenario.T, 0.005)
    p = design_vector(cfg.vehicle.design)
    whole = Simulator(model, grid).run(p)
    monkeypatch.setattr(integrate, "CHUNK", 700)
    model.cache.clear()
    sim = Simulator(model, grid)
    assert len(sim._pieces) == -(-grid.N // 700) > 2
    pieced = sim.run(p)
    assert np.array_equal(whole.x, pieced.x) and np.array_equal(whole.q, pieced.q)
    assert np.array_equal(whole.s_samples, pieced.s_samples)


def test_evaluate_on_numpy_memory_gives_the_plain_calls_bits():
    # calls.evaluate hands CasADi the arrays' memory instead of converting them: the
    # same function on the same numbers, so the same bits, broadcasting as CasADi does
    from halfcar_opt.numerics.calls import evaluate

    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    f = ca.Function("f", [x, p], [ca.sin(x) * p[0] + p[1], ca.sumsqr(x) * p])
    fm = f.map(50)
    rng = np.random.default_rng(1)
    X, P = rng.standard_normal((3, 50)), rng.standard_normal(2)
    for got, want in zip(evaluate(fm, X, P), fm(X, P), strict=True):
        assert got.shape == want.shape and np.array_equal(got, np.array(want))
    # a C-ordered slice, a scalar argument, and a sparse input (falls back to a plain call)
    g = ca.Function("g", [x, ca.SX.sym("h")], [x * 2])
    assert np.array_equal(evaluate(g, X[:, 4], 0.5)[0], np.array(g(X[:, 4], 0.5)))
    s = ca.SX.sym("s", ca.Sparsity.diag(3))
    h = ca.Function("h", [s], [ca.sum2(s)])
    assert np.array_equal(evaluate(h, np.eye(3))[0], np.ones((3, 1)))


@pytest.mark.parametrize("n", [1, 2, 5])
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_evaluate_map_gives_the_whole_maps_bits(n, threads):
    # threads instances at a time through one small map and one buffer: the same bits as
    # the map of all n, with shared and per-instance arguments and an odd last step
    from halfcar_opt.numerics.calls import evaluate, evaluate_map

    x, y, z = ca.MX.sym("x", 3), ca.MX.sym("y", 2, 2), ca.MX.sym("z", 4)
    f = ca.Function("f", [x, y, z], [ca.sin(x) * ca.sum1(ca.vec(y)),
                                     ca.mtimes(y, x[:2]) + z[:2], ca.dot(z, z) + x[0]])
    rng = np.random.default_rng(n + 10 * threads)
    X, Y, Z = (rng.standard_normal(3), rng.standard_normal((2, 2 * n)),
               rng.standard_normal((4, n)))
    want = evaluate(f.map(n, "thread", threads), X, Y, Z)
    got = evaluate_map(f, n, X, Y, Z, threads=threads)
    assert all(g.shape == w.shape and np.array_equal(g, w) for g, w in zip(got, want,
                                                                          strict=True))
