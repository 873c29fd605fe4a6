"""Modes, ride frequencies and frequency responses of the linearised car (docs/model.md,
"Modes"): a car whose ends decouple (``Iyy = m Lf Lr``) against the two quarter cars'
closed forms and an independent eigen-analysis of each quarter car, the damping ratios'
exact derivatives, the responses against the quarter car's transfer function, the new
metrics as limits, the damper and spring tables."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import config_dict, linear_car

from halfcar_opt import api
from halfcar_opt.config.config import ConfigError, config_from_dict
from halfcar_opt.model.metrics import DESIGN, design_metrics
from halfcar_opt.model.modes import modal_analysis, zeta_function, zeta_names
from halfcar_opt.model.parts import Parts, parts_of
from halfcar_opt.model.vehicle import build_model
from halfcar_opt.numerics.frequency import frequency_response, linearise, road_input
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.views import damper_rows

G = 9.81


def decoupled(model: str) -> dict:
    """The Avalon with ``Iyy = m Lf Lr``: each end of the body moves on its own axle (a
    point over one axle is the other end's node), so the half car is two quarter cars."""
    d = linear_car(config_dict("avalon" if model == "tyre" else "avalon_paper"))
    v = d["vehicle"]
    v["Iyy"] = v["mass"] * v["Lf"] * v["Lr"]
    return d


def _quarter(ms: float, K: float, C: float, mu: float | None = None,
             kt: float | None = None) -> np.ndarray:
    """An axle's quarter car as ``xdot = A x`` (sprung mass ``ms`` on ``K``, ``C``; with
    ``mu``, ``kt``: the unsprung mass on the tyre), written here from Newton's law."""
    if mu is None:
        return np.array([[0, 1], [-K / ms, -C / ms]])
    return np.array([[0, 1, 0, 0], [-K / ms, -C / ms, K / ms, C / ms], [0, 0, 0, 1],
                     [K / mu, C / mu, -(K + kt) / mu, -C / mu]])


def _pairs(A: np.ndarray) -> list[tuple[float, float]]:
    lam = np.linalg.eigvals(A)
    return sorted((abs(x) / (2 * np.pi), -x.real / abs(x)) for x in lam if x.imag > 0)


@pytest.mark.parametrize("kind", ["rigid", "tyre"])
def test_a_decoupled_car_has_the_quarter_cars_modes(kind):
    cfg = config_from_dict(decoupled(kind))
    v, p = cfg.vehicle, design_vector(cfg.vehicle.design)
    m = build_model(v, kind)
    L = v.Lf + v.Lr
    ends = [(v.mass * v.Lr / L, 2 * v.Kf, 2 * v.Cf, 2 * (v.muf or 0), 2 * (v.kt or 0)),
            (v.mass * v.Lf / L, 2 * v.Kr, 2 * v.Cr, 2 * (v.mur or 0), 2 * (v.kt or 0))]
    want = sorted(x for ms, K, C, mu, kt in ends
                  for x in _pairs(_quarter(ms, K, C, *((mu, kt) if kind == "tyre" else ()))))
    modes = modal_analysis(m, p)
    got = sorted((e["f_Hz"], e["zeta"]) for e in modes.values())
    assert len(got) == len(want)
    for (fg, zg), (fw, zw) in zip(got, want, strict=True):
        assert fg == pytest.approx(fw, rel=1e-9)
        assert zg == pytest.approx(zw, rel=1e-9)
    if kind == "rigid":  # a 1-DOF end: the closed forms sqrt(K/m), C / (2 sqrt(K m))
        for ms, K, C, *_ in ends:
            f, z = np.sqrt(K / ms) / (2 * np.pi), C / (2 * np.sqrt(K * ms))
            assert any(abs(e["f_Hz"] - f) < 1e-9 * f and abs(e["zeta"] - z) < 1e-9
                       for e in modes.values())
    # each end's mode does not move the other axle: its node is there
    for e in (modes["bounce"], modes["pitch"]):
        assert min(abs(e["node_x"] - v.Lf), abs(e["node_x"] + v.Lr)) < 1e-6
    # the ride frequencies are the ends' undamped frequencies on their ride rates
    dm = dict(zip(DESIGN, np.array(design_metrics(m)(m.params(p))).ravel(), strict=True))
    for (ms, K, *_), k in zip(ends, ("f_ride_f", "f_ride_r"), strict=True):
        rate = K * 2 * v.kt / (K + 2 * v.kt) if kind == "tyre" else K
        assert dm[k] == pytest.approx(np.sqrt(rate / ms) / (2 * np.pi), rel=1e-12)
    assert dm["olley_ratio"] == pytest.approx(dm["f_ride_f"] / dm["f_ride_r"], rel=1e-14)
    # the NLP's damping ratios (Newton on the mode's subspace) are the eigen-analysis's
    names = {"zeta_bounce": "bounce", "zeta_pitch": "pitch", "zeta_hop_f": "wheel_hop_front",
             "zeta_hop_r": "wheel_hop_rear"}
    for k in zeta_names(m):
        assert dm[k] == pytest.approx(modes[names[k]]["zeta"], abs=1e-10), k


def test_the_damping_ratios_derivatives_are_exact():
    cfg = config_from_dict(linear_car(config_dict("avalon")))
    m = build_model(cfg.vehicle, "tyre")
    P = m.params(np.array([30000.0, 25000.0, 2500.0, 2200.0]))
    p = ca.SX.sym("p", m.n_par)
    J = ca.Function("J", [p], [ca.jacobian(zeta_function(m)(p), p)])
    got = np.array(J(P))
    for j in range(4):  # the design: central differences, step 1e-5 relative
        h = 1e-5 * P[j]
        e = np.zeros_like(P)
        e[j] = h
        fd = (np.array(zeta_function(m)(P + e)) - np.array(zeta_function(m)(P - e))).ravel()
        assert got[:, j] == pytest.approx(fd / (2 * h), rel=1e-6, abs=1e-12)


def test_the_frequency_response_is_the_quarter_cars_transfer_function():
    cfg = config_from_dict(decoupled("rigid"))
    v = cfg.vehicle
    m = build_model(v, "rigid")
    lin = linearise(m, design_vector(v.design))
    f = np.geomspace(0.3, 30.0, 50)
    speed, L = 4.0, v.Lf + v.Lr
    Y = frequency_response(lin, road_input(f, speed, L), f)
    s = 2j * np.pi * f
    for ms, K, C, x, delay in ((v.mass * v.Lr / L, 2 * v.Kf, 2 * v.Cf, v.Lf, 1.0),
                               (v.mass * v.Lf / L, 2 * v.Kr, 2 * v.Cr, -v.Lr,
                                np.exp(-s * L / speed))):
        H = (C * s + K) / (ms * s**2 + C * s + K)  # body over road displacement
        acc = Y["zdd"] - x * Y["thetadd"]  # the body point over the axle
        assert acc == pytest.approx(s**2 * H * delay, rel=1e-9)
    # a footprint of 2a averages the road: sin(ka)/(ka) on each input
    U = road_input(f, speed, L, contact_length=0.2)
    k = 2 * np.pi * f / speed
    assert U[0] == pytest.approx(np.sin(k * 0.1) / (k * 0.1), rel=1e-12)


def test_ride_limits_are_met_by_the_optimum():
    d = config_dict("avalon_paper")
    d["optimize"] = {"constraints": {"zeta_bounce": {"min": 0.3}, "olley_ratio": {"max": 0.9}}}
    opt = api.optimize(config_from_dict(d))
    assert opt.success
    met = opt.optimum.metrics
    assert met["zeta_bounce"] >= 0.3 - 1e-9 and met["olley_ratio"] <= 0.9 + 1e-9
    assert {"zeta_bounce >= 0.3", "olley_ratio <= 0.9"} <= set(opt.active)
    free = api.optimize(config_from_dict(config_dict("avalon_paper")))
    assert free.optimum.metrics["olley_ratio"] > 0.9  # the limits bind: J pays for them
    assert opt.J > free.J


def test_a_wheel_hop_metric_needs_the_tyre_model():
    d = config_dict("avalon_paper")
    d["optimize"] = {"constraints": {"zeta_hop_f": {"min": 0.2}}}
    with pytest.raises(ConfigError) as e:
        config_from_dict(d)
    assert e.value.path == "optimize.constraints.zeta_hop_f"


def test_the_damper_table_is_the_law_at_the_test_speeds():
    parts = Parts(rho=(2.5, 1.0), knee=(0.2, None), blowoff=(0.4, 1.0))
    rows = damper_rows(parts, {"Cf": 3500.0, "Cr": 2000.0}, "x")
    F = {(r["axle"], r["direction"], r["speed_m_per_s"]): r["force_per_damper_N"]
         for r in rows}
    cc, cr = 2 * 3500 / 3.5, 2 * 3500 * 2.5 / 3.5  # compression, rebound coefficients
    assert F["front", "compression", 0.1] == pytest.approx(cc * 0.1, rel=1e-14)
    assert F["front", "compression", 0.5] == pytest.approx(cc * (0.2 + 0.4 * 0.3), rel=1e-14)
    assert F["front", "rebound", 1.0] == pytest.approx(cr * (0.2 + 0.4 * 0.8), rel=1e-14)
    assert F["rear", "rebound", 0.3] == F["rear", "compression", 0.3] == 2000 * 0.3
    # a design's own ratio, where Rf is a design variable
    rows = damper_rows(parts, {"Cf": 3500.0, "Cr": 2000.0, "Rf": 1.0, "Rr": 3.0}, "x")
    assert rows[0]["force_per_damper_N"] == pytest.approx(3500 * 0.05, rel=1e-14)


def test_the_real_cars_modes_are_its_linear_cars_at_rest():
    # at rest no wheel flies, no stop is touched and a damper acts with its mean
    # coefficient: the real car linearised is the linear car with the same design
    real = config_from_dict(config_dict("avalon"))
    lin = config_from_dict(linear_car(config_dict("avalon")))
    p = np.array([30000.0, 25000.0, 2500.0, 2200.0])
    a = modal_analysis(build_model(real.vehicle, "tyre", parts=parts_of(real)), p)
    b = modal_analysis(build_model(lin.vehicle, "tyre"), p)
    for name in b:
        for k in ("f_Hz", "zeta", "f_damped_Hz"):
            assert a[name][k] == pytest.approx(b[name][k], rel=1e-12), (name, k)
        assert a[name]["f_damped_Hz"] == pytest.approx(
            a[name]["f_Hz"] * np.sqrt(1 - a[name]["zeta"] ** 2), rel=1e-12)
