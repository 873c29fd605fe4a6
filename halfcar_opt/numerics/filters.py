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
  particular solution. The model carries the filters in their modal coordinates
  (:class:`~halfcar_opt.model.iso2631.Modal`), where ``e^{A t}`` is each mode's
  ``e^{lambda t}`` in closed form: no series, no step limit, and a 2x2 block per mode
  in the step's derivatives.

A step's filter states are then exact for the quadratic input: the step is set by the
vehicle and the accuracy control, not by the filters (:func:`~halfcar_opt.numerics.checks.
largest_stable_step` judges the vehicle's modes only). ``tests/test_filters.py`` checks
the propagation against the matrix exponential of the augmented system.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from halfcar_opt.model.iso2631 import WE, WK, Modal, Weighting
from halfcar_opt.model.vehicle import HalfCarModel

Complex = tuple[ca.SX, ca.SX]


def _mul(a: Complex, b: complex) -> Complex:
    """``a * b`` for a symbolic ``a = (re, im)`` and a constant ``b``."""
    return a[0] * b.real - a[1] * b.imag, a[0] * b.imag + a[1] * b.real


class ExactFilter:
    """One LTI filter with a scalar input in its modal coordinates
    (:class:`~halfcar_opt.model.iso2631.Modal`), propagated exactly over a fraction of a
    step for a quadratic input. In modes, each state answers to its own pole alone, so
    a step's Jacobian in the states is a 2x2 block per mode."""

    def __init__(self, modal: Modal) -> None:
        self.modal = modal
        self.n = len(modal.B)

    def propagate(self, z0: ca.SX, c: tuple[ca.SX, ca.SX, ca.SX], tau: ca.SX) -> ca.SX:
        """The states at time ``tau`` (s) from ``z0`` under ``a(t) = c0 + c1 t + c2 t^2``
        (``t`` in s from the start of ``z0``).

        Per mode, ``z' = lam z + beta a`` has the particular solution
        ``p0 + p1 t + p2 t^2`` (``p2 = -beta c2/lam``, ``p1 = (2 p2 - beta c1)/lam``,
        ``p0 = (p1 - beta c0)/lam``), and
        ``z(tau) - z0 = (e^{lam tau} - 1)(z0 - p0) + p1 tau + p2 tau^2``; the increment is
        added to ``z0``. ``e^{lam tau} - 1`` takes ``expm1`` and ``cos - 1 = -2 sin^2(/2)``:
        a short step's increment keeps its digits.
        """
        out, at = [], 0
        for lam, k in zip(self.modal.lam, self.modal.sizes, strict=True):
            zr, zi = z0[at], (z0[at + 1] if k == 2 else 0.0)
            beta = float(self.modal.B[at])
            inv = 1 / lam
            p2 = _mul((-beta * c[2], 0.0), inv)
            p1 = _mul((2 * p2[0] - beta * c[1], 2 * p2[1]), inv)
            p0 = _mul((p1[0] - beta * c[0], p1[1]), inv)
            s, o = lam.real * tau, lam.imag * tau
            em1 = ca.expm1(s)
            E = (em1 * ca.cos(o) - 2 * ca.sin(o / 2) ** 2, (em1 + 1) * ca.sin(o)) if k == 2 \
                else (em1, 0.0)
            r = (zr - p0[0], zi - p0[1])
            out.append(zr + E[0] * r[0] - E[1] * r[1] + p1[0] * tau + p2[0] * tau**2)
            if k == 2:
                out.append(zi + E[0] * r[1] + E[1] * r[0] + p1[1] * tau + p2[1] * tau**2)
            at += k
        return ca.vertcat(*out)


@dataclass(frozen=True)
class FilterBlock:
    """Where one filter sits in a model: its states ``x[start:start + filt.n]`` and the
    output (by index in ``model.outputs``) that drives it."""

    start: int
    output: int
    filt: ExactFilter


def _exact(w: Weighting) -> ExactFilter:
    return ExactFilter(w.modal())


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
    drives = [(wk, f"a_z@{name}") for name, _ in model.seats if name in model.filtered]
    if model.pitch_filter:
        drives.append((_exact(WE), "thetadd"))
    for filt, output in drives:
        out.append(FilterBlock(at, names.index(output), filt))
        at += filt.n
    if at != model.nx:
        raise AssertionError("the filter states must follow the vehicle's, all of them")
    model.cache[key] = tuple(out)
    return model.cache[key]


def quadratic(a0: ca.SX, am: ca.SX, a1: ca.SX, h: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(c0, c1, c2)`` of the quadratic ``c0 + c1 t + c2 t^2`` through ``a0`` at ``t = 0``,
    ``am`` at ``h/2`` and ``a1`` at ``h``. A step of length 0 (the padding of a shooting
    interval) gets finite coefficients, which it multiplies by ``t = 0``."""
    h = (h if h > 0 else 1.0) if isinstance(h, float | int) else ca.if_else(h > 0, h, 1.0)
    return a0, (4 * am - 3 * a0 - a1) / h, (2 * a0 - 4 * am + 2 * a1) / h**2
