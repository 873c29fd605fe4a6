"""Exact stationary statistics on ISO 8608 roads: the quarter car's closed forms, an
independent frequency-domain computation, the time-domain estimate, exact derivatives
and the comfort-optimal damper found by the optimiser."""

import dataclasses
import itertools

import casadi as ca
import numpy as np
import pytest
from conftest import config_dict, linear_car, one
from reference import WE_CONSTANTS, WK_CONSTANTS, iso_weighting
from scipy.integrate import quad

from halfcar_opt import api
from halfcar_opt.config.config import ConfigError, config_from_dict
from halfcar_opt.model.vehicle import build_model
from halfcar_opt.numerics.integrate import Simulator
from halfcar_opt.numerics.stationary import Stationary
from halfcar_opt.study.study import Study

M, LF, LR = 1570.0, 1.23, 1.65
L = LF + LR
P0 = np.array([36400.0, 27300.0, 3250.0, 2600.0])
#: Seats above the axles: with Iyy = m Lf Lr the half car is two quarter cars, and the
#: body point above an axle moves as that axle's quarter car (docs/model.md).
AXLE_SEATS = [{"name": "front", "x": LF}, {"name": "rear", "x": -LR}]
GD0 = 64e-6  # class B


def _decoupled(v=5.0, band=(0.004, 40.0), **extra):
    d = linear_car(config_dict("avalon"))
    d.pop("pareto")
    d["vehicle"]["Iyy"] = M * LF * LR
    d["moment"] = {"M0": 0.0, "t_on": 0.0}
    d["road"] = {"kind": "iso8608", "class": "B", "speed": v, "band": list(band),
                 "fade": 1.0}
    d["scenario"] = {"T": 2.0, "dt": "auto"}
    d["seats"] = AXLE_SEATS
    d.update(extra)
    return config_from_dict(d)


def _quarter(v, axle):
    """Per-corner sprung and unsprung mass and the road velocity's one-sided PSD
    ``G = (2 pi n0)^2 Gd(n0) v`` of a white-velocity road (waviness 2)."""
    vv = _decoupled(v).vehicle
    ms = M * (LR if axle == "front" else LF) / (2 * L)
    mu = vv.muf if axle == "front" else vv.mur
    return ms, mu, vv.kt, 4 * np.pi**2 * GD0 * 0.1**2 * v


def test_quarter_car_closed_forms():
    # white road velocity of intensity G/2: var(body acc) = G/4 ((ms+mu) k^2/(c ms^2) +
    # c kt / ms^2), var(travel) = G/4 (ms+mu)/c (Gobbi & Mastinu 2001); the band here
    # (0.004-40 cycles/m at 5 m/s, 0.02-200 Hz) leaves out 1.3e-5 of the acceleration
    cfg = _decoupled()
    model = build_model(cfg.vehicle, "tyre", tuple((s.name, s.x) for s in cfg.seats))
    st = Stationary(model, cfg.road)
    e = st.metrics(P0)
    var_d = []
    for axle, k, c in (("front", P0[0], P0[2]), ("rear", P0[1], P0[3])):
        ms, mu, kt, G = _quarter(5.0, axle)
        acc = np.sqrt(G / 4 * ((ms + mu) * k**2 / (c * ms**2) + c * kt / ms**2))
        assert e[f"a_rms@{axle}"] == pytest.approx(acc, rel=5e-5)
        var_d.append(G / 4 * (ms + mu) / c)
    assert e["rms_defl"] == pytest.approx(np.sqrt(np.mean(var_d)), rel=5e-5)
    # the frequency rule's own error estimate is far below those
    assert max(st.error(P0).values()) < 1e-6


