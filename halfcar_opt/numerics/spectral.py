"""The design kernels of exact stationary statistics: every frequency of the rule at
once in numpy, with the exact first and second derivatives in the design from the same
factorisation.

The linear car's second-order form at ``s = j w`` (:class:`FrequencyForm`) is
``Z q = B~ U`` with ``Z = K~ - w^2 I + j w C~``, the outputs ``Y = S (C_y X + D_y U)``
(``X = [q, j w q]`` the states, ``S`` the weighting of each weighted output), a metric's
mean integrand ``m = sum_f g_f Re(Y^H H Y) / 2`` (:mod:`~halfcar_opt.numerics.stationary`).
``K~, C~, B~, C_y, D_y`` are affine in the design ``d`` (the springs and dampers enter
linearly; checked when the form is built) and ``H`` does not depend on it, so with
``Z_k = dZ/dd_k``:

* ``q_k = Z^-1 (B~_k U - Z_k q)``, ``q_kl = -Z^-1 (Z_k q_l + Z_l q_k)``;
* ``Y_k = S (C_y X_k + C_y,k X + D_y,k U)``,
  ``Y_kl = S (C_y X_kl + C_y,k X_l + C_y,l X_k)``;
* ``dm/dd_k = sum g Re(Y^H H Y_k)``,
  ``d^2 (mu'm) / dd_k dd_l = sum g Re(Y_l^H H_mu Y_k + Y^H H_mu Y_kl)``, ``H_mu = sum mu_j H_j``.

``q_kl`` is never formed: in ``Re(Y^H H_mu Y_kl)`` its part ``lam' q_kl`` (``lam' =
Y^H H_mu S C_y dX/dq``) is ``-nu' (Z_k q_l + Z_l q_k)`` with the one adjoint solve
``nu' = lam' Z^-1`` per frequency. One inverse of ``Z`` per frequency serves the values,
the Jacobian and the Hessian, and
the last design's responses are kept: IPOPT asks for ``f``, ``g``, their gradients and
the Hessian at one point, and each of those reuses them. CasADi's own derivatives of the
symbolic rule (:attr:`Stationary.function
<halfcar_opt.numerics.stationary.Stationary.function>`) are the reference they are
tested against; they stay for the derivatives in the vehicle's numbers and the speed
(the sensitivities), which these kernels do not take.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from halfcar_opt.model.iso2631 import Weighting
from halfcar_opt.names import N_DESIGN
from halfcar_opt.numerics.frequency import road_input


def weighting_response(w, weighting: Weighting) -> tuple:
    """Real and imaginary part of a weighting at ``j w`` (``w`` in rad/s, CasADi SX or
    numpy): the product of its sections, each ``(b0 - b2 w^2 + j b1 w) / (w_i^2 - w^2 +
    j w w_i/Q)``."""
    re, im = 1.0, 0.0
    for sc in weighting.sections():
        nr, ni = sc.b0 - sc.b2 * w**2, sc.b1 * w
        dr, di = sc.w**2 - w**2, w * sc.w / sc.Q
        den = dr**2 + di**2
        hr, hi = (nr * dr + ni * di) / den, (ni * dr - nr * di) / den
        re, im = re * hr - im * hi, re * hi + im * hr
    return re, im


@dataclasses.dataclass(frozen=True)
class FrequencyForm:
    """A linear model's second-order form, as functions of its parameters ``p``.

    Attributes
    ----------
    parts : casadi.Function
        ``p -> (K~, C~, B~, C_y, D_y, L)``: the stiffness and damping of the positions
        (``nq x nq``), the inputs' action on the accelerations (``nq x NU``), the outputs
        of the mechanical states ``[pos, vel]`` interleaved as the model's (``ny x nm``)
        and of the inputs (``ny x NU``), and the wheelbase ``L`` (m).
    slopes : casadi.Function
        ``p -> d [vec K~; vec C~; vec B~; vec C_y; vec D_y] / dd`` (constant in ``d``).
    hessians : casadi.Function
        ``p -> [H_1; ...; H_M]``: each metric's Hessian in the outputs (``M ny x ny``).
    pos, vel : tuple of int
        The mechanical states that are positions and their velocities.
    source : tuple of int
        Per output, the output it is computed from (itself, or the signal a weighted
        output weights).
    weighting : tuple
        Per output, its :class:`~halfcar_opt.model.iso2631.Weighting` or ``None``.
    """

    parts: ca.Function
    slopes: ca.Function
    hessians: ca.Function
    pos: tuple[int, ...]
    vel: tuple[int, ...]
    source: tuple[int, ...]
    weighting: tuple[Weighting | None, ...]

    @property
    def shapes(self) -> list[tuple[int, int]]:
        """The shapes of ``K~, C~, B~, C_y, D_y``."""
        return [self.parts.size_out(i) for i in range(5)]


class Responses:
    """The mean integrands of a frequency rule and their derivatives in the design, in
    numpy (the module's formulas), for a :class:`FrequencyForm` on the nodes ``n``
    (cycles/m) with weights ``g`` (rule x PSD x footprint, m^2 per node)."""

    def __init__(self, form: FrequencyForm, n: np.ndarray, g: np.ndarray) -> None:
        self.form, self.n, self.g = form, np.asarray(n, float), np.asarray(g, float)
        self._data: dict[bytes, dict] = {}  # per (r, v): what the design does not move
        self._key: bytes | None = None
        self._at: dict[str, np.ndarray] = {}  # the last design's responses

    def _fixed(self, r: np.ndarray, v: float) -> dict:
        """What the design does not move, per ``(r, v)``: every part of the form is affine
        in ``d`` (its value at ``d = 0`` plus ``d_k`` times its slope), ``H`` and ``L``
        do not depend on it."""
        key = r.tobytes() + float(v).hex().encode()
        if key not in self._data:
            f = self.form
            p0 = np.concatenate([np.zeros(N_DESIGN), r])
            *base, L = (np.array(m) for m in f.parts(p0))
            w = 2 * np.pi * v * self.n
            fac = np.ones((len(w), len(f.source)), complex)
            for i, wt in enumerate(f.weighting):
                if wt is not None:
                    hr, hi = weighting_response(w, wt)
                    fac[:, i] = hr + 1j * hi
            slopes = np.array(f.slopes(p0))
            split, at = [], 0
            for rows, cols in f.shapes:  # CasADi's vec is column-major
                block = slopes[at:at + rows * cols].T.reshape(N_DESIGN, cols, rows)
                split.append(block.transpose(0, 2, 1))
                at += rows * cols
            ny = len(f.source)
            select = np.zeros((ny, ny))  # Y = (Y0 @ select) * fac
            select[list(f.source), np.arange(ny)] = 1.0
            H = np.array(f.hessians(p0)).reshape(-1, ny, ny)
            if len(self._data) >= 8:  # a few speeds and payloads per study
                self._data.clear()
            self._data[key] = {"w": w, "fac": fac, "U": road_input(v * self.n, v, L.item()).T,
                               "select": select, "slopes": split, "base": base, "H": H,
                               # side by side, complex: one product gives every H_j Y
                               "Hcat": np.hstack(list(H)).astype(complex)}
        return self._data[key]

    def _states(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``X = [q, j w q]`` in the model's order; the frequency on the first axis."""
        f = self.form
        X = np.empty((*q.shape[:-1], len(f.pos) + len(f.vel)), complex)
        X[..., f.pos] = q
        X[..., f.vel] = 1j * w.reshape((-1,) + (1,) * (q.ndim - 1)) * q
        return X

    def _point(self, d: np.ndarray, r: np.ndarray, v: float, level: int) -> dict:
        """The responses at ``(d, r, v)`` (level 0) and their first derivatives in the
        design (level 1), each computed once per design (the Hessian needs no second
        derivatives of them: :meth:`hessian`)."""
        key = d.tobytes() + r.tobytes() + float(v).hex().encode()
        if key != self._key:  # a new point (IPOPT asks for several things at each)
            self._key, self._at = key, {"fx": self._fixed(r, v)}
        at = self._at
        fx = at["fx"]
        w, U, fac, src = fx["w"], fx["U"], fx["fac"], list(self.form.source)
        dK, dC, dB, dCy, dDy = fx["slopes"]
        if "Y" not in at:
            K, C, B, Cy, Dy = (m0 + np.tensordot(d, dm, axes=1)
                               for m0, dm in zip(fx["base"], fx["slopes"], strict=True))
            Z = K[None] - (w**2)[:, None, None] * np.eye(len(K)) + 1j * w[:, None, None] * C
            at["Zi"] = np.linalg.inv(Z)
            at["q"] = (at["Zi"] @ (U @ B.T)[..., None])[..., 0]
            at["X"] = self._states(at["q"], w)
            at["Cy"] = Cy
            at["Y"] = (at["X"] @ Cy.T + U @ Dy.T)[:, src] * fac
            # H_j Y per metric (H symmetric), frequency first: (f, j, y)
            at["HY"] = (at["Y"] @ fx["Hcat"]).reshape(len(w), -1, len(src))
        if level >= 1 and "Yk" not in at:
            Zkq = (np.tensordot(at["q"], dK, axes=([1], [2]))  # Z_k q: (f, k, i)
                   + 1j * w[:, None, None] * np.tensordot(at["q"], dC, axes=([1], [2])))
            rhs = np.tensordot(U, dB, axes=([1], [2])) - Zkq
            at["qk"] = rhs @ at["Zi"].transpose(0, 2, 1)  # (f, k, i)
            at["Xk"] = self._states(at["qk"], w)
            Y0k = (at["Xk"] @ at["Cy"].T + np.tensordot(at["X"], dCy, axes=([1], [2]))
                   + np.tensordot(U, dDy, axes=([1], [2])))
            at["Yk"] = Y0k[..., src] * fac[:, None, :]
        return at

    def mean(self, d: np.ndarray, r: np.ndarray, v: float) -> np.ndarray:
        """The mean integrands ``m`` (one per metric)."""
        at = self._point(d, r, v, 0)
        if "mean" not in at:
            wY = at["Y"].conj() * self.g[:, None]
            at["mean"] = 0.5 * np.tensordot(wY, at["HY"], axes=([0, 1], [0, 2])).real
        return at["mean"].copy()

    def jacobian(self, d: np.ndarray, r: np.ndarray, v: float) -> np.ndarray:
        """``dm/dd`` (metrics x design)."""
        at = self._point(d, r, v, 1)
        if "jacobian" not in at:
            wHY = at["HY"].conj() * self.g[:, None, None]
            at["jacobian"] = np.tensordot(wHY, at["Yk"], axes=([0, 2], [0, 2])).real
        return at["jacobian"].copy()

    def hessian(self, d: np.ndarray, r: np.ndarray, v: float, mu: np.ndarray) -> np.ndarray:
        """``d^2 (mu'm) / dd^2`` (design x design): ``sum g Re(Y_l^H H_mu Y_k)`` and, for
        ``sum g Re(Y^H H_mu Y_kl)``, the adjoint of the one solve (no ``q_kl``)."""
        at = self._point(d, r, v, 1)
        fx = at["fx"]
        f, w, g = self.form, fx["w"], self.g
        Hm = np.tensordot(mu, fx["H"], axes=1)
        Yk = at["Yk"]
        first = np.tensordot(Yk.conj() * g[:, None, None], Yk @ Hm,
                             axes=([0, 2], [0, 2])).real  # symmetric in k, l
        # phi . Y0 = conj(Y)' H_mu Y for any Y0 (the weighting and the sources folded in)
        phi = ((at["Y"].conj() @ Hm) * fx["fac"]) @ fx["select"].T
        lam_x = phi @ at["Cy"]  # phi . C_y X
        lam_q = lam_x[:, list(f.pos)] + 1j * w[:, None] * lam_x[:, list(f.vel)]
        nu = (lam_q[:, None, :] @ at["Zi"])[:, 0]  # lam_q . q_kl = -nu . (Z_k q_l + Z_l q_k)
        dK, dC, _, dCy, _ = fx["slopes"]
        nuZ = (np.tensordot(nu, dK, axes=([1], [1]))  # nu' Z_k: (f, k, j)
               + 1j * w[:, None, None] * np.tensordot(nu, dC, axes=([1], [1])))
        A = -nuZ @ at["qk"].transpose(0, 2, 1)
        B = np.tensordot(phi, dCy, axes=([1], [1])) @ at["Xk"].transpose(0, 2, 1)
        second = np.tensordot(g, A + B, axes=1).real  # (k, l): C_y,k X_l
        return first + second + second.T


class _Call(ca.Callback):
    """A numpy function of dense arguments as a CasADi function (no derivatives: those
    are the kernels' other functions)."""

    def __init__(self, name: str, fun, shapes_in: list[tuple[int, int]],
                 shape_out: tuple[int, int]) -> None:
        ca.Callback.__init__(self)
        self._fun, self._in, self._out = fun, shapes_in, shape_out
        self.construct(name, {})

    def get_n_in(self) -> int:
        return len(self._in)

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(*self._in[i])

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(*self._out)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: list, res: list) -> int:
        # CasADi's own buffers (no DM to convert: a tenth of eval's cost per call)
        d, r, v, *mu = (np.frombuffer(a, dtype=float) for a in arg)
        out = np.frombuffer(res[0], dtype=float)
        out[:] = np.ravel(self._fun(d, r, float(v[0]), *mu), order="F")
        return 0


