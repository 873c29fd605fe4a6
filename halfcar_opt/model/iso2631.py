"""ISO 2631-1 (Annex A) frequency weightings as cascades of second-order sections.

The standard defines each weighting as the product of analogue transfer functions in
``s = j 2 pi f`` (``w_i = 2 pi f_i``):

* band limiting, a 2nd-order Butterworth high pass at ``f1`` and low pass at ``f2``
  (``Q1 = 1/sqrt 2``): ``H_h = s^2 / (s^2 + w1 s/Q1 + w1^2)``,
  ``H_l = w2^2 / (s^2 + w2 s/Q1 + w2^2)``;
* the acceleration-velocity transition
  ``H_t = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``;
* the upward step ``H_s = (s^2 + w5 s/Q5 + w5^2) / (s^2 + w6 s/Q6 + w6^2)``.

:data:`WK` weights vertical acceleration at a seat, :data:`WE` rotational (pitch)
acceleration; :data:`WD` (horizontal) shares We's structure and is kept because its
table pins the same code with other constants.

Each factor is one section ``(b2 s^2 + b1 s + b0) / (s^2 + w s/Q + w^2)``, realised with
the states scaled to the input (``x1' = w x2``, ``x2' = w (u - x1 - x2/Q)``, so
``X1/U`` has unit DC gain): the states of a 100 Hz low pass and a 0.4 Hz high pass are
then of one size, which the NLP's scaling and IPOPT like. The strictly proper sections
come first in the cascade, so the weighted signal is a linear function of the filter's
states alone (no feedthrough of the input, which jumps at a kink of the road).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Q1 = 1 / np.sqrt(2.0)


@dataclass(frozen=True)
class Section:
    """``(b2 s^2 + b1 s + b0) / (s^2 + w s / Q + w^2)``; ``w`` in rad/s."""

    w: float
    Q: float
    b2: float
    b1: float
    b0: float

    def response(self, s: np.ndarray) -> np.ndarray:
        """The section's transfer function at complex frequencies ``s`` (rad/s)."""
        return (self.b2 * s**2 + self.b1 * s + self.b0) / (s**2 + self.w * s / self.Q
                                                            + self.w**2)


