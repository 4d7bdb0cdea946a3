"""The non-symmetric direct solvers (a state-coupled Jacobian) on matrices with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from photoshell_cli.solvers.linear import _backend_works
from photoshell_cli.solvers.unsymmetric import _permutation_sign, make_unsymmetric_solver

BACKENDS = [b for b in ("pardiso", "superlu") if _backend_works(b)]


def _matrix(n=60, seed=0):
    """A non-symmetric matrix on a symmetric pattern (a banded one with a few far couplings),
    well conditioned (diagonally dominant), and its pattern."""
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=0.08, random_state=seed, format="csr")
    A = A + A.T + sp.eye(n)                                  # the pattern: symmetric, every diagonal
    A = sp.csr_matrix(A)
    A.sort_indices()
    pattern = A.copy()
    pattern.data[:] = 1.0
    data = rng.normal(size=A.nnz)                            # values: not symmetric
    M = sp.csr_matrix((data, A.indices, A.indptr), shape=A.shape).toarray()
    M += np.diag(np.abs(M).sum(axis=1) + 1.0)
    data = sp.csr_matrix(M)[A.nonzero()]                     # back in the pattern's order
    M2 = sp.csr_matrix((np.asarray(data).ravel(), A.indices, A.indptr), shape=A.shape)
    return pattern, M2.data.copy(), M2.toarray()


@pytest.mark.parametrize("backend", BACKENDS)
def test_it_solves_with_the_matrix_and_with_its_transpose(backend):
    pattern, data, dense = _matrix()
    assert np.abs(dense - dense.T).max() > 0.1              # the test means something
    s = make_unsymmetric_solver(backend, pattern)
    s.factorize(data)
    rng = np.random.default_rng(1)
    b = rng.normal(size=dense.shape[0])
    np.testing.assert_allclose(s.solve(b), np.linalg.solve(dense, b), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(s.solve(b, transpose=True), np.linalg.solve(dense.T, b), rtol=1e-10, atol=1e-12)
    B = rng.normal(size=(dense.shape[0], 3))                 # several right-hand sides
    np.testing.assert_allclose(s.solve(B), np.linalg.solve(dense, B), rtol=1e-10, atol=1e-12)
    assert s.inertia() is None


@pytest.mark.parametrize("flip", [False, True])
def test_the_determinants_sign_is_numpys(flip):
    pattern, data, dense = _matrix(n=40, seed=2)
    if flip:  # one real eigenvalue through zero: the first row and column's diagonal made very negative
        k = np.flatnonzero((pattern.indices == 0) & (np.arange(pattern.nnz) < pattern.indptr[1]))[0]
        data = data.copy()
        data[k] = -1e3
        dense = dense.copy()
        dense[0, 0] = -1e3
    s = make_unsymmetric_solver("superlu", pattern)
    s.factorize(data)
    assert s.determinant_sign() == int(np.sign(np.linalg.det(dense)))


def test_the_parity_of_a_permutation():
    assert _permutation_sign([0, 1, 2, 3]) == 1
    assert _permutation_sign([1, 0, 2, 3]) == -1                # one swap
    assert _permutation_sign([1, 2, 0, 3]) == 1                 # a 3-cycle: two swaps
    assert _permutation_sign([3, 2, 1, 0]) == 1                 # two swaps


def test_a_backend_without_a_non_symmetric_mode_gives_superlus():
    pattern, _, _ = _matrix(n=10)
    assert make_unsymmetric_solver("kvxopt", pattern).name == "superlu"
    with pytest.raises(ValueError, match="no non-symmetric solver"):
        make_unsymmetric_solver("nonsense", pattern)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_part_outside_the_pattern_is_solved_by_woodbury(backend):
    """``J = A + U V^T`` (a coupling no stencil holds, rank 4) factorised as ``A``: solves
    with ``J`` and ``J^T``, of a vector and a block, to round-off; the inertia is not
    claimed; a later factorisation without the part forgets it."""
    from photoshell_cli.solvers.linear import Factor

    pattern, data, dense = _matrix()
    rng = np.random.default_rng(2)
    U, V = rng.normal(size=(len(dense), 4)), rng.normal(size=(len(dense), 4))
    J = dense + U @ V.T
    factor = Factor(make_unsymmetric_solver(backend, pattern), pattern)
    assert factor.exact(data, low_rank=(U, V)) is None
    b = rng.normal(size=(len(dense), 2))
    np.testing.assert_allclose(J @ factor.solve(b[:, 0]), b[:, 0], atol=1e-11)
    np.testing.assert_allclose(J @ factor.solve(b), b, atol=1e-11)
    np.testing.assert_allclose(J.T @ factor.solve(b[:, 1], transpose=True), b[:, 1], atol=1e-11)
    factor.exact(data)
    np.testing.assert_allclose(dense @ factor.solve(b[:, 0]), b[:, 0], atol=1e-11)
