"""Half-car dynamics as CasADi SX functions (docs/model.md "rigid" and "tyre" models).

Conventions: ``z`` up, ``theta`` nose down, everything measured from static
equilibrium; body points above the axles ``z_bf = z - Lf theta``, ``z_br = z + Lr theta``.
Each axle has two identical corners, so a per-corner rate ``K`` acts as ``2K`` per axle.

Both models take the same three inputs:

``x``
    state (:data:`RIGID_STATES` or :data:`TYRE_STATES`),
``p``
    the parameters: the per-corner design ``[Kf, Kr, Cf, Cr]`` (N/m, N s/m) followed by
    the vehicle's numbers :data:`VEHICLE_PARAMS` (mass, pitch inertia, CG position,
    unsprung masses, tyre), all symbolic: the optimiser differentiates through the design,
    a payload changes only the numbers (no rebuild), and the sensitivities of an optimum
    differentiate through the numbers,
``u``
    exogenous input ``[h_f, hd_f, h_r, hd_r, M]`` (:data:`INPUT_NAMES`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from halfcar_opt.config.config import VehicleConfig
from halfcar_opt.model.iso2631 import WE, WK
from halfcar_opt.model.params import (
    NUMBER_NAMES,
    NV,
    VEHICLE_PARAMS,
    design_params,
    vehicle_numbers,
)
from halfcar_opt.model.parts import (
    WIDTH_SCALES,
    Parts,
    Structure,
    airborne,
    damper_force,
    smax,
    stop_force,
)
from halfcar_opt.names import N_DESIGN

G = 9.81  # m/s^2, docs/model.md

RIGID_STATES: tuple[tuple[str, str], ...] = (
    ("z", "m"), ("zd", "m/s"), ("theta", "rad"), ("thetad", "rad/s"))
TYRE_STATES: tuple[tuple[str, str], ...] = (
    *RIGID_STATES, ("z_uf", "m"), ("zd_uf", "m/s"), ("z_ur", "m"), ("zd_ur", "m/s"))
INPUT_NAMES: tuple[tuple[str, str], ...] = (
    ("h_f", "m"), ("hd_f", "m/s"), ("h_r", "m"), ("hd_r", "m/s"), ("M", "N m"))
#: Outputs of :attr:`HalfCarModel.outputs`, in order. ``T_*`` are dynamic tyre loads of
#: an axle (road on wheel, up); ``d_*`` suspension deflections (wheel minus body point).
OUTPUT_NAMES: tuple[tuple[str, str], ...] = (
    ("zdd", "m/s^2"), ("thetadd", "rad/s^2"), ("F_f", "N"), ("F_r", "N"),
    ("T_f", "N"), ("T_r", "N"), ("d_f", "m"), ("d_r", "m"))
NU = len(INPUT_NAMES)
NY = len(OUTPUT_NAMES)


@dataclass(frozen=True)
class HalfCarModel:
    """A half-car model: dynamics and outputs as CasADi functions plus its static data.

    Attributes
    ----------
    kind : str
        ``"rigid"`` or ``"tyre"``.
    vehicle : VehicleConfig
        The data it was built from.
    state_names, state_units : tuple of str
        Labels of ``x``.
    input_names, input_units : tuple of str
        Labels of ``u`` (road under each axle, pitch moment).
    output_names, output_units : tuple of str
        Labels of ``y``.
    ode : casadi.Function
        ``(x, p, u) -> xdot``; ``p`` is the design and the vehicle's numbers
        (:meth:`params`).
    outputs : casadi.Function
        ``(x, p, u) -> y`` with ``y`` as :data:`OUTPUT_NAMES`.
    static_load : casadi.Function
        ``(p) -> [T0_f, T0_r]``: static tyre load of each axle (N), as
        :attr:`static_tyre_load` but of the numbers in ``p``.
    static_tyre_load : tuple of float
        Static load of the front and rear axle on the road (N): the sprung weight, plus
        the unsprung weight in the tyre model. Handling metrics are relative to it.
    sprung_weight : tuple of float
        ``W_f = m g Lr / L``, ``W_r = m g Lf / L`` (N).
    unladen_weight : tuple of float
        The sprung axle weights of the vehicle the model was built for (without payload):
        the static sag under a payload is measured from them.
    """

    kind: str
    vehicle: VehicleConfig
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    ode: ca.Function
    outputs: ca.Function
    static_load: ca.Function
    static_tyre_load: tuple[float, float]
    sprung_weight: tuple[float, float]
    unladen_weight: tuple[float, float]
    #: The seats ``(name, x)`` whose ISO 2631-1 weighted accelerations the model carries
    #: as filter states (``x`` ahead of the unladen CG, m); empty: no comfort filters.
    seats: tuple[tuple[str, float], ...] = ()
    #: The seats with a Wk filter (the others have their unweighted acceleration only),
    #: and whether the We filter of the pitch acceleration is there.
    filtered: tuple[str, ...] = ()
    pitch_filter: bool = False
    #: The vehicle the model was built for (the seats' positions are measured from its
    #: CG), kept by :meth:`with_vehicle`.
    base_vehicle: VehicleConfig | None = None
    #: The parts it carries symbolically (the union over a study's scenarios) and this
    #: scenario's numbers of them, at the smoothing width ``delta`` (0: the exact laws).
    structure: Structure = Structure()
    parts: Parts = Parts()
    delta: float = 0.0
    #: The names of :attr:`switches`' rows (``tyre_f``, ``v_f``, ``knee+_f``, ...).
    switch_names: tuple[str, ...] = ()
    #: ``(x, p, u) -> sigma``: the parts' switching functions, each changing sign where
    #: a part switches (all affine in ``x`` and ``u``).
    switches: ca.Function | None = None
    #: Functions built from this model (the NLP's interval functions), shared by every
    #: copy of it :meth:`with_vehicle` makes.
    cache: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    @property
    def nx(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def n_mech(self) -> int:
        """Number of mechanical states (the comfort filters' states follow them)."""
        return len(RIGID_STATES) if self.kind == "rigid" else len(TYRE_STATES)

    @property
    def n_par(self) -> int:
        """Length of the parameter vector ``p``: the design, then the vehicle's numbers."""
        return N_DESIGN + NV

    @property
    def numbers(self) -> np.ndarray:
        """The numbers :data:`NUMBER_NAMES`: the vehicle's (SI; absent wheel data as 0)
        and its parts' at the model's width."""
        return self.numbers_of(self.vehicle)

    def numbers_of(self, v: VehicleConfig) -> np.ndarray:
        """:data:`NUMBER_NAMES` of vehicle ``v`` with this model's parts and width."""
        return np.concatenate([vehicle_numbers(v), self.parts.numbers(self.delta)])

    def active_switches(self) -> list[int]:
        """Rows of :attr:`switches` of the parts this scenario's car has (a row of a part
        that another load case has, here at its neutral numbers, never switches)."""
        pa, out = self.parts, []
        for i, name in enumerate(self.switch_names):
            kind, a = name.rsplit("_", 1)
            j = 0 if a == "f" else 1
            if (kind == "tyre" and pa.unilateral) \
                    or (kind == "v" and (pa.rho[j] != 1.0 or pa.free_ratios)) \
                    or (kind.startswith("knee") and pa.knee[j] is not None
                        and pa.blowoff[j] != 1.0) \
                    or (kind == "stop" and pa.stops[j] is not None):
                out.append(i)
        return out

    def with_width(self, delta: float) -> HalfCarModel:
        """The same model (no rebuild) with the parts smoothed at width ``delta``."""
        return dataclasses.replace(self, delta=float(delta))

    def params(self, design: np.ndarray) -> np.ndarray:
        """The parameter vector of a design ``[Kf, Kr, Cf, Cr]`` (or with ``Rf, Rr``) on
        this vehicle."""
        return design_params(np.asarray(design, dtype=float).ravel(), self.numbers)

    def with_vehicle(self, v: VehicleConfig, parts: Parts | None = None) -> HalfCarModel:
        """The same model (the same CasADi functions, no rebuild) for other vehicle
        numbers, say the vehicle with a payload, and (optionally) other parts' numbers
        within the model's :attr:`structure`."""
        parts = self.parts if parts is None else parts
        if (parts.structure | self.structure) != self.structure:
            raise ValueError("the parts need a model built with them")
        return dataclasses.replace(self, vehicle=v, static_tyre_load=static_tyre_load(v,
                                   self.kind), sprung_weight=sprung_axle_weights(v),
                                   parts=parts)

    def state_matrix(self, p: np.ndarray) -> np.ndarray:
        """``A = d xdot / d x`` of design ``p`` at rest: the linear model's, with each
        damper's mean coefficient (every part is linear about the static equilibrium,
        where no wheel flies and no stop is touched)."""
        x = ca.SX.sym("x", self.nx)
        A = ca.Function("A", [x], [ca.jacobian(self.ode(x, self.params(p), np.zeros(NU)), x)])
        return np.array(A(np.zeros(self.nx)))


def static_tyre_load(v: VehicleConfig, kind: str) -> tuple[float, float]:
    """Static tyre load of each axle (N): the sprung weight, plus the unsprung weight in
    the tyre model."""
    W_f, W_r = sprung_axle_weights(v)
    if kind == "tyre":
        return W_f + 2 * v.muf * G, W_r + 2 * v.mur * G
    return W_f, W_r


def sprung_axle_weights(v: VehicleConfig) -> tuple[float, float]:
    """Static sprung weight per axle ``(W_f, W_r)`` in N (moment balance about the CG)."""
    L = v.Lf + v.Lr
    return v.mass * G * v.Lr / L, v.mass * G * v.Lf / L


def comfort_names(seats: tuple[tuple[str, float], ...], filtered: tuple[str, ...],
                  pitch: bool
                  ) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
    """The filter states and the outputs the comfort filters add for ``seats``.

    Per seat ``s``: the output ``a_z@s`` (vertical acceleration of the body at the seat);
    if ``s`` is ``filtered``, the states ``wk<i>@s`` of its Wk filter (modal coordinates,
    :class:`~halfcar_opt.model.iso2631.Modal`) and the output
    ``a_wz@s`` (its Wk-weighted value). With ``pitch``: the states ``we<i>`` of the We
    filter and the output ``a_wtheta`` (the We-weighted pitch acceleration, the same at
    every seat of a rigid body).
    """
    states = tuple((f"wk{i}@{n}", "m/s^2") for n, _ in seats if n in filtered
                   for i in range(WK.n_states))
    states += tuple((f"we{i}", "rad/s^2") for i in range(WE.n_states)) if pitch else ()
    outs = tuple(o for n, _ in seats for o in ((f"a_z@{n}", "m/s^2"),
                                               *(((f"a_wz@{n}", "m/s^2"),)
                                                 if n in filtered else ())))
    return states, (*outs, *((("a_wtheta", "rad/s^2"),) if pitch else ()))


def build_model(v: VehicleConfig, kind: str, seats: tuple[tuple[str, float], ...] = (),
                filtered: tuple[str, ...] | None = None, pitch_filter: bool | None = None,
                parts: Parts | None = None, structure: Structure | None = None
                ) -> HalfCarModel:
    """Build the symbolic half-car model.

    Parameters
    ----------
    v : VehicleConfig
        Body, geometry and (for ``kind="tyre"``) unsprung masses and tyre data.
    kind : {"rigid", "tyre"}
        ``rigid``: massless wheels, road enters at the spring base (2 DOF).
        ``tyre``: unsprung masses on tyre springs (4 DOF).
    seats : tuple of (str, float)
        Seats ``(name, x)``, ``x`` (m) ahead of the CG of ``v``: each adds the states of
        an ISO 2631-1 Wk filter of its vertical acceleration ``zdd - x_s thetadd``
        (docs/model.md: the seat moves as ``z - x_s theta``), and the model one We filter
        of the pitch acceleration (:func:`comfort_names`). A payload moves the CG, and
        the seat's lever ``x_s = x + Lf - Lf0`` follows it (``Lf0`` the CG position of
        ``v``, ``Lf`` the symbolic one of the vehicle simulated).
    filtered : tuple of str, optional
        The seats that get a Wk filter (default: all). An NLP carries only the filters
        its metrics read (:func:`halfcar_opt.model.metrics.needed_filters`): each costs 8
        states at every node.
    pitch_filter : bool, optional
        Whether the We filter is built (default: when there are seats).
    parts : Parts, optional
        The car's non-linear parts (default none: the linear model).
    structure : Structure, optional
        The parts built symbolically (default those of ``parts``; a study builds the
        union of its load cases' parts once).

    Returns
    -------
    HalfCarModel
    """
    states = {"rigid": RIGID_STATES, "tyre": TYRE_STATES}[kind]
    parts = Parts() if parts is None else parts
    st = parts.structure if structure is None else structure | parts.structure
    seats = tuple(seats)
    filtered = tuple(n for n, _ in seats) if filtered is None else tuple(filtered)
    pitch_filter = bool(seats) if pitch_filter is None else pitch_filter
    extra_states, extra_outputs = comfort_names(seats, filtered, pitch_filter)
    states = (*states, *extra_states)
    x = ca.SX.sym("x", len(states))
    p = ca.SX.sym("p", N_DESIGN + NV)
    u = ca.SX.sym("u", NU)
    Kf, Kr, Cf, Cr = ca.vertsplit(p[:N_DESIGN])
    nums = dict(zip(NUMBER_NAMES, ca.vertsplit(p[N_DESIGN:]), strict=True))
    mass, Iyy, Lf, Lr, muf, mur, kt, ct = (nums[k] for k in VEHICLE_PARAMS)
    h_f, hd_f, h_r, hd_r, M = ca.vertsplit(u)
    z, zd, th, thd = x[0], x[1], x[2], x[3]
    z_bf, z_br = z - Lf * th, z + Lr * th
    zd_bf, zd_br = zd - Lf * thd, zd + Lr * thd
    W_f, W_r = mass * G * Lr / (Lf + Lr), mass * G * Lf / (Lf + Lr)

    if kind == "rigid":
        # massless wheel on the road: the spring base moves with the road
        w_f, wd_f, w_r, wd_r = h_f, hd_f, h_r, hd_r
    else:
        w_f, wd_f, w_r, wd_r = x[4], x[5], x[6], x[7]
    d_f, d_r, v_f, v_r = w_f - z_bf, w_r - z_br, wd_f - zd_bf, wd_r - zd_br
    w_v, w_d = (nums["delta"] * WIDTH_SCALES[k][0] for k in ("damper", "stop"))
    switch: list[tuple[str, ca.SX]] = []
    F = []
    for a, K, C, d, vel in (("f", Kf, Cf, d_f, v_f), ("r", Kr, Cr, d_r, v_r)):
        force = 2 * K * d + damper_force(C, vel, nums[f"rho_{a}"], nums[f"knee_{a}"],
                                         nums[f"blow_{a}"], w_v, st)
        if st.stops:
            force += stop_force(d, nums[f"gap_{a}"], nums[f"k1_{a}"], nums[f"k3_{a}"], w_d)
            switch.append((f"stop_{a}", d - nums[f"gap_{a}"]))
        if st.asymmetric:
            switch.append((f"v_{a}", vel))
        if st.knee:
            switch += [(f"knee+_{a}", vel - nums[f"knee_{a}"]),
                       (f"knee-_{a}", -vel - nums[f"knee_{a}"])]
        F.append(force)
    F_f, F_r = F
    zdd = (F_f + F_r) / mass
    thdd = (-Lf * F_f + Lr * F_r + M) / Iyy
    xdot = [zd, zdd, thd, thdd]

    if kind == "rigid":
        T_f, T_r = F_f, F_r  # a massless wheel passes the suspension force to the road
        static = (W_f, W_r)
    else:
        static = (W_f + 2 * muf * G, W_r + 2 * mur * G)
        T_f = 2 * kt * (h_f - w_f) + 2 * ct * (hd_f - wd_f)
        T_r = 2 * kt * (h_r - w_r) + 2 * ct * (hd_r - wd_r)
        air = []
        if st.unilateral:  # the tyre only pushes: N = max(0, W_t + T_linear)
            T, u_on = [], nums["unil"]
            for a, Wt, Tl in (("f", static[0], T_f), ("r", static[1], T_r)):
                arg, w_N = Wt + Tl, nums["delta"] * WIDTH_SCALES["tyre"][0] * Wt
                T.append(u_on * (smax(arg, w_N) - Wt) + (1 - u_on) * Tl)
                air.append(u_on * airborne(arg, w_N))
                switch.insert(0, (f"tyre_{a}", arg))
            T_f, T_r = T
        xdot += [wd_f, (T_f - F_f) / (2 * muf), wd_r, (T_r - F_r) / (2 * mur)]

    y = [zdd, thdd, F_f, F_r, T_f, T_r, d_f, d_r]
    extra_outputs = (*((("air_f", "-"), ("air_r", "-")) if kind == "tyre" and st.unilateral
                       else ()), *extra_outputs)
    if kind == "tyre" and st.unilateral:
        y += air
    if seats:
        xdot_f, y_f = _comfort(x[len(xdot):], zdd, thdd, Lf - v.Lf, seats, filtered,
                               pitch_filter)
        xdot += xdot_f
        y += y_f
    y = ca.vertcat(*y)
    ode = ca.Function("halfcar_ode", [x, p, u], [ca.vertcat(*xdot)], ["x", "p", "u"], ["xdot"])
    outputs = ca.Function("halfcar_outputs", [x, p, u], [y], ["x", "p", "u"], ["y"])
    loads = ca.Function("static_load", [p], [ca.vertcat(*static)], ["p"], ["W"])
    switches = ca.Function("switches", [x, p, u], [ca.vertcat(*(e for _, e in switch))
                                                   if switch else ca.SX(0, 1)],
                           ["x", "p", "u"], ["sigma"])
    return HalfCarModel(
        kind=kind, vehicle=v,
        state_names=tuple(n for n, _ in states), state_units=tuple(s for _, s in states),
        input_names=tuple(n for n, _ in INPUT_NAMES), input_units=tuple(u for _, u in INPUT_NAMES),
        output_names=tuple(n for n, _ in (*OUTPUT_NAMES, *extra_outputs)),
        output_units=tuple(u for _, u in (*OUTPUT_NAMES, *extra_outputs)),
        ode=ode, outputs=outputs, static_load=loads,
        static_tyre_load=static_tyre_load(v, kind), sprung_weight=sprung_axle_weights(v),
        unladen_weight=sprung_axle_weights(v), seats=seats, filtered=filtered,
        pitch_filter=pitch_filter, base_vehicle=v, structure=st, parts=parts,
        switch_names=tuple(n for n, _ in switch), switches=switches)


def _comfort(w: ca.SX, zdd: ca.SX, thdd: ca.SX, shift: ca.SX,
             seats: tuple[tuple[str, float], ...], filtered: tuple[str, ...],
             pitch: bool) -> tuple[list, list]:
    """The comfort filters' state derivatives and outputs (:func:`comfort_names` order).

    ``w`` the filter states, ``shift = Lf - Lf0`` how far the CG has moved back from where
    the seats were measured. The filters are linear with constant matrices, in their
    modal coordinates (:meth:`~halfcar_opt.model.iso2631.Weighting.modal`: the
    realisation whose step :mod:`~halfcar_opt.numerics.filters` takes exactly).
    """
    xdot, outs = [], []
    mk = WK.modal()
    Ak, Bk, Ck = ca.DM(mk.A), ca.DM(mk.B), ca.DM(mk.C)
    nk, at = WK.n_states, 0
    for name, x_seat in seats:
        a = zdd - (x_seat + shift) * thdd  # the seat moves as z - x_s theta
        outs.append(a)
        if name in filtered:
            wi = w[at:at + nk]
            at += nk
            xdot += ca.vertsplit(ca.mtimes(Ak, wi) + Bk * a)
            outs.append(ca.dot(Ck, wi))
    if pitch:
        me = WE.modal()
        Ae, Be, Ce = ca.DM(me.A), ca.DM(me.B), ca.DM(me.C)
        we = w[at:at + WE.n_states]
        xdot += ca.vertsplit(ca.mtimes(Ae, we) + Be * thdd)
        outs.append(ca.dot(Ce, we))
    return xdot, outs


def lean_model(model: HalfCarModel, filtered: tuple[str, ...], pitch: bool
               ) -> HalfCarModel:
    """``model`` with only the comfort filters ``filtered`` (and We if ``pitch``), for
    the vehicle it is now on; built once per model family (the shared cache) and
    ``model`` itself when it has no others."""
    if set(filtered) == set(model.filtered) and pitch == model.pitch_filter:
        return model
    key = ("lean", tuple(filtered), pitch)
    if key not in model.cache:
        model.cache[key] = build_model(model.base_vehicle, model.kind, model.seats,
                                       filtered, pitch, structure=model.structure)
    return model.cache[key].with_vehicle(model.vehicle, model.parts).with_width(model.delta)