def test_optimiser_finds_the_comfort_optimal_damper_per_axle(monkeypatch):
    # minimise the seat accelerations over the axles: each depends on its own axle only,
    # the springs go to their lower bounds and the dampers to c = k sqrt((ms+mu)/kt)
    # (Crolla; Gobbi & Mastinu); issue 10 asks for 0.5 %, the exact statistics give 1e-4
    d = {"weights": {"a_rms@front": 0.5, "a_rms@rear": 0.5},
         "constraints": {"d_max": None, "static_defl_f": None, "static_defl_r": None},
         "bounds": {"Kf": [30000.0, 80000.0], "Kr": [25000.0, 80000.0],
                    "Cf": [500.0, 8000.0], "Cr": [500.0, 8000.0]}}
    o = api.optimize(_decoupled(optimize=d), sensitivity=False)
    assert o.success
    des = o.optimum.design
    assert des["Kf"] == pytest.approx(30000.0, rel=1e-6)
    assert des["Kr"] == pytest.approx(25000.0, rel=1e-6)
    for axle, k, key in (("front", 30000.0, "Cf"), ("rear", 25000.0, "Cr")):
        ms, mu, kt, _ = _quarter(5.0, axle)
        assert des[key] == pytest.approx(k * np.sqrt((ms + mu) / kt), rel=1e-4), key
    # a block of exact metrics alone needs no shooting: the NLP is the design itself
    runs, run = [], Simulator.run
    monkeypatch.setattr(Simulator, "run", lambda self, *a, **k: runs.append(a) or run(
        self, *a, **k))
    st = Study(_decoupled(optimize=d))
    assert runs == []  # dt auto: no metric in use is the run's, so no trial runs
    st.baseline()
    block = st.problem().blocks[0]
    assert block.K == 0 and not block.timed and block.exact and block.scaling_run is None
    # ... and no simulation: neither its scaling, its start nor its screen runs the car
    runs.clear()
    sol = st.optimize()
    assert runs == []
    assert sol.design == pytest.approx(des, rel=1e-9)


def _independent(cfg, p, speed, weights=True, footprint=0.0):
    """The metrics from docs/model.md's tyre model written out in numpy, its frequency
    response integrated over the band by scipy's adaptive quad (per output), with the
    reference simulator's tf2ss weightings: shares no code with Stationary. A footprint
    ``2a`` averages the road over its window: the wheel sees ``sin(k a) / (k a)`` of each
    wave, ``k = 2 pi n``."""
    v = cfg.vehicle
    Kf, Kr, Cf, Cr = p
    m, Iyy, Lf, Lr = v.mass, v.Iyy, v.Lf, v.Lr
    mf, mr, kt = 2 * v.muf, 2 * v.mur, 2 * v.kt
    K = np.array([[2 * (Kf + Kr), -2 * Kf * Lf + 2 * Kr * Lr, -2 * Kf, -2 * Kr],
                  [-2 * Kf * Lf + 2 * Kr * Lr, 2 * (Kf * Lf**2 + Kr * Lr**2), 2 * Kf * Lf,
                   -2 * Kr * Lr],
                  [-2 * Kf, 2 * Kf * Lf, 2 * Kf + kt, 0.0],
                  [-2 * Kr, -2 * Kr * Lr, 0.0, 2 * Kr + kt]])
    C = np.array([[2 * (Cf + Cr), -2 * Cf * Lf + 2 * Cr * Lr, -2 * Cf, -2 * Cr],
                  [-2 * Cf * Lf + 2 * Cr * Lr, 2 * (Cf * Lf**2 + Cr * Lr**2), 2 * Cf * Lf,
                   -2 * Cr * Lr],
                  [-2 * Cf, 2 * Cf * Lf, 2 * Cf, 0.0],
                  [-2 * Cr, -2 * Cr * Lr, 0.0, 2 * Cr]])
    Mm = np.diag([m, Iyy, mf, mr])
    tau = (Lf + Lr) / speed
    Wf, Wr = m * 9.81 * Lr / (Lf + Lr) + mf * 9.81, m * 9.81 * Lf / (Lf + Lr) + mr * 9.81
    wk, we = iso_weighting(**WK_CONSTANTS), iso_weighting(**WE_CONSTANTS)
    x_seat = cfg.seats[0].x

    def resp(W, s):
        A, B, Cc, D = W
        return Cc @ np.linalg.solve(s * np.eye(len(B)) - A, B) + D

    def outputs(n):
        s = 2j * np.pi * speed * n
        road = np.array([0.0, 0.0, kt, kt * np.exp(-s * tau)])  # tyre force per unit h
        q = np.linalg.solve(-(2 * np.pi * speed * n) ** 2 * Mm + s * C + K, road)
        acc = s**2 * q
        a_seat = acc[0] - x_seat * acc[1]
        Tf, Tr = kt * (1 - q[2]), kt * (np.exp(-s * tau) - q[3])
        return {"a_rms": acc[0], "a_wz": resp(wk, s) * a_seat, "a_wtheta": resp(we, s) * acc[1],
                "rms_thetadd": acc[1], "l_rms": (Tf / Wf, Tr / Wr),
                "rms_defl": (q[2] - q[0] + Lf * q[1], q[3] - q[0] - Lr * q[1])}

    band, gd = cfg.road.band, cfg.road.Gd0 or 256e-6

    def mean_square(key):
        def f(n):
            y = outputs(n)[key]
            y = y if isinstance(y, tuple) else (y,)
            a = footprint / 2
            gain = np.sin(2 * np.pi * n * a) / (2 * np.pi * n * a) if a else 1.0
            return (sum(abs(c) ** 2 for c in y) / len(y) * gd * (n / 0.1) ** -2.0
                    * gain**2)
        edges = np.geomspace(*band, 40)
        return sum(quad(f, a, b, epsabs=0, epsrel=1e-11, limit=200)[0]
                   for a, b in itertools.pairwise(edges))

    return {k: float(np.sqrt(mean_square(k))) for k in
            ("a_rms", "a_wz", "a_wtheta", "rms_thetadd", "l_rms", "rms_defl")}


