"""The real car's parts (docs/model.md, "Where the real car is not linear"): each part
alone and all together against an independent event-located reference (scipy's DOP853
by modes, tests/reference.py), the exact simulator's order, the smoothing's error going
to zero with its width, the linear model recovered where no part switches, bad keys."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import config_dict, one
from reference import Reference

from halfcar_opt.config.config import ConfigError, config_from_dict
from halfcar_opt.model.metrics import metric_set, metrics_from_samples
from halfcar_opt.numerics.integrate import Simulator, make_grid
from halfcar_opt.study.optimum import solve
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study

DAMPERS = {"front": {"rebound_ratio": 2.5, "knee": 0.2, "blowoff": 0.4},
           "rear": {"rebound_ratio": 3.0, "knee": 0.15, "blowoff": 0.5}}
STOPS = {"front": {"gap": 0.06, "k1": 50000.0, "k3": 2.0e7},
         "rear": {"gap": 0.05, "k1": 40000.0}}
#: The metrics compared, each with what its error is relative to.
COMPARED = ("a_rms", "l_rms", "d_max", "rms_defl", "peak_zdd", "peak_thetadd", "rms_thetadd")


def car(**parts) -> dict:
    """The Avalon (tyre model) with the linear tyre and no parts, then ``parts``: a
    config dict of the keys to set (``contact``, ``contact_length`` under vehicle)."""
    d = config_dict("avalon")
    for k in ("dampers", "bump_stops", "pareto"):
        d.pop(k, None)
    d["vehicle"] = {k: v for k, v in d["vehicle"].items()
                    if k not in ("contact", "contact_length")}
    d["vehicle"]["contact"] = "linear"
    d["scenario"] = {"T": 10.0, "dt": 0.002, "tol": 1e-4}
    for k, v in parts.items():
        if k in ("contact", "contact_length"):
            d["vehicle"][k] = v
        else:
            d[k] = v
    return d


CASES = {
    "unilateral": car(contact="unilateral"),
    "dampers": car(dampers=DAMPERS),
    "bump_stops": car(bump_stops=STOPS),
    "footprint": car(contact_length=0.18),
    "all": car(contact="unilateral", dampers=DAMPERS, bump_stops=STOPS, contact_length=0.18),
    "all_cosine_tyre_damping": {**car(contact="unilateral", dampers=DAMPERS,
                                      bump_stops=STOPS, contact_length=0.15),
                                "road": {"kind": "cosine_hump", "length": 1.2, "height": 0.09,
                                         "speed": 5.0, "t_start": 6.0}},
}
CASES["all_cosine_tyre_damping"]["vehicle"]["ct"] = 150.0


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    cfg = config_from_dict(copy.deepcopy(CASES[request.param]))
    st = Study(cfg)
    p = design_vector(cfg.vehicle.design)
    ref = Reference(cfg)
    return request.param, cfg, st, p, ref, ref.metrics(p)


def test_each_part_and_all_agree_with_an_event_located_reference(case):
    # at 2 ms, with every switch on a node, RK4 keeps its order: the integrals agree with
    # DOP853 at 1e-12 to ~1e-6; a peak to its samples' spacing (quarter steps: ~5e-5 of
    # a peak that sits between them), which tol's step doubling bounds
    name, _, st, p, ref, want = case
    got = st.metrics(p)
    for k in COMPARED:
        rel = 1e-4 if k in ("d_max", "peak_zdd", "peak_thetadd") else 2e-5
        assert got[k] == pytest.approx(want[k], rel=rel), (name, k)
    W = min(one(st).model.static_tyre_load)
    assert abs(got["min_tyre_load"] - want["min_tyre_load"]) < 1e-5 * W, name
    if "t_air" in want:
        assert got["t_air"] == pytest.approx(want["t_air"], abs=1e-6), name
        # the switching instants themselves: lift-off and landing of each axle
        tr = one(st).simulator.run(p)
        for k in ("tyre_f", "tyre_r"):
            np.testing.assert_allclose(tr.switches[k], want_switches(ref, k), atol=1e-6)


def want_switches(ref: Reference, key: str) -> np.ndarray:
    return np.array(ref.switch_times.get(key, []))


def test_the_shipped_hump_lifts_both_wheels_and_the_linear_tyre_pulls():
    # the reason for the unilateral tyre: the linear tyre's load goes negative
    lin = Study(config_from_dict(car())).metrics(design_vector(config_from_dict(car())
                                                               .vehicle.design))
    uni_cfg = config_from_dict(car(contact="unilateral"))
    uni = Study(uni_cfg).metrics(design_vector(uni_cfg.vehicle.design))
    assert lin["min_tyre_load"] < -1000.0
    assert uni["min_tyre_load"] == 0.0 and uni["t_air"] > 0.05


def test_the_exact_simulator_converges_at_rk4s_order():
    # every switch on a node: the error of the integrals falls by 2^3-2^4 per halving
    # (stepping over the switches, a kink inside a step, would give 2^2)
    cfg = config_from_dict(copy.deepcopy(CASES["all"]))
    sc = one(Study(cfg))
    p = design_vector(cfg.vehicle.design)
    steps = (0.008, 0.004, 0.002)
    fine = sc.ladder.metrics(0.0005, p)
    for k in ("a_rms", "l_rms"):  # (rms_defl's errors cancel to 1e-9 already at 8 ms)
        err = [abs(sc.ladder.metrics(h, p)[k] - fine[k]) for h in steps]
        order = np.log2(np.array(err[:-1]) / np.array(err[1:]))
        assert np.all(order > 2.8), (k, err, order)


def test_the_smoothing_error_goes_to_zero_with_the_width():
    # the NLP's parts at width delta, on the exact grid of the design: the smoothing
    # keeps each law's area, so the difference from the exact laws falls as delta^2
    cfg = config_from_dict(copy.deepcopy(CASES["all"]))
    sc = one(Study(cfg))
    p = design_vector(cfg.vehicle.design)
    tr = sc.simulator.run(p)
    exact = sc.metrics(p)
    err = {}
    for delta in (0.1, 0.05, 0.025):
        m = sc.model.with_width(delta)
        run = Simulator(m, tr.grid).run(p)
        got = metrics_from_samples(metric_set(m), run.q, run.s_samples, run.design_values,
                                   cfg.scenario.T)
        err[delta] = max(abs(got[k] - exact[k]) / exact[k] for k in ("a_rms", "l_rms", "d_max"))
    assert err[0.1] > 3 * err[0.05] > 9 * err[0.025], err
    assert err[0.025] < 2e-4, err


def test_a_car_whose_parts_never_switch_is_the_linear_car():
    # a 2 cm hump: no wheel lifts, no stop is reached; with symmetric dampers the
    # unilateral tyre and the stops change nothing, to rounding
    low = {"kind": "circular_hump", "length": 0.9, "height": 0.02, "speed": 4.1667,
           "t_start": 6.0}
    lin = config_from_dict({**car(), "road": low})
    real = config_from_dict({**car(contact="unilateral", bump_stops=STOPS), "road": low})
    p = design_vector(lin.vehicle.design)
    a, b = Study(lin).metrics(p), Study(real).metrics(p)
    assert b["t_air"] == 0.0
    for k in (*COMPARED, "min_tyre_load"):
        assert b[k] == pytest.approx(a[k], rel=1e-12, abs=1e-15), k


def test_the_footprint_ramps_the_road_velocity():
    # a point contact jumps by v h'(0+) = 1.95 m/s at the hump's edge; the footprint
    # ramps it over 2a / v, and its kinks move to -a and +a
    cfg = config_from_dict(car(contact_length=0.2))
    sc = one(Study(cfg))
    g = make_grid(sc.road, cfg.scenario.T, 0.001)
    jump = np.abs(g.u_start[1, 1:] - g.u_end[1, :-1]).max()
    assert jump < 1e-9
    v, L = cfg.road.speed, cfg.wheelbase
    s = np.array([-0.1, 0.1, 0.8, 1.0])
    want = np.concatenate([6.0 + s / v, 6.0 + (s + L) / v])
    np.testing.assert_allclose(np.sort(sc.road.kinks(10.0))[-8:], np.sort(want), atol=1e-12)


@pytest.mark.parametrize(("edit", "path"), [
    (lambda d: d["vehicle"].update(contact="sticky"), "vehicle.contact"),
    (lambda d: d.update(model="rigid"), "vehicle.contact"),
    (lambda d: d.update(bump_stops={"front": {"gap": -0.01, "k1": 1e4}}), "bump_stops.front.gap"),
    (lambda d: d.update(bump_stops={"rear": {"gap": 0.05, "k1": 0.0}}), "bump_stops.rear"),
    (lambda d: d.update(dampers={"front": {"rebound_ratio": 0.0}}),
     "dampers.front.rebound_ratio"),
    (lambda d: d.update(dampers={"rear": {"rebound_ratio": -2.0}}),
     "dampers.rear.rebound_ratio"),
    (lambda d: d.update(dampers={"front": {"knee": 0.2}}), "dampers.front.knee"),
    (lambda d: d.update(dampers={"front": {"blowoff": 0.4}}), "dampers.front.blowoff"),
    (lambda d: d.update(dampers={"front": {"knee": -0.1, "blowoff": 0.4}}),
     "dampers.front.knee"),
    (lambda d: d.update(dampers={"middle": {}}), "dampers.middle"),
    (lambda d: d["vehicle"].update(contact_length=-0.1), "vehicle.contact_length"),
])
def test_bad_part_keys_are_refused_with_their_key_path(edit, path):
    d = car(contact="unilateral")
    edit(d)
    with pytest.raises(ConfigError) as exc:
        config_from_dict(d)
    assert exc.value.path == path, exc.value


def test_the_airborne_time_needs_a_tyre_that_can_lift():
    d = car()  # the linear tyre
    d["optimize"]["constraints"]["t_air"] = {"max": 0.0}
    with pytest.raises(ConfigError) as exc:
        config_from_dict(d)
    assert exc.value.path == "optimize.constraints.t_air"


def test_a_no_lift_off_limit_is_met_on_the_exact_run():
    # t_air <= 0 on the shipped hump: the NLP keeps every tyre loaded by at least its
    # band; the exact re-simulation of the optimum flies for no time at all
    d = car(contact="unilateral")
    d["optimize"]["constraints"]["t_air"] = {"max": 0.0}
    d["scenario"]["dt"] = "auto"
    # IPOPT's proof of infeasibility depends on its path, and so on the NLP's layout
    # (the same discretisation): with 10 RK4 steps per interval it comes in 39
    # iterations, with 5 in 18, with 2 in 178, with 'auto''s count for these rows not
    # within the 500 allowed. The claim tested is the tool's answer on one NLP.
    d["optimize"]["shooting_steps"] = 10
    cfg = config_from_dict(d)
    opt, _ = solve(Study(cfg), sensitivity=False)
    if opt.success:
        assert opt.optimum.metrics["t_air"] == 0.0
        assert opt.optimum.metrics["min_tyre_load"] > 0.0
    else:  # infeasible is an answer too, if IPOPT proves it
        assert opt.status in ("Infeasible_Problem_Detected", "Restoration_Failed")


def test_a_footprint_keeps_a_random_roads_step_bound():
    # the footprint only smooths the road: the step that resolves its highest
    # frequency (8 steps a period) is the road's own
    d = car(contact_length=0.18)
    d["road"] = {"kind": "iso8608", "class": "B", "speed": 27.78, "seed": 1, "fade": 50.0}
    d["moment"] = {"M0": 0.0}
    sc = one(Study(config_from_dict(d)))
    assert sc.road.max_step == pytest.approx(1 / (8 * 27.78 * 2.83), rel=1e-3)


def test_a_random_roads_footprint_in_closed_form_is_the_window_mean(monkeypatch):
    # on a sum of sinusoids the window's integral is H(s + a) - H(s - a) in closed form
    # (model/iso8608.py, Iso8608.window); the general rule (16 Gauss-Legendre nodes per
    # smooth piece, exact to rounding there) and scipy's adaptive quad of the faded road
    # give the same mean, on the fade, across both breaks and beyond
    from scipy.integrate import quad

    from halfcar_opt.model.road import footprint, make_profile

    d = car(contact_length=0.18)
    d["road"] = {"kind": "iso8608", "class": "C", "speed": 16.67, "seed": 2, "fade": 30.0}
    road = make_profile(config_from_dict(d).road)
    seen = footprint(road, 0.18)
    s = np.concatenate([np.linspace(-0.5, 120.0, 4001),
                        [-0.09, 0.0, 0.05, 0.09, 29.91, 29.95, 30.0, 30.09]])
    h, dh = seen(s)
    assert road.closed_form  # the closed form, not the rule
    with monkeypatch.context() as m:
        m.setitem(road.__dict__, "closed_form", False)
        h_rule, dh_rule = seen(s)
    scale = np.max(np.abs(h_rule))
    assert np.max(np.abs(h - h_rule)) <= 1e-12 * scale
    np.testing.assert_array_equal(dh, dh_rule)  # the slope is the ends' difference
    for x in (0.05, 29.95, 71.3):
        ref = quad(lambda y: road(np.array([y]))[0][0], x - 0.09, x + 0.09,
                   points=[p for p in (0.0, 30.0) if x - 0.09 < p < x + 0.09],
                   epsabs=1e-15, epsrel=1e-13, limit=200)[0] / 0.18
        assert seen(np.array([x]))[0][0] == pytest.approx(ref, rel=1e-10, abs=1e-14)


@pytest.mark.parametrize("name,parts", [
    ("linear", {}), ("tyre", {"contact": "unilateral"}), ("dampers", {"dampers": DAMPERS}),
    ("stops", {"bump_stops": STOPS}), ("footprint only", {"contact_length": 0.18}),
    ("symmetric dampers, a knee without blow-off",
     {"dampers": {"front": {"rebound_ratio": 1.0, "knee": 0.2, "blowoff": 1.0},
                  "rear": {"rebound_ratio": 1.0}}})])
def test_whether_a_config_switches_is_what_its_models_say(name, parts):
    # the run command decides from the config, before it builds the study, whether the
    # sweep starts beside the optimum: the same answer as the built models' switches
    from halfcar_opt.model.parts import switches

    cfg = config_from_dict(car(**parts), name="sw")
    models = [sc.model for sc in Study(cfg).scenarios.values()]
    assert switches(cfg) == any(m.active_switches() for m in models)
    assert switches(cfg) == (name not in ("linear", "footprint only",
                                          "symmetric dampers, a knee without blow-off"))


@pytest.mark.parametrize("name", ["avalon_loadcases", "avalon_ride", "avalon_paper"])
def test_whether_a_shipped_study_switches_is_what_its_models_say(name):
    from halfcar_opt.model.parts import switches

    cfg = config_from_dict(config_dict(name), name=name)
    models = [sc.model for sc in Study(cfg).scenarios.values()]
    assert switches(cfg) == any(m.active_switches() for m in models) == (
        name == "avalon_loadcases")
