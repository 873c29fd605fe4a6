"""The ISO 2631-1 comfort filters integrated exactly within each RK4 step.

The filters are linear with constant matrices, ``w' = A w + B a``, driven by a body
acceleration ``a`` (a seat's vertical acceleration, or the pitch acceleration), and
nothing of the vehicle depends on them. RK4 on them would have to stay stable on their
100 Hz band limit (``|lambda| = 628 1/s``: ``h <= 4.3 ms``), a mode that the vehicle does
not have. So the vehicle's states take RK4 and the filters take their exact solution for
the input that RK4 implies:

* over one step of length ``h`` the input is the quadratic through the acceleration at
  RK4's stages, ``a(0) = a_1``, ``a(h/2) = (a_2 + a_3)/2``, ``a(h) = a_4``. It is the
  time derivative of RK4's cubic dense output of the velocity, so its integral over the
  step is RK4's own velocity increment (Simpson's weights), and it is accurate to
  ``O(h^3)`` like that dense output;
* for that input ``w(t) = e^{A t} (w_0 - w_p(0)) + w_p(t)``, with ``w_p`` the quadratic
  particular solution, evaluated in the filter's modes (``A = V diag(lambda) V^-1``):
  ``e^{lambda t}`` of each mode in closed form, no series and no step limit.

A step's filter states are then exact for the quadratic input: the step is set by the
vehicle and the accuracy control, not by the filters (:func:`~halfcar_opt.numerics.checks.
largest_stable_step` judges the vehicle's modes only). ``tests/test_filters.py`` checks
the propagation against the matrix exponential of the augmented system.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from halfcar_opt.model.iso2631 import WE, WK, Weighting
from halfcar_opt.model.vehicle import HalfCarModel

#: The largest condition number of a filter's eigenvector matrix that the modal solution
#: takes (the shipped weightings' are below 1e3: their poles are well apart).
MAX_CONDITION = 1e8

Complex = tuple[ca.SX, ca.SX]


def _mul(a: Complex, b: complex) -> Complex:
    """``a * b`` for a symbolic ``a = (re, im)`` and a constant ``b``."""
    return a[0] * b.real - a[1] * b.imag, a[0] * b.imag + a[1] * b.real


@dataclass(frozen=True)
class Mode:
    """One eigenvalue ``lam`` of a filter (of a complex pair, the one with ``Im > 0``):
    its right eigenvector ``v``, left eigenvector ``u`` (the row of ``V^-1``) and the
    modal input ``beta = u B``; ``pair`` when its conjugate is the pair's other half."""

    lam: complex
    v: np.ndarray
    u: np.ndarray
    beta: complex
    pair: bool