@pytest.mark.parametrize(("speed", "footprint"), [(8.0, 0.0), (25.0, 0.0), (8.0, 0.18)])
def test_exact_statistics_agree_with_an_independent_computation(speed, footprint):
    # the Avalon on a class C road: both wheels, a wheelbase apart, pitch coupled (the
    # delay matters), the weighted seat and pitch values; to 1e-6 (issue 10: 0.1 %);
    # with the shipped real car's 0.18 m footprint (at 8 m/s it takes 0.5-8 % off them)
    d = linear_car(config_dict("avalon"))
    d["vehicle"]["contact_length"] = footprint
    d.pop("pareto")
    d["moment"] = {"M0": 0.0, "t_on": 0.0}
    d["road"] = {"kind": "iso8608", "class": "C", "speed": speed}
    d["seats"] = [{"name": "driver", "x": 0.35}]
    cfg = config_from_dict(d)
    model = build_model(cfg.vehicle, "tyre", (("driver", 0.35),))
    ours = Stationary(model, cfg.road, contact_length=footprint).metrics(P0)
    ref = _independent(cfg, P0, speed, footprint=footprint)
    for k, val in ref.items():
        assert ours[k] == pytest.approx(val, rel=1e-6), k
    # and the study takes the footprint from its vehicle
    assert one(Study(cfg)).stationary.metrics(P0) == ours


def test_derivatives_are_exact():
    # the NLP differentiates the stationary values symbolically: against central
    # differences in the design and in the speed
    cfg = _decoupled(v=20.0, band=(0.011, 2.83))
    model = build_model(cfg.vehicle, "tyre", (("front", LF),))
    st = Stationary(model, cfg.road)
    p, v = ca.MX.sym("p", model.n_par), ca.MX.sym("v")
    jac = ca.Function("j", [p, v], [ca.jacobian(st.function(p, v), ca.vertcat(p, v))])
    x0, v0 = model.params(P0), 20.0
    J = np.array(jac(x0, v0))
    for i, h in [(0, 1.0), (2, 0.1), (4, 0.1), (model.n_par, 1e-4)]:  # Kf, Cf, mass, speed
        e = np.zeros(model.n_par + 1)
        e[i] = h
        up = np.array(st.function(x0 + e[:-1], v0 + e[-1])).ravel()
        dn = np.array(st.function(x0 - e[:-1], v0 - e[-1])).ravel()
        assert J[:, i] == pytest.approx((up - dn) / (2 * h), rel=1e-5, abs=1e-12), i


def test_design_kernels_are_casadis_derivatives_of_the_rule():
    # the NLP that IPOPT solves takes the values, the Jacobian and the Hessian in the
    # design from numpy over all frequencies at once (numerics/spectral.py: the design
    # derivatives by hand, the Hessian's second part by an adjoint solve): the same
    # numbers as CasADi's own derivatives of the symbolic rule Stationary.function, to
    # rounding; at two speeds and two loads (what the kernels keep per speed and load),
    # under a footprint
    cfg = _decoupled(v=20.0, band=(0.011, 2.83))
    model = build_model(cfg.vehicle, "tyre", (("front", LF),))
    st = Stationary(model, cfg.road, contact_length=0.18)
    k = st.kernels
    d, mu = ca.MX.sym("d", 4), ca.MX.sym("mu", len(st.names))
    P = model.params(P0)
    heavier = P[4:].copy()
    heavier[0] += 75.0  # the mass (kg)
    rng = np.random.default_rng(3)
    for r, v in ((P[4:], 20.0), (heavier, 12.0)):
        mean = st.function(ca.vertcat(d, r), v) ** 2  # the RMS values' squares
        ref = ca.Function("ref", [d, mu], [mean, ca.jacobian(mean, d),
                                           ca.hessian(ca.dot(mu, mean), d)[0]])
        for design in (P0, P0 * (1 + 0.3 * rng.standard_normal(4))):
            m = rng.standard_normal(len(st.names))
            want = [np.array(x) for x in ref(design, m)]
            got = [np.array(k.mean(design, r, v)), np.array(k.jacobian(design, r, v)),
                   np.array(k.hessian(design, r, v, m))]
            for a, b in zip(want, got, strict=True):
                assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a)), (a, b)
            # and through CasADi: the mean's own Jacobian is the kernels' (custom_jacobian)
            J = ca.Function("J", [d], [ca.jacobian(k.mean(d, r, v), d)])(design)
            assert np.max(np.abs(np.array(J) - want[1])) <= 1e-12 * np.max(np.abs(want[1]))
            if v == 20.0:  # the values a study reports (its own load) are the same numbers
                vals = np.array(list(st.metrics(design, v).values()))
                assert vals**2 == pytest.approx(want[0].ravel(), rel=1e-12)


