"""Tests of the sparse symmetric direct solvers (photoshell_cli.solvers.linear)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from photoshell_cli.solvers import linear
from photoshell_cli.solvers.linear import BackendError, NotPositiveDefinite, available_backends, make_solver

AVAILABLE = available_backends()
ALL = ["pardiso", "kvxopt", "superlu", "cholmod"]
# the backends that handle symmetric indefinite matrices
INDEFINITE = ["pardiso", "kvxopt", "superlu"]


def _skip_unless(name):
    if name == "kvxopt":
        # CI installs kvxopt (a default dependency): skipped only where it is not installed
        pytest.importorskip("kvxopt.cholmod")
    if name not in AVAILABLE:
        reason = {
            "cholmod": "scikit-sparse (sksparse.cholmod) is not installed",
            "pardiso": "pypardiso / MKL is not installed or cannot be loaded",
        }.get(name, f"{name} not available")
        pytest.skip(reason)


def _canon(A):
    A = sp.csr_matrix(A, dtype=np.float64)
    A.sum_duplicates()
    A.sort_indices()
    return A


def lap2d(m1, m2):
    """Dirichlet 5-point Laplacian on an m1 x m2 grid (SPD, distinct eigenvalues if m1 != m2)."""
    T1 = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m1, m1))
    T2 = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m2, m2))
    return _canon(sp.kron(T1, sp.eye(m2)) + 1.3 * sp.kron(sp.eye(m1), T2))


def lap3d(m):
    T = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    I = sp.eye(m)
    return _canon(sp.kron(sp.kron(T, I), I) + sp.kron(sp.kron(I, T), I) + sp.kron(sp.kron(I, I), T))


def random_sym_indefinite(n, seed, density=0.01):
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=density, random_state=rng, data_rvs=rng.standard_normal)
    A = A + A.T + sp.diags(rng.standard_normal(n) + 0.3 * np.sign(rng.standard_normal(n)))
    return _canon(A)


def eig_inertia(A, rel_tol=1e-12):
    w = np.linalg.eigvalsh(A.toarray())
    tol = rel_tol * np.abs(w).max()
    return (int(np.sum(w > tol)), int(np.sum(w < -tol)), int(np.sum(np.abs(w) <= tol)))


def shifted(A, sigma):
    """A - sigma I on A's own pattern (A has every diagonal entry)."""
    B = _canon(A - sigma * sp.eye(A.shape[0]))
    assert np.array_equal(B.indices, A.indices) and np.array_equal(B.indptr, A.indptr)
    return B


def residual(A, x, b):
    return np.linalg.norm(A @ x - b) / np.linalg.norm(b)


SPD_MATRICES = {"lap2d": lambda: lap2d(30, 33), "lap3d": lambda: lap3d(10)}
INDEF_MATRICES = {f"rand{n}_{s}": (lambda n=n, s=s: random_sym_indefinite(n, s))
                  for n, s in [(300, 1), (800, 2), (2000, 3)]}


# ----------------------------------------------------------------------------- solves
@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("mat", list(SPD_MATRICES))
def test_solve_spd(name, mat):
    _skip_unless(name)
    A = SPD_MATRICES[mat]()
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    s = make_solver(name, A)
    assert s.name == name
    s.factorize(A.data)
    assert residual(A, s.solve(b), b) < 1e-10
    assert s.inertia() == (A.shape[0], 0, 0)


@pytest.mark.parametrize("name", INDEFINITE)
@pytest.mark.parametrize("mat", list(INDEF_MATRICES))
def test_solve_indefinite(name, mat):
    _skip_unless(name)
    A = INDEF_MATRICES[mat]()
    rng = np.random.default_rng(1)
    s = make_solver(name, A)
    s.factorize(A.data)
    b = rng.standard_normal(A.shape[0])
    # PARDISO solves without iterative refinement (it doubled the cost of a solve of the
    # shell's Hessian and left its residual as it was): a backward error of ~1e-10 on these
    # random indefinite matrices, 1e-14 with two refinement steps
    tol = 1e-9 if name == "pardiso" else 1e-10
    assert residual(A, s.solve(b), b) < tol
    B = rng.standard_normal((A.shape[0], 3))      # several right-hand sides
    X = s.solve(B)
    assert X.shape == B.shape
    assert np.linalg.norm(A @ X - B) / np.linalg.norm(B) < tol
    if A.shape[0] <= 800:
        assert s.inertia() in (eig_inertia(A), None)
        if name == "pardiso":
            assert s.inertia() == eig_inertia(A)