class ExactFilter:
    """One LTI filter ``w' = A w + B a`` with a scalar input, propagated exactly over a
    fraction of a step for a quadratic input.

    Parameters
    ----------
    A : ndarray (n, n)
        State matrix (1/s); its eigenvalues distinct and non-zero (a cascade of
        second-order sections with distinct poles, as ISO 2631-1's weightings).
    B : ndarray (n,)
        Input vector.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray) -> None:
        lam, V = np.linalg.eig(A)
        if np.min(np.abs(lam)) == 0.0 or np.linalg.cond(V) > MAX_CONDITION:
            raise ValueError("the filter needs distinct, non-zero poles")
        U = np.linalg.inv(V)
        self.n = len(B)
        self.modes: list[Mode] = []
        for i, li in enumerate(lam):
            pair = abs(li.imag) > 1e-12 * abs(li)
            if pair and li.imag < 0:
                continue  # the conjugate's half of the pair
            self.modes.append(Mode(complex(li), V[:, i], U[i], complex(U[i] @ B), pair))

    def propagate(self, w0: ca.SX, c: tuple[ca.SX, ca.SX, ca.SX], tau: ca.SX) -> ca.SX:
        """The states at time ``tau`` (s) from ``w0`` under ``a(t) = c0 + c1 t + c2 t^2``
        (``t`` in s from the start of ``w0``).

        Per mode, ``xi' = lam xi + beta a`` has the particular solution
        ``p0 + p1 t + p2 t^2`` (``p2 = -beta c2/lam``, ``p1 = (2 p2 - beta c1)/lam``,
        ``p0 = (p1 - beta c0)/lam``), and
        ``xi(tau) - xi0 = (e^{lam tau} - 1)(xi0 - p0) + p1 tau + p2 tau^2``; the increment
        is summed back, so ``w0`` itself passes unrounded. ``e^{lam tau} - 1`` takes
        ``expm1`` and ``cos - 1 = -2 sin^2(/2)``: a short step's increment keeps its digits.
        """
        dw = ca.SX.zeros(self.n)
        for m in self.modes:
            x0 = (ca.dot(ca.DM(m.u.real), w0), ca.dot(ca.DM(m.u.imag), w0))
            b = [(ck * m.beta.real, ck * m.beta.imag) for ck in c]
            inv = 1 / m.lam
            p2 = _mul(b[2], -inv)
            p1 = _mul((2 * p2[0] - b[1][0], 2 * p2[1] - b[1][1]), inv)
            p0 = _mul((p1[0] - b[0][0], p1[1] - b[0][1]), inv)
            s, o = m.lam.real * tau, m.lam.imag * tau
            em1 = ca.expm1(s)
            E = (em1 * ca.cos(o) - 2 * ca.sin(o / 2) ** 2, (em1 + 1) * ca.sin(o))
            r = (x0[0] - p0[0], x0[1] - p0[1])
            d = (E[0] * r[0] - E[1] * r[1] + p1[0] * tau + p2[0] * tau**2,
                 E[0] * r[1] + E[1] * r[0] + p1[1] * tau + p2[1] * tau**2)
            if m.pair:  # the conjugate adds the complex conjugate: twice the real part
                dw += 2 * (ca.DM(m.v.real) * d[0] - ca.DM(m.v.imag) * d[1])
            else:
                dw += ca.DM(m.v.real) * d[0]
        return w0 + dw


@dataclass(frozen=True)
class FilterBlock:
    """Where one filter sits in a model: its states ``x[start:start + n]`` and the
    output (by index in ``model.outputs``) that drives it."""

    start: int
    n: int
    output: int
    filt: ExactFilter


def _exact(w: Weighting) -> ExactFilter:
    A, B, _ = w.state_space()
    return ExactFilter(A, B)


def filter_blocks(model: HalfCarModel) -> tuple[FilterBlock, ...]:
    """The model's comfort filters, in its state order (``build_model``: a Wk filter per
    filtered seat, driven by ``a_z@seat``, then the We filter, driven by ``thetadd``).
    Empty for a model without filters."""
    key = ("filter_blocks",)
    if key in model.cache:
        return model.cache[key]
    out, at = [], model.n_mech
    names = model.output_names
    wk = _exact(WK) if model.filtered else None
    for name, _ in model.seats:
        if name in model.filtered:
            out.append(FilterBlock(at, WK.n_states, names.index(f"a_z@{name}"), wk))
            at += WK.n_states
    if model.pitch_filter:
        out.append(FilterBlock(at, WE.n_states, names.index("thetadd"), _exact(WE)))
        at += WE.n_states
    if at != model.nx:
        raise AssertionError("the filter states must follow the vehicle's, all of them")
    model.cache[key] = tuple(out)
    return model.cache[key]


def quadratic(a0: ca.SX, am: ca.SX, a1: ca.SX, h: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(c0, c1, c2)`` of the quadratic ``c0 + c1 t + c2 t^2`` through ``a0`` at ``t = 0``,
    ``am`` at ``h/2`` and ``a1`` at ``h``."""
    return a0, (4 * am - 3 * a0 - a1) / h, (2 * a0 - 4 * am + 2 * a1) / h**2
