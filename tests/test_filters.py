"""The comfort filters integrated exactly within each RK4 step
(halfcar_opt.numerics.filters): the propagation against the matrix exponential, a sine's
weighted RMS and VDV against the closed form, and seat metrics on steps beyond RK4's
stability limit for the filters against the independent adaptive reference."""

import casadi as ca
import numpy as np
import pytest
from conftest import config_dict
from reference import Reference
from scipy.linalg import expm

from halfcar_opt.config.config import config_from_dict
from halfcar_opt.model.iso2631 import WE, WK
from halfcar_opt.model.vehicle import build_model
from halfcar_opt.numerics.checks import largest_stable_step, rk4_stable_radius
from halfcar_opt.numerics.filters import ExactFilter, quadratic
from halfcar_opt.study.scenario import design_vector
from halfcar_opt.study.study import Study


def _propagator(w) -> tuple[ca.Function, np.ndarray, np.ndarray, np.ndarray]:
    m = w.modal()
    A, B, C = m.A, m.B, m.C
    f = ExactFilter(m)
    w0, c, tau = ca.SX.sym("w", len(B)), ca.SX.sym("c", 3), ca.SX.sym("tau")
    return ca.Function("F", [w0, c, tau], [f.propagate(w0, (c[0], c[1], c[2]), tau)]), A, B, C


@pytest.mark.parametrize("w", [WK, WE], ids=["Wk", "We"])
def test_the_modal_realisation_is_the_standards_filter(w):
    # the model integrates the filters in their modes: the same transfer function as
    # the standard's formula, to rounding (the eigenvectors' condition number is 4-5)
    f = np.logspace(-2, 3, 61)
    m = w.modal()
    assert np.allclose(m.response(f), w.analogue(f), rtol=1e-10, atol=0)
    assert m.B == pytest.approx([abs(lm) if k else 0.0 for lm in m.lam for k in (1, 0)])


@pytest.mark.parametrize("w", [WK, WE], ids=["Wk", "We"])
def test_a_quadratic_input_is_propagated_exactly(w):
    # w' = A w + B (c0 + c1 t + c2 t^2) is the top block of the augmented linear system
    # z = [w, 1, t, t^2], z' = M z, solved by scipy's expm (Pade, scaling and squaring):
    # rounding only, from a microsecond (where e^{lam t} - 1 cancels) to 50 ms (where the
    # 100 Hz mode has decayed by e^-22 and RK4 would be unstable 10 times over)
    F, A, B, _ = _propagator(w)
    n = len(B)
    rng = np.random.default_rng(7)
    for tau in (1e-6, 1e-4, 2.5e-3, 1e-2, 5e-2):
        w0, c = rng.normal(size=n), rng.normal(size=3) * [1.0, 1e2, 1e4]
        M = np.zeros((n + 3, n + 3))
        M[:n, :n], M[:n, n:] = A, np.outer(B, c)
        M[n + 1, n], M[n + 2, n + 1] = 1.0, 2.0
        exact = (expm(M * tau) @ np.concatenate([w0, [1.0, 0.0, 0.0]]))[:n]
        got = np.array(F(w0, c, tau)).ravel()
        assert np.max(np.abs(got - exact)) <= 1e-13 * np.max(np.abs(exact)), tau