def test_time_domain_estimate_agrees_within_its_statistical_error():
    # a 600 m realisation (40 s at 15 m/s): its RMS values against the exact ones; the
    # fade-in alone removes 10/600 of the mean square (-0.8 %), the finite sum of
    # sinusoids and the record length leave about as much again
    base = linear_car(config_dict("avalon"))
    base.pop("pareto")
    base["moment"] = {"M0": 0.0, "t_on": 0.0}
    base["road"] = {"kind": "iso8608", "class": "C", "speed": 15.0, "components": 2000}
    base["scenario"] = {"T": 40.0, "dt": "auto"}
    st = Study(config_from_dict(base))
    exact = st.metrics(P0)
    ev = one(st).evaluate(dict(zip(("Kf", "Kr", "Cf", "Cr"), P0, strict=True)))
    assert set(ev.time_domain) == set(one(st).exact)
    for k in ("a_rms", "l_rms", "rms_defl", "rms_thetadd"):
        assert ev.time_domain[k] == pytest.approx(exact[k], rel=0.03), k
    timed = dataclasses.replace(st.cfg, road=dataclasses.replace(st.cfg.road,
                                                                 statistics="time"))
    assert Study(timed).metrics(P0)["a_rms"] == pytest.approx(ev.time_domain["a_rms"],
                                                              rel=1e-12)


@pytest.mark.parametrize(("road", "path"), [
    ({"kind": "circular_hump", "length": 0.9, "height": 0.1, "speed": 4.0,
      "statistics": "exact"}, "road.statistics"),
    ({"kind": "iso8608", "class": "B", "speed": 20.0, "statistics": "lyapunov"},
     "road.statistics"),
    ({"kind": "iso8608", "class": "B", "iso_class": "B", "speed": 20.0}, "road.class"),
])
def test_bad_statistics_keys_name_their_path(road, path):
    d = linear_car(config_dict("avalon"))
    d.pop("pareto")
    d["road"] = road
    with pytest.raises(ConfigError) as exc:
        config_from_dict(d)
    assert exc.value.path == path


@pytest.mark.slow
def test_time_domain_optimiser_finds_the_optimal_damper_within_its_statistical_error():
    # the same quarter cars on the time-domain road (statistics: time), three seeds: each
    # run's RMS is an estimate from a 120 m record, so its optimal damper scatters about
    # c* = k sqrt((ms+mu)/kt); the seeds' mean must lie within three standard errors of
    # their scatter (and every seed within 10 %: the optimum of a/c + b c is flat, a 1 %
    # error of the estimate moves it by several)
    d = {"weights": {"a_rms@front": 0.5, "a_rms@rear": 0.5},
         "constraints": {"d_max": None, "static_defl_f": None, "static_defl_r": None},
         "bounds": {"Kf": [30000.0, 80000.0], "Kr": [25000.0, 80000.0],
                    "Cf": [500.0, 8000.0], "Cr": [500.0, 8000.0]}}
    ratios = []
    for seed in (0, 1, 2):
        cfg = _decoupled(optimize=d)
        # a 10 m fade-in (2 body periods at 5 m/s); a 1 m one is a ramp onto the long waves whose
        # transient biases the record's RMS by +3-6 % (measured), towards more damping
        road = dataclasses.replace(cfg.road, statistics="time", seed=seed, components=5000,
                                   fade=10.0)
        cfg = dataclasses.replace(cfg, road=road,
                                  scenario=dataclasses.replace(cfg.scenario, T=24.0))
        o = api.optimize(cfg, sensitivity=False)
        assert o.success
        des = o.optimum.design
        for axle, k, key in (("front", 30000.0, "Cf"), ("rear", 25000.0, "Cr")):
            ms, mu, kt, _ = _quarter(5.0, axle)
            ratios.append(des[key] / (k * np.sqrt((ms + mu) / kt)))
    r = np.array(ratios)
    assert np.all(np.abs(r - 1) < 0.10), r
    assert abs(r.mean() - 1) <= 3 * r.std(ddof=1) / np.sqrt(len(r)) + 1e-3, r
