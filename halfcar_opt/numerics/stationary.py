"""Exact stationary statistics of the linear half-car on an ISO 8608 road.

On a random road the RMS metrics are statistics of a stationary process. For a linear
model they follow from the frequency response without any sampling noise:

* the front wheel sees ``h(t)`` with the one-sided temporal PSD
  ``G(f) = Gd(f / v) / v`` over the road's band ``[v n1, v n2]`` (so ``G(f) df =
  Gd(n) dn``: the rule runs over spatial frequency); the rear wheel sees the same road a
  wheelbase later, ``h(t - tau)``, ``tau = L / v`` (exactly, no Pade);
* per unit ``h`` the input is ``U(jw) = F [1, jw, e^{-jw tau}, jw e^{-jw tau}, 0]``
  (:data:`~halfcar_opt.model.vehicle.INPUT_NAMES`; ``F`` the footprint's real response,
  1 for point contact), the outputs ``Y = (C (jw I - A)^-1 B + D) U``;
* the covariance of the outputs is ``S = int Re(Y Y^H) G(f) df``, and the mean of a
  metric's integrand ``c(y)`` (a quadratic form, :data:`~halfcar_opt.names.METRICS`) is
  ``E c = tr(H_c S) / 2`` with ``H_c`` its Hessian: the RMS is ``sqrt(E c)``.

The model enters through its second-order form (:class:`~halfcar_opt.numerics.spectral.
FrequencyForm`, built once per model). The NLP takes the values and their derivatives
in the design from numpy (:mod:`~halfcar_opt.numerics.spectral`); :attr:`Stationary.function`
is the same rule in CasADi SX of the parameters ``p`` (design and vehicle) and the speed,
the mechanical block solved symbolically at each frequency, for derivatives in all of
them (the sensitivities) and as the reference of those kernels. A weighted output
(``a_wz``, ``a_wtheta``) is the ISO 2631-1 weighting's response times the signal it
weights, which is what the filter states do in the time domain. The integral over
frequency is a composite Gauss-Legendre rule on panels evenly spaced in ``log n``; the
same rule on half the panels estimates its error.
"""

from __future__ import annotations

import dataclasses
import itertools

import casadi as ca
import numpy as np