@pytest.mark.parametrize("f", [1.0, 4.0, 8.0, 16.0])
def test_weighted_rms_and_vdv_of_a_sine(f):
    # a sine of amplitude a from its periodic steady state over whole periods:
    # a_w = |W| a / sqrt 2, VDV = |W| a (3 T / 8)^(1/4). The step as the model takes it:
    # the quadratic through the input at t, t + h/2, t + h, the filter's exact solution,
    # the quadratures by Simpson's weights on the states at those times. 100 steps a
    # period: the quadratic's error, O((w h)^3) within a step, averages to O((w h)^4)
    # over it (Simpson's rule is exact for cubics): 2.4e-7 at w h = 2 pi / 100
    a, periods, per = 2.0, 8, 100
    F, A, B, C = _propagator(WK)
    w = 2 * np.pi * f
    X = np.linalg.solve(1j * w * np.eye(len(B)) - A, B) * a  # steady state of a e^{jwt}
    x = X.imag  # sin = Im e^{jwt}
    h, q = 1 / f / per, np.zeros(2)
    for i in range(periods * per):
        t = i * h
        c = quadratic(*(a * np.sin(w * s) for s in (t, t + h / 2, t + h)), h)
        xm, x1 = (np.array(F(x, c, tau)).ravel() for tau in (h / 2, h))
        y = np.array([C @ x, C @ xm, C @ x1])
        q += h / 6 * np.array([y[0] ** k + 4 * y[1] ** k + y[2] ** k for k in (2, 4)])
        x = x1
    T = periods / f
    gain = abs(WK.response(f)[0])
    assert np.sqrt(q[0] / T) == pytest.approx(gain * a / np.sqrt(2), rel=1e-6)
    assert q[1] ** 0.25 == pytest.approx(gain * a * (3 * T / 8) ** 0.25, rel=1e-6)


SEATS = [{"name": "driver", "x": -0.12}, {"name": "rear", "x": -1.02}]


def _seated(dt: float):
    d = config_dict("avalon_ride")
    for k in ("pareto", "scenarios", "payloads"):
        d.pop(k)
    d["scenario"]["dt"] = dt
    return config_from_dict(d)


def test_the_filters_do_not_bound_the_step():
    # the 100 Hz band limit (|lambda| = 628 1/s) would hold RK4 to 4.3 ms; integrated
    # exactly, the filters leave the step to the vehicle: the seated model's stable step
    # is the seatless one's
    cfg = _seated(0.005)
    lam = np.linalg.eigvals(WK.state_space()[0])
    assert min(rk4_stable_radius(x / abs(x)) / abs(x) for x in lam) < 0.0044
    p = design_vector(cfg.vehicle.design)
    seated = build_model(cfg.vehicle, cfg.model, tuple((s.name, s.x) for s in cfg.seats))
    bare = build_model(cfg.vehicle, cfg.model)
    assert seated.nx == bare.nx + 2 * WK.n_states + WE.n_states
    assert largest_stable_step(seated, [p]) == largest_stable_step(bare, [p])


def test_seat_metrics_on_steps_rk4_could_not_take():
    # 5 ms and 2.5 ms on the ride study's hump (the seat filters' RK4 limit is 4.3 ms)
    # against the independent reference (tf2ss realisation, DOP853 at 1e-11): measured
    # up to 1.1e-5 at 5 ms, so 3e-5, and the error falls at least 6x when the step
    # halves: third order, 8x asymptotically (the quadratic input's error is O(h^3) and
    # the 100 Hz mode follows it), measured 7.4x (the VDV) to 14x
    ref = Reference(_seated(0.001)).metrics(design_vector(_seated(0.001).vehicle.design))
    err = {}
    for dt in (0.005, 0.0025):
        cfg = _seated(dt)
        st = Study(cfg)
        assert not st.warnings
        m = st.metrics(design_vector(cfg.vehicle.design))
        err[dt] = {k: abs(m[k] - ref[k]) / abs(ref[k])
                   for k in ("a_wz", "vdv", "a_wtheta", "a_wz@rear", "vdv@rear")}
    for k, e in err[0.005].items():
        assert e <= 3e-5, k
        assert err[0.0025][k] <= e / 6, k


def test_a_zero_length_step_is_the_identity():
    # the NLP pads a shooting interval's last steps with h = 0: the filters' step must
    # pass the states through (its quadratic's coefficients divide by h)
    from halfcar_opt.numerics.integrate import rk4_step

    cfg = _seated(0.005)
    model = build_model(cfg.vehicle, cfg.model, tuple((s.name, s.x) for s in cfg.seats))
    p = model.params(design_vector(cfg.vehicle.design))
    x = np.random.default_rng(3).normal(size=model.nx)
    xf, dq = rk4_step(model)(x, p, np.linspace(0.01, 0.1, 15), 0.0)
    assert np.array_equal(np.array(xf).ravel(), x) and not np.any(np.array(dq))
