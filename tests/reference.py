"""An independent reference simulator: docs/model.md's equations in plain numpy, integrated
by scipy's adaptive DOP853 at tight tolerances, piecewise between the instants where
the inputs are not smooth.

It shares no code with the CasADi model, road or integrator (only the validated config),
so the tests and benchmarks use it as the accurate judge of our RK4 results. Needs
scipy (the ``test`` extra). Supports the circular and cosine humps and the step roads.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import matrix_balance
from scipy.signal import tf2ss

from halfcar_opt.config.config import Config, config_to_dict

G = 9.81


def hump(s, piece, Lh, H):
    """Circular hump height and slope; piece 1 is the arc."""
    R = (Lh**2 / 4 + H**2) / (2 * H)
    if piece != 1:
        return 0.0 * s, 0.0 * s
    r = np.sqrt(np.maximum(R**2 - (s - Lh / 2) ** 2, 0.0))
    return r - (R - H), -(s - Lh / 2) / r


def cosine(s, piece, Lh, H):
    """Cosine hump ``H/2 (1 - cos(2 pi s / Lh))`` height and slope; piece 1 is the hump."""
    if piece != 1:
        return 0.0 * s, 0.0 * s
    w = 2 * np.pi / Lh
    return H / 2 * (1 - np.cos(w * s)), H / 2 * w * np.sin(w * s)


def ramp_step(s, piece, Hs, ramp):
    if piece == 0:
        return 0.0 * s, 0.0 * s
    if piece == 1:
        return Hs * s / ramp, Hs / ramp + 0.0 * s
    return Hs + 0.0 * s, 0.0 * s


def iso_weighting(f1, f2, f3, f4, Q4, f5=None, Q5=None, f6=None, Q6=None):
    """``(A, B, C, D)`` of an ISO 2631-1 weighting: the standard's product of transfer
    functions multiplied out as polynomials, realised by scipy's ``tf2ss`` and balanced
    (a realisation independent of the package's cascade of sections)."""
    w1, w2, w3, w4 = (2 * np.pi * f for f in (f1, f2, f3, f4))
    q1 = 1 / np.sqrt(2)
    num = np.polymul([1.0, 0.0, 0.0], [w2**2])
    den = np.polymul([1.0, w1 / q1, w1**2], [1.0, w2 / q1, w2**2])
    num, den = np.polymul(num, [1 / w3, 1.0]), np.polymul(den, [1 / w4**2, 1 / (Q4 * w4), 1.0])
    if f5 is not None:
        w5, w6 = 2 * np.pi * f5, 2 * np.pi * f6
        num = np.polymul(num, [1.0, w5 / Q5, w5**2])
        den = np.polymul(den, [1.0, w6 / Q6, w6**2])
    A, B, C, D = tf2ss(num, den)
    _, (sc, _) = matrix_balance(A, permute=False, separate=True)
    return A * (1 / sc)[:, None] * sc[None, :], B[:, 0] / sc, C[0] * sc, float(D[0, 0])


#: The standard's constants (ISO 2631-1 Table A.2).
WK_CONSTANTS = dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, Q4=0.63, f5=2.37, Q5=0.91, f6=3.35,
                    Q6=0.91)
WE_CONSTANTS = dict(f1=0.4, f2=100.0, f3=1.0, f4=1.0, Q4=0.63)


