"""An independent reference simulator: docs/model.md's equations in plain numpy, integrated
by scipy's adaptive DOP853 at tight tolerances, piecewise between the instants where
the inputs are not smooth.

It shares no code with the CasADi model, road or integrator (only the validated config),
so the tests and benchmarks use it as the accurate judge of our RK4 results. Needs
scipy (the ``test`` extra). Supports the circular and cosine humps and the step roads.

The car's non-linear parts (unilateral tyre, asymmetric dampers with a knee, bump stops)
are integrated by *modes*: each part's law is fixed on a segment (the smooth branch,
continued past its switch), scipy's event location stops the segment where a switching
function crosses zero in the direction that leaves the mode, and the next segment
starts there in the other mode. The footprint uses the profiles' closed-form integrals.
"""

from __future__ import annotations

import itertools
import math
from bisect import bisect_right

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import matrix_balance
from scipy.signal import tf2ss

from halfcar_opt.config.config import Config, config_to_dict

G = 9.81
#: Offset of the event functions (in the switching function's unit: N, m/s, m).
EPS = 1e-12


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


def hump_integral(s, Lh, H):
    """``int_0^s h`` of the circular hump (closed form of the circle's area); a scalar
    ``s`` (the integrator's right-hand side) in ``math``, which is 5x quicker there."""
    R = (Lh**2 / 4 + H**2) / (2 * H)
    if np.ndim(s) == 0:
        sqrt, asin, x = math.sqrt, math.asin, min(max(float(s), 0.0), Lh) - Lh / 2
    else:
        sqrt, asin, x = np.sqrt, np.arcsin, np.clip(s, 0.0, Lh) - Lh / 2

    def F(x):
        return 0.5 * (x * sqrt(R**2 - x**2) + R**2 * asin(x / R)) - (R - H) * x
    return F(x) - F(-Lh / 2)


def cosine_integral(s, Lh, H):
    x, w = np.minimum(np.maximum(s, 0.0), Lh), 2 * np.pi / Lh
    return H / 2 * (x - np.sin(w * x) / w)


