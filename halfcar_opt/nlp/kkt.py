"""The KKT matrix at an optimum and its solve (the sensitivities' linear algebra).

The matrix ``[[H, A^T], [A, 0]]`` of :mod:`halfcar_opt.nlp.sensitivity` is symmetric and
indefinite, and on a multiple-shooting NLP large and sparse (the load cases': 178 849
rows, 2.5 million nonzeros). It is solved by LU with partial pivoting: numpy's dense LU
(LAPACK) up to :data:`DENSE_ROWS` rows, SuperLU (scipy, COLAMD order) above. Measured on
2026-12-22 against what CasADi offers: SuperLU took 0.9 s on the ride study's 131 712
rows where CasADi's sparse QR took 6.4 s (5.3 s of it its symbolic set-up), and CasADi's
``csparse``, ``ldl`` and ``mumps`` fail on the matrix (a fill that does not end, zeros in
D, wrong solutions). The dense LU keeps the small studies (the paper's 801 rows: 4 ms)
from importing scipy's sparse linear algebra, which costs 0.6 s in a new process.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

if TYPE_CHECKING:  # imported where it is used: see the module's note
    from scipy.sparse import csc_array

#: Largest KKT matrix solved dense (a dense LU of it: about 0.1 s and 32 MB).
DENSE_ROWS = 2000
#: Largest relative residual of a KKT solve that is reported (a regular optimum's is
#: ~1e-13): above it the matrix is numerically singular.
KKT_RESIDUAL = 1e-8


@dataclass(frozen=True)
class Coo:
    """A sparse matrix as coordinates: ``val[k]`` at ``(row[k], col[k])``, no duplicates."""

    row: np.ndarray
    col: np.ndarray
    val: np.ndarray
    shape: tuple[int, int]

    @classmethod
    def of(cls, m: ca.DM) -> Coo:
        """CasADi's compressed columns as coordinates (no densifying)."""
        s = m.sparsity()
        col = np.repeat(np.arange(s.size2()), np.diff(np.array(s.colind())))
        return cls(np.array(s.row(), dtype=np.int64), col, np.array(m.nonzeros()), m.shape)

    def symmetric_from_upper(self) -> Coo:
        """The symmetric matrix whose upper triangle (diagonal included) this is."""
        off = self.row != self.col
        return Coo(np.r_[self.row, self.col[off]], np.r_[self.col, self.row[off]],
                   np.r_[self.val, self.val[off]], self.shape)

    def select(self, rows: np.ndarray, cols: np.ndarray) -> Coo:
        """The sub-matrix of ``rows`` and ``cols`` (index arrays, in that order)."""
        new_r = np.full(self.shape[0], -1)
        new_c = np.full(self.shape[1], -1)
        new_r[rows], new_c[cols] = np.arange(len(rows)), np.arange(len(cols))
        r, c = new_r[self.row], new_c[self.col]
        keep = (r >= 0) & (c >= 0)
        return Coo(r[keep], c[keep], self.val[keep], (len(rows), len(cols)))

    def dense(self) -> np.ndarray:
        """The matrix as a dense array."""
        out = np.zeros(self.shape)
        out[self.row, self.col] = self.val
        return out

    def csc(self) -> csc_array:
        """The matrix as scipy's compressed columns (scipy imported here, not with the
        module: see the module's note)."""
        import scipy.sparse as sp

        return sp.csc_array((self.val, (self.row, self.col)), shape=self.shape)


def kkt_matrix(hess_upper: ca.DM, jac: ca.DM, free: np.ndarray, active: np.ndarray) -> Coo:
    """``[[H_ff, A_af^T], [A_af, 0]]``: the Hessian of the Lagrangian (given as its upper
    triangle, as IPOPT takes it) on the ``free`` variables, and the Jacobian's ``active``
    rows on them."""
    H = Coo.of(hess_upper).symmetric_from_upper().select(free, free)
    A = Coo.of(jac).select(active, free)
    n, m = len(free), len(active)
    return Coo(np.r_[H.row, A.row + n, A.col], np.r_[H.col, A.col, A.row + n],
               np.r_[H.val, A.val, A.val], (n + m, n + m))


def solve_kkt(K: Coo, rhs: np.ndarray, dense_rows: int = DENSE_ROWS
              ) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``K X = rhs`` (``rhs``: one column per right side); also the relative
    residual of each column, relative to its own size (their units differ: kg, m/s,
    N m ...). Dense LU up to ``dense_rows`` rows, SuperLU above.

    Raises
    ------
    RuntimeError
        Where ``K`` is singular, or so ill-conditioned that a column's relative residual
        exceeds :data:`KKT_RESIDUAL` (the optimum is not a smooth function of the data).
    """
    if not rhs.size:
        return rhs.copy(), np.zeros(rhs.shape[1])
    if K.shape[0] <= dense_rows:
        mat = K.dense()
        try:
            X = np.linalg.solve(mat, rhs)
        except np.linalg.LinAlgError as exc:
            raise RuntimeError(f"the KKT matrix is singular ({exc})") from None
    else:
        from scipy.sparse.linalg import splu

        mat = K.csc()
        X = splu(mat, permc_spec="COLAMD").solve(rhs)  # RuntimeError if exactly singular
    resid = np.abs(mat @ X - rhs).max(0) / np.maximum(np.abs(rhs).max(0), 1e-300)
    if not np.all(np.isfinite(X)) or resid.max() > KKT_RESIDUAL:
        raise RuntimeError(f"relative residual {resid.max():.1e} of the KKT solve")
    return X, resid