@pytest.mark.parametrize("name", INDEFINITE)
def test_refactorize_same_pattern(name):
    """Repeated numeric factorisations with new values (SPD -> indefinite -> SPD) on one pattern."""
    _skip_unless(name)
    A = lap2d(14, 15)
    w = np.linalg.eigvalsh(A.toarray())
    n = A.shape[0]
    rng = np.random.default_rng(2)
    s = make_solver(name, A)
    for k in [None, 0, 4, None, 17, 1, 60]:
        sigma = 0.0 if k is None else 0.5 * (w[k] + w[k + 1])
        B = shifted(A, sigma)
        s.factorize(B.data)
        b = rng.standard_normal(n)
        assert residual(B, s.solve(b), b) < 1e-10
        n_neg = 0 if k is None else k + 1
        got = s.inertia()
        if name == "pardiso":
            assert got == (n - n_neg, n_neg, 0)
        else:
            assert got in ((n - n_neg, n_neg, 0), None)
    assert s.n_factorizations == 7


@pytest.mark.parametrize("name", INDEFINITE)
def test_inertia_two_negative(name):
    """A matrix with exactly 2 negative eigenvalues, and nearly singular shifts."""
    _skip_unless(name)
    A = lap2d(17, 19)
    n = A.shape[0]
    w = np.linalg.eigvalsh(A.toarray())
    assert w[1] < w[2]
    s = make_solver(name, A)
    # between the 2nd and 3rd eigenvalue: 2 negative
    B = shifted(A, 0.5 * (w[1] + w[2]))
    s.factorize(B.data)
    assert eig_inertia(B) == (n - 2, 2, 0)
    assert s.inertia() == (n - 2, 2, 0)
    # nearly singular: an eigenvalue 1e-9 * ||A|| on either side of zero
    for delta in (1e-9, -1e-9):
        sigma = w[2] + delta * w[-1]
        B = shifted(A, sigma)
        n_neg = 3 if delta > 0 else 2
        s.factorize(B.data)
        got = s.inertia()
        if name == "pardiso" or got is not None:
            assert got == (n - n_neg, n_neg, 0), (delta, got)


@pytest.mark.parametrize("name", INDEFINITE)
def test_inertia_random_against_eigvalsh(name):
    _skip_unless(name)
    n_checked = 0
    for seed in range(6):
        A = random_sym_indefinite(300 + 50 * seed, 10 + seed, density=0.02)
        s = make_solver(name, A)
        s.factorize(A.data)
        got = s.inertia()
        if got is not None:
            assert got == eig_inertia(A)
            n_checked += 1
    assert n_checked >= 4


@pytest.mark.skipif("pardiso" not in AVAILABLE, reason="pypardiso / MKL not available")
def test_pardiso_saddle_point():
    """KKT matrix [[K, B^T], [B, 0]]: zero diagonal block, inertia (nK, m, 0)."""
    K = lap2d(12, 13)
    m = 30
    Bm = sp.random(m, K.shape[0], density=0.05, random_state=3)
    A = _canon(sp.bmat([[K, Bm.T], [Bm, sp.csr_matrix((m, m))]]))
    s = make_solver("pardiso", A)
    s.factorize(A.data)
    b = np.random.default_rng(4).standard_normal(A.shape[0])
    assert residual(A, s.solve(b), b) < 1e-10
    assert s.inertia() == (K.shape[0], m, 0) == eig_inertia(A)


@pytest.mark.skipif("pardiso" not in AVAILABLE, reason="pypardiso / MKL not available")
def test_pardiso_missing_diagonal_and_matching_fallback():
    # a pattern without diagonal entries (PARDISO needs them: inserted as zeros)
    Z = sp.csr_matrix(np.array([[0.0, 1.0], [1.0, 0.0]]))
    A = _canon(sp.kron(sp.eye(20), Z))
    A.eliminate_zeros()
    assert A.diagonal().nonzero()[0].size == 0 and A.nnz == 40
    s = make_solver("pardiso", A)
    assert s.matching
    s.factorize(A.data)
    assert not s.matching   # the analysis retried without weighted matching
    b = np.arange(40.0)
    assert residual(A, s.solve(b), b) < 1e-12
    assert s.inertia() == (20, 20, 0)
    s.close()
    s.close()   # idempotent


