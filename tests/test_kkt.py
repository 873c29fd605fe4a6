"""The KKT matrix at an optimum and its solve, against dense numpy built independently."""

from __future__ import annotations

import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from conftest import CONFIGS, REPO

from halfcar_opt.nlp.kkt import Coo, kkt_matrix, solve_kkt

#: Both solvers: dense LU (any matrix this small) and SuperLU (forced: no dense rows).
SOLVERS = {"dense": 10_000, "sparse": 0}


def _kkt(H: np.ndarray, A: np.ndarray) -> Coo:
    return Coo.of(ca.DM(np.block([[H, A.T], [A, np.zeros((len(A), len(A)))]])))


def test_kkt_matrix_is_the_free_and_active_blocks_of_hessian_and_jacobian():
    rng = np.random.default_rng(2)
    nx, ng = 9, 6
    H = rng.standard_normal((nx, nx))
    H = np.where(rng.random((nx, nx)) < 0.5, H + H.T, 0.0)  # symmetric, sparse
    H = np.triu(H) + np.triu(H, 1).T
    J = np.where(rng.random((ng, nx)) < 0.4, rng.standard_normal((ng, nx)), 0.0)
    free, act = np.array([0, 2, 3, 5, 8]), np.array([1, 4, 5])
    K = kkt_matrix(ca.sparsify(ca.DM(np.triu(H))), ca.sparsify(ca.DM(J)), free, act)
    Jf = J[np.ix_(act, free)]
    want = np.block([[H[np.ix_(free, free)], Jf.T], [Jf, np.zeros((3, 3))]])
    np.testing.assert_array_equal(K.dense(), want)
    np.testing.assert_array_equal(K.csc().toarray(), want)


@pytest.mark.parametrize("solver", SOLVERS)
def test_kkt_solve_matches_a_dense_solve_on_an_indefinite_system(solver):
    # an indefinite Hessian (a saddle of L, positive on the null space of A): the KKT
    # matrix of a regular optimum that Cholesky cannot take; LU with pivoting must
    rng = np.random.default_rng(3)
    n, m = 12, 5
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    H = Q @ np.diag(np.r_[-np.ones(3), np.linspace(1, 1e3, n - 3)]) @ Q.T
    A = rng.standard_normal((m, n))
    K, rhs = _kkt(H, A), rng.standard_normal((n + m, 4)) * [1, 1e3, 1e-3, 7]
    X, resid = solve_kkt(K, rhs, dense_rows=SOLVERS[solver])
    want = np.linalg.solve(np.block([[H, A.T], [A, np.zeros((m, m))]]), rhs)
    np.testing.assert_allclose(X, want, rtol=1e-9, atol=1e-12)
    assert resid.shape == (4,) and resid.max() < 1e-12


@pytest.mark.parametrize("solver", SOLVERS)
def test_kkt_solve_refuses_a_singular_system(solver):
    # two active rows that are one constraint (a duplicated limit): no unique multipliers,
    # so no sensitivities (the study warns instead of reporting numbers)
    rng = np.random.default_rng(4)
    H, a = np.eye(6), rng.standard_normal(6)
    with pytest.raises(RuntimeError):
        solve_kkt(_kkt(H, np.vstack([a, a])), rng.standard_normal((8, 2)),
                  dense_rows=SOLVERS[solver])
    # numerically singular (1e-12 apart): LU factors it, the residual (about 10 here)
    # refuses it
    K = _kkt(H, np.vstack([a, a + 1e-12 * rng.standard_normal(6)]))
    with pytest.raises(RuntimeError):
        solve_kkt(K, rng.standard_normal((8, 2)), dense_rows=SOLVERS[solver])


def test_a_small_study_solves_its_kkt_system_without_scipy():
    # the paper's 801-row system goes dense: a run of it never pays the 0.6 s import of
    # scipy's sparse linear algebra (the module's note)
    code = ("import sys, halfcar_opt as hc; "
            f"o = hc.optimize(r'{CONFIGS / 'avalon_paper.yaml'}'); "
            "k = o.sensitivity['kkt']; assert k['free_variables'] + k['active_rows'] <= 2000; "
            "assert o.sensitivity['parameters'], 'no sensitivities'; "
            "print(sorted(m for m in sys.modules if m.startswith('scipy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=REPO).stdout
    assert out.strip() == "[]", out
