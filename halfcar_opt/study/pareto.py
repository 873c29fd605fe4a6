"""Pareto fronts: the sweep plan (epsilon-constraint or weighted sum), the non-dominated
filter, exact hypervolume (2 and 3 objectives) and the knee point.

Only mathematics and bookkeeping live here; running the solves (serial, processes, Dask),
the journal and resuming are :mod:`halfcar_opt.study.sweep`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from halfcar_opt.names import DESIGN_NAMES, design_names, metric_info

#: Weight of the other objectives in an epsilon-constraint or anchor solve, relative to
#: the primary one (both range-normalised). It makes every point properly Pareto-optimal
#: (not just weakly) and is too small to move a point measurably along the front.
AUGMENT = 1e-4
#: Points of a front closer than this (relative to each objective's range) are one point.
SAME_RTOL = 1e-7


@dataclass(frozen=True)
class PointSpec:
    """One solve of a sweep.

    Attributes
    ----------
    id : str
        Stable name (``anchor-a_rms``, ``eps-007``, ``ws-012``), the journal's key.
    kind : str
        ``anchor``, ``epsilon`` or ``weighted_sum``.
    weights : dict
        Objective weight per metric; the metrics are divided by their range.
    limits : dict
        Upper limits on objectives (epsilon points), ``{name: value}``.
    chain : int
        Points of one chain are solved in order, each warm-started from the one before.
    between : tuple, optional
        ``(objective, id_lo, id_hi, fraction)``: one more upper limit on ``objective``,
        placed at ``fraction`` between its values at the points ``id_lo`` and ``id_hi``
        (earlier in the same chain), resolved when the chain reaches this point.
    collapse : tuple, optional
        ``(objective, level, next_level)``: where that range is empty (the row's ends
        coincide: the two objectives do not conflict at this level), the point moves the
        row's own limit on ``objective`` to ``1 - fraction`` of the way to the next row's
        level instead, so the budget fills the front between rows rather than repeating.
    start : str, optional
        A chain's first point only: the id of a point of another chain whose solution
        starts it (the chain waits for that point; where it failed, the chain starts
        from its nearest anchor, as one without ``start`` does).
    """

    id: str
    kind: str
    weights: dict[str, float]
    limits: dict[str, float] = field(default_factory=dict)
    chain: int = 0
    between: tuple[str, str, str, float] | None = None
    collapse: tuple[str, float, float] | None = None
    start: str | None = None

    def resolve(self, values: dict[str, dict[str, float]]) -> PointSpec:
        """The spec with its ``between`` limit placed, from the metrics of earlier points."""
        if self.between is None:
            return self
        name, lo, hi, frac = self.between
        a, b = values[lo][name], values[hi][name]
        if self.collapse is not None and abs(b - a) <= SAME_RTOL * max(abs(a), abs(b)):
            row, level, nxt = self.collapse
            limits = {**self.limits, row: level + (1 - frac) * (nxt - level)}
        else:
            limits = {**self.limits, name: a + frac * (b - a)}
        return PointSpec(self.id, self.kind, self.weights, limits, self.chain)


def anchor_specs(objectives: tuple[str, ...]) -> list[PointSpec]:
    """Minimise each objective alone (lightly augmented by the others): the first stage
    of each anchor (:func:`lexicographic_spec` is its second)."""
    return [PointSpec(f"anchor-{o}", "anchor",
                      {k: (1.0 if k == o else AUGMENT) for k in objectives}, chain=-1 - i)
            for i, o in enumerate(objectives)]


def anchor_objective(spec: PointSpec) -> str:
    """The objective an anchor minimises (its id names it)."""
    return spec.id.removeprefix("anchor-")


def anchor_start(anchor: PointSpec, design: dict[str, float],
                 bounds: dict[str, tuple[float, float]]) -> dict[str, float] | None:
    """Where an anchor's first stage starts: ``None`` (the vehicle's ``design``), or for an
    objective that falls as the suspension stiffens (:attr:`~halfcar_opt.names.MetricInfo.
    stiff`, the suspension travel) ``design`` with every free spring and damper at its
    upper bound.

    Why: travel over an event falls with stiffer springs and more damping, so its minimum
    lies at or near that corner of the box, far from the vehicle's design. On
    configs/avalon.yaml the ``d_max`` anchor's first stage took 52 iterations from the
    vehicle's design and 26 from the corner, to the same design (the front the same to
    2e-11). The corner meets the static-deflection limits wherever the vehicle does.
    """
    if not metric_info(anchor_objective(anchor)).stiff:
        return None
    return {**design, **{k: float(bounds[k][1]) for k in DESIGN_NAMES if k in bounds}}


def lexicographic_spec(anchor: PointSpec, value: float, rtol: float) -> PointSpec:
    """An anchor's second stage: the other objectives, with its own held within ``rtol``
    of the minimum ``value`` the first stage found.

    The anchors' other values make the nadir, which sets every epsilon level and the
    hypervolume's reference. But a minimum of one objective is often not unique in the
    others: ``d_max`` is set by the front axle while the rear spring is free, and a
    1e-4 augmentation leaves the rear wherever the solver's path stopped (on
    ``configs/avalon.yaml`` 77 kN/m, and 54 kN/m with one IPOPT option changed: the
    nadir moved by 7 %).
    Designs within the metrics' own accuracy ``rtol`` of the minimum are equally
    minimal; among them the anchor is the best in the others (lexicographic
    optimisation, as in the payoff table of AUGMECON, Mavrotas 2009).
    """
    own = anchor_objective(anchor)
    return PointSpec(anchor.id, anchor.kind,
                     {k: (AUGMENT if k == own else 1.0) for k in anchor.weights},
                     {own: value + rtol * abs(value)}, anchor.chain)


def _levels(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` levels strictly between ``lo`` and ``hi`` (the ends are the anchors)."""
    return lo + (hi - lo) * np.arange(1, n + 1) / (n + 1)


