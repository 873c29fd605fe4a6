"""Metrics of docs/model.md, defined once as CasADi expressions of the model outputs.

Each metric is one entry of the registry :data:`halfcar_opt.names.METRICS` (its kind
and its expression of the outputs); this module turns the registry into CasADi
functions. The same definitions serve the optimiser (symbolically, inside the NLP) and the report
(numerically, on a simulated trajectory), so the two cannot drift apart:

* *running* metrics are RMS values ``sqrt(q / T)`` of a quadrature ``q = int c(y) dt``
  that the RK4 step integrates alongside the states;
* *peak* metrics are ``max |s(y)|`` over samples taken at both one-sided limits of every
  grid node (the inputs, and so the accelerations, jump at the kinks) and at the interior
  points of every step;
* *floor* metrics are ``min s(y)`` over the same samples;
* *design* metrics depend on the design ``p`` only (static deflection, natural
  frequencies).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from halfcar_opt.model.modes import modal_analysis, zeta_function, zeta_names
from halfcar_opt.model.vehicle import VEHICLE_PARAMS, G, HalfCarModel
from halfcar_opt.names import METRICS, N_DESIGN, MetricInfo, metric_info, of_kind, seat_metric_names

#: The design metrics (functions of the design alone), in registry order: the rows of
#: :func:`design_metrics`. A model's whole set, seats included, is :func:`metric_set`.
DESIGN: tuple[str, ...] = of_kind("design")


@dataclass(frozen=True)
class MetricSet:
    """The metrics one model offers, by how they are computed, each with its registry
    entry bound to the model's seats (:func:`~halfcar_opt.names.metric_info`).

    Attributes
    ----------
    quadrature : tuple of str
        ``rms`` and ``dose`` metrics, in the order of the quadrature vector ``q``.
    peak, floor, design, ratio : tuple of str
        The other kinds.
    info : dict
        ``{name: MetricInfo}`` of every metric of the set.
    signal_rows : dict
        Rows of :func:`sample_signals` that belong to each peak/floor metric.
    """

    quadrature: tuple[str, ...]
    peak: tuple[str, ...]
    floor: tuple[str, ...]
    design: tuple[str, ...]
    ratio: tuple[str, ...]
    info: dict[str, MetricInfo]
    signal_rows: dict[str, slice]

    @property
    def names(self) -> tuple[str, ...]:
        """Every metric of the set, the registry's order then the seats'."""
        return tuple(self.info)

    @property
    def continuous(self) -> frozenset[str]:
        """Peak metrics whose signal is continuous in time (positions, filter outputs):
        nodes suffice."""
        return frozenset(k for k in self.peak if self.info[k].continuous)

    def shoots(self, metrics: tuple[str, ...], exact: tuple[str, ...] = ()) -> bool:
        """Whether ``metrics`` need the run: a quadrature that is not one of the ``exact``
        stationary metrics, a peak or a floor (exact stationary and design metrics alone
        need no shooting, and no simulation at all)."""
        return any(m in self.peak or m in self.floor or (m in self.quadrature
                                                          and m not in exact)
                   for m in metrics)

    def value(self, name: str, q: float, T: float) -> float:
        """A quadrature metric's value from its integral ``q`` over ``[0, T]``: ``sqrt(q /
        T)`` (rms), ``q^(1/4)`` (dose) or ``q`` itself (time)."""
        q = max(q, 0.0)
        kind = self.info[name].kind
        if kind == "time":
            return float(q)
        return float(q ** 0.25 if kind == "dose" else np.sqrt(q / T))


def metric_names(seats: tuple[str, ...]) -> tuple[str, ...]:
    """Every metric name a model with these seats offers (none: no comfort metrics)."""
    base = [k for k, m in METRICS.items() if seats or not m.comfort]
    return (*base, *seat_metric_names(seats))


def metric_set(model: HalfCarModel) -> MetricSet:
    """The :class:`MetricSet` of a model (cached on it)."""
    key = ("metric_set",)
    if key not in model.cache:
        seats = tuple(n for n, _ in model.seats)
        first = seats[0] if seats else None
        info = {}
        present = dict.fromkeys(model.output_names, 0.0)
        for k in metric_names(seats):
            m = metric_info(k, first)
            try:  # a metric of a filter this model does not carry is not offered
                if m.terms is not None:
                    m.terms(present, (1.0, 1.0))
            except KeyError:
                continue
            if m.kind == "ratio" and not set(m.of) <= set(info):
                continue
            if m.wheels and model.kind != "tyre":
                continue
            info[k] = m

        def kind(*ks: str) -> tuple[str, ...]:
            return tuple(k for k, m in info.items() if m.kind in ks)

        zeros = dict.fromkeys(model.output_names, 0.0)
        rows, n0 = {}, 0
        for k in kind("peak") + kind("floor"):  # the order sample_signals stacks them
            n = len(info[k].terms(zeros, (1.0, 1.0)))
            rows[k], n0 = slice(n0, n0 + n), n0 + n
        model.cache[key] = MetricSet(kind("rms", "dose", "time"), kind("peak"), kind("floor"),
                                     kind("design"), kind("ratio"), info, rows)
    return model.cache[key]


class _Reads(dict):
    """Outputs as zeros, remembering which ones a metric's terms read."""

    def __init__(self) -> None:
        super().__init__()
        self.read: set[str] = set()

    def __getitem__(self, key: str) -> float:
        self.read.add(key)
        return 0.0


