"""Exact stationary statistics of the linear half-car on an ISO 8608 road.

On a random road the RMS metrics are statistics of a stationary process. For a linear
model they follow from the frequency response without any sampling noise:

* the front wheel sees ``h(t)`` with the one-sided temporal PSD
  ``G(f) = Gd(f / v) / v`` over the road's band ``[v n1, v n2]`` (so ``G(f) df =
  Gd(n) dn``: the rule runs over spatial frequency); the rear wheel sees the same road a
  wheelbase later, ``h(t - tau)``, ``tau = L / v`` (exactly, no Pade);
* per unit ``h`` the input is ``U(jw) = [1, jw, e^{-jw tau}, jw e^{-jw tau}, 0]``
  (:data:`~halfcar_opt.model.vehicle.INPUT_NAMES`), the outputs ``Y = (C (jw I - A)^-1 B + D) U``;
* the covariance of the outputs is ``S = int Re(Y Y^H) G(f) df``, and the mean of a
  metric's integrand ``c(y)`` (a quadratic form, :data:`~halfcar_opt.names.METRICS`) is
  ``E c = tr(H_c S) / 2`` with ``H_c`` its Hessian: the RMS is ``sqrt(E c)``.

Everything is CasADi SX of the parameters ``p`` (design and vehicle) and the speed, so
IPOPT gets exact derivatives. The mechanical block (4 or 8 states) is solved
symbolically at each frequency; a weighted output (``a_wz``, ``a_wtheta``) is the
ISO 2631-1 weighting's response times the signal it weights, which is what the filter
states do in the time domain. The integral over frequency is a composite Gauss-Legendre
rule on panels evenly spaced in ``log n``; the same rule on half the panels estimates
its error.
"""

from __future__ import annotations

import dataclasses
import itertools

import casadi as ca
import numpy as np

from halfcar_opt.config.config import ISO8608_CLASSES, RoadConfig
from halfcar_opt.model.iso2631 import WE, WK, Weighting
from halfcar_opt.model.metrics import MetricSet, metric_set
from halfcar_opt.model.road import footprint_gain, iso8608_psd
from halfcar_opt.model.vehicle import NU, VEHICLE_PARAMS, HalfCarModel
from halfcar_opt.names import N_DESIGN
from halfcar_opt.numerics.compiled import compiled

#: Panels per decade of frequency and Gauss-Legendre nodes per panel: a resonance of
#: damping ratio 0.05 (half-power width 10 % of its frequency) spans two panels and
#: twelve nodes.
PANELS_PER_DECADE = 24
NODES = 6
#: The widest panel as a fraction of the wheelbase delay's period ``1/L`` in ``n``.
DELAY_PANELS = 1 / 3


