"""ISO 8608 random roads: the sum of sinusoids of a road class, faded in from flat, and
its primitive in closed form for a tyre's footprint."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from halfcar_opt.model.profile import Profile


@dataclass(frozen=True)
class Iso8608(Profile):
    """A random road of ISO 8608: ``h(s) = sum_k A_k cos(2 pi n_k s + phi_k)`` with the
    spatial frequencies ``n_k`` evenly spaced over the band, amplitudes
    ``A_k = sqrt(2 Gd(n_k) dn)`` from the one-sided displacement PSD
    ``Gd(n) = Gd(n0) (n / n0)^-w`` (``n0 = 0.1`` cycles/m), and seeded random phases.

    The road is flat before ``s = 0`` and fades in over ``fade`` metres with the weight
    ``(1 - cos(pi s / fade)) / 2`` (continuous with its slope: the car starts at rest
    and the input has no kink); beyond the fade it is the realisation itself.
    """

    n: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    fade: float

    def realisation(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height and slope of the sum of sinusoids (no fade).

        The frequencies are evenly spaced, ``n_k = n_0 + k dn``, so the sum is
        ``Re(e^{j 2 pi n_0 s} P(z))`` with ``z = e^{j 2 pi dn s}`` and ``P`` a polynomial
        of the complex amplitudes ``A_k e^{j phi_k}``: Horner's rule costs one complex
        multiply-add per component and sample instead of a cosine and a sine (15x faster
        on a 2000-component road; on ``|z| = 1`` it is as accurate).
        """
        h, dh = self._sums(s, (0, 1))
        return h, dh

    @functools.cached_property
    def _nu(self) -> float:
        """The fade's ``cos(pi s / fade) = cos(2 pi nu s)``: ``nu = 1 / (2 fade)`` (no fade
        yet, as a realisation alone may be: infinite, its terms 0)."""
        return 1 / (2 * self.fade) if self.fade else np.inf

    @functools.cached_property
    def _coefs(self) -> np.ndarray:
        """The polynomials' coefficients, a row each: the height ``c_k = A_k e^{j phi_k}``,
        the slope, ``int h`` and, shifted by ``+nu`` and ``-nu``, the two halves of ``int
        cos(2 pi nu s) h / 2`` (each ``1/4`` of a sinusoid at ``n_k +- nu``)."""
        c, n, nu = self.amplitude * np.exp(1j * self.phase), self.n, self._nu
        with np.errstate(divide="ignore", invalid="ignore"):  # only used where finite
            return np.array([c, 2j * np.pi * n * c, c / (2j * np.pi * n),
                             c / (8j * np.pi * (n + nu)), c / (8j * np.pi * (n - nu))])

    def _sums(self, s: np.ndarray, rows: tuple[int, ...]) -> list[np.ndarray]:
        """``Re(sum_k C_k e^{j 2 pi (n_k + shift) s})`` of the ``rows`` of :attr:`_coefs`
        (shifts 0, 0, 0, ``+nu``, ``-nu``), by Horner's rule in ``z = e^{j 2 pi dn s}``
        (:meth:`realisation`), the rows in one pass."""
        s = np.asarray(s, dtype=float)
        C = self._coefs[list(rows)]
        z = np.exp(2j * np.pi * (self.n[1] - self.n[0]) * s) if len(self.n) > 1 else 0 * s
        acc = np.repeat(C[:, -1:], s.size, axis=1).reshape(len(rows), *s.shape)
        col = C.reshape(*C.shape, *([1] * s.ndim))
        for k in range(len(self.n) - 2, -1, -1):  # in place: a third less time
            acc *= z
            acc += col[:, k]
        rot = np.exp(2j * np.pi * self.n[0] * s)
        sign = {3: 1.0, 4: -1.0}  # the fade's rows
        return [(rot * (np.exp(2j * np.pi * sign[i] * self._nu * s) if i in sign else 1.0)
                 * a).real for i, a in zip(rows, acc, strict=True)]

    @functools.cached_property
    def closed_form(self) -> bool:
        """Whether :meth:`window` holds: no component within 1e-4 cycles/m of 0 or of
        ``nu`` (there the closed form's terms would cancel to no digits)."""
        return bool(np.min(self.n) >= 1e-4 and np.min(np.abs(self.n - self._nu)) >= 1e-4)

    @functools.cached_property
    def _ends(self) -> tuple[float, float, float]:
        """``G(0)``, ``G(fade)`` (``G`` the fade piece's primitive) and ``R(fade)`` (the
        realisation's)."""
        r, up, down = self._sums(np.array([0.0, self.fade]), (2, 3, 4))
        g = r / 2 - (up + down)
        return float(g[0]), float(g[1]), float(r[1])

    def window(self, s: np.ndarray, a: float, lo_p: np.ndarray, hi_p: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray] | None:
        """A footprint ``2a``'s mean ``(H(s + a) - H(s - a)) / (2a)`` and its slope ``(h(s
        + a) - h(s - a)) / (2a)``, the ends' heights on the pieces ``lo_p``, ``hi_p``
        (:class:`~halfcar_opt.model.road.Footprint`), in closed form (``None`` unless
        :attr:`closed_form`): ``H = int_0^s h`` of the faded road, each end on its own
        piece; on the fade ``w h = h/2 - cos(2 pi nu s) h/2``, sinusoids at ``n_k`` and
        ``n_k +- nu``."""
        if not self.closed_form:
            return None
        s = np.asarray(s, dtype=float)
        x = np.concatenate([s.ravel() - a, s.ravel() + a])
        h, r = self._sums(x, (0, 2))  # the ends' heights and int h
        g0, g_end, r_end = self._ends
        H = np.where(x <= 0, 0.0, g_end - g0 + r - r_end)
        on = (x > 0) & (x < self.fade)  # the fade's sinusoids only where it is
        up, down = self._sums(x[on], (3, 4))
        H[on] = r[on] / 2 - (up + down) - g0
        weight, _ = self._fade_weight(x, np.concatenate([lo_p.ravel(), hi_p.ravel()]))
        hw = weight * h
        m = s.size
        return ((H[m:] - H[:m]).reshape(s.shape) / (2 * a),
                (hw[m:] - hw[:m]).reshape(s.shape) / (2 * a))

    def _fade_weight(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fade's weight ``w`` on ``piece`` (0 before the road, 1 beyond the fade) and
        its slope."""
        x = np.clip(s / self.fade, 0.0, 1.0)
        w = np.where(piece == 0, 0.0, np.where(piece == 1, (1 - np.cos(np.pi * x)) / 2, 1.0))
        dw = np.where(piece == 1, np.pi / (2 * self.fade) * np.sin(np.pi * x), 0.0)
        return w, dw

    def eval_on(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=float)
        h, dh = self.realisation(s.ravel())
        h, dh = h.reshape(s.shape), dh.reshape(s.shape)
        w, dw = self._fade_weight(s, piece)
        return w * h, dw * h + w * dh

    @property
    def n_max(self) -> float:
        """Highest spatial frequency of the realisation (cycles/m)."""
        return float(self.n.max())


def iso8608_psd(n: np.ndarray, Gd0: float, waviness: float) -> np.ndarray:
    """ISO 8608's displacement PSD ``Gd(n) = Gd(n0) (n / n0)^-w`` (m^3), n0 = 0.1."""
    return Gd0 * (np.asarray(n, dtype=float) / 0.1) ** (-waviness)
