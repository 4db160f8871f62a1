"""fem.eigen: SLEPc shift-and-invert on a scipy pencil, against the closed form of a clamped
spring chain: K = k·tridiag(−1, 2, −1) (n × n), M = m·1, λ_j = (2k/m)(1 − cos(jπ/(n + 1)))."""
import numpy as np
import pytest

pytest.importorskip("slepc4py")

from fem.eigen import lowest_eigenpairs  # noqa: E402


def test_spring_chain_eigenvalues_and_m_orthonormal_vectors():
    import scipy.sparse as sp

    n, k, m = 400, 3.0e6, 0.2
    K = sp.diags([-k * np.ones(n - 1), 2 * k * np.ones(n), -k * np.ones(n - 1)], [-1, 0, 1]).tocsr()
    M = np.full(n, m)
    lam, X = lowest_eigenpairs(K, M, 5)
    exact = 2 * k / m * (1 - np.cos(np.arange(1, 6) * np.pi / (n + 1)))
    assert lam == pytest.approx(exact, rel=5e-12)                       # measured 1.5e-12
    assert X.T @ (M[:, None] * X) == pytest.approx(np.eye(5), abs=2e-14)  # measured 6.4e-15
    residual = np.abs(K @ X - (M[:, None] * X) * lam).max() / np.abs(K @ X).max()
    assert residual < 1.5e-12                                           # measured 5.0e-13
