"""Sensitivity of an optimum to the vehicle's and the scenarios' numbers, and to its limits.

At a regular optimum (strict complementarity, independent active constraints) the
solution ``z*(theta)`` of the NLP is a smooth function of its data ``theta``, and its
derivative solves the KKT system at the solution::

    [ H    A^T ] [ dz/dtheta   ]     [ d(grad_z L)/dtheta ]
    [ A    0   ] [ dlam/dtheta ] = - [ d(g_A)/dtheta      ]

with ``H`` the Hessian of the Lagrangian ``L = f + lam^T g``, ``A`` the Jacobian of the
active constraints (equalities, limits that hold with equality, active bounds fix their
variables). The optimal objective moves by ``dJ/dtheta = dL/dtheta`` (envelope theorem).
A limit ``b`` of an active row moves the solution by the same system with a unit right
side in that row, and ``J`` by ``-lam``.

The NLP depends on a number through its data: each block's vehicle numbers ``v``, stage
inputs ``U`` and steps ``H``. Their derivatives with respect to a config number are
central differences of the (smooth, cheap) data maps at a fixed grid topology: the nodes
on kinks move with the kinks (:func:`~halfcar_opt.numerics.integrate.moved_grid`), so a speed
change is a smooth change of the steps, not a regrid. The NLP's gradient, rows and
Lagrangian along each such direction are central differences too (relative step 1e-6:
their error is ~1e-9, far below what the tests ask); ``H`` and ``A`` are the solver's
exact ones. The objective's normalisers (the vehicle's own metrics) are held fixed:
``J`` keeps its meaning while a number moves.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from halfcar_opt.config.config import Config, scenario_configs
from halfcar_opt.model.road import road_input
from halfcar_opt.names import DESIGN_UNITS, metric_info
from halfcar_opt.nlp.derivatives import interval_parts
from halfcar_opt.nlp.kkt import kkt_matrix, solve_kkt
from halfcar_opt.nlp.problem import DesignProblem, Solution
from halfcar_opt.numerics.calls import evaluate_map
from halfcar_opt.numerics.checks import with_fade
from halfcar_opt.numerics.integrate import moved_grid

#: A limit row is taken as active where its multiplier exceeds this (the NLP is scaled to
#: O(1)) and its slack; an interior point method leaves ``lam * slack ~ mu`` on every row,
#: so the ratio, not the multiplier alone, tells an active row from a near one.
ACTIVE_LAM = 1e-7
#: Relative step of the central differences of the data maps.
DATA_STEP = 1e-6


@dataclass(frozen=True)
class Parameter:
    """A number of the config that the optimum depends on.

    Attributes
    ----------
    name : str
        Key path (``vehicle.mass``, ``scenarios.laden_25.road.speed``, ``payloads.full``).
    unit : str
        Its unit.
    value : float
        Its value in the config.
    per : float
        The change it is reported for (100 kg, 1 km/h ...), in ``unit``.
    per_label : str
        That change for people (``per +100 kg``).
    """

    name: str
    unit: str
    value: float
    per: float
    per_label: str


def parameters(cfg: Config) -> list[Parameter]:
    """The numbers whose effect on the optimum is reported: body mass, pitch inertia and
    tyre stiffness, each payload's mass, and each scenario's speed, bump height and
    pitch moment (where it has one)."""
    v = cfg.vehicle
    out = [Parameter("vehicle.mass", "kg", v.mass, 100.0, "per +100 kg"),
           Parameter("vehicle.Iyy", "kg m^2", v.Iyy, 100.0, "per +100 kg m^2")]
    if cfg.model == "tyre":
        out.append(Parameter("vehicle.kt", "N/m", v.kt, 10000.0, "per +10 kN/m"))
    for name, items in cfg.payloads.items():
        if cfg.scenarios and any(sc.payload == name for sc in cfg.scenarios):
            out.append(Parameter(f"payloads.{name}", "kg", sum(i.mass for i in items), 100.0,
                                 "per +100 kg (all its masses in proportion)"))
    roads = ([(f"scenarios.{sc.name}.", sc.road, sc.moment) for sc in cfg.scenarios]
             if cfg.scenarios else [("", cfg.road, cfg.moment)])
    for at, road, moment in roads:
        out.append(Parameter(f"{at}road.speed", "m/s", road.speed, 1 / 3.6, "per +1 km/h"))
        if road.kind.endswith("hump") or road.kind == "step":
            out.append(Parameter(f"{at}road.height", "m", road.height, 0.01, "per +1 cm"))
        if moment.M0 != 0:
            out.append(Parameter(f"{at}moment.M0", "N m", moment.M0, 10.0, "per +10 N m"))
    return out


def smooth_parameters(prob: DesignProblem, cfg: Config, params: list[Parameter]
                      ) -> tuple[list[Parameter], list[dict]]:
    """The numbers of ``params`` the optimum is a smooth function of, and the others with
    the reason.

    On a random road a peak, a floor or a dose of the run (``d_max``, ``vdv`` ...) is an
    extreme or a sum over one sampled realisation: at another speed the window covers
    another stretch of road and the extreme jumps from one bump to the next, so neither
    the KKT derivative nor a finite difference says how a re-solve moves. Such a
    scenario's speed is refused while the NLP uses any metric of its run; the exact
    stationary metrics alone are smooth in the speed.
    """
    runs = {b.name: b.timed for b in prob.blocks}  # uses a metric of the run
    roads = ({sc.name: sc.road for sc in cfg.scenarios} if cfg.scenarios
             else {prob.blocks[0].name: cfg.road})
    keep, refused = [], []
    for par in params:
        at = par.name.removesuffix("road.speed")
        name = at.removeprefix("scenarios.").rstrip(".") or prob.blocks[0].name
        if (par.name.endswith("road.speed") and roads[name].kind == "iso8608"
                and runs[name]):
            refused.append({"name": par.name, "reason": (
                "a random road's speed moves the run's peaks and doses (extremes of one "
                "realisation) discontinuously; only its exact stationary metrics are "
                "smooth in it")})
        else:
            keep.append(par)
    return keep, refused


def perturbed(cfg: Config, name: str, delta: float) -> Config:
    """``cfg`` with the number ``name`` (a :class:`Parameter` name) changed by ``delta``."""
    rep = dataclasses.replace
    parts = name.split(".")
    if parts[0] == "vehicle":
        return rep(cfg, vehicle=rep(cfg.vehicle, **{parts[1]: getattr(cfg.vehicle, parts[1])
                                                     + delta}))
    if parts[0] == "payloads":
        items = cfg.payloads[parts[1]]
        scale = 1 + delta / sum(i.mass for i in items)
        return rep(cfg, payloads={**cfg.payloads, parts[1]: tuple(rep(i, mass=i.mass * scale)
                                                                   for i in items)})

    def moved(obj: Any, key: str) -> Any:
        return rep(obj, **{key: getattr(obj, key) + delta})

    if parts[0] == "scenarios":
        scs = []
        for sc in cfg.scenarios:
            if sc.name == parts[1]:
                sc = rep(sc, **{parts[2]: moved(getattr(sc, parts[2]), parts[3])})
            scs.append(sc)
        return rep(cfg, scenarios=tuple(scs))
    return rep(cfg, **{parts[0]: moved(getattr(cfg, parts[0]), parts[1])})


def _block_data(prob: DesignProblem, cfgs: list[Config], base: list[Config]) -> list[tuple]:
    """Each block's ``(U, H, v)`` for the scenario configs ``cfgs``, on the topology of
    the blocks' grids (built for ``base``)."""
    out = []
    for b, c, c0 in zip(prob.blocks, cfgs, base, strict=True):
        T = c0.scenario.T
        c, c0 = with_fade(c, b.model), with_fade(c0, b.model)  # as the scenario resolved it
        # what road_input reads: a number elsewhere (a mass, a rate) leaves the grid as it is
        same = (c.road, c.moment, c.wheelbase, c.vehicle.contact_length) == (
            c0.road, c0.moment, c0.wheelbase, c0.vehicle.contact_length)
        g = b.grid if same else moved_grid(b.grid, road_input(c), road_input(c0).kinks(T), T)
        U, H = b.chunks(g)
        out.append((U, H, b.numbers(c.vehicle, c.road.speed)))
    return out