@pytest.mark.skipif("superlu" not in AVAILABLE, reason="scipy missing")
def test_superlu_inertia_none_when_off_diagonal_pivoting():
    Z = sp.csr_matrix(np.array([[0.0, 1.0], [1.0, 0.0]]))
    A = _canon(sp.kron(sp.eye(5), Z) + sp.diags(np.r_[np.zeros(9), 1.0]) * 0)
    s = make_solver("superlu", A)
    s.factorize(A.data)
    b = np.arange(10.0)
    assert residual(A, s.solve(b), b) < 1e-12
    assert s.inertia() is None   # zero diagonal pivots -> row interchanges


@pytest.mark.skipif("superlu" not in AVAILABLE, reason="scipy missing")
def test_superlu_nnz_factor_counts_the_factors_without_fill():
    """A diagonal matrix has no fill: L is its unit diagonal, U its diagonal, n entries in all;
    a 2 x 2 dense block adds one entry below and one above."""
    A = _canon(sp.diags(np.arange(1.0, 9.0)))
    s = make_solver("superlu", A)
    assert s.nnz_factor == 0
    s.factorize(A.data)
    assert s.nnz_factor == 8
    B = _canon(sp.block_diag([np.array([[2.0, 1.0], [1.0, 3.0]]), sp.diags(np.arange(1.0, 7.0))]))
    s = make_solver("superlu", B)
    s.factorize(B.data)
    assert s.nnz_factor == 10


@pytest.mark.skipif("cholmod" not in AVAILABLE, reason="scikit-sparse (sksparse.cholmod) is not installed")
def test_cholmod_not_positive_definite():
    A = lap2d(10, 11)
    s = make_solver("cholmod", A)
    s.factorize(A.data)
    assert s.inertia() == (A.shape[0], 0, 0)
    B = shifted(A, 1.0)
    with pytest.raises(NotPositiveDefinite):
        s.factorize(B.data)


# ----------------------------------------------------------------------------- kvxopt
def _kvxopt_solver(A):
    pytest.importorskip("kvxopt.cholmod")
    return make_solver("kvxopt", A)


