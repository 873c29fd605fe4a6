"""Metrics of docs/model.md, defined once as CasADi expressions of the model outputs.

The same definitions serve the optimiser (symbolically, inside the NLP) and the report
(numerically, on a simulated trajectory), so the two cannot drift apart:

* *running* metrics are RMS values ``sqrt(q / T)`` of a quadrature ``q = int c(y) dt``
  that the RK4 step integrates alongside the states;
* *peak* metrics are ``max |s(y)|`` over samples taken at both one-sided limits of every
  grid node (the inputs, and so the accelerations, jump at the kinks);
* *floor* metrics are ``min s(y)`` over the same samples;
* *design* metrics depend on the design ``p`` only (static deflection, natural
  frequencies).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .names import FLOOR_METRICS, PEAK_METRICS
from .vehicle import OUTPUT_NAMES, G, HalfCarModel

_Y = {name: i for i, (name, _) in enumerate(OUTPUT_NAMES)}

#: Running metrics, in the order of the quadrature vector ``q``.
RUNNING: tuple[str, ...] = ("a_rms", "l_rms", "rms_thetadd", "rms_defl")
#: Peak metrics ``max |signal|``.
PEAK: tuple[str, ...] = PEAK_METRICS
#: Floor metrics ``min signal``.
FLOOR: tuple[str, ...] = FLOOR_METRICS
#: Metrics of the design alone.
DESIGN: tuple[str, ...] = ("static_defl_f", "static_defl_r", "f_bounce", "f_pitch")
#: Peak/floor metrics whose signal is continuous in time (positions): nodes suffice.
CONTINUOUS: frozenset[str] = frozenset({"d_max"})


def _y(y: ca.SX, name: str) -> ca.SX:
    return y[_Y[name]]


def running_integrands(model: HalfCarModel) -> ca.Function:
    """``c(y)``: integrands of the :data:`RUNNING` metrics (their units squared).

    ``l_rms`` uses the dynamic tyre load relative to the static tyre load of each axle
    (docs/model.md: in the tyre model that includes the axle's unsprung weight).
    """
    y = ca.SX.sym("y", len(OUTPUT_NAMES))
    Wf, Wr = model.static_tyre_load
    c = ca.vertcat(
        _y(y, "zdd") ** 2,
        ((_y(y, "T_f") / Wf) ** 2 + (_y(y, "T_r") / Wr) ** 2) / 2,
        _y(y, "thetadd") ** 2,
        (_y(y, "d_f") ** 2 + _y(y, "d_r") ** 2) / 2)
    return ca.Function("running_integrands", [y], [c], ["y"], ["c"])


def sample_signals(model: HalfCarModel) -> ca.Function:
    """``s(y)``: one row per :data:`PEAK` and :data:`FLOOR` metric signal.

    Rows are ``d_max`` (2: front, rear), ``peak_zdd``, ``peak_thetadd``,
    ``min_tyre_load`` (2: total front and rear tyre load in N).
    """
    y = ca.SX.sym("y", len(OUTPUT_NAMES))
    Wf, Wr = model.static_tyre_load
    s = ca.vertcat(_y(y, "d_f"), _y(y, "d_r"), _y(y, "zdd"), _y(y, "thetadd"),
                   Wf + _y(y, "T_f"), Wr + _y(y, "T_r"))
    return ca.Function("sample_signals", [y], [s], ["y"], ["s"])


#: Rows of :func:`sample_signals` that belong to each peak/floor metric.
SIGNAL_ROWS: dict[str, slice] = {"d_max": slice(0, 2), "peak_zdd": slice(2, 3),
                                 "peak_thetadd": slice(3, 4), "min_tyre_load": slice(4, 6)}


def _ride_rate(K: ca.SX, model: HalfCarModel) -> ca.SX:
    """Per-corner ride rate: the spring in series with the tyre (tyre model)."""
    if model.kind == "tyre":
        kt = model.vehicle.kt
        return K * kt / (K + kt)
    return K


def design_metrics(model: HalfCarModel) -> ca.Function:
    """``(p) -> [static_defl_f, static_defl_r, f_bounce, f_pitch]`` (m, m, Hz, Hz).

    The frequencies are the undamped body modes on the ride rates, from the 2x2
    eigenproblem ``K v = w^2 M v``. The bounce mode is the one that tends to the
    uncoupled bounce frequency ``sqrt(K11 / m)``: by interlacing, the lower root when
    ``K11/m < K22/Iyy``, else the upper.
    """
    v = model.vehicle
    p = ca.SX.sym("p", 4)
    Kf, Kr = _ride_rate(p[0], model), _ride_rate(p[1], model)
    Wf, Wr = model.sprung_weight
    k11 = 2 * Kf + 2 * Kr
    k12 = -2 * Kf * v.Lf + 2 * Kr * v.Lr
    k22 = 2 * Kf * v.Lf**2 + 2 * Kr * v.Lr**2
    a, d = k11 / v.mass, k22 / v.Iyy
    # eigenvalues of M^-1 K: trace/determinant form, written to avoid cancellation
    disc = ca.sqrt((a - d) ** 2 + 4 * k12**2 / (v.mass * v.Iyy))
    lo, hi = (a + d - disc) / 2, (a + d + disc) / 2
    w2_bounce = ca.if_else(a <= d, lo, hi)
    w2_pitch = ca.if_else(a <= d, hi, lo)
    out = ca.vertcat(Wf / (2 * p[0]), Wr / (2 * p[1]),
                     ca.sqrt(w2_bounce) / (2 * np.pi), ca.sqrt(w2_pitch) / (2 * np.pi))
    return ca.Function("design_metrics", [p], [out], ["p"], ["m"])


def metrics_from_samples(q: np.ndarray, s_samples: np.ndarray, design_values: np.ndarray,
                         T: float) -> dict[str, float]:
    """Assemble every metric from the quadratures, signal samples and design values.

    Parameters
    ----------
    q : ndarray, shape (len(RUNNING),)
        Quadratures over ``[0, T]``.
    s_samples : ndarray, shape (6, n)
        :func:`sample_signals` at both one-sided limits of every node.
    design_values : ndarray, shape (4,)
        :func:`design_metrics` of the design.
    T : float
        Horizon (s).
    """
    out = {name: float(np.sqrt(max(qi, 0.0) / T)) for name, qi in zip(RUNNING, q, strict=True)}
    for name in PEAK:
        out[name] = float(np.max(np.abs(s_samples[SIGNAL_ROWS[name]])))
    for name in FLOOR:
        out[name] = float(np.min(s_samples[SIGNAL_ROWS[name]]))
    out.update({n: float(x) for n, x in zip(DESIGN, design_values, strict=True)})
    return out


def objective_coefficients(weights: dict[str, float], norm: dict[str, float]
                           ) -> dict[str, float]:
    """The objective as a linear form in the metrics: ``J = sum_i c_i f_i``,
    ``c_i = w_i / f_i(p0)`` (docs/model.md), for the metrics with a non-zero weight."""
    return {k: w / norm[k] for k, w in weights.items() if w}


def objective_value(metrics: dict[str, float], weights: dict[str, float],
                    norm: dict[str, float]) -> float:
    """``J = sum_i w_i f_i / f_i(p0)``: the one formula of the objective (the NLP uses
    the same :func:`objective_coefficients`). At ``p0`` itself ``J = sum_i w_i``."""
    return float(sum(c * metrics[k] for k, c in objective_coefficients(weights, norm).items()))


def static_loads(model: HalfCarModel) -> dict[str, float]:
    """Static axle loads (N): sprung weight per axle and total tyre load per axle.

    The static spring deflections are design metrics (:func:`design_metrics`).
    """
    Wf, Wr = model.sprung_weight
    Tf, Tr = model.static_tyre_load
    return {"W_f": Wf, "W_r": Wr, "tyre_load_f": Tf, "tyre_load_r": Tr, "g": G}


def modal_analysis(model: HalfCarModel, p: np.ndarray) -> dict[str, dict[str, float]]:
    """Damped modes of the linearised model: natural frequency (Hz) and damping ratio.

    Each complex pair of eigenvalues ``lambda`` of ``A = d xdot / d x`` gives
    ``f = |lambda| / (2 pi)`` and ``zeta = -Re(lambda) / |lambda|``. A mode is named by
    the degree of freedom that holds most of its kinetic energy (body bounce, body pitch,
    front or rear wheel hop). Overdamped (real) modes are reported with ``f = 0``.
    """
    v = model.vehicle
    lam, vec = np.linalg.eig(model.state_matrix(p))
    inertia = [v.mass, v.Iyy] + ([2 * v.muf, 2 * v.mur] if model.kind == "tyre" else [])
    names = ["bounce", "pitch", "wheel_hop_front", "wheel_hop_rear"]
    modes: dict[str, dict[str, float]] = {}
    for i in np.argsort(np.abs(lam)):
        if lam[i].imag < 0:
            continue  # one of each conjugate pair
        pos = vec[0::2, i]  # position components: z, theta, (z_uf, z_ur)
        energy = np.array(inertia) * np.abs(pos) ** 2
        name = names[int(np.argmax(energy))]
        mag = abs(lam[i])
        entry = {"f_Hz": float(mag / (2 * np.pi)) if lam[i].imag > 0 else 0.0,
                 "zeta": float(-lam[i].real / mag) if lam[i].imag > 0 else 1.0}
        if name not in modes or (lam[i].imag > 0 and modes[name]["f_Hz"] == 0.0):
            modes[name] = entry
    return modes
