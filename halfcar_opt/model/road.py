"""Road profiles (humps, a kerb, a measured table, a tyre's footprint), the road of a
config, and the exogenous input history ``u(t) = [h_f, hd_f, h_r, hd_r, M]``.

Every profile evaluates ``h`` and ``h'`` on a named piece (:mod:`halfcar_opt.model.profile`);
the random road of ISO 8608 is :mod:`halfcar_opt.model.iso8608`.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from halfcar_opt.config.config import ISO8608_CLASSES, Config, ConfigError, MomentConfig, RoadConfig
from halfcar_opt.model.iso8608 import Iso8608, iso8608_psd
from halfcar_opt.model.profile import Profile


@dataclass(frozen=True)
class CircularHump(Profile):
    """Circular-arc hump of chord ``length`` and ``height`` (UK road-hump shape)."""

    length: float
    height: float

    @property
    def radius(self) -> float:
        """Arc radius ``R = (Lh^2/4 + H^2) / (2H)`` in m."""
        return (self.length**2 / 4 + self.height**2) / (2 * self.height)

    def eval_on(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        R, c = self.radius, self.length / 2
        s = np.asarray(s, dtype=float)
        on = piece == 1  # the arc alone: most of a run is on the flat road around it
        h, dh = np.zeros(s.shape), np.zeros(s.shape)
        x = s[on] - c
        # clip: at the chord ends the radicand is 0 up to rounding
        root = np.sqrt(np.clip(R**2 - x**2, 0.0, None))
        h[on] = root - (R - self.height)
        dh[on] = -x / np.where(root > 0, root, 1.0)
        return h, dh


@dataclass(frozen=True)
class CosineHump(Profile):
    """Smooth hump ``h = H/2 (1 - cos(2 pi s / Lh))``: slope continuous, curvature jumps."""

    length: float
    height: float

    def eval_on(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        on = piece == 1
        w = 2 * np.pi / self.length
        h = np.where(on, self.height / 2 * (1 - np.cos(w * s)), 0.0)
        dh = np.where(on, self.height / 2 * w * np.sin(w * s), 0.0)
        return h, dh


@dataclass(frozen=True)
class Step(Profile):
    """A kerb of ``height`` reached over a linear ``ramp`` (m): a true step would make
    the road velocity a Dirac impulse, which the rigid model's damper passes to the body."""

    height: float
    ramp: float

    def eval_on(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        slope = self.height / self.ramp
        h = np.select([piece == 0, piece == 1], [0.0 * s, slope * s], self.height + 0.0 * s)
        dh = np.where(piece == 1, slope, 0.0)
        return h, dh


@dataclass(frozen=True)
class Table(Profile):
    """Measured profile: linear interpolation of ``(s, h)`` samples, held flat outside."""

    s_knots: np.ndarray
    h_knots: np.ndarray

    def eval_on(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.s_knots)
        inside = (piece >= 1) & (piece <= n - 1)
        i = np.clip(piece - 1, 0, n - 2)
        s0, s1 = self.s_knots[i], self.s_knots[i + 1]
        h0, h1 = self.h_knots[i], self.h_knots[i + 1]
        slope = (h1 - h0) / (s1 - s0)
        h_in = h0 + slope * (s - s0)
        h_out = np.where(piece == 0, self.h_knots[0], self.h_knots[-1])
        return np.where(inside, h_in, h_out), np.where(inside, slope, 0.0)


@dataclass(frozen=True)
class Footprint(Profile):
    """The profile as a tyre of footprint ``2a`` sees it (docs/model.md, "Tyre
    enveloping"): ``h_e(s) = 1/(2a) int_{s-a}^{s+a} h(x) dx`` and ``h_e'(s) = (h(s+a) -
    h(s-a)) / (2a)``. Its breaks are the base profile's moved by ``-a`` and ``+a``: the
    road velocity no longer jumps at a slope break, it ramps over the footprint.

    The mean is a Gauss-Legendre rule on each smooth piece of the base profile inside
    the window (:data:`FOOTPRINT_NODES` nodes: every shipped profile's pieces are
    analytic there, so the rule is exact to rounding).
    """

    base: Profile
    a: float

    def eval_on(self, s: np.ndarray, piece: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=float)
        a, b = self.a, self.base.breaks
        # a point inside the piece stands for it: its window's ends lie on known pieces
        B = self.breaks
        ref = np.where(piece == 0, B[0] - 1.0, np.where(
            piece >= len(B), B[-1] + 1.0,
            (B[np.clip(piece - 1, 0, len(B) - 1)] + B[np.clip(piece, 0, len(B) - 1)]) / 2))
        lo_p, hi_p = self.base.piece(ref - a), self.base.piece(ref + a)
        closed = self.base.window(s, a, lo_p, hi_p)  # a closed form, where the base has one
        if closed is not None:
            return closed
        h_hi, _ = self.base.eval_on(s + a, hi_p)
        h_lo, _ = self.base.eval_on(s - a, lo_p)
        flat = s.ravel()
        # the window's integral, piece by piece of the base (cuts at its breaks inside),
        # the rule applied only where the window meets the piece: a hump's pieces each
        # meet a part of the run (the rule on every point of every piece took 3x longer)
        x, wq = _GAUSS
        total = np.zeros_like(flat)
        for j in range(len(b) + 1):
            left = np.maximum(flat - a, b[j - 1] if j else -np.inf)
            right = np.minimum(flat + a, b[j] if j < len(b) else np.inf)
            on = np.flatnonzero(right > left)
            if not on.size:
                continue
            lf, rt = left[on], right[on]
            mid, half = (lf + rt) / 2, (rt - lf) / 2
            nodes = mid[:, None] + half[:, None] * x
            h, _ = self.base.eval_on(nodes, np.full(nodes.shape, j))
            total[on] += half * (h @ wq)
        return total.reshape(s.shape) / (2 * a), (h_hi - h_lo) / (2 * a)


#: Gauss-Legendre nodes per smooth piece of a footprint's window.
FOOTPRINT_NODES = 16
_GAUSS = np.polynomial.legendre.leggauss(FOOTPRINT_NODES)


def footprint(profile: Profile, length: float) -> Profile:
    """``profile`` seen through a footprint of ``length`` ``2a`` (m; 0: itself)."""
    if not length > 0:
        return profile
    a = length / 2
    return Footprint(np.unique(np.concatenate([profile.breaks - a, profile.breaks + a])),
                     profile, a)


def footprint_gain(n: np.ndarray, length: float) -> np.ndarray:
    """The frequency response of a footprint of ``length`` ``2a`` (m) at spatial
    frequencies ``n`` (cycles/m): the window mean's ``sin(k a) / (k a)``, ``k = 2 pi n``
    (real: the window is symmetric; 1 for point contact)."""
    n = np.asarray(n, dtype=float)
    return np.sinc(n * length) if length > 0 else np.ones_like(n)


def read_table(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV road table with a header row ``s,h`` (m, m).

    The heights are shifted so that the table starts at ``h = 0``: the states are
    deviations from static equilibrium on the road where the run starts.

    Raises
    ------
    ConfigError
        If the table is malformed (names ``road.file`` and the line).
    """
    rows: list[tuple[float, float]] = []
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = [c.strip() for c in next(reader, [])]
        if header[:2] != ["s", "h"]:
            raise ConfigError("road.file", f"{path}: header must be 's,h', got {','.join(header)}")
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                rows.append((float(row[0]), float(row[1])))
            except (ValueError, IndexError):
                raise ConfigError("road.file", f"{path}:{lineno}: expected two numbers, "
                                  f"got {','.join(row)}") from None
    if len(rows) < 2:
        raise ConfigError("road.file", f"{path}: need at least 2 rows of (s, h)")
    s, h = np.array(rows).T
    if not np.all(np.isfinite(s)) or not np.all(np.isfinite(h)):
        raise ConfigError("road.file", f"{path}: values must be finite")
    if np.any(np.diff(s) <= 0):
        raise ConfigError("road.file", f"{path}: s must be strictly increasing")
    return s, h - h[0]


def make_profile(r: RoadConfig) -> Profile:
    """Build the profile a validated :class:`RoadConfig` describes."""
    if r.kind == "circular_hump":
        return CircularHump(np.array([0.0, r.length]), r.length, r.height)
    if r.kind == "cosine_hump":
        return CosineHump(np.array([0.0, r.length]), r.length, r.height)
    if r.kind == "step":
        return Step(np.array([0.0, r.ramp]), r.height, r.ramp)
    if r.kind == "table":
        s, h = read_table(r.file)
        return Table(s.copy(), s, h)
    if r.kind == "iso8608":
        lo, hi = r.band
        dn = (hi - lo) / r.components
        n = lo + dn * (np.arange(r.components) + 0.5)
        Gd0 = r.Gd0 if r.Gd0 is not None else ISO8608_CLASSES[r.iso_class]
        amp = np.sqrt(2 * iso8608_psd(n, Gd0, r.waviness) * dn)
        phase = np.random.default_rng(r.seed).uniform(0.0, 2 * np.pi, r.components)
        return Iso8608(np.array([0.0, r.fade]), n, amp, phase, r.fade)
    raise ValueError(f"unknown road kind {r.kind!r}")  # config validation prevents this


@dataclass(frozen=True)
class RoadInput:
    """The exogenous inputs of a scenario, as functions of time.

    Attributes
    ----------
    profile : Profile
        ``h(s)`` under the front wheel.
    speed : float
        Forward speed (m/s).
    t_start : float
        Time the front wheel reaches ``s = 0`` (s).
    wheelbase : float
        ``L = Lf + Lr`` (m): the rear wheel sees ``h(s_f - L)``.
    moment : MomentConfig
        Pitch-moment step.
    """

    profile: Profile
    speed: float
    t_start: float
    wheelbase: float
    moment: MomentConfig

    @property
    def max_step(self) -> float:
        """The longest RK4 step (s) that resolves the road: 8 steps per period of its
        highest temporal frequency (a random road's ``speed * n_max``); inf otherwise."""
        base = self.profile.base if isinstance(self.profile, Footprint) else self.profile
        if isinstance(base, Iso8608):  # a footprint only smooths it: the same bound holds
            return 1.0 / (8 * self.speed * base.n_max)
        return np.inf

    def kinks(self, T: float) -> np.ndarray:
        """Instants in ``(0, T)`` where the input is not smooth, sorted (s).

        Each axle's passing of every profile break, and the moment step.
        """
        b = self.profile.breaks
        t = np.concatenate([self.t_start + b / self.speed,
                            self.t_start + (b + self.wheelbase) / self.speed,
                            [self.moment.t_on] if self.moment.M0 != 0 else []])
        return np.unique(t[(t > 0) & (t < T)])

    def evaluate(self, t: np.ndarray, t_ref: np.ndarray | None = None) -> np.ndarray:
        """Inputs ``u`` at times ``t``, shape ``(5, len(t))``.

        Parameters
        ----------
        t : ndarray
            Times (s).
        t_ref : ndarray, optional
            For each ``t``, a time inside the smooth piece to evaluate on (an RK4 step's
            midpoint). Default: ``t`` itself, i.e. right-hand limits at the kinks.
        """
        t = np.asarray(t, dtype=float)
        t_ref = t if t_ref is None else np.broadcast_to(np.asarray(t_ref, dtype=float), t.shape)
        v, L = self.speed, self.wheelbase
        rows = []
        for shift in (0.0, L):  # front wheel, then rear a wheelbase behind
            s = v * (t - self.t_start) - shift
            piece = self.profile.piece(v * (t_ref - self.t_start) - shift)
            h, dh = self.profile.eval_on(s, piece)
            rows += [h, v * dh]
        M = np.where(t_ref >= self.moment.t_on, self.moment.M0, 0.0)
        return np.vstack([*rows, M])


def road_input(cfg: Config) -> RoadInput:
    """The :class:`RoadInput` of a validated config."""
    return RoadInput(footprint(make_profile(cfg.road), cfg.vehicle.contact_length or 0.0),
                     cfg.road.speed, cfg.road.t_start, cfg.wheelbase, cfg.moment)