def _scenario_cfgs(cfg: Config) -> list[Config]:
    return [c for _, c in scenario_configs(cfg)] if cfg.scenarios else [cfg]


def data_derivatives(prob: DesignProblem, cfg: Config, params: list[Parameter]
                     ) -> list[list[tuple]]:
    """Per parameter, per block: ``(dU, dH, dv)`` per unit of the parameter."""
    base = _scenario_cfgs(cfg)
    out = []
    for par in params:
        eps = DATA_STEP * max(abs(par.value), par.per)
        up = _block_data(prob, _scenario_cfgs(perturbed(cfg, par.name, eps)), base)
        dn = _block_data(prob, _scenario_cfgs(perturbed(cfg, par.name, -eps)), base)
        out.append([tuple((a - b) / (2 * eps) for a, b in zip(u, d, strict=True))
                    for u, d in zip(up, dn, strict=True)])
    return out


def _active(lam: np.ndarray, val: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Equalities, and the inequalities whose multiplier is both above
    :data:`ACTIVE_LAM` and larger than its slack (strict complementarity)."""
    with np.errstate(invalid="ignore"):
        slack = np.where(lam > 0, hi - val, val - lo)
    return (lo == hi) | ((np.abs(lam) > ACTIVE_LAM) & (np.abs(lam) > np.abs(slack)))


def _limit_rows(prob: DesignProblem, sol: Solution
                ) -> list[tuple[int, str, str, float, list[int]]]:
    """The active metric limits: ``(row of g, label, metric, bound, rows)``.

    A limit on a design metric (a static deflection) of scenarios with the same vehicle
    numbers is one function of the one design, so its rows are duplicates (the KKT
    matrix would be singular): they form one limit, kept as its first row, labelled with
    every scenario; ``rows`` lists them all (their multipliers add up).
    """
    groups: dict[tuple, list] = {}
    multi = len(prob.blocks) > 1
    for s, b in enumerate(prob.blocks):
        for n in b.valued:
            row = prob.rows.find("value", b.name, n).rows.start
            lo, hi = sol.scenario_limits[s].get(n, (None, None))
            lam = sol.lam_g[row]
            bound = hi if lam > 0 else lo
            g = sol.bounds["g"][row]
            if (bound is not None and abs(lam) > ACTIVE_LAM
                    and abs(lam) > abs(g - bound)):
                same = (tuple(b.model.numbers) if metric_info(n).kind == "design" else s)
                key = (n, float(bound), same)
                groups.setdefault(key, [n, float(bound), [], []])
                groups[key][2].append(b.name)
                groups[key][3].append(row)
    out = []
    for n, bound, names, rows in groups.values():
        label = f"{', '.join(names)}: {n}" if multi else n
        out.append((rows[0], label, n, bound, rows))
    return out


def _data_directions(prob: DesignProblem, sol: Solution, cval: np.ndarray,
                     dd: list[list[tuple]], h: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Along each number's direction of the data (``dd``, per unit; steps ``h``): the
    change of the gradient of ``L``, of the rows and of ``L`` at ``sol``, by central
    differences of these exact functions (they are smooth in the data; a symbolic
    Jacobian in the data would cost as much as building the NLP again).

    Each datum that a number moves (a mass moves no road input, a scenario's speed no
    other scenario's) is an input, and each number's two steps give it in numpy: as
    ``base + D theta`` in the graph, that product took three quarters of each evaluation
    (0.46 against 0.10 s for the rows on the ride study). A block's interval rows (nearly
    all of the work) are evaluated only along the numbers that move its data: the others
    leave them as they are, and their differences are zero (on the load cases 35 of the
    100 block-directions). The rest of the NLP (values, ties, aggregates, ``f``) is small
    and is evaluated along every number.
    """
    nth = len(h)
    if not nth:
        return (np.zeros((prob.n_var, 0)), np.zeros((prob.n_con, 0)), np.zeros(0))
    data, inputs = [], []  # inputs: (block, symbol, per-direction steps of the datum)
    for s, b in enumerate(prob.blocks):
        block = []
        for k, base in enumerate(b.data()):
            dirs = [np.reshape(dd[j][s][k], base.shape, order="F") for j in range(nth)]
            if any(np.any(d) for d in dirs):
                sym = ca.MX.sym(f"data_{s}_{k}", *base.shape)
                base = np.array(base, dtype=float)
                inputs.append((s, sym, base, dirs))
                base = sym
            block.append(base)
        data.append(tuple(block))

    def steps(item: tuple, which: list[int]) -> np.ndarray:
        # the map's instances side by side: every number of ``which`` +h, then each -h
        _, _, base, dirs = item
        return np.hstack([base + sign * h[j] * dirs[j] for sign in (1, -1) for j in which])

    ex = prob.expressions(data)
    x, c, f = ex["x"], ex["p"], ex["f"]
    n_x = x.numel()
    starts = np.cumsum([0] + [b.n_var for b in prob.blocks])
    B, Gt, dL = np.zeros((n_x, nth)), np.zeros((prob.n_con, nth)), np.zeros(nth)
    rest, rest_at, at = [], [], 0
    for s, piece in ex["pieces"]:
        n = piece.numel()
        if s is None:
            rest.append(piece)
            rest_at.append(np.arange(at, at + n))
        else:
            mine = [it for it in inputs if it[0] == s]  # this block's moved data
            which = [j for j in range(nth) if any(np.any(it[3][j]) for it in mine)]
            if which:
                # the interval rows and their Jacobian from the intervals' own (compiled)
                # Jacobians: J' lam without CasADi's reverse sweep through the NLP
                g, J, *_ = interval_parts(prob.blocks[s], ex["nodes"][s], int(starts[s]),
                                          n_x, None, prob.threads, data[s])
                lam = ca.MX.sym("lam", n)
                # dense outputs: evaluate_map's one buffer (J' lam is zero off the block)
                fun = ca.Function("kkt_data_block", [x, lam, *(it[1] for it in mine)],
                                  [ca.densify(ca.mtimes(J.T, lam)), g, ca.dot(lam, g)])
                # every number's two steps through one buffer, side by side on the
                # threads (one call each took as long to set up its work memory as to
                # run: 0.13 s on the load cases; a map of all 40 took 2 s to build)
                outs = evaluate_map(fun, 2 * len(which), sol.w, sol.lam_g[at:at + n],
                                    *(steps(it, which) for it in mine), threads=prob.threads)
                d_grad, d_rows, d_lag = _central(outs, h[which])
                B[:, which] += d_grad
                Gt[at:at + n, which] = d_rows
                dL[which] += d_lag.ravel()
        at += n
    g = ca.vertcat(*rest)
    lam = ca.MX.sym("lam", g.numel())
    rows = np.concatenate(rest_at) if rest_at else np.zeros(0, int)
    fun = ca.Function("kkt_data_rest", [x, c, lam, *(it[1] for it in inputs)],
                      [ca.densify(ca.gradient(f, x) + ca.mtimes(ca.jacobian(g, x).T, lam)),
                       g, f + ca.dot(lam, g)])
    every = list(range(nth))
    outs = evaluate_map(fun, 2 * nth, sol.w, cval, sol.lam_g[rows],
                        *(steps(it, every) for it in inputs), threads=prob.threads)
    d_grad, d_rows, d_lag = _central(outs, h)
    B += d_grad
    Gt[rows] = d_rows
    dL += d_lag.ravel()
    return B, Gt, dL


def _central(outs: list[np.ndarray], h: np.ndarray) -> list[np.ndarray]:
    """Central differences of outputs whose columns are every step +h, then every -h."""
    m = len(h)
    return [(a[:, :m] - a[:, m:]) / (2 * h) for a in outs]


def sensitivities(prob: DesignProblem, sol: Solution, cfg: Config, weights: dict[str, float],
                  f_norm: dict[str, float], params: list[Parameter] | None = None
                  ) -> dict[str, Any]:
    """The derivatives of the optimal design and of ``J`` with respect to the config's
    numbers and to each active limit, from the KKT system at ``sol``.

    Parameters
    ----------
    prob : DesignProblem
        The problem ``sol`` solves (the study's, as last rebuilt).
    sol : Solution
        A successful solve.
    cfg : Config
        The study's config (the scenarios' numbers come from it).
    weights, f_norm : dict
        The objective ``sol`` minimised (its normalisers are held fixed).
    params : list of Parameter, optional
        Default :func:`parameters`.

    Returns
    -------
    dict
        ``parameters``: per number its value, unit, the change reported, and the change of
        each design variable and of ``J`` for it; ``limits``: the same per active limit
        (per 1 % of the limit); ``kkt``: the system's size and its residual.
    """
    params = parameters(cfg) if params is None else params
    params, refused = smooth_parameters(prob, cfg, params)
    nth = len(params)
    dd = data_derivatives(prob, cfg, params)
    h = np.array([DATA_STEP * max(abs(par.value), par.per) for par in params])
    cval = prob.coefficients(weights, f_norm).ravel(order="F")
    B, Gt, dL = _data_directions(prob, sol, cval, dd, h)
    # the Hessian and the Jacobian at the solution: the solver's own (built for IPOPT)
    hess = prob.solver.get_function("nlp_hess_l")(sol.w, cval, 1.0, sol.lam_g)  # upper
    jac = prob.solver.get_function("nlp_jac_g")(sol.w, cval)[1]
    lbx, ubx, lbg, ubg = (sol.bounds[k] for k in ("lbx", "ubx", "lbg", "ubg"))
    limit_rows = _limit_rows(prob, sol)
    act = _active(sol.lam_g, sol.bounds["g"], lbg, ubg)
    for *_, rows in limit_rows:
        act[rows[1:]] = False  # duplicates of the group's first row
    act_g = np.flatnonzero(act)
    fixed = _active(sol.lam_x, sol.w, lbx, ubx)
    free = np.flatnonzero(~fixed)
    n, m = len(free), len(act_g)
    K = kkt_matrix(hess, jac, free, act_g)
    # right sides: the parameters, then a unit change of each active limit's bound
    E = np.zeros((n + m, len(limit_rows)))
    pos = {int(r): i for i, r in enumerate(act_g)}
    for k, (row, *_rest) in enumerate(limit_rows):
        E[n + pos[row], k] = 1.0
    rhs = np.hstack([np.vstack([-B[free], -Gt[act_g]]), E])
    sol_kkt, resid = solve_kkt(K, rhs)
    dz = np.zeros((prob.n_var, rhs.shape[1]))
    dz[free] = sol_kkt[:n]
    b0 = prob.blocks[0]
    dp = dz[b0.layout.p] * b0.p_ref[:, None]  # design per unit of each right side
    dJ = dL
    out_p = []
    for j, par in enumerate(params):
        out_p.append({"name": par.name, "unit": par.unit, "value": par.value, "per": par.per,
                      "per_label": par.per_label,
                      "design": {k: float(dp[i, j] * par.per)
                                 for i, k in enumerate(b0.design_names)},
                      "J": float(dJ[j] * par.per)})
    out_l = []
    for k, (_row, label, metric, bound, rows) in enumerate(limit_rows):
        per = 0.01 * abs(bound) if bound else 1.0
        out_l.append({"name": label, "metric": metric, "unit": metric_info(metric).unit,
                      "value": bound, "per": per, "per_label": "per +1 % of the limit",
                      "design": {kk: float(dp[i, nth + k] * per)
                                 for i, kk in enumerate(b0.design_names)},
                      "J": float(-sol.lam_g[rows].sum() * per)})
    return {"parameters": out_p, "limits": out_l, "refused": refused,
            "design_units": {k: DESIGN_UNITS[k] for k in b0.design_names}, "normalisers_held": True,
            "kkt": {"free_variables": n, "active_rows": m,
                    "relative_residual": float(resid.max()) if resid.size else 0.0,
                    "relative_residual_of": dict(zip(
                        [p.name for p in params] + [r[1] for r in limit_rows],
                        map(float, resid), strict=True))}}