def needed_filters(model: HalfCarModel, names: tuple[str, ...]
                   ) -> tuple[tuple[str, ...], bool]:
    """The seats whose Wk filter, and whether the We filter, the metrics ``names`` of
    ``model`` read (the seats' unweighted accelerations need none)."""
    ms = metric_set(model)
    rec = _Reads()
    todo = [k for k in names if k in ms.info]
    todo += [o for k in todo if ms.info[k].kind == "ratio" for o in ms.info[k].of]
    for k in todo:
        if ms.info[k].terms is not None:
            ms.info[k].terms(rec, (1.0, 1.0))
    filtered = tuple(n for n, _ in model.seats if f"a_wz@{n}" in rec.read)
    return filtered, "a_wtheta" in rec.read


def _named(y: ca.SX, model: HalfCarModel) -> dict[str, ca.SX]:
    return {name: y[i] for i, name in enumerate(model.output_names)}


def running_integrands(model: HalfCarModel) -> ca.Function:
    """``c(y, W)``: integrands of the model's quadrature metrics (:attr:`MetricSet.
    quadrature`: RMS values' squares, the VDV's fourth powers), from the registry
    (:data:`halfcar_opt.names.METRICS`).

    ``l_rms`` uses the dynamic tyre load relative to the static tyre load of each axle
    (docs/model.md: in the tyre model that includes the axle's unsprung weight), ``W``
    (``model.static_load(p)``, a function of the vehicle's numbers).
    """
    ms = metric_set(model)
    y, W = ca.SX.sym("y", len(model.output_names)), ca.SX.sym("W", 2)
    terms = [ms.info[k].terms(_named(y, model), (W[0], W[1]))[0] for k in ms.quadrature]
    return ca.Function("running_integrands", [y, W], [ca.vertcat(*terms)], ["y", "W"], ["c"])


def sample_signals(model: HalfCarModel) -> ca.Function:
    """``s(y, W)``: the signals of every peak and floor metric of the model, stacked in
    :attr:`MetricSet.signal_rows` order; ``W`` the static tyre loads
    (``model.static_load(p)``)."""
    ms = metric_set(model)
    y, W = ca.SX.sym("y", len(model.output_names)), ca.SX.sym("W", 2)
    rows = [t for k in ms.peak + ms.floor
            for t in ms.info[k].terms(_named(y, model), (W[0], W[1]))]
    return ca.Function("sample_signals", [y, W], [ca.vertcat(*rows)], ["y", "W"], ["s"])


def ride_rate(K: Any, kt: Any, model: HalfCarModel) -> Any:
    """Per-corner ride rate (N/m, symbolic or a number): the spring in series with the
    tyre (tyre model), the spring itself (rigid model)."""
    if model.kind == "tyre":
        return K * kt / (K + kt)
    return K