@dataclass(frozen=True)
class Weighting:
    """One ISO 2631-1 frequency weighting.

    Attributes
    ----------
    name : str
        ``"Wk"``, ``"We"``, ``"Wd"``.
    f1, f2, f3, f4, Q4, f5, Q5, f6, Q6 : float
        The standard's constants (Hz); ``f5 = None`` when the weighting has no upward
        step.
    """

    name: str
    f1: float
    f2: float
    f3: float
    f4: float
    Q4: float
    f5: float | None = None
    Q5: float | None = None
    f6: float | None = None
    Q6: float | None = None

    def _w(self, f: float) -> float:
        return 2 * np.pi * f

    def analogue(self, f: np.ndarray) -> np.ndarray:
        """The standard's formula evaluated directly at frequencies ``f`` (Hz): complex
        ``H_h H_l H_t H_s`` (independent of :meth:`sections`, which the model uses)."""
        s = 2j * np.pi * np.asarray(f, dtype=float)
        w1, w2, w3, w4 = (self._w(x) for x in (self.f1, self.f2, self.f3, self.f4))
        H = s**2 / (s**2 + w1 * s / Q1 + w1**2) * w2**2 / (s**2 + w2 * s / Q1 + w2**2)
        H = H * (1 + s / w3) / (1 + s / (self.Q4 * w4) + s**2 / w4**2)
        if self.f5 is not None:
            w5, w6 = self._w(self.f5), self._w(self.f6)
            H = H * (s**2 + w5 * s / self.Q5 + w5**2) / (s**2 + w6 * s / self.Q6 + w6**2)
        return H

    def sections(self) -> tuple[Section, ...]:
        """The cascade, strictly proper sections first (low pass, transition), then the
        high pass and the upward step."""
        w1, w2, w3, w4 = (self._w(x) for x in (self.f1, self.f2, self.f3, self.f4))
        out = [Section(w2, Q1, 0.0, 0.0, w2**2),
               Section(w4, self.Q4, 0.0, w4**2 / w3, w4**2),
               Section(w1, Q1, 1.0, 0.0, 0.0)]
        if self.f5 is not None:
            w5 = self._w(self.f5)
            out.append(Section(self._w(self.f6), self.Q6, 1.0, w5 / self.Q5, w5**2))
        return tuple(out)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C)`` of the cascade: ``x' = A x + B u``, ``y = C x`` (no feedthrough).

        Per section ``i`` with input ``u_i`` (the previous section's output):
        ``x1' = w x2``, ``x2' = w (u_i - x1 - x2/Q)`` and
        ``y_i = c1 x1 + c2 x2 + b2 u_i`` with ``c1 = b0/w^2 - b2``,
        ``c2 = (b1 - b2 w/Q)/w``; the first section has ``b2 = 0``.
        """
        secs = self.sections()
        n = 2 * len(secs)
        A, B = np.zeros((n, n)), np.zeros(n)
        # the input of section i as a row over the states (and a weight on u)
        in_x, in_u = np.zeros(n), 1.0
        for i, sc in enumerate(secs):
            a, b = 2 * i, 2 * i + 1
            A[a, b] = sc.w
            A[b] += sc.w * in_x
            B[b] += sc.w * in_u
            A[b, a] -= sc.w
            A[b, b] -= sc.w / sc.Q
            out_x = sc.b2 * in_x
            out_x[a] += sc.b0 / sc.w**2 - sc.b2
            out_x[b] += (sc.b1 - sc.b2 * sc.w / sc.Q) / sc.w
            in_x, in_u = out_x, sc.b2 * in_u
        if in_u != 0.0:
            raise AssertionError("the cascade must be strictly proper")
        return A, B, in_x

    def modal(self) -> Modal:
        """The cascade in its modes (the realisation the model integrates,
        :class:`Modal`)."""
        return Modal.of(*self.state_space())

    def response(self, f: np.ndarray) -> np.ndarray:
        """Frequency response of :meth:`state_space` at ``f`` (Hz): ``C (sI - A)^-1 B``."""
        A, B, C = self.state_space()
        f = np.atleast_1d(np.asarray(f, dtype=float))
        eye = np.eye(len(B))
        return np.array([C @ np.linalg.solve(2j * np.pi * fi * eye - A, B) for fi in f])

    @property
    def n_states(self) -> int:
        """Number of filter states."""
        return 2 * len(self.sections())


@dataclass(frozen=True)
class Modal:
    """A filter in real modal coordinates: per complex pair ``lam = s + j o`` (``o > 0``)
    the states ``(Re z, Im z)`` of ``z' = lam z + beta u``, per real pole one state
    ``z' = lam z + beta u``; ``y = C x``. Each mode's eigenvector is scaled so that
    ``beta = |lam|``: a mode's state answers a constant input with a response of the
    input's size, as the cascade's sections do. The filter's poles must be distinct
    (ISO 2631-1's are): its eigenvectors are then a basis, well conditioned where the
    poles are well apart (cond 5 for Wk, 4 for We).

    Attributes
    ----------
    lam : tuple of complex
        The poles (1/s), one per mode (of a pair, the one with ``Im > 0``).
    A, B, C : ndarray
        ``x' = A x + B u``, ``y = C x`` in the modal states (2x2 blocks ``[[s, -o],
        [o, s]]`` and the real poles on the diagonal).
    """

    lam: tuple[complex, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @property
    def sizes(self) -> tuple[int, ...]:
        """States per mode: 2 for a complex pair, 1 for a real pole."""
        return tuple(1 if lm.imag == 0 else 2 for lm in self.lam)

    @classmethod
    def of(cls, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> Modal:
        """The modal form of ``x' = A x + B u``, ``y = C x``."""
        lam, V = np.linalg.eig(A)
        if np.min(np.abs(lam)) == 0.0 or np.linalg.cond(V) > 1e8:
            raise ValueError("the filter needs distinct, non-zero poles")
        U = np.linalg.inv(V)
        poles, Ab, Bb, Cb = [], [], [], []
        for i in np.argsort(-np.abs(lam), kind="stable"):  # fastest first
            li = complex(lam[i])
            pair = abs(li.imag) > 1e-12 * abs(li)
            if pair and li.imag < 0:
                continue  # the conjugate's half of the pair
            beta = complex(U[i] @ B)
            k = beta / abs(li)  # rescale: z -> z / k, so that beta becomes |lam|
            cv = complex(C @ V[:, i]) * k
            if pair:
                poles.append(li)
                Ab.append(np.array([[li.real, -li.imag], [li.imag, li.real]]))
                Bb += [abs(li), 0.0]
                Cb += [2 * cv.real, -2 * cv.imag]  # y = sum 2 Re(C v z)
            else:
                poles.append(complex(li.real, 0.0))
                Ab.append(np.array([[li.real]]))
                Bb.append(abs(li))
                Cb.append(cv.real)
        n = sum(a.shape[0] for a in Ab)
        Am, at = np.zeros((n, n)), 0
        for a in Ab:
            Am[at:at + a.shape[0], at:at + a.shape[0]] = a
            at += a.shape[0]
        return cls(tuple(poles), Am, np.array(Bb), np.array(Cb))

    def response(self, f: np.ndarray) -> np.ndarray:
        """Frequency response ``C (sI - A)^-1 B`` at ``f`` (Hz)."""
        eye = np.eye(len(self.B))
        return np.array([self.C @ np.linalg.solve(2j * np.pi * fi * eye - self.A, self.B)
                         for fi in np.atleast_1d(np.asarray(f, dtype=float))])


#: Vertical acceleration at the seat (ISO 2631-1 Table A.2).
WK = Weighting("Wk", f1=0.4, f2=100.0, f3=12.5, f4=12.5, Q4=0.63,
               f5=2.37, Q5=0.91, f6=3.35, Q6=0.91)
#: Rotational acceleration (pitch, roll, yaw).
WE = Weighting("We", f1=0.4, f2=100.0, f3=1.0, f4=1.0, Q4=0.63)
#: Horizontal acceleration (not used by the model; its table checks the same code).
WD = Weighting("Wd", f1=0.4, f2=100.0, f3=2.0, f4=2.0, Q4=0.63)