def frequency_rule(n_lo: float, n_hi: float, per_decade: int = PANELS_PER_DECADE,
                   widest: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Nodes ``n`` and weights ``w`` of ``int_{n_lo}^{n_hi} g(n) dn ~ sum w g(n)``:
    Gauss-Legendre on panels evenly spaced in ``log n`` (for the resonances, whose width
    grows with their frequency), each panel wider than ``widest`` split evenly (for the
    wheelbase delay's ``cos(2 pi n L)``, whose period ``1/L`` is the same at every
    frequency)."""
    decades = np.log10(n_hi / n_lo)
    edges = np.geomspace(n_lo, n_hi, max(1, int(np.ceil(per_decade * decades))) + 1)
    parts = [np.linspace(a, b, int(np.ceil((b - a) / widest)) + 1)[:-1]
             for a, b in itertools.pairwise(edges)]
    edges = np.append(np.concatenate(parts), n_hi)
    x, wx = np.polynomial.legendre.leggauss(NODES)
    mid, half = (edges[1:] + edges[:-1]) / 2, (edges[1:] - edges[:-1]) / 2
    return ((mid[:, None] + half[:, None] * x[None, :]).ravel(),
            (half[:, None] * wx[None, :]).ravel())


def _weighting(w: ca.SX, weighting: Weighting) -> tuple[ca.SX, ca.SX]:
    """Real and imaginary part of a weighting at ``j w`` (``w`` symbolic, rad/s): the
    product of its sections, each ``(b0 - b2 w^2 + j b1 w) / (w_i^2 - w^2 + j w w_i/Q)``."""
    re, im = ca.SX(1.0), ca.SX(0.0)
    for sc in weighting.sections():
        nr, ni = sc.b0 - sc.b2 * w**2, sc.b1 * w
        dr, di = sc.w**2 - w**2, w * sc.w / sc.Q
        den = dr**2 + di**2
        hr, hi = (nr * dr + ni * di) / den, (ni * dr - nr * di) / den
        re, im = re * hr - im * hi, re * hi + im * hr
    return re, im


@dataclasses.dataclass(frozen=True)
class DesignKernels:
    """The mean integrands ``m(d, r, v) = sum_k per([d; r], v, n_k, g_k)`` of a frequency
    rule as sums of per-frequency kernels, with their derivatives in the design ``d``.

    CasADi's own second derivatives of the rule (a map over ~400 frequencies of a
    symbolic 8 x 8 solve) take 0.1 s a call: forward over reverse sweeps through every
    frequency, in every direction. Here each frequency's Jacobian in ``d`` and its
    Hessian of ``mu'per`` are differentiated once, symbolically, and summed over the
    frequencies side by side (compiled where the cache has them). Exact: the same
    derivatives, summed in another order (``tests/test_stationary.py`` checks them
    against CasADi's of :attr:`Stationary.function`).

    Attributes
    ----------
    mean : casadi.Function
        ``(d, r, v) -> m``, ``r`` and ``v`` not differentiable (constants of the NLP that
        IPOPT solves); its Jacobian is :attr:`jacobian` (``custom_jacobian``). CasADi
        cannot differentiate that Jacobian again (its kernel may be compiled code): the
        second derivatives are :attr:`hessian`'s, taken by the chain rule
        (:func:`~halfcar_opt.nlp.derivatives.rest_hessian`).
    jacobian : casadi.Function
        ``(d, r, v) -> dm/dd`` (metrics x design).
    hessian : casadi.Function
        ``(d, r, v, mu) -> d^2 (mu'm) / dd^2`` (design x design).
    """

    mean: ca.Function
    jacobian: ca.Function
    hessian: ca.Function


@dataclasses.dataclass(frozen=True)
class ExactCall:
    """Where a block's NLP takes its exact stationary statistics: the ``mean`` integrands
    from the kernels' :attr:`~halfcar_opt.numerics.stationary.DesignKernels.mean` of the
    design ``d`` (an affine function of the NLP's variables) and the constants ``r``,
    ``v``."""

    kernels: DesignKernels
    d: ca.MX
    r: ca.MX
    v: ca.MX
    mean: ca.MX

    @classmethod
    def of(cls, kernels: DesignKernels, d: ca.MX, r: ca.MX, v: ca.MX) -> ExactCall:
        """The call of ``kernels.mean`` on ``(d, r, v)``."""
        return cls(kernels, d, r, v, kernels.mean(d, r, v))


def design_kernels(per: ca.Function, n: np.ndarray, g: np.ndarray) -> DesignKernels:
    """:class:`DesignKernels` of the per-frequency function ``per(p, v, n, g)`` on the
    nodes ``n`` with weights ``g``, ``p = [d; r]``, ``d`` the first
    :data:`~halfcar_opt.names.N_DESIGN` entries."""
    nd, nr = N_DESIGN, per.size1_in(0) - N_DESIGN
    nm, k = per.size1_out(0), len(n)
    d, r, mu = ca.SX.sym("d", nd), ca.SX.sym("r", nr), ca.SX.sym("mu", nm)
    v, nk, gk = (ca.SX.sym(per.name_in(i)) for i in (1, 2, 3))
    out = per(ca.vertcat(d, r), v, nk, gk)
    ins = [d, r, v, nk, gk]
    terms = compiled(ca.Function("psd_terms", ins, [out]))
    jac = compiled(ca.Function("psd_design_jac", ins,
                               [ca.vec(ca.densify(ca.jacobian(out, d)))]))
    hess = compiled(ca.Function("psd_design_hess", [*ins, mu], [ca.vec(ca.densify(
        ca.hessian(ca.dot(mu, out), d)[0]))]))
    D, R, V, MU = ca.MX.sym("d", nd), ca.MX.sym("r", nr), ca.MX.sym("v"), ca.MX.sym("mu", nm)

    def total(kernel: ca.Function, *extra: ca.MX) -> ca.MX:  # over the frequencies
        return ca.sum2(kernel.map(k, "thread", 2)(
            ca.repmat(D, 1, k), ca.repmat(R, 1, k), ca.repmat(V, 1, k), ca.DM(n).T,
            ca.DM(g).T, *(ca.repmat(e, 1, k) for e in extra)))

    J = ca.reshape(total(jac), nm, nd)
    # CasADi's signature of a Jacobian: the inputs and a (structurally empty) one per
    # output; an output per input, empty where the input is not differentiable
    jac_fun = ca.Function("jac_mean", [D, R, V, ca.MX.sym("out_mean", ca.Sparsity(nm, 1))],
                          [J, ca.MX(nm, nr), ca.MX(nm, 1)], ["d", "r", "v", "out_mean"],
                          ["jac_mean_d", "jac_mean_r", "jac_mean_v"],
                          {"is_diff_in": [True, False, False, False]})
    mean = ca.Function("mean", [D, R, V], [total(terms)], ["d", "r", "v"], ["mean"],
                       {"custom_jacobian": jac_fun, "jac_penalty": 0,
                        "is_diff_in": [True, False, False]})
    return DesignKernels(mean, ca.Function("mean_jac", [D, R, V], [J]),
                         ca.Function("mean_hess", [D, R, V, MU],
                                     [ca.reshape(total(hess, MU), nd, nd)]))


class Stationary:
    """The exact stationary RMS metrics of one model on one ISO 8608 road.

    Parameters
    ----------
    model : HalfCarModel
        The model (seats included: their weighted RMS values are exact too).
    road : RoadConfig
        A validated ``iso8608`` road: its PSD level, waviness and band. The speed is an
        input of :attr:`function` (the rule runs over spatial frequency ``n``, ``f = v
        n``, ``G(f) df = Gd(n) dn``), so a speed's sensitivity is exact too.
    per_decade : int
        Panels per decade of the frequency rule.
    contact_length : float
        The tyre's footprint ``2a`` (m; 0: point contact). Both wheels see the road
        through it (:func:`~halfcar_opt.model.road.footprint_gain` ``F(n)``, real), so
        every output's response carries the factor ``F`` and every mean square ``F^2``:
        it weighs the rule's nodes with the PSD.

    Attributes
    ----------
    names : tuple of str
        The metrics computed (the model's ``rms`` metrics; a VDV or a peak is not a
        stationary moment and stays with the time-domain run).
    function : casadi.Function
        ``(p, v) -> values`` in :attr:`names` order; ``p`` the model's parameters, ``v``
        the speed (m/s).
    """

    def __init__(self, model: HalfCarModel, road: RoadConfig,
                 per_decade: int = PANELS_PER_DECADE, contact_length: float = 0.0) -> None:
        ms = metric_set(model)
        self.model, self.road, self.per_decade = model, road, per_decade
        self.contact_length = contact_length
        self.names = tuple(k for k in ms.quadrature if ms.info[k].kind == "rms")
        # a third of the delay's period per panel (a payload moves the CG, not the
        # wheelbase)
        L = model.vehicle.Lf + model.vehicle.Lr
        n, w = frequency_rule(road.band[0], road.band[1], per_decade,
                              DELAY_PANELS * PANELS_PER_DECADE / (per_decade * L))
        Gd0 = road.Gd0 if road.Gd0 is not None else ISO8608_CLASSES[road.iso_class]
        self.n = n
        key = ("stationary", per_decade, tuple(n), Gd0, road.waviness, contact_length)
        g = w * iso8608_psd(n, Gd0, road.waviness) * footprint_gain(n, contact_length) ** 2
        self._key, self._rule = key, (n, g)
        if key not in model.cache:  # one build serves every scenario on this road
            model.cache[key] = self._build(ms, *self._rule)
        self.function, self._per = model.cache[key]

    def _build(self, ms: MetricSet, n: np.ndarray, g: np.ndarray
               ) -> tuple[ca.Function, ca.Function]:
        """``(p, v) -> rms`` over the nodes ``n`` with weights ``g`` (rule x PSD), and the
        per-frequency function ``(p, v, n, g) -> mean integrands`` it sums."""
        m = self.model
        nx, nm, ny = m.nx, m.n_mech, len(m.output_names)
        p, x, u = ca.SX.sym("p", m.n_par), ca.SX.sym("x", nx), ca.SX.sym("u", NU)
        xdot, y = m.ode(x, p, u), m.outputs(x, p, u)
        at0 = ca.DM(np.zeros(nx + NU))
        A, B, C, D = (ca.substitute(ca.jacobian(e, s), ca.vertcat(x, u), at0)
                      for e, s in ((xdot, x), (xdot, u), (y, x), (y, u)))
        rows = list(range(0, nm, 2))
        top = ca.horzcat(A[rows, :], B[rows, :])  # must be x_pos' = x_vel, no input
        want = np.hstack([np.eye(nx)[[i + 1 for i in rows]], np.zeros((len(rows), NU))])
        if ca.depends_on(top, p) or not np.allclose(np.array(ca.evalf(top)), want):
            raise AssertionError("the states must be (position, velocity) pairs")
        lv = dict(zip(VEHICLE_PARAMS, ca.vertsplit(p[N_DESIGN:N_DESIGN + len(VEHICLE_PARAMS)]),
                      strict=True))
        nk, gk, v = ca.SX.sym("n"), ca.SX.sym("g"), ca.SX.sym("v")
        wk = 2 * np.pi * v * nk
        tau = (lv["Lf"] + lv["Lr"]) / v  # the rear wheel's delay, exactly
        cr, sn = ca.cos(wk * tau), ca.sin(wk * tau)
        Ur = ca.vertcat(1, 0, cr, wk * sn, 0)
        Ui = ca.vertcat(0, wk, -sn, wk * cr, 0)
        # second-order form: the states are (position, velocity) pairs, x_pos' = x_vel and
        # the inputs act on the accelerations, so (K~ - w^2 I + j w C~) q = B~ U with
        # K~ = -A[vel, pos], C~ = -A[vel, vel]: half the size of (j w I - A), an eighth
        # of the work per frequency (and of its derivatives)
        pos, vel = list(range(0, nm, 2)), list(range(1, nm, 2))
        nd = len(pos)
        Kt, Ct, Bv = -A[vel, pos], -A[vel, vel], B[vel, :]
        eye = ca.SX.eye(nd)
        Zr, Zi = Kt - wk**2 * eye, wk * Ct
        Z = ca.blockcat([[Zr, -Zi], [Zi, Zr]])
        q = ca.solve(Z, ca.vertcat(ca.mtimes(Bv, Ur), ca.mtimes(Bv, Ui)))
        qr, qi = q[:nd], q[nd:]
        Xr, Xi = ca.SX(nm, 1), ca.SX(nm, 1)
        Xr[pos], Xi[pos] = qr, qi
        Xr[vel], Xi[vel] = -wk * qi, wk * qr  # x_vel = j w x_pos
        # the mechanical outputs; a seat's acceleration a_z is one of them
        Yr = ca.mtimes(C[:, :nm], Xr) + ca.mtimes(D, Ur)
        Yi = ca.mtimes(C[:, :nm], Xi) + ca.mtimes(D, Ui)
        # the weighted outputs: the weighting's response times the signal it weights
        # (what the filter states do in the time domain)
        names = list(m.output_names)
        rows_r, rows_i = ca.vertsplit(Yr), ca.vertsplit(Yi)
        for i, k in enumerate(names):
            source = {"a_wtheta": ("thetadd", WE)}.get(k)
            if k.startswith("a_wz@"):
                source = ("a_z@" + k.split("@", 1)[1], WK)
            if source is not None:
                j = names.index(source[0])
                hr, hi = _weighting(wk, source[1])
                rows_r[i] = hr * Yr[j] - hi * Yi[j]
                rows_i[i] = hr * Yi[j] + hi * Yr[j]
        Yr, Yi = ca.vertcat(*rows_r), ca.vertcat(*rows_i)
        # each metric's mean integrand: E c = tr(H_c S) / 2 with S = int Re(Y Y^H) Gd dn
        # and H_c the Hessian of its (quadratic) integrand; per frequency only these
        # few numbers, not the whole covariance (the derivatives cost as many outputs)
        ys, W = ca.SX.sym("y", ny), m.static_load(p)
        named = {name: ys[i] for i, name in enumerate(names)}
        Hs = [ca.hessian(ms.info[name].terms(named, (W[0], W[1]))[0], ys)[0]
              for name in self.names]
        per_metric = [gk * (ca.bilin(H, Yr, Yr) + ca.bilin(H, Yi, Yi)) / 2 for H in Hs]
        per = ca.Function("psd_term", [p, v, nk, gk], [ca.cse(ca.vertcat(*per_metric))])
        P, V = ca.MX.sym("p", m.n_par), ca.MX.sym("v")
        k = len(n)
        mean = ca.sum2(per.map(k, "thread", 2)(ca.repmat(P, 1, k), ca.repmat(V, 1, k),
                                               ca.DM(n).T, ca.DM(g).T))
        vals = self.values(mean)
        return ca.Function("stationary", [P, V], [vals], ["p", "v"], ["rms"]), per

    @property
    def kernels(self) -> DesignKernels:
        """The mean integrands with their derivatives in the design from per-frequency
        kernels (:class:`DesignKernels`; built on first use: only an NLP needs them)."""
        key = (*self._key, "kernels")
        if key not in self.model.cache:
            self.model.cache[key] = design_kernels(self._per, *self._rule)
        return self.model.cache[key]

    @staticmethod
    def values(mean: ca.MX) -> ca.MX:
        """The RMS values of the mean integrands (as :attr:`function` takes them)."""
        return ca.sqrt(ca.fmax(mean, 0))

    def nlp_values(self, P: ca.MX, v: ca.MX, kernels: bool
                   ) -> tuple[ca.MX, ExactCall | None]:
        """The values in an NLP of the model's parameters ``P`` and the speed ``v``, and
        the call of the design kernels that gives them: with ``kernels`` (only where
        ``P`` beyond the design and ``v`` are constants), :attr:`kernels`' mean and its
        derivatives in the design; else :attr:`function`, CasADi's own derivatives."""
        if not kernels:
            return self.function(P, v), None
        call = ExactCall.of(self.kernels, P[:N_DESIGN], P[N_DESIGN:], v)
        return self.values(call.mean), call

    def metrics(self, design: np.ndarray, speed: float | None = None) -> dict[str, float]:
        """The exact stationary RMS metrics of a design ``[Kf, Kr, Cf, Cr]`` (at the
        road's speed unless ``speed`` is given, m/s)."""
        v = self.road.speed if speed is None else speed
        vals = np.array(self.function(self.model.params(design), v)).ravel()
        return dict(zip(self.names, (float(x) for x in vals), strict=True))

    def error(self, design: np.ndarray) -> dict[str, float]:
        """Estimated relative error of the frequency rule per metric: the difference to
        the rule on half the panels, twice as wide (far less accurate than this one, so
        the estimate bounds the error in practice)."""
        coarse = Stationary(self.model, self.road, self.per_decade // 2,
                            self.contact_length).metrics(design)
        fine = self.metrics(design)
        return {k: abs(fine[k] - coarse[k]) / max(abs(fine[k]), 1e-300) for k in fine}