def _chains(items: list, chain_length: int) -> list[list]:
    """``items`` in order, cut into the fewest chains of at most ``chain_length``, of
    lengths that differ by at most one (8 points: 4 + 4, not 5 + 3, whose longer chain
    the other worker would wait for)."""
    n = -(-len(items) // chain_length)
    return [items[int(c[0]):int(c[-1]) + 1]
            for c in np.array_split(np.arange(len(items)), n)]


def _serpentine(rows: list[list]) -> list[list]:
    """Reverse every other row so consecutive rows start next to where the last ended."""
    return [r if i % 2 == 0 else r[::-1] for i, r in enumerate(rows)]


def sweep_specs(method: str, objectives: tuple[str, ...], points: int,
                utopia: dict[str, float], nadir: dict[str, float],
                chain_length: int = 5) -> list[PointSpec]:
    """The points of a sweep, grouped into warm-start chains.

    Parameters
    ----------
    method : {"epsilon", "weighted_sum"}
        epsilon: minimise the first objective with upper limits on the others, spread
        evenly between utopia and nadir; weighted sum: an even grid on the simplex.
    objectives : tuple of str
        2 or 3 metric names.
    points : int
        Number of points besides the anchors (for 3 objectives, rounded up to a grid).
    utopia, nadir : dict
        From the anchors: best and worst value of each objective among them.
    chain_length : int
        Most points per chain (2 objectives: the fewest chains, of equal lengths to one
        point); for 3, a chain is one row of the grid.
    """
    m = len(objectives)
    specs: list[PointSpec] = []
    if method == "epsilon":
        first, others = objectives[0], objectives[1:]
        w = {k: (1.0 if k == first else AUGMENT) for k in objectives}
        if m == 2:
            lev = _levels(utopia[others[0]], nadir[others[0]], points)
            cells = [{others[0]: float(e)} for e in lev]
            rows = _chains(cells, chain_length)
            k = 0
            for c, row in enumerate(rows):
                for lim in row:
                    specs.append(PointSpec(f"eps-{k:03d}", "epsilon", w, lim, chain=c))
                    k += 1
        else:
            # rows of levels of the second objective; within a row the third objective's
            # useful limits lie between its minimum under the row's limit (row end "lo")
            # and its value where the first objective is minimal under it (row end "hi"):
            # spread there, every limit binds and every point is feasible. A row's "lo"
            # starts from the "lo" of the row below, whose tighter limit on the second
            # objective makes it a feasible start (configs/avalon.yaml: 12-18 iterations
            # against 20-24 from the nearest anchor; from the row above, infeasible, 32-68);
            # the top row starts from its anchor, so that two rows start at once
            n = math.ceil(math.sqrt(points))
            per_row = max(math.ceil(points / n) - 2, 1)
            f2, f3 = others
            w3 = {k: (1.0 if k == f3 else AUGMENT) for k in objectives}
            levels = _levels(utopia[f2], nadir[f2], n)
            for c, e2 in enumerate(levels):
                lim = {f2: float(e2)}
                nxt = float(levels[c + 1]) if c + 1 < n else float(nadir[f2])
                lo, hi = f"eps-{c:02d}-lo", f"eps-{c:02d}-hi"
                below = f"eps-{c - 1:02d}-lo" if 0 < c < n - 1 else None
                specs += [PointSpec(lo, "epsilon", w3, lim, chain=c, start=below),
                          PointSpec(hi, "epsilon", w, lim, chain=c)]
                fracs = np.arange(per_row, 0, -1) / (per_row + 1)  # from hi towards lo
                specs += [PointSpec(f"eps-{c:02d}-{j:02d}", "epsilon", w, lim, chain=c,
                                    between=(f3, lo, hi, float(fr)),
                                    collapse=(f2, float(e2), nxt))
                          for j, fr in enumerate(fracs)]
    elif method == "weighted_sum":
        if m == 2:
            ws = [(a, 1 - a) for a in _levels(0.0, 1.0, points)]
            rows = _chains(ws, chain_length)
        else:
            H = 3
            while (H - 1) * (H - 2) // 2 < points:
                H += 1
            rows = _serpentine([[(i / H, j / H, (H - i - j) / H) for j in range(1, H - i)]
                                for i in range(1, H - 1)])
        k = 0
        for c, row in enumerate(rows):
            for wt in row:
                specs.append(PointSpec(f"ws-{k:03d}", "weighted_sum",
                                       dict(zip(objectives, map(float, wt), strict=True)),
                                       chain=c))
                k += 1
    else:
        raise ValueError(f"unknown method {method!r}")
    return specs


def utopia_nadir(F_anchor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Utopia (column minima) and nadir (column maxima) of the anchors' payoff table."""
    return F_anchor.min(axis=0), F_anchor.max(axis=0)


def non_dominated(F: np.ndarray, tol: np.ndarray | float = 0.0) -> np.ndarray:
    """Boolean mask of the rows of ``F`` (n, m) that no other row dominates (minimising).

    Row ``j`` dominates ``i`` when it is no worse in every objective and better in one,
    by more than ``tol`` (per objective). Equal rows do not dominate each other, so
    duplicates are all kept.
    """
    F = np.asarray(F, dtype=float)
    tol = np.broadcast_to(np.asarray(tol, dtype=float), F.shape[1:])
    le = np.all(F[:, None, :] <= F[None, :, :] + tol, axis=2)  # le[j, i]: j no worse than i
    lt = np.any(F[:, None, :] < F[None, :, :] - tol, axis=2)
    dominated = np.any(le & lt, axis=0)
    return ~dominated


def hypervolume(F: np.ndarray, ref: np.ndarray) -> float:
    """Exact hypervolume dominated by ``F`` (n, m) and bounded by ``ref``, for m = 2 or 3.

    Points not strictly better than ``ref`` in every objective add nothing.
    """
    F = np.asarray(F, dtype=float)
    ref = np.asarray(ref, dtype=float)
    F = F[np.all(F < ref, axis=1)]
    if len(F) == 0:
        return 0.0
    if F.shape[1] == 2:
        return _hv2(F, ref)
    if F.shape[1] == 3:
        # slice along the third objective: between consecutive levels, the dominated
        # set is a prism over the 2-D front of the points at or below the level
        F = F[np.argsort(F[:, 2])]
        levels = np.append(F[:, 2], ref[2])
        return float(sum(_hv2(F[:i + 1, :2], ref[:2]) * (levels[i + 1] - levels[i])
                         for i in range(len(F))))
    raise ValueError("hypervolume is implemented for 2 and 3 objectives")


def _hv2(F: np.ndarray, ref: np.ndarray) -> float:
    F = F[np.argsort(F[:, 0])]
    hv, best_y = 0.0, ref[1]
    for x, y in F:
        if y < best_y:
            hv += (ref[0] - x) * (best_y - y)
            best_y = y
    return float(hv)


def knee(F: np.ndarray, utopia: np.ndarray, nadir: np.ndarray) -> int:
    """Index of the point nearest the utopia point after scaling each objective to [0, 1]."""
    span = np.where(nadir > utopia, nadir - utopia, 1.0)
    return int(np.argmin(np.linalg.norm((F - utopia) / span, axis=1)))


def default_reference(utopia: np.ndarray, nadir: np.ndarray) -> np.ndarray:
    """Hypervolume reference: the nadir pushed out by 10 % of the front's range."""
    return nadir + 0.1 * (nadir - utopia)


@dataclass(frozen=True)
class ParetoFront:
    """A computed front.

    Attributes
    ----------
    objectives : tuple of str
        Metric names, the columns of ``F``.
    ids : list of str
        Point ids of the front, the rows of ``X`` and ``F``, sorted by the first objective.
    X : ndarray (n, 4) or (n, 6)
        Designs ``[Kf, Kr, Cf, Cr]`` per corner (SI).
    F : ndarray (n, m)
        Objective values (SI), by forward simulation.
    knee : int
        Row of the suggested balanced design.
    utopia, nadir, reference : ndarray (m,)
        From the anchors; ``reference`` bounds the hypervolume.
    hypervolume : float
        Exact hypervolume of ``F`` against ``reference`` (product of the objectives' units).
    """

    objectives: tuple[str, ...]
    ids: list[str]
    X: np.ndarray
    F: np.ndarray
    knee: int
    utopia: np.ndarray
    nadir: np.ndarray
    reference: np.ndarray
    hypervolume: float


def make_front(records: list[dict], objectives: tuple[str, ...], utopia: np.ndarray,
               nadir: np.ndarray, reference: np.ndarray | None = None) -> ParetoFront:
    """The distinct non-dominated successful points of a sweep, with knee and hypervolume."""
    ok = [r for r in records if r["success"]]
    F = np.array([[r["metrics"][k] for k in objectives] for r in ok]).reshape(-1, len(objectives))
    names = design_names(ok[0]["design"]) if ok else DESIGN_NAMES
    X = np.array([[r["design"][k] for k in names] for r in ok]).reshape(-1, len(names))
    # solver tolerance: points closer than this are the same design found twice (an
    # epsilon limit that does not bind gives its neighbour's solution again)
    tol = SAME_RTOL * np.maximum(np.asarray(nadir) - np.asarray(utopia), 1e-300)
    keep = non_dominated(F, tol) if len(F) else np.zeros(0, dtype=bool)
    for i in np.flatnonzero(keep):  # list each distinct point once
        if any(np.all(np.abs(F[i] - F[j]) <= tol) for j in np.flatnonzero(keep[:i])):
            keep[i] = False
    order = np.argsort(F[keep, 0], kind="stable")
    ids = [r["id"] for r, k in zip(ok, keep, strict=True) if k]
    F, X = F[keep][order], X[keep][order]
    ids = [ids[i] for i in order]
    ref = default_reference(utopia, nadir) if reference is None else np.asarray(reference)
    return ParetoFront(tuple(objectives), ids, X, F, knee(F, utopia, nadir) if len(F) else -1,
                       np.asarray(utopia), np.asarray(nadir), ref, hypervolume(F, ref))


def pairs(objectives: tuple[str, ...]) -> list[tuple[str, str]]:
    """Every pair of objectives, for 2-D views of a 3-objective front."""
    return list(itertools.combinations(objectives, 2))