class Reference:
    """Reference simulation of one config.

    Parameters
    ----------
    config : Config
        A validated config (circular-hump or step road).
    unladen : dict, optional
        ``mass, Lf, Lr`` of the vehicle without its payload, for the static sag
        (default: the config's vehicle, no sag).
    """

    def __init__(self, config: Config, unladen: dict | None = None):
        cfg = config_to_dict(config)
        v, r, m = cfg["vehicle"], cfg["road"], cfg["moment"]
        self.v, self.kind = v, cfg["model"]
        self.T = cfg["scenario"]["T"]
        self.L = v["Lf"] + v["Lr"]
        self.speed, self.t0 = r["speed"], r["t_start"]
        if r["kind"] == "circular_hump":
            self.breaks = [0.0, r["length"]]
            self.prof = lambda s, k: hump(s, k, r["length"], r["height"])
        elif r["kind"] == "cosine_hump":
            self.breaks = [0.0, r["length"]]
            self.prof = lambda s, k: cosine(s, k, r["length"], r["height"])
        elif r["kind"] == "step":
            ramp = r["ramp"]
            self.breaks = [0.0, ramp]
            self.prof = lambda s, k: ramp_step(s, k, r["height"], ramp)
        else:
            raise NotImplementedError(r["kind"])
        self.M0, self.tM = m["M0"], m["t_on"]
        self.seats = [(st["name"], st["x"]) for st in cfg.get("seats") or ()]
        self.wk, self.we = iso_weighting(**WK_CONSTANTS), iso_weighting(**WE_CONSTANTS)
        W = v["mass"] * G
        self.Wf, self.Wr = W * v["Lr"] / self.L, W * v["Lf"] / self.L
        u = unladen or v
        L0 = u["Lf"] + u["Lr"]
        self.Wf0, self.Wr0 = u["mass"] * G * u["Lr"] / L0, u["mass"] * G * u["Lf"] / L0
        if self.kind == "tyre":
            self.Tsf = self.Wf + 2 * v["muf"] * G
            self.Tsr = self.Wr + 2 * v["mur"] * G
        else:
            self.Tsf, self.Tsr = self.Wf, self.Wr

    def kinks(self):
        t = [self.t0 + b / self.speed for b in self.breaks]
        t += [self.t0 + (b + self.L) / self.speed for b in self.breaks]
        if self.M0:
            t.append(self.tM)
        return sorted(x for x in set(t) if 0 < x < self.T)

    def road(self, t, tref):
        out = []
        for shift in (0.0, self.L):
            s = self.speed * (t - self.t0) - shift
            sref = self.speed * (tref - self.t0) - shift
            piece = int(np.searchsorted(self.breaks, sref, side="right"))
            h, dh = self.prof(s, piece)
            out += [h, self.speed * dh]
        M = self.M0 if tref >= self.tM else 0.0
        return out, M

    def forces(self, X, t, tref, p):
        v = self.v
        Kf, Kr, Cf, Cr = p
        (hf, hdf, hr, hdr), M = self.road(t, tref)
        z, zd, th, thd = X[0], X[1], X[2], X[3]
        zbf, zbr = z - v["Lf"] * th, z + v["Lr"] * th
        zdbf, zdbr = zd - v["Lf"] * thd, zd + v["Lr"] * thd
        if self.kind == "rigid":
            wf, wdf, wr, wdr = hf, hdf, hr, hdr
        else:
            wf, wdf, wr, wdr = X[4], X[5], X[6], X[7]
        Ff = 2 * Kf * (wf - zbf) + 2 * Cf * (wdf - zdbf)
        Fr = 2 * Kr * (wr - zbr) + 2 * Cr * (wdr - zdbr)
        zdd = (Ff + Fr) / v["mass"]
        thdd = (-v["Lf"] * Ff + v["Lr"] * Fr + M) / v["Iyy"]
        if self.kind == "rigid":
            Tf, Tr = Ff, Fr
        else:
            ct = v["ct"]
            Tf = 2 * v["kt"] * (hf - wf) + 2 * ct * (hdf - wdf)
            Tr = 2 * v["kt"] * (hr - wr) + 2 * ct * (hdr - wdr)
        return dict(zdd=zdd, thdd=thdd, Ff=Ff, Fr=Fr, Tf=Tf, Tr=Tr, df=wf - zbf, dr=wr - zbr,
                    wdf=wdf, wdr=wdr)

    @property
    def nx(self) -> int:
        """Mechanical states, then the seats' Wk filters and the We filter."""
        nm = 4 if self.kind == "rigid" else 8
        return nm + (len(self.seats) * len(self.wk[1]) + len(self.we[1]) if self.seats else 0)

    def comfort(self, X, f):
        """Per seat: its acceleration ``a_z``, weighted ``a_w`` and the filter's state
        derivative; and the We-weighted pitch acceleration with its derivative."""
        nm, nk = (4 if self.kind == "rigid" else 8), len(self.wk[1])
        out, dots = [], []
        A, B, C, D = self.wk
        for i, (_, x) in enumerate(self.seats):
            w = X[nm + i * nk:nm + (i + 1) * nk]
            a = f["zdd"] - x * f["thdd"]
            out.append((a, C @ w + D * a))
            dots.append(A @ w + np.multiply.outer(B, a))
        A, B, C, D = self.we
        w = X[nm + len(self.seats) * nk:self.nx]
        dots.append(A @ w + np.multiply.outer(B, f["thdd"]))
        return out, C @ w + D * f["thdd"], dots

    def rhs(self, t, X, tref, p):
        f = self.forces(X, t, tref, p)
        d = [X[1], f["zdd"], X[3], f["thdd"]]
        if self.kind == "tyre":
            d += [X[5], (f["Tf"] - f["Ff"]) / (2 * self.v["muf"]),
                  X[7], (f["Tr"] - f["Fr"]) / (2 * self.v["mur"])]
        q = [f["zdd"] ** 2, ((f["Tf"] / self.Tsf) ** 2 + (f["Tr"] / self.Tsr) ** 2) / 2,
             f["thdd"] ** 2, (f["df"] ** 2 + f["dr"] ** 2) / 2]
        if self.seats:
            seats, a_wth, dots = self.comfort(X, f)
            d += [float(v) for dd in dots for v in dd]
            q += [v for a, aw in seats for v in (a**2, aw**2, aw**4)] + [a_wth**2]
        return np.array(d + q)

    def design_metrics(self, p) -> dict[str, float]:
        """Static deflections and the undamped body modes on the ride rates, from the
        2x2 eigenproblem in plain numpy (the bounce mode is the one whose shape is
        mostly heave, judged by kinetic energy)."""
        v = self.v
        Kf, Kr = p[0], p[1]
        if self.kind == "tyre":  # the spring in series with the tyre
            Kf, Kr = Kf * v["kt"] / (Kf + v["kt"]), Kr * v["kt"] / (Kr + v["kt"])
        K = 2 * np.array([[Kf + Kr, -Kf * v["Lf"] + Kr * v["Lr"]],
                          [-Kf * v["Lf"] + Kr * v["Lr"], Kf * v["Lf"] ** 2 + Kr * v["Lr"] ** 2]])
        M = np.diag([v["mass"], v["Iyy"]])
        w2, vec = np.linalg.eig(np.linalg.solve(M, K))
        energy = np.diag(M)[:, None] * np.abs(vec) ** 2
        bounce = int(np.argmax(energy[0] / energy.sum(axis=0)))
        f = np.sqrt(w2.real) / (2 * np.pi)
        sag_f, sag_r = (self.Wf - self.Wf0) / (2 * Kf), (self.Wr - self.Wr0) / (2 * Kr)
        return {"static_defl_f": self.Wf / (2 * p[0]), "static_defl_r": self.Wr / (2 * p[1]),
                "sag_f": sag_f, "sag_r": sag_r, "sag_pitch": (sag_f - sag_r) / self.L,
                "f_bounce": float(f[bounce]), "f_pitch": float(f[1 - bounce])}

    def metrics(self, p, samples_per_s: int = 20000) -> dict[str, float]:
        """Every metric the package reports, of design ``p = [Kf, Kr, Cf, Cr]``.

        RMS values from quadratures integrated with the states; peaks and the smallest
        tyre load over a dense output sampled at ``samples_per_s`` and at both one-sided
        limits of every kink.
        """
        nx, ns = self.nx, len(self.seats)
        X = np.zeros(nx + 4 + (3 * ns + 1 if ns else 0))
        edges = [0.0, *self.kinks(), self.T]
        d_max, peak_zdd, peak_thdd, min_load = 0.0, 0.0, 0.0, np.inf
        peak_a, peak_aw = np.zeros(ns), np.zeros(ns)
        for a, b in itertools.pairwise(edges):
            tref = (a + b) / 2
            sol = solve_ivp(self.rhs, (a, b), X, method="DOP853", rtol=1e-11, atol=1e-13,
                            dense_output=True, args=(tref, p))
            ts = np.linspace(a, b, max(3, int((b - a) * samples_per_s)))
            f = self.forces(sol.sol(ts), ts, tref, p)
            d_max = max(d_max, np.abs(f["df"]).max(), np.abs(f["dr"]).max())
            peak_zdd = max(peak_zdd, np.abs(f["zdd"]).max())
            peak_thdd = max(peak_thdd, np.abs(f["thdd"]).max())
            min_load = min(min_load, (self.Tsf + f["Tf"]).min(), (self.Tsr + f["Tr"]).min())
            if ns:
                seats, _, _ = self.comfort(sol.sol(ts), f)
                peak_a = np.maximum(peak_a, [np.abs(a).max() for a, _ in seats])
                peak_aw = np.maximum(peak_aw, [np.abs(aw).max() for _, aw in seats])
            X = sol.y[:, -1]
        rms = {n: float(np.sqrt(X[nx + i] / self.T))
               for i, n in enumerate(("a_rms", "l_rms", "rms_thetadd", "rms_defl"))}
        out = {**rms, "d_max": d_max, "peak_zdd": peak_zdd, "peak_thetadd": peak_thdd,
               "min_tyre_load": min_load, **self.design_metrics(p)}
        for i, (name, _) in enumerate(self.seats):
            q = X[nx + 4 + 3 * i:nx + 7 + 3 * i]
            tag = "" if i == 0 else f"@{name}"
            out[f"a_rms@{name}"] = float(np.sqrt(q[0] / self.T))
            out[f"peak_zdd@{name}"] = float(peak_a[i])
            out[f"a_wz{tag}"] = float(np.sqrt(q[1] / self.T))
            out[f"vdv{tag}"] = float(q[2] ** 0.25)
            out[f"peak_awz{tag}"] = float(peak_aw[i])
            out[f"crest{tag}"] = float(peak_aw[i] / np.sqrt(q[1] / self.T))
        if ns:
            out["a_wtheta"] = float(np.sqrt(X[nx + 4 + 3 * ns] / self.T))
        return out
