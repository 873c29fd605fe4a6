"""The modes of the half-car linearised about rest: frequency, damping ratio and shape of
body bounce, body pitch and (tyre model) each axle's wheel hop, and their damping ratios
as smooth functions of the design for the NLP (docs/model.md, "Modes").

A mode is a pair of eigenvalues of ``A = d xdot / d x`` (the mechanical block; the
comfort filters are driven by the body and leave its modes alone), i.e. the quadratic
factor ``s^2 + 2 zeta w_n s + w_n^2`` of the characteristic polynomial that they are the
roots of: ``f = w_n / (2 pi) = |lambda| / (2 pi)`` and ``zeta = -Re(lambda) / |lambda|``
for a complex pair; ``w_n^2 = lambda_1 lambda_2`` and ``2 zeta w_n = -(lambda_1 +
lambda_2)`` for an overdamped one (two real roots, ``zeta > 1``). It is named by the
degree of freedom that holds most of its kinetic energy.

For the NLP the factor is the solution of ``A V = V S`` for the mode's invariant subspace
``V`` (n x 2, normalised so that its rows of the dominant degree of freedom's position and
velocity are ``[1, 0]`` and ``[0, 1]``) and ``S`` (2 x 2, ``det S = w_n^2``, ``tr S = -2
zeta w_n``): smooth in the design through critical damping, solved by Newton from the
vehicle's own mode (CasADi's rootfinder, exact derivatives by the implicit function
theorem).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from halfcar_opt.model.vehicle import NU, HalfCarModel

#: The modes by name, with the position state that dominates each.
MODE_DOF: dict[str, str] = {"bounce": "z", "pitch": "theta", "wheel_hop_front": "z_uf",
                            "wheel_hop_rear": "z_ur"}
#: The damping-ratio metric of each mode (docs/model.md).
ZETA_METRICS: dict[str, str] = {"zeta_bounce": "bounce", "zeta_pitch": "pitch",
                                "zeta_hop_f": "wheel_hop_front",
                                "zeta_hop_r": "wheel_hop_rear"}


#: Steps of the continuation from the vehicle's own modes to a design's.
CONTINUATION = 8


def _mode_names(model: HalfCarModel) -> list[str]:
    return [n for n in MODE_DOF if MODE_DOF[n] in model.state_names[:model.n_mech]]


def _pairs(model: HalfCarModel, A: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each named mode's two eigenvalues and their eigenvectors (the pair with the most
    kinetic energy in the mode's degree of freedom; a complex pair, else two real
    roots)."""
    v, nm = model.vehicle, model.n_mech
    lam, vec = np.linalg.eig(A[:nm, :nm])
    inertia = np.array([v.mass, v.Iyy] + ([2 * v.muf, 2 * v.mur] if model.kind == "tyre"
                                          else []))
    names = _mode_names(model)
    energy = inertia[:, None] * np.abs(vec[0::2]) ** 2  # positions: z, theta, z_uf, z_ur
    share = energy / energy.sum(0)
    owner = np.argmax(share, axis=0)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for j, name in enumerate(names):
        cplx = [i for i in np.flatnonzero(owner == j) if lam[i].imag > 0]
        if cplx:
            i = cplx[np.argmax(energy[j, cplx])]
            out[name] = (np.array([lam[i], np.conj(lam[i])]), vec[:, [i, i]])
    # an overdamped mode: the two real roots with the largest share in its DOF of those
    # that no other overdamped mode has taken
    real = [i for i in range(nm) if lam[i].imag == 0]
    for j, name in enumerate(names):
        if name not in out and len(real) >= 2:
            i2 = sorted(real, key=lambda i: -share[j, i])[:2]
            real = [i for i in real if i not in i2]
            out[name] = (lam[i2], vec[:, i2])
    return {n: out[n] for n in names if n in out}