from halfcar_opt.config.config import ISO8608_CLASSES, RoadConfig
from halfcar_opt.model.iso2631 import WE, WK
from halfcar_opt.model.metrics import MetricSet, metric_set
from halfcar_opt.model.road import footprint_gain, iso8608_psd
from halfcar_opt.model.vehicle import NU, VEHICLE_PARAMS, HalfCarModel
from halfcar_opt.names import N_DESIGN
from halfcar_opt.numerics.spectral import (
    DesignKernels,
    FrequencyForm,
    Responses,
    design_kernels,
    weighting_response,
)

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
        if ("frequency_form",) not in model.cache:  # one per model: every road, every rule
            model.cache["frequency_form",] = self._build(ms)
        self._form, self._sx = model.cache["frequency_form",]
        if key not in model.cache:  # one evaluator serves every scenario on this road
            model.cache[key] = Responses(self._form, n, g)
        #: The rule's mean integrands and their design derivatives, in numpy.
        self.responses: Responses = model.cache[key]

    @property
    def function(self) -> ca.Function:
        """``(p, v) -> values`` in :attr:`names` order; ``p`` the model's parameters,
        ``v`` the speed (m/s): the rule as CasADi SX, for its derivatives in everything
        (built on first use: only sensitivities and the tests need it)."""
        key = (*self._key, "function")
        if key not in self.model.cache:
            self.model.cache[key] = self._rule_function(self._sx, *self._rule)
        return self.model.cache[key]

    def _build(self, ms: MetricSet) -> tuple[FrequencyForm, dict]:
        """The model's second-order form (:class:`~halfcar_opt.numerics.spectral.
        FrequencyForm`) and its SX expressions of the parameters ``p``, which
        :attr:`function` takes the rule of."""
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
        # second-order form: the states are (position, velocity) pairs, x_pos' = x_vel and
        # the inputs act on the accelerations, so (K~ - w^2 I + j w C~) q = B~ U with
        # K~ = -A[vel, pos], C~ = -A[vel, vel]: half the size of (j w I - A)
        pos, vel = list(range(0, nm, 2)), list(range(1, nm, 2))
        Kt, Ct, Bv, Cy = -A[vel, pos], -A[vel, vel], B[vel, :], C[:, :nm]
        # the weighted outputs: the weighting's response times the signal it weights
        # (what the filter states do in the time domain)
        names = list(m.output_names)
        source, weighting = list(range(ny)), [None] * ny
        for i, k in enumerate(names):
            pair = {"a_wtheta": ("thetadd", WE)}.get(k)
            if k.startswith("a_wz@"):
                pair = ("a_z@" + k.split("@", 1)[1], WK)
            if pair is not None:
                source[i], weighting[i] = names.index(pair[0]), pair[1]
        # each metric's mean integrand: E c = tr(H_c S) / 2 with S = int Re(Y Y^H) Gd dn
        # and H_c the Hessian of its (quadratic) integrand
        ys, W = ca.SX.sym("y", ny), m.static_load(p)
        named = {name: ys[i] for i, name in enumerate(names)}
        Hs = [ca.hessian(ms.info[name].terms(named, (W[0], W[1]))[0], ys)[0]
              for name in self.names]
        lv = dict(zip(VEHICLE_PARAMS, ca.vertsplit(p[N_DESIGN:N_DESIGN + len(VEHICLE_PARAMS)]),
                      strict=True))
        L = lv["Lf"] + lv["Lr"]  # a payload moves the CG, not the wheelbase
        lin = ca.vertcat(*(ca.vec(e) for e in (Kt, Ct, Bv, Cy, D)))
        slopes = ca.jacobian(lin, p)[:, :N_DESIGN]
        H = ca.vertcat(*Hs)
        d = p[:N_DESIGN]
        if ca.depends_on(slopes, d) or ca.depends_on(H, d):
            raise AssertionError("the linear car's form must be affine in the design")
        form = FrequencyForm(ca.Function("frequency_form", [p], [Kt, Ct, Bv, Cy, D, L]),
                             ca.Function("frequency_slopes", [p], [slopes]),
                             ca.Function("metric_hessians", [p], [H]),
                             tuple(pos), tuple(vel), tuple(source), tuple(weighting))
        return form, {"p": p, "Kt": Kt, "Ct": Ct, "Bv": Bv, "Cy": Cy, "D": D, "Hs": Hs,
                      "L": L}

    def _rule_function(self, sx: dict, n: np.ndarray, g: np.ndarray) -> ca.Function:
        """``(p, v) -> rms`` over the nodes ``n`` with weights ``g``: the form solved
        symbolically at each frequency, for CasADi's derivatives in everything."""
        p, Kt, Ct, Bv, Cy, D = (sx[k] for k in ("p", "Kt", "Ct", "Bv", "Cy", "D"))
        nk, gk, v = ca.SX.sym("n"), ca.SX.sym("g"), ca.SX.sym("v")
        wk = 2 * np.pi * v * nk
        tau = sx["L"] / v  # the rear wheel's delay, exactly
        cr, sn = ca.cos(wk * tau), ca.sin(wk * tau)
        Ur = ca.vertcat(1, 0, cr, wk * sn, 0)
        Ui = ca.vertcat(0, wk, -sn, wk * cr, 0)
        f = self._form
        nq, nm = len(f.pos), len(f.pos) + len(f.vel)
        Zr, Zi = Kt - wk**2 * ca.SX.eye(nq), wk * Ct
        q = ca.solve(ca.blockcat([[Zr, -Zi], [Zi, Zr]]),
                     ca.vertcat(ca.mtimes(Bv, Ur), ca.mtimes(Bv, Ui)))
        qr, qi = q[:nq], q[nq:]
        Xr, Xi = ca.SX(nm, 1), ca.SX(nm, 1)
        Xr[list(f.pos)], Xi[list(f.pos)] = qr, qi
        Xr[list(f.vel)], Xi[list(f.vel)] = -wk * qi, wk * qr  # x_vel = j w x_pos
        Yr, Yi = ca.mtimes(Cy, Xr) + ca.mtimes(D, Ur), ca.mtimes(Cy, Xi) + ca.mtimes(D, Ui)
        rows_r, rows_i = ca.vertsplit(Yr), ca.vertsplit(Yi)
        for i, (j, wt) in enumerate(zip(f.source, f.weighting, strict=True)):
            if wt is not None:
                hr, hi = weighting_response(wk, wt)
                rows_r[i], rows_i[i] = hr * Yr[j] - hi * Yi[j], hr * Yi[j] + hi * Yr[j]
        Yr, Yi = ca.vertcat(*rows_r), ca.vertcat(*rows_i)
        per_metric = [gk * (ca.bilin(H, Yr, Yr) + ca.bilin(H, Yi, Yi)) / 2 for H in sx["Hs"]]
        per = ca.Function("psd_term", [p, v, nk, gk], [ca.cse(ca.vertcat(*per_metric))])
        P, V = ca.MX.sym("p", self.model.n_par), ca.MX.sym("v")
        k = len(n)
        mean = ca.sum2(per.map(k, "thread", 2)(ca.repmat(P, 1, k), ca.repmat(V, 1, k),
                                               ca.DM(n).T, ca.DM(g).T))
        return ca.Function("stationary", [P, V], [self.values(mean)], ["p", "v"], ["rms"])

    @property
    def kernels(self) -> DesignKernels:
        """The mean integrands with their derivatives in the design as CasADi functions
        of :attr:`responses` (:class:`~halfcar_opt.numerics.spectral.DesignKernels`;
        built on first use: only an NLP needs them)."""
        key = (*self._key, "kernels")
        if key not in self.model.cache:
            self.model.cache[key] = design_kernels(self.responses, len(self.names))
        return self.model.cache[key]

    @staticmethod
    def values(mean: ca.MX | np.ndarray) -> ca.MX | np.ndarray:
        """The RMS values of the mean integrands (CasADi or numpy: :attr:`function`,
        the NLP and :meth:`metrics` take them so)."""
        if isinstance(mean, np.ndarray):
            return np.sqrt(np.fmax(mean, 0))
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
        P = self.model.params(design)
        vals = self.values(self.responses.mean(P[:N_DESIGN], P[N_DESIGN:], v))
        return dict(zip(self.names, (float(x) for x in vals), strict=True))

    def error(self, design: np.ndarray) -> dict[str, float]:
        """Estimated relative error of the frequency rule per metric: the difference to
        the rule on half the panels, twice as wide (far less accurate than this one, so
        the estimate bounds the error in practice)."""
        coarse = Stationary(self.model, self.road, self.per_decade // 2,
                            self.contact_length).metrics(design)
        fine = self.metrics(design)
        return {k: abs(fine[k] - coarse[k]) / max(abs(fine[k]), 1e-300) for k in fine}
