"""The layouts of the design NLP, declared once: a lifted shooting node's variables
(:class:`NodeLayout`) and the constraint vector ``g`` (:class:`RowLayout`).

:class:`RowLayout` names every run of rows by what it constrains: a block's shooting
intervals, a metric's value in a block, a block's design copy tied to the first block's,
a metric's aggregate over the blocks, a block's ``J`` under the worst-case epigraph.
The NLP is assembled in this order and its bounds are filled by these names; the
sensitivities find the row of an active limit here. Nobody counts offsets by hand.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NodeLayout:
    """The blocks of one lifted shooting node ``w_k``, in order: states ``x``, running
    quadratures ``q``, the design copy ``p`` and the epigraph bounds ``s`` of the peaks.
    Declared once; every index into a node follows from it."""

    x: slice
    q: slice
    p: slice
    s: slice

    @classmethod
    def of(cls, nx: int, nq: int, npar: int, ns: int) -> NodeLayout:
        """Blocks of sizes ``nx, nq, npar, ns``, one after the other."""
        ends = np.cumsum([0, nx, nq, npar, ns])
        return cls(*(slice(int(a), int(b)) for a, b in itertools.pairwise(ends)))

    @property
    def size(self) -> int:
        """Entries of one node."""
        return self.s.stop


#: The kinds of row groups, in the order the NLP stacks them.
KINDS = ("interval", "value", "tie", "aggregate", "worst_case")


@dataclass(frozen=True)
class RowGroup:
    """Consecutive rows of ``g``.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`: ``interval`` (a block's gap and path rows, interval by
        interval), ``value`` (one metric's value), ``tie`` (a block's design copy minus
        the first block's), ``aggregate`` (one metric's weighted sum over the blocks),
        ``worst_case`` (the epigraph ``tau - J_s >= 0`` of one block).
    block : str or None
        The block's (scenario's) name; ``None`` for an aggregate.
    metric : str or None
        The metric of a ``value`` or ``aggregate`` row.
    rows : slice
        Where the group sits in ``g``.
    """

    kind: str
    block: str | None
    metric: str | None
    rows: slice


class RowLayout:
    """The row groups of ``g`` in order, built as the rows are stacked (:meth:`add`)."""

    def __init__(self) -> None:
        self.groups: list[RowGroup] = []
        self._by: dict[tuple, RowGroup] = {}
        self.size = 0

    def add(self, kind: str, n: int, block: str | None = None, metric: str | None = None
            ) -> RowGroup:
        """Append ``n`` rows of ``kind`` (for ``block`` and ``metric``); return the group."""
        if kind not in KINDS:
            raise ValueError(f"row kind {kind!r}, expected one of {KINDS}")
        key = (kind, block, metric)
        if key in self._by:
            raise ValueError(f"rows {key} declared twice")
        grp = RowGroup(kind, block, metric, slice(self.size, self.size + int(n)))
        self.groups.append(grp)
        self._by[key] = grp
        self.size += int(n)
        return grp

    def find(self, kind: str, block: str | None = None, metric: str | None = None
             ) -> RowGroup:
        """The group of ``kind`` for ``block`` and ``metric``."""
        return self._by[(kind, block, metric)]

    def of_kind(self, kind: str) -> list[RowGroup]:
        """Every group of ``kind``, in order."""
        return [g for g in self.groups if g.kind == kind]