def design_metrics(model: HalfCarModel, modes: bool = True) -> ca.Function:
    """``(p) -> [static_defl_f, ..., f_bounce, f_pitch, f_ride_f, ..., zeta_hop_r]``
    (:data:`DESIGN`, the registry's order; a metric the model does not have, a rigid
    model's wheel hop, is NaN).

    ``f_bounce`` and ``f_pitch`` are the undamped body modes on the ride rates, from the
    2x2 eigenproblem ``K v = w^2 M v``; the bounce mode is the one that tends to the
    uncoupled bounce frequency ``sqrt(K11 / m)``: by interlacing, the lower root when
    ``K11/m < K22/Iyy``, else the upper. ``f_ride_f`` is the front end's frequency on
    its own axle, ``sqrt(2 K_ride,f / m_f) / (2 pi)`` with ``m_f = m Lr / L`` the sprung
    mass that axle carries (likewise rear). The damping ratios are the linearised
    model's modes' (:func:`~halfcar_opt.model.modes.zeta_function`); with ``modes``
    false they are NaN (an NLP that uses none of them does not carry their solve).
    """
    key = ("design_metrics", modes)
    if key in model.cache:
        return model.cache[key]
    p = ca.SX.sym("p", model.n_par)
    v = dict(zip(VEHICLE_PARAMS, ca.vertsplit(p[N_DESIGN:N_DESIGN + len(VEHICLE_PARAMS)]),
                 strict=True))
    mass, Iyy, Lf, Lr = v["mass"], v["Iyy"], v["Lf"], v["Lr"]
    Kf, Kr = ride_rate(p[0], v["kt"], model), ride_rate(p[1], v["kt"], model)
    Wf, Wr = mass * G * Lr / (Lf + Lr), mass * G * Lf / (Lf + Lr)
    k11 = 2 * Kf + 2 * Kr
    k12 = -2 * Kf * Lf + 2 * Kr * Lr
    k22 = 2 * Kf * Lf**2 + 2 * Kr * Lr**2
    a, d = k11 / mass, k22 / Iyy
    # eigenvalues of M^-1 K: trace/determinant form, written to avoid cancellation
    disc = ca.sqrt((a - d) ** 2 + 4 * k12**2 / (mass * Iyy))
    lo, hi = (a + d - disc) / 2, (a + d + disc) / 2
    w2_bounce = ca.if_else(a <= d, lo, hi)
    w2_pitch = ca.if_else(a <= d, hi, lo)
    # a payload's extra axle load sinks the body by the spring and tyre in series
    sag_f = (Wf - model.unladen_weight[0]) / (2 * Kf)
    sag_r = (Wr - model.unladen_weight[1]) / (2 * Kr)
    values = {"static_defl_f": Wf / (2 * p[0]), "static_defl_r": Wr / (2 * p[1]),
              "sag_f": sag_f, "sag_r": sag_r, "sag_pitch": (sag_f - sag_r) / (Lf + Lr),
              "f_bounce": ca.sqrt(w2_bounce) / (2 * np.pi),
              "f_pitch": ca.sqrt(w2_pitch) / (2 * np.pi),
              "f_ride_f": ca.sqrt(2 * Kf * G / Wf) / (2 * np.pi),
              "f_ride_r": ca.sqrt(2 * Kr * G / Wr) / (2 * np.pi)}
    values["olley_ratio"] = values["f_ride_f"] / values["f_ride_r"]
    zeta = zeta_function(model)(p) if modes else None
    for i, k in enumerate(zeta_names(model)):
        values[k] = zeta[i] if modes else ca.SX(np.nan)
    out = ca.vertcat(*(values.get(k, ca.SX(np.nan)) for k in DESIGN))  # registry's order
    model.cache[key] = ca.Function("design_metrics", [p], [out], ["p"], ["m"])
    return model.cache[key]


def metrics_from_samples(ms: MetricSet, q: np.ndarray, s_samples: np.ndarray,
                         design_values: np.ndarray, T: float) -> dict[str, float]:
    """Assemble every metric of a set from the quadratures, signal samples and design
    values.

    Parameters
    ----------
    ms : MetricSet
        The model's metrics (:func:`metric_set`).
    q : ndarray, shape (len(ms.quadrature),)
        Quadratures over ``[0, T]``.
    s_samples : ndarray, shape (rows, n)
        :func:`sample_signals` at every sample.
    design_values : ndarray, shape (len(DESIGN),)
        :func:`design_metrics` of the design.
    T : float
        Horizon (s).
    """
    out = {name: ms.value(name, qi, T) for name, qi in zip(ms.quadrature, q, strict=True)}
    for name in ms.peak:
        out[name] = float(np.max(np.abs(s_samples[ms.signal_rows[name]])))
    for name in ms.floor:
        out[name] = float(np.min(s_samples[ms.signal_rows[name]]))
    out.update({n: float(x) for n, x in zip(DESIGN, design_values, strict=True)})
    for name in ms.ratio:
        num, den = ms.info[name].of
        out[name] = out[num] / out[den] if out[den] > 0 else float("nan")
    return {k: out[k] for k in ms.names}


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


def aggregate(values: list[dict[str, float]], norms: list[dict[str, float]],
              weights: np.ndarray, kind: str, names: list[str]) -> dict[str, float]:
    """The aggregate over load cases of each metric of ``names`` (docs/model.md, "Load
    cases"): ``n_i^s = f_i^s / norm_i^s``, then ``sum_s w_s n_i^s`` (``weighted_sum``,
    ``w`` summing to 1) or ``max_s n_i^s`` (``worst_case``). The one formula of the
    aggregate: the NLP's rows build the same sum (:class:`~halfcar_opt.nlp.problem.DesignProblem`).
    A zero normaliser gives NaN (the metric cannot be normalised in that case)."""
    out = {}
    for k in names:
        v = np.array([f[k] / n[k] if n[k] != 0 else np.nan
                      for f, n in zip(values, norms, strict=True)])
        out[k] = float(v.max() if kind == "worst_case" else np.dot(weights, v))
    return out


def static_loads(model: HalfCarModel) -> dict[str, float]:
    """Static axle loads (N): sprung weight per axle and total tyre load per axle.

    The static spring deflections are design metrics (:func:`design_metrics`).
    """
    Wf, Wr = model.sprung_weight
    Tf, Tr = model.static_tyre_load
    return {"W_f": Wf, "W_r": Wr, "tyre_load_f": Tf, "tyre_load_r": Tr, "g": G}


__all__ = ["DESIGN", "MetricSet", "aggregate", "design_metrics", "metric_names", "metric_set",
           "modal_analysis", "needed_filters", "objective_coefficients", "objective_value",
           "running_integrands", "sample_signals", "static_loads"]