@dataclasses.dataclass(frozen=True)
class DesignKernels:
    """The mean integrands ``m(d, r, v)`` of a frequency rule with their derivatives in
    the design ``d`` (:class:`Responses`), as CasADi functions for the NLP.

    Attributes
    ----------
    mean : casadi.Function
        ``(d, r, v) -> m``, ``r`` and ``v`` not differentiable (constants of the NLP that
        IPOPT solves); its Jacobian is :attr:`jacobian` (``custom_jacobian``). CasADi
        cannot differentiate that Jacobian again (it is numpy): the second derivatives
        are :attr:`hessian`'s, taken by the chain rule
        (:func:`~halfcar_opt.nlp.derivatives.rest_hessian`).
    jacobian : casadi.Function
        ``(d, r, v) -> dm/dd`` (metrics x design).
    hessian : casadi.Function
        ``(d, r, v, mu) -> d^2 (mu'm) / dd^2`` (design x design).
    responses : Responses
        What they evaluate.
    calls : tuple of casadi.Callback
        The callbacks behind the three functions, held here: a CasADi function does not
        keep the Python object of a callback it calls alive.
    """

    mean: ca.Function
    jacobian: ca.Function
    hessian: ca.Function
    responses: Responses
    calls: tuple[_Call, ...]


def design_kernels(res: Responses, n_metrics: int) -> DesignKernels:
    """:class:`DesignKernels` of the ``n_metrics`` mean integrands of ``res``."""
    nd, nr = N_DESIGN, res.form.parts.size1_in(0) - N_DESIGN
    ins = [(nd, 1), (nr, 1), (1, 1)]
    calls = (_Call("psd_mean", res.mean, ins, (n_metrics, 1)),
             _Call("psd_design_jac", res.jacobian, ins, (n_metrics, nd)),
             _Call("psd_design_hess", res.hessian, [*ins, (n_metrics, 1)], (nd, nd)))
    D, R, V, MU = (ca.MX.sym("d", nd), ca.MX.sym("r", nr), ca.MX.sym("v"),
                   ca.MX.sym("mu", n_metrics))
    J = calls[1](D, R, V)
    # CasADi's signature of a Jacobian: the inputs and a (structurally empty) one per
    # output; an output per input, empty where the input is not differentiable
    jac_fun = ca.Function("jac_mean", [D, R, V, ca.MX.sym("out_mean", ca.Sparsity(n_metrics, 1))],
                          [J, ca.MX(n_metrics, nr), ca.MX(n_metrics, 1)],
                          ["d", "r", "v", "out_mean"],
                          ["jac_mean_d", "jac_mean_r", "jac_mean_v"],
                          {"is_diff_in": [True, False, False, False]})
    mean = ca.Function("mean", [D, R, V], [calls[0](D, R, V)], ["d", "r", "v"], ["mean"],
                       {"custom_jacobian": jac_fun, "jac_penalty": 0,
                        "is_diff_in": [True, False, False]})
    return DesignKernels(mean, ca.Function("mean_jac", [D, R, V], [J]),
                         ca.Function("mean_hess", [D, R, V, MU], [calls[2](D, R, V, MU)]),
                         res, calls)