def step_integral(s, Hs, ramp):
    x = np.minimum(np.maximum(s, 0.0), ramp)
    return Hs * x**2 / (2 * ramp) + Hs * np.maximum(s - ramp, 0.0)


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
            self.integral = lambda s: hump_integral(s, r["length"], r["height"])
        elif r["kind"] == "cosine_hump":
            self.breaks = [0.0, r["length"]]
            self.prof = lambda s, k: cosine(s, k, r["length"], r["height"])
            self.integral = lambda s: cosine_integral(s, r["length"], r["height"])
        elif r["kind"] == "step":
            ramp = r["ramp"]
            self.breaks = [0.0, ramp]
            self.prof = lambda s, k: ramp_step(s, k, r["height"], ramp)
            self.integral = lambda s: step_integral(s, r["height"], ramp)
        else:
            raise NotImplementedError(r["kind"])
        # the parts (docs/model.md): per axle, absent ones neutral
        self.a = (v.get("contact_length") or 0.0) / 2
        self.unilateral = self.kind == "tyre" and v.get("contact") != "linear"
        dm = cfg.get("dampers") or {}
        bs = cfg.get("bump_stops") or {}
        self.rho, self.knee, self.blow, self.stop = [], [], [], []
        for axle in ("front", "rear"):
            d = dm.get(axle) or {}
            self.rho.append(d.get("rebound_ratio", 1.0))
            self.knee.append(d.get("knee"))
            self.blow.append(d.get("blowoff") or 1.0)
            b = bs.get(axle)
            self.stop.append(None if b is None else (b["gap"], b["k1"], b.get("k3", 0.0)))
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
        bb = ([b + e for b in self.breaks for e in (-self.a, self.a)] if self.a
              else self.breaks)
        t = [self.t0 + b / self.speed for b in bb]
        t += [self.t0 + (b + self.L) / self.speed for b in bb]
        if self.M0:
            t.append(self.tM)
        return sorted(x for x in set(t) if 0 < x < self.T)

    def road(self, t, tref):
        out = []
        for shift in (0.0, self.L):
            s = self.speed * (t - self.t0) - shift
            sref = self.speed * (tref - self.t0) - shift
            if self.a:  # the footprint's mean: closed-form integral, ends on their pieces
                a = self.a
                hi = self.prof(s + a, bisect_right(self.breaks, sref + a))
                lo = self.prof(s - a, bisect_right(self.breaks, sref - a))
                h = (self.integral(s + a) - self.integral(s - a)) / (2 * a)
                dh = (hi[0] - lo[0]) / (2 * a)
            else:
                # the piece of a scalar time (bisect on the list: searchsorted converted
                # the list to an array on every right-hand side)
                piece = bisect_right(self.breaks, sref)
                h, dh = self.prof(s, piece)
            out += [h, self.speed * dh]
        M = self.M0 if tref >= self.tM else 0.0
        return out, M

    def damper(self, j, C, vel, mode):
        """Axle ``j``'s damper force in ``mode`` (compression?, above the knee?, below
        minus the knee?), its law continued past the switches."""
        comp, above, below = mode
        rho, knee, b = self.rho[j], self.knee[j], self.blow[j]
        c = 4 * C / (1 + rho) if comp else 4 * C * rho / (1 + rho)
        if knee is not None and above:
            g = knee + b * (vel - knee)
        elif knee is not None and below:
            g = -knee + b * (vel + knee)
        else:
            g = vel
        return c * g

    def forces(self, X, t, tref, p, modes=None):
        v = self.v
        Kf, Kr, Cf, Cr = p
        modes = modes or self.modes0
        (hf, hdf, hr, hdr), M = self.road(t, tref)
        z, zd, th, thd = X[0], X[1], X[2], X[3]
        zbf, zbr = z - v["Lf"] * th, z + v["Lr"] * th
        zdbf, zdbr = zd - v["Lf"] * thd, zd + v["Lr"] * thd
        if self.kind == "rigid":
            wf, wdf, wr, wdr = hf, hdf, hr, hdr
        else:
            wf, wdf, wr, wdr = X[4], X[5], X[6], X[7]
        df, dr = wf - zbf, wr - zbr
        Ff = 2 * Kf * df + self.damper(0, Cf, wdf - zdbf, modes["damper"][0])
        Fr = 2 * Kr * dr + self.damper(1, Cr, wdr - zdbr, modes["damper"][1])
        for j, d in enumerate((df, dr)):
            if self.stop[j] is not None and modes["stop"][j]:
                gap, k1, k3 = self.stop[j]
                force = 2 * (k1 * (d - gap) + k3 * (d - gap) ** 3)
                Ff, Fr = (Ff + force, Fr) if j == 0 else (Ff, Fr + force)
        zdd = (Ff + Fr) / v["mass"]
        thdd = (-v["Lf"] * Ff + v["Lr"] * Fr + M) / v["Iyy"]
        if self.kind == "rigid":
            Tf, Tr = Ff, Fr
        else:
            ct = v["ct"]
            Tf = 2 * v["kt"] * (hf - wf) + 2 * ct * (hdf - wdf)
            Tr = 2 * v["kt"] * (hr - wr) + 2 * ct * (hdr - wdr)
            if self.unilateral:  # no contact: no load (T = N - W_t = -W_t)
                Tf = Tf if modes["contact"][0] else -self.Tsf + 0 * Tf
                Tr = Tr if modes["contact"][1] else -self.Tsr + 0 * Tr
        return dict(zdd=zdd, thdd=thdd, Ff=Ff, Fr=Fr, Tf=Tf, Tr=Tr, df=df, dr=dr,
                    wdf=wdf, wdr=wdr, vf=wdf - zdbf, vr=wdr - zdbr,
                    argf=None if self.kind == "rigid" else self.Tsf + 2 * v["kt"] * (hf - wf)
                    + 2 * v.get("ct", 0.0) * (hdf - wdf),
                    argr=None if self.kind == "rigid" else self.Tsr + 2 * v["kt"] * (hr - wr)
                    + 2 * v.get("ct", 0.0) * (hdr - wdr))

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

    def switches(self):
        """The active switching functions ``(name, axle, f -> sigma)``: each changes sign
        where a part switches (the names are the package's)."""
        out = []
        for j, a in enumerate("fr"):
            if self.unilateral:
                out.append(("tyre", j, lambda f, a=a: f[f"arg{a}"]))
            if self.rho[j] != 1.0:
                out.append(("v", j, lambda f, a=a: f[f"v{a}"]))
            if self.knee[j] is not None and self.blow[j] != 1.0:
                k = self.knee[j]
                out.append(("knee+", j, lambda f, a=a, k=k: f[f"v{a}"] - k))
                out.append(("knee-", j, lambda f, a=a, k=k: -f[f"v{a}"] - k))
            if self.stop[j] is not None:
                g = self.stop[j][0]
                out.append(("stop", j, lambda f, a=a, g=g: f[f"d{a}"] - g))
        return out

    def modes_at(self, t, X, tref, p, modes):
        """Each part's mode at ``(t, X)``: the sign of its switching function, or where
        that is 0 the sign it takes just after (a look-ahead along the motion)."""
        f0 = self.forces(X, t, tref, p, modes)
        X1 = X + 1e-7 * self.rhs(t, X, tref, p, modes)[:len(X)]
        f1 = self.forces(X1, t + 1e-7, tref, p, modes)
        m = {k: [list(x) if isinstance(x, tuple | list) else x for x in v]
             for k, v in modes.items()}
        for name, j, sig in self.switches():
            s0, s1 = sig(f0), sig(f1)
            on = (s0 > 0) if abs(s0) > 10 * abs(s1 - s0) else (s1 > 0)
            self._set(m, name, j, bool(on))
        return self._freeze(m)

    @staticmethod
    def _set(m, name, j, on):
        if name == "tyre":
            m["contact"][j] = on
        elif name == "stop":
            m["stop"][j] = on
        else:
            m["damper"][j][{"v": 0, "knee+": 1, "knee-": 2}[name]] = on

    @staticmethod
    def _get(m, name, j):
        if name == "tyre":
            return m["contact"][j]
        if name == "stop":
            return m["stop"][j]
        return m["damper"][j][{"v": 0, "knee+": 1, "knee-": 2}[name]]

    @staticmethod
    def _freeze(m):
        return {"contact": tuple(m["contact"]), "stop": tuple(m["stop"]),
                "damper": tuple(tuple(x) for x in m["damper"])}

    @property
    def modes0(self):
        """The modes at rest: tyres on the road, stops free, dampers low-speed."""
        return {"contact": (True, True), "stop": (False, False),
                "damper": ((True, False, False), (True, False, False))}

    def rhs(self, t, X, tref, p, modes=None):
        f = self.forces(X, t, tref, p, modes)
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
        # each end on its own axle: the sprung mass it carries on its ride rate
        ff = np.sqrt(2 * Kf / (v["mass"] * v["Lr"] / self.L)) / (2 * np.pi)
        fr = np.sqrt(2 * Kr / (v["mass"] * v["Lf"] / self.L)) / (2 * np.pi)
        out = {"static_defl_f": self.Wf / (2 * p[0]), "static_defl_r": self.Wr / (2 * p[1]),
               "sag_f": sag_f, "sag_r": sag_r, "sag_pitch": (sag_f - sag_r) / self.L,
               "f_bounce": float(f[bounce]), "f_pitch": float(f[1 - bounce]),
               "f_ride_f": ff, "f_ride_r": fr, "olley_ratio": ff / fr}
        return {**out, **self.damping_ratios(p)}

    def damping_ratios(self, p) -> dict[str, float]:
        """The damping ratio of each mode of the car at rest, from its mass, damping and
        stiffness matrices written here (each damper at its mean coefficient, the tyre
        linear) and numpy's eigenvalues; a mode named by the DOF with most of its kinetic
        energy."""
        v, (Kf, Kr, Cf, Cr) = self.v, p[:4]
        Lf, Lr = v["Lf"], v["Lr"]
        if self.kind == "rigid":  # q = (z, theta); the body over each axle: z -+ L theta
            Tb = np.array([[1.0, -Lf], [1.0, Lr]])
            Kq = Tb.T @ np.diag([2 * Kf, 2 * Kr]) @ Tb
            Cq = Tb.T @ np.diag([2 * Cf, 2 * Cr]) @ Tb
            M = np.diag([v["mass"], v["Iyy"]])
            names = ["zeta_bounce", "zeta_pitch"]
        else:  # q = (z, theta, z_uf, z_ur); spring i between body point i and wheel i
            D = np.array([[-1.0, Lf, 1, 0], [-1.0, -Lr, 0, 1]])  # wheel minus body point
            kt, ct = 2 * v["kt"], 2 * v.get("ct", 0.0)
            Kq = D.T @ np.diag([2 * Kf, 2 * Kr]) @ D + np.diag([0, 0, kt, kt])
            Cq = D.T @ np.diag([2 * Cf, 2 * Cr]) @ D + np.diag([0, 0, ct, ct])
            M = np.diag([v["mass"], v["Iyy"], 2 * v["muf"], 2 * v["mur"]])
            names = ["zeta_bounce", "zeta_pitch", "zeta_hop_f", "zeta_hop_r"]
        n = len(M)
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(M, Kq), -np.linalg.solve(M, Cq)]])
        lam, vec = np.linalg.eig(A)
        out = {}
        for i in np.flatnonzero(lam.imag > 0):
            e = np.diag(M) * np.abs(vec[:n, i]) ** 2
            out.setdefault(names[int(np.argmax(e))], float(-lam[i].real / abs(lam[i])))
        return out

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
        modes, t_air = self.modes0, 0.0
        self.switch_times: dict[str, list[float]] = {}
        for a, b in itertools.pairwise(edges):
            tref, t = (a + b) / 2, a
            modes = self.modes_at(t, X, tref, p, modes)  # a kink: each part's mode anew
            while t < b:
                evs, names = [], []
                for name, j, sig in self.switches():
                    on = self._get(modes, name, j)

                    # leaving the mode: sigma crosses -EPS downwards (mode sigma > 0) or
                    # +EPS upwards; the offset keeps a sigma resting on 0 (a damper at
                    # rest, a switch just taken) from firing at once
                    def ev(tt, XX, tr_, p_, modes_, sig=sig, off=EPS if on else -EPS):
                        return sig(self.forces(XX, tt, tr_, p_, modes_)) + off
                    ev.terminal, ev.direction = True, (-1 if on else 1)
                    evs.append(ev)
                    names.append((name, j))
                sol = solve_ivp(self.rhs, (t, b), X, method="DOP853", rtol=1e-12,
                                atol=1e-14, dense_output=True, args=(tref, p, modes),
                                events=evs or None)
                end = sol.t[-1]
                ts = np.linspace(t, end, max(3, int((end - t) * samples_per_s)))
                f = self.forces(sol.sol(ts), ts, tref, p, modes)
                d_max = max(d_max, np.abs(f["df"]).max(), np.abs(f["dr"]).max())
                peak_zdd = max(peak_zdd, np.abs(f["zdd"]).max())
                peak_thdd = max(peak_thdd, np.abs(f["thdd"]).max())
                # a segment ends on its event to rounding: a unilateral load is >= 0
                lo = min((self.Tsf + f["Tf"]).min(), (self.Tsr + f["Tr"]).min())
                min_load = min(min_load, max(lo, 0.0) if self.unilateral else lo)
                if self.unilateral:
                    t_air += (end - t) * ((not modes["contact"][0]) + (not modes["contact"][1]))
                if ns:
                    seats, _, _ = self.comfort(sol.sol(ts), f)
                    peak_a = np.maximum(peak_a, [np.abs(a).max() for a, _ in seats])
                    peak_aw = np.maximum(peak_aw, [np.abs(aw).max() for _, aw in seats])
                X = sol.y[:, -1]
                hit = [i for i, te in enumerate(sol.t_events or []) if len(te)]
                if sol.status == 1 and hit:
                    name, j = names[hit[0]]
                    self.switch_times.setdefault(f"{name}_{'fr'[j]}", []).append(end)
                    m = {k: [list(x) if isinstance(x, tuple) else x for x in v]
                         for k, v in modes.items()}
                    self._set(m, name, j, not self._get(modes, name, j))
                    modes = self._freeze(m)
                    t = end
                    if b - t < 1e-13:
                        break
                    continue
                break
        rms = {n: float(np.sqrt(X[nx + i] / self.T))
               for i, n in enumerate(("a_rms", "l_rms", "rms_thetadd", "rms_defl"))}
        out = {**rms, "d_max": d_max, "peak_zdd": peak_zdd, "peak_thetadd": peak_thdd,
               "min_tyre_load": min_load, **self.design_metrics(p)}
        if self.unilateral:
            out["t_air"] = float(t_air)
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
