"""The linearised half-car in the frequency domain: frequency responses to the road and
the modes with their frequencies, damping ratios and shapes.

Every part of the real car is linear about the static equilibrium (no wheel flies, no
stop is touched, the bands of the smoothed switches lie clear of rest, an asymmetric
damper acts with its mean coefficient), so ``A = d xdot / d x``, ``B = d xdot / d u``,
``C = d y / d x`` and ``D = d y / d u`` at rest are the small-motion model of the car.

Road input per unit displacement of the road under the front wheel (one sinusoid
``h = e^{j w t}``): the front tyre sees ``[h_f, hd_f] = [1, j w] F(w)``, the rear the same a
wheelbase later, ``e^{-j w tau} [1, j w] F(w)``, ``tau = L / v``; ``F`` is the footprint's
filter ``sin(k a) / (k a)``, ``k = w / v`` (the mean of the profile over ``2a``; 1 for
point contact). The outputs are ``Y = (C (j w I - A)^-1 B + D) U``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from halfcar_opt.model.road import footprint_gain
from halfcar_opt.model.vehicle import INPUT_NAMES, NU, HalfCarModel

#: The band of the frequency responses (Hz): from below the body modes to above the
#: wheel hop, where ride engineers read transmissibility.
BAND = (0.3, 30.0)
_IN = [n for n, _ in INPUT_NAMES]


@dataclass(frozen=True)
class Linearisation:
    """``xdot = A x + B u``, ``y = C x + D u`` about rest, with the names of ``x``, ``u``
    and ``y`` (the model's)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    outputs: tuple[str, ...]


def linearise(model: HalfCarModel, p: np.ndarray) -> Linearisation:
    """The model of design ``p`` linearised about its static equilibrium (exact
    derivatives, by CasADi; the function of the parameters is built once per model)."""
    key = ("linearise",)
    if key not in model.cache:
        x, u, P = ca.SX.sym("x", model.nx), ca.SX.sym("u", NU), ca.SX.sym("p", model.n_par)
        xd, y = model.ode(x, P, u), model.outputs(x, P, u)
        model.cache[key] = ca.Function("lin", [x, u, P], [
            ca.jacobian(xd, x), ca.jacobian(xd, u), ca.jacobian(y, x), ca.jacobian(y, u)])
    rest = (np.zeros(model.nx), np.zeros(NU))
    A, B, C, D = (np.array(m) for m in model.cache[key](*rest, model.params(p)))
    return Linearisation(A, B, C, D, model.state_names, model.output_names)


def road_input(f: np.ndarray, speed: float, wheelbase: float,
               contact_length: float = 0.0) -> np.ndarray:
    """``U(j w)`` per unit road displacement at the front wheel, shape ``(NU, len(f))``:
    rows :data:`~halfcar_opt.model.vehicle.INPUT_NAMES` (the pitch moment's row is 0)."""
    w = 2 * np.pi * np.asarray(f, dtype=float)
    F = footprint_gain(w / (2 * np.pi * speed), contact_length)  # at n = f / v
    delay = np.exp(-1j * w * wheelbase / speed)
    U = np.zeros((NU, w.size), dtype=complex)
    U[_IN.index("h_f")], U[_IN.index("hd_f")] = F, 1j * w * F
    U[_IN.index("h_r")], U[_IN.index("hd_r")] = delay * F, 1j * w * delay * F
    return U


def frequency_response(lin: Linearisation, U: np.ndarray, f: np.ndarray
                       ) -> dict[str, np.ndarray]:
    """Each output's complex response ``Y(j w)`` to the input ``U`` (:func:`road_input`)
    at the frequencies ``f`` (Hz), keyed by output name."""
    n = lin.A.shape[0]
    Y = np.empty((lin.C.shape[0], len(f)), dtype=complex)
    for i, fi in enumerate(np.asarray(f, dtype=float)):
        X = np.linalg.solve(2j * np.pi * fi * np.eye(n) - lin.A, lin.B @ U[:, i])
        Y[:, i] = lin.C @ X + lin.D @ U[:, i]
    return dict(zip(lin.outputs, Y, strict=True))