def test_kvxopt_spd_against_dense_solve():
    """The Cholesky branch: solves equal numpy's dense ones (1-D and 2-D), inertia (n, 0, 0)."""
    A = lap2d(9, 11)
    s = _kvxopt_solver(A)
    rng = np.random.default_rng(5)
    dense = A.toarray()
    for scale in (1.0, 3.0):        # refactorise with new values on the same pattern
        B = _canon(A * scale)
        s.factorize(B.data)
        b = rng.standard_normal(A.shape[0])
        X = rng.standard_normal((A.shape[0], 4))
        np.testing.assert_allclose(s.solve(b), np.linalg.solve(scale * dense, b), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(s.solve(X), np.linalg.solve(scale * dense, X), rtol=1e-9, atol=1e-12)
        assert s.solve(b).shape == b.shape and s.solve(X).shape == X.shape
        assert s.inertia() == (A.shape[0], 0, 0) == eig_inertia(B)
        assert s.positive_definite is True
    assert s.n_fallbacks == 0


def test_kvxopt_indefinite_against_dense():
    """Not positive definite: the SuperLU branch solves and counts the negative eigenvalues,
    and the next positive definite matrix goes back to the Cholesky."""
    A = lap2d(12, 13)
    n = A.shape[0]
    w = np.linalg.eigvalsh(A.toarray())
    s = _kvxopt_solver(A)
    rng = np.random.default_rng(6)
    for k in (0, 1, 7):
        B = shifted(A, 0.5 * (w[k] + w[k + 1]))
        s.factorize(B.data)
        b = rng.standard_normal(n)
        np.testing.assert_allclose(s.solve(b), np.linalg.solve(B.toarray(), b), rtol=1e-8, atol=1e-10)
        assert s.inertia() == (n - k - 1, k + 1, 0) == eig_inertia(B)
        assert s.positive_definite is False
    assert s.n_fallbacks == 3
    s.factorize(A.data)
    assert s.positive_definite is True and s.inertia() == (n, 0, 0)
    assert s.n_fallbacks == 3


def test_kvxopt_status_of_previous_call_is_not_reported():
    """kvxopt's numeric() reports the previous CHOLMOD status: alternating definite and
    indefinite values must each be classified by their own factorisation."""
    A = lap2d(8, 9)
    n = A.shape[0]
    w = np.linalg.eigvalsh(A.toarray())
    B = shifted(A, 0.5 * (w[2] + w[3]))
    s = _kvxopt_solver(A)
    for M, pd in ((A, True), (B, False), (B, False), (A, True), (A, True), (B, False), (A, True)):
        s.factorize(M.data)
        assert s.positive_definite is pd
        assert s.inertia() == ((n, 0, 0) if pd else (n - 3, 3, 0))
        b = np.arange(n, dtype=float)
        assert residual(M, s.solve(b), b) < 1e-10


def test_kvxopt_nearly_singular_inertia():
    """An eigenvalue 1e-10 ||A|| either side of zero: the Cholesky must fail (or succeed)
    exactly as the dense eigenvalues say."""
    A = lap2d(15, 16)
    n = A.shape[0]
    w = np.linalg.eigvalsh(A.toarray())
    s = _kvxopt_solver(A)
    for delta, n_neg in ((1e-10, 1), (-1e-10, 0)):
        B = shifted(A, w[0] + delta * w[-1])
        assert eig_inertia(B, rel_tol=1e-13) == (n - n_neg, n_neg, 0)
        s.factorize(B.data)
        assert s.inertia() == (n - n_neg, n_neg, 0), delta


def test_kvxopt_lower_triangle_gather():
    """An unsymmetric pattern order (random sparse SPD matrix): the gathered lower triangle
    is the matrix's, so the solve matches the dense one."""
    rng = np.random.default_rng(7)
    R = sp.random(120, 120, density=0.05, random_state=rng)
    A = _canon(R @ R.T + sp.eye(120))
    s = _kvxopt_solver(A)
    s.factorize(A.data)
    b = rng.standard_normal(120)
    np.testing.assert_allclose(s.solve(b), np.linalg.solve(A.toarray(), b), rtol=1e-9, atol=1e-12)
    s.close()
    with pytest.raises(RuntimeError):
        s.solve(b)


def test_kvxopt_restores_cholmod_options():
    cholmod = pytest.importorskip("kvxopt.cholmod")
    cholmod.options["supernodal"] = 0
    try:
        A = lap2d(5, 6)
        s = make_solver("kvxopt", A)
        s.factorize(A.data)
        s.solve(np.ones(A.shape[0]))
        assert cholmod.options == {"supernodal": 0}
    finally:
        cholmod.options.clear()


def test_auto_prefers_kvxopt_without_pardiso(monkeypatch):
    pytest.importorskip("kvxopt.cholmod")
    monkeypatch.setattr(linear, "_backend_works", lambda name: name in ("kvxopt", "superlu"))
    assert make_solver("auto", lap2d(4, 5)).name == "kvxopt"


# ----------------------------------------------------------------------------- factory
def test_unknown_backend_raises_backend_error():
    """The solver layer names the backend and the ones there are; the run names the case
    key (tests/data/invalid/unknown_linear_solver.toml)."""
    A = lap2d(4, 5)
    with pytest.raises(BackendError) as ei:
        make_solver("nonexistent", A)
    msg = str(ei.value)
    assert "'nonexistent'" in msg and "superlu" in msg and "solver.linear" not in msg


def test_unavailable_backend_raises_backend_error(monkeypatch):
    monkeypatch.setattr(linear, "_backend_works", lambda name: name == "superlu")
    with pytest.raises(BackendError, match="pardiso"):
        make_solver("pardiso", lap2d(4, 5))
    s = make_solver("auto", lap2d(4, 5))
    assert s.name == "superlu"


def test_auto():
    A = lap2d(20, 21)
    s = make_solver("auto", A)
    assert s.name == next(b for b in ("pardiso", "kvxopt", "superlu") if b in AVAILABLE)
    s.factorize(A.data)
    b = np.ones(A.shape[0])
    assert residual(A, s.solve(b), b) < 1e-10
    assert "superlu" in AVAILABLE
    assert "cholmod" not in linear._AUTO_ORDER


def test_bad_input():
    A = lap2d(4, 5)
    s = make_solver("superlu", A)
    with pytest.raises(ValueError):
        s.factorize(A.data[:-1])
    with pytest.raises(RuntimeError):
        s.solve(np.ones(A.shape[0]))
    with pytest.raises(ValueError):
        make_solver("superlu", sp.csr_matrix(np.ones((3, 4))))


def test_no_heavy_imports_at_module_import():
    code = ("import sys, photoshell_cli.solvers.linear; "
            "bad = [m for m in ('scipy.sparse.linalg', 'pypardiso', 'sksparse', 'kvxopt') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


# -- a low-rank part outside the pattern (Factor.exact(..., low_rank=(U, V))) ---------------
def _low_rank_problem(n=80, k=30, scale=0.002, seed=4):
    """A banded non-symmetric ``A`` (its pattern's data) and a rank-``k`` part ``U V^T`` of
    size ``scale`` against it, with the dense ``J = A + U V^T``."""
    rng = np.random.default_rng(seed)
    A = sp.diags([rng.uniform(-1, 1, n - 2), rng.uniform(-1, 1, n - 1), rng.uniform(3, 4, n),
                  rng.uniform(-1, 1, n - 1), rng.uniform(-1, 1, n - 2)], [-2, -1, 0, 1, 2]).tocsr()
    A.sort_indices()
    U = rng.standard_normal((n, k)) * scale
    V = rng.standard_normal((n, k))
    return A, U, V, A.toarray() + U @ V.T


def _factor(A):
    from photoshell_cli.solvers.unsymmetric import make_unsymmetric_solver

    pattern = A.copy()
    pattern.data[:] = 1.0
    return linear.Factor(make_unsymmetric_solver("superlu", pattern), pattern)


def test_a_low_rank_part_is_solved_by_gmres_on_the_factorisation():
    """k = 30: each solve (plain and transposed, a vector and a block) is J's to 1e-10, by
    GMRES within k + 1 iterations and far fewer solves with A than the Woodbury identity's k;
    after k solves spent it changes to the identity, which is exact too."""
    A, U, V, J = _low_rank_problem()
    f = _factor(A)
    f.exact(A.data, low_rank=(U, V))
    low = f._low
    rng = np.random.default_rng(5)
    b = rng.standard_normal(A.shape[0])
    np.testing.assert_allclose(J @ f.solve(b), b, atol=1e-10)
    first = low.solves
    assert 1 <= first < low.k // 2 and not low.identity_built
    np.testing.assert_allclose(J.T @ f.solve(b, transpose=True), b, atol=1e-10)
    B = rng.standard_normal((A.shape[0], 3))
    np.testing.assert_allclose(J @ f.solve(B), B, atol=1e-10)
    while not low.identity_built:         # the identity takes over once GMRES has spent k solves
        np.testing.assert_allclose(J @ f.solve(b), b, atol=1e-10)
    spent = low.solves
    np.testing.assert_allclose(J @ f.solve(b), b, atol=1e-10)
    assert low.solves == spent + 1       # from then on one solve each


def test_a_small_low_rank_part_takes_the_woodbury_identity_at_once():
    A, U, V, J = _low_rank_problem(k=linear.LOW_RANK_DIRECT)
    f = _factor(A)
    f.exact(A.data, low_rank=(U, V))
    assert f._low.identity_built and f._low.solves == linear.LOW_RANK_DIRECT
    b = np.arange(A.shape[0], dtype=float)
    np.testing.assert_allclose(J @ f.solve(b), b, atol=1e-10)
    np.testing.assert_allclose(J.T @ f.solve(b, transpose=True), b, atol=1e-10)


def test_a_gmres_that_does_not_converge_falls_back_to_the_identity(monkeypatch):
    """With the tolerance at 0 GMRES never stops early: after k + 1 iterations it gives up and
    the Woodbury identity solves, exactly."""
    monkeypatch.setattr(linear, "GMRES_TOLERANCE", 0.0)
    A, U, V, J = _low_rank_problem(k=12)
    f = _factor(A)
    f.exact(A.data, low_rank=(U, V))
    b = np.ones(A.shape[0])
    np.testing.assert_allclose(J @ f.solve(b), b, atol=1e-10)
    assert f._low.identity_built and f._low.iterations == 13