def modal_analysis(model: HalfCarModel, p: np.ndarray) -> dict[str, dict]:
    """The modes of design ``p``: ``{name: {f_Hz, zeta, f_damped_Hz, shape, node_x}}``.

    ``f_Hz`` is the natural frequency ``w_n / (2 pi)``, ``zeta`` the damping ratio (> 1:
    overdamped), ``f_damped_Hz`` the damped one ``w_n sqrt(1 - zeta^2) / (2 pi)`` (0 when
    overdamped). ``shape`` is each position's amplitude relative to the dominant one's
    (``z`` m, ``theta`` rad, ``z_uf``, ``z_ur`` m, real parts with the dominant one
    real: the phase of a lightly damped mode is nearly 0 or 180 degrees) and
    ``shape_phase_deg`` their phases. ``node_x`` (body modes) is where on the body the
    shape does not move, m ahead of the CG (negative: behind; a point at ``x`` moves by
    ``z - x theta``, so ``node_x = z / theta`` of the real parts): the pitch centre of
    the pitch mode, far outside the wheelbase for a nearly pure bounce.
    """
    A = model.state_matrix(p)
    pos = list(model.state_names[:model.n_mech:2])  # z, theta, (z_uf, z_ur)
    out: dict[str, dict] = {}
    for name, (lam, vec) in _pairs(model, A).items():
        wn2, two_zw = float(np.real(lam[0] * lam[1])), float(-np.real(lam[0] + lam[1]))
        wn = np.sqrt(max(wn2, 0.0))
        x = vec[0::2, 0] / vec[0::2, 0][pos.index(MODE_DOF[name])]
        entry = {"f_Hz": float(wn / (2 * np.pi)), "zeta": float(two_zw / (2 * wn)),
                 "f_damped_Hz": float(abs(lam[0].imag) / (2 * np.pi)),
                 "shape": {k: float(np.real(c)) for k, c in zip(pos, x, strict=True)},
                 "shape_phase_deg": {k: float(np.degrees(np.angle(c)))
                                     for k, c in zip(pos, x, strict=True)}}
        if name in ("bounce", "pitch"):  # where the shape's body line crosses rest
            z, th = entry["shape"]["z"], entry["shape"]["theta"]
            entry["node_x"] = z / th if th != 0 else float("inf")
        out[name] = entry
    return out


def zeta_function(model: HalfCarModel) -> ca.Function:
    """``(p) -> [zeta of each mode of ZETA_METRICS that the model has]``, smooth in the
    design and the numbers (the model's parameter vector, as ``model.ode``'s ``p``).

    Each mode is followed from the vehicle's own (the seed, named by the eigen-analysis)
    along the straight line to ``p`` in :data:`CONTINUATION` steps, Newton on ``A V = V
    S`` at each from the last: where two modes come close (bounce and pitch of a car
    near flat ride) a single Newton from the seed may land on the other one, the
    continuation keeps to the branch. The derivative is the implicit function's at
    ``p`` (the guesses carry none), exact. Cached on the model."""
    key = ("zeta_function",)
    if key in model.cache:
        return model.cache[key]
    nm, names = model.n_mech, list(model.state_names)
    x, P = ca.SX.sym("x", model.nx), ca.SX.sym("p", model.n_par)
    A = ca.jacobian(model.ode(x, P, ca.DM.zeros(NU)), x)
    A = ca.substitute(A, x, ca.DM.zeros(model.nx))[:nm, :nm]
    p0 = np.array([float(getattr(model.vehicle, k)) for k in ("Kf", "Kr", "Cf", "Cr")])
    seeds = _pairs(model, model.state_matrix(p0))
    zetas = []
    for mode in (ZETA_METRICS[k] for k in zeta_names(model)):
        ip = names.index(MODE_DOF[mode])
        iv = ip + 1  # each position state is followed by its velocity
        free = [i for i in range(nm) if i not in (ip, iv)]
        u = ca.SX.sym("u", 2 * len(free) + 4)
        V = ca.SX.zeros(nm, 2)
        V[ip, 0], V[iv, 1] = 1.0, 1.0
        for j, i in enumerate(free):
            V[i, 0], V[i, 1] = u[2 * j], u[2 * j + 1]
        S = ca.reshape(u[-4:], 2, 2)
        res = ca.vec(ca.mtimes(A, V) - ca.mtimes(V, S))
        rf = ca.rootfinder(f"mode_{mode}", "newton", {"x": u, "p": P, "g": res},
                           {"error_on_fail": False, "abstol": 1e-13, "max_iter": 50})
        lam, vec = seeds[mode]
        basis = np.column_stack([vec[:, 0].real, vec[:, 0].imag]) if lam[0].imag != 0 \
            else np.column_stack([vec[:, 0].real, vec[:, 1].real])
        Ain = np.array(model.state_matrix(p0))[:nm, :nm]
        V0 = basis @ np.linalg.inv(basis[[ip, iv]])
        S0 = np.linalg.lstsq(V0, Ain @ V0, rcond=None)[0]
        u0 = np.concatenate([V0[free].ravel(), S0.ravel(order="F")])
        P0 = model.params(p0)
        sol = ca.DM(u0)
        for k in range(1, CONTINUATION + 1):
            sol = rf(sol, P0 + k / CONTINUATION * (P - P0))
        S = ca.reshape(sol[-4:], 2, 2)
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        zetas.append(-(S[0, 0] + S[1, 1]) / (2 * ca.sqrt(det)))
    fn = ca.Function("zeta", [P], [ca.vertcat(*zetas)], ["p"], ["zeta"])
    model.cache[key] = fn
    return fn


def zeta_names(model: HalfCarModel) -> tuple[str, ...]:
    """The damping-ratio metrics the model has (the rigid model: the body's only)."""
    have = _mode_names(model)
    return tuple(k for k, m in ZETA_METRICS.items() if m in have)

