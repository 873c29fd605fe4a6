"""The strongest simple alternative to our simulator: what an expert writes in numpy.

The half-car is linear and time-invariant, so one RK4 step is an exact affine map

    x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1/2} + G2 u_{k+1},

with ``Phi, G*`` functions of the design and the step length only. They are computed
once per design and per distinct step length (the kink-aligned grid has a handful), the
input terms of the whole grid in a few matrix products, and the recursion runs over all
designs of a batch at once (a finite-difference gradient, or a whole NSGA-II population).
The road data (the same kink-aligned grid and one-sided stage inputs as ours) is built
once, outside any timing. Metrics: trapezoidal RMS over both one-sided samples of every
step, peaks at the nodes: second order, the way a practitioner would.
"""

from __future__ import annotations

import numpy as np

from halfcar_opt.config.config import Config
from halfcar_opt.model.road import road_input
from halfcar_opt.model.vehicle import NU
from halfcar_opt.numerics.integrate import make_grid

G = 9.81


class AffineRK4:
    """Batched affine-map RK4 simulation of one config's scenario.

    Parameters
    ----------
    cfg : Config
        A validated config with a numeric ``scenario.dt``.
    """

    def __init__(self, cfg: Config) -> None:
        self.cfg, v = cfg, cfg.vehicle
        self.tyre = cfg.model == "tyre"
        self.nx = 8 if self.tyre else 4
        g = make_grid(road_input(cfg), cfg.scenario.T, cfg.scenario.dt)
        self.h = g.h
        self.N = g.N
        self.hs, self.which = np.unique(np.round(g.h, 15), return_inverse=True)
        self.u0, self.um, self.u1 = g.U[:NU].T, g.U[NU:2 * NU].T, g.U[2 * NU:].T  # (N, NU)
        L = v.Lf + v.Lr
        Wf, Wr = v.mass * G * v.Lr / L, v.mass * G * v.Lf / L
        self.static = (Wf + 2 * v.muf * G, Wr + 2 * v.mur * G) if self.tyre else (Wf, Wr)
        self.evals = 0

    # --------------------------------------------------------------- linear model
    def matrices(self, P: np.ndarray) -> tuple[np.ndarray, ...]:
        """``A (B, nx, nx)``, ``Bu (B, nx, NU)`` and the output maps of designs ``P (4, B)``.

        Outputs ``y = Cx x + Cu u`` with rows ``zdd, d_f, d_r, T_f, T_r``.
        """
        v, nx, n = self.cfg.vehicle, self.nx, P.shape[1]
        Kf, Kr, Cf, Cr = P
        m, Iy, a, b = v.mass, v.Iyy, v.Lf, v.Lr
        A = np.zeros((n, nx, nx))
        Bu = np.zeros((n, nx, NU))
        Cx = np.zeros((n, 5, nx))
        Cu = np.zeros((n, 5, NU))
        # forces F_f = 2Kf (w_f - z + a th) + 2Cf (wd_f - zd + a thd), F_r likewise (-b)
        Ff_x = np.zeros((n, nx))
        Fr_x = np.zeros((n, nx))
        Ff_u = np.zeros((n, NU))
        Fr_u = np.zeros((n, NU))
        Ff_x[:, 0], Ff_x[:, 1], Ff_x[:, 2], Ff_x[:, 3] = -2 * Kf, -2 * Cf, 2 * Kf * a, 2 * Cf * a
        Fr_x[:, 0], Fr_x[:, 1], Fr_x[:, 2], Fr_x[:, 3] = -2 * Kr, -2 * Cr, -2 * Kr * b, -2 * Cr * b
        if self.tyre:
            Ff_x[:, 4], Ff_x[:, 5] = 2 * Kf, 2 * Cf
            Fr_x[:, 6], Fr_x[:, 7] = 2 * Kr, 2 * Cr
        else:
            Ff_u[:, 0], Ff_u[:, 1] = 2 * Kf, 2 * Cf
            Fr_u[:, 2], Fr_u[:, 3] = 2 * Kr, 2 * Cr
        A[:, 0, 1] = A[:, 2, 3] = 1.0
        A[:, 1] = (Ff_x + Fr_x) / m
        Bu[:, 1] = (Ff_u + Fr_u) / m
        A[:, 3] = (-a * Ff_x + b * Fr_x) / Iy
        Bu[:, 3] = (-a * Ff_u + b * Fr_u) / Iy
        Bu[:, 3, 4] = 1.0 / Iy
        Cx[:, 0], Cu[:, 0] = A[:, 1], Bu[:, 1]
        if self.tyre:
            kt, ct = v.kt, v.ct
            for wi, hi, mu, F_x, F_u, row in ((4, 0, v.muf, Ff_x, Ff_u, 3),
                                              (6, 2, v.mur, Fr_x, Fr_u, 4)):
                T_x = np.zeros((n, nx))
                T_u = np.zeros((n, NU))
                T_x[:, wi], T_x[:, wi + 1] = -2 * kt, -2 * ct
                T_u[:, hi], T_u[:, hi + 1] = 2 * kt, 2 * ct
                A[:, wi, wi + 1] = 1.0
                A[:, wi + 1] = (T_x - F_x) / (2 * mu)
                Bu[:, wi + 1] = (T_u - F_u) / (2 * mu)
                Cx[:, row], Cu[:, row] = T_x, T_u
            Cx[:, 1, 4], Cx[:, 1, 0], Cx[:, 1, 2] = 1.0, -1.0, a
            Cx[:, 2, 6], Cx[:, 2, 0], Cx[:, 2, 2] = 1.0, -1.0, -b
        else:
            Cx[:, 3], Cu[:, 3] = Ff_x, Ff_u
            Cx[:, 4], Cu[:, 4] = Fr_x, Fr_u
            Cx[:, 1, 0], Cx[:, 1, 2], Cu[:, 1, 0] = -1.0, a, 1.0
            Cx[:, 2, 0], Cx[:, 2, 2], Cu[:, 2, 2] = -1.0, -b, 1.0
        return A, Bu, Cx, Cu

    @staticmethod
    def rk4_maps(A: np.ndarray, Bu: np.ndarray, h: float) -> tuple[np.ndarray, ...]:
        """``Phi, G0, G1, G2`` of one RK4 step of length ``h`` (batched over designs)."""
        eye = np.broadcast_to(np.eye(A.shape[1]), A.shape)
        hA = h * A
        hA2 = hA @ hA
        Phi = eye + hA + hA2 / 2 + hA2 @ hA / 6 + hA2 @ hA2 / 24
        # k1 = A x + B u0; k2 = A (x + h k1/2) + B um; k3 = A (x + h k2/2) + B um;
        # k4 = A (x + h k3) + B u1; x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)
        G0 = h / 6 * (eye + hA + hA2 / 2 + hA2 @ hA / 4) @ Bu
        G1 = h / 6 * (4 * eye + 2 * hA + hA2 / 2) @ Bu
        G2 = h / 6 * Bu
        return Phi, G0, G1, G2

    # --------------------------------------------------------------- simulation
    def metrics(self, P: np.ndarray) -> np.ndarray:
        """``[a_rms, l_rms, d_max]`` (3, B) of designs ``P`` (4, B)."""
        P = np.asarray(P, dtype=float)
        B = P.shape[1]
        self.evals += B
        A, Bu, Cx, Cu = self.matrices(P)
        maps = [self.rk4_maps(A, Bu, h) for h in self.hs]
        Phi = np.stack([m[0] for m in maps])  # (nh, B, nx, nx)
        # input terms of every step, all designs: (N, B, nx)
        Wk = np.zeros((self.N, B, self.nx))
        for i, (_, G0, G1, G2) in enumerate(maps):
            k = self.which == i
            Wk[k] = (np.einsum("bxu,nu->nbx", G0, self.u0[k])
                     + np.einsum("bxu,nu->nbx", G1, self.um[k])
                     + np.einsum("bxu,nu->nbx", G2, self.u1[k]))
        X = np.zeros((self.N + 1, B, self.nx))
        x = np.zeros((B, self.nx))
        for k in range(self.N):  # the recursion: one batched matvec per step
            x = np.einsum("bij,bj->bi", Phi[self.which[k]], x) + Wk[k]
            X[k + 1] = x
        # outputs at both one-sided ends of every step: (N, B, 5)
        ys = np.einsum("byx,nbx->nby", Cx, X[:-1]) + np.einsum("byu,nu->nby", Cu, self.u0)
        ye = np.einsum("byx,nbx->nby", Cx, X[1:]) + np.einsum("byu,nu->nby", Cu, self.u1)
        T, h = self.cfg.scenario.T, self.h[:, None]
        Sf, Sr = self.static

        def rms(f):  # trapezoid over each step's one-sided ends
            return np.sqrt(np.sum(h * (f(ys) + f(ye)) / 2, axis=0) / T)

        a = rms(lambda y: y[..., 0] ** 2)
        ll = rms(lambda y: ((y[..., 3] / Sf) ** 2 + (y[..., 4] / Sr) ** 2) / 2)
        d = np.max(np.abs(np.concatenate([ys[..., 1:3], ye[..., 1:3]])), axis=(0, 2))
        return np.array([a, ll, d])
