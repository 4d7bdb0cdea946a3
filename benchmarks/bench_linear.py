"""Benchmark of the sparse direct solvers in ``photoshell_cli.solvers.linear``.

Test matrix: a bending-like stiffness matrix on a triangulated disc.
  * ``--nodes`` points (default 12417) of a seeded, jittered hex lattice in the
    unit disc, Delaunay-triangulated; L = graph Laplacian of its edges.
  * K_v = L @ L + s I (2-ring pattern like a bending stencil, SPD; the constant
    vector is L's null vector so lambda_min(K_v) = s exactly; s = 0.1 lambda_2(L)^2
    mu_1/mu_3, so K_v is as ill-conditioned as a bending matrix, ~h^-4).
  * H = kron(K_v + small random diagonal, S) with S a random SPD 3x3: 3 dof per
    vertex, ~37,000 unknowns.
  * the indefinite version subtracts sigma*I with sigma placed between the 3
    eigenvalues s*mu_j(S) and the next ones lambda_2(K_v)*mu_1(S): exactly 3
    negative eigenvalues (checked against each backend's inertia).

For each backend (each in a fresh subprocess so thread settings and peak memory
are its own): first factorisation (solver construction + analysis + numeric),
later numeric factorisations (new values, same pattern), one solve; medians
over ``--repeat`` runs. PARDISO is run with 1 and 2 MKL threads (set by
MKL_NUM_THREADS in the subprocess and MKL_Set_Num_Threads) and without
weighted matching. Writes ``benchmarks/results/linear.json`` and prints a
markdown table.

``--matrix shell`` measures the shell's own Hessian instead: ``cases/flat_normal.toml``
on ``--nodes`` vertices, run (with the default backend) up to I = ``SHELL_INTENSITY``
just below the bowl's loss of stability, or read from ``--state`` (a run folder's
state.npz of that case). SPD matrices: H at that state and at the intensity one step
lower. Indefinite ones ("past the bifurcation"): H - sigma I with sigma just above
the smallest eigenvalue (one negative eigenvalue, below zero by SHELL_GAP_FRACTION
of its gap to the second: tiny, like the critical eigenvalue the path follower
meets past I_c) and just above the second (two negative); the eigenvalues come
from a shift-invert Lanczos with SuperLU. (Newton continued past I_c from that
state stays on a stable branch of the slightly asymmetric mesh, so the path's own
indefinite Hessians are exercised by runs of the case instead:
``photoshell run cases/flat_normal.toml --set solver.linear=kvxopt`` against
``--set solver.linear=pardiso``, the same critical intensity.)

Besides the backends of ``photoshell_cli.solvers.linear``, two candidates that are
measured only: ``qdldl`` (LDL^T without pivoting, AMD ordering; inertia from the
signs of D) and ``kvxopt-ldl`` (CHOLMOD's simplicial LDL^T through kvxopt, no
pivoting; inertia from D). Each reports inertia None when it breaks down.

    python -m benchmarks.bench_linear [--nodes 12417] [--repeat 5] [--backends pardiso,cholmod,superlu]
           [--matrix synthetic|shell] [--state STATE.npz] [--out benchmarks/results/linear.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import RESULTS, shell_problem
from studies import lab as C


# ------------------------------------------------------------------ test matrix
def build_problem(nodes: int, seed: int = 12417):
    import scipy.sparse as sp
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    # hex lattice covering the unit disc with a bit more than `nodes` points
    h = np.sqrt(2 * np.pi / (np.sqrt(3) * nodes)) * 0.97
    m = int(np.ceil(1.2 / h))
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    pts = np.c_[(i + 0.5 * j).ravel() * h, (j * np.sqrt(3) / 2).ravel() * h]
    pts += rng.uniform(-0.15 * h, 0.15 * h, pts.shape)
    r = np.hypot(pts[:, 0], pts[:, 1])
    pts = pts[np.argsort(r, kind="stable")[:nodes]]
    tri = Delaunay(pts).simplices
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    n = len(pts)
    W = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    W = (W + W.T).tocsr()
    Lg = (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()
    Q = rng.standard_normal((3, 3))
    S = Q @ Q.T + np.eye(3)
    mu = np.linalg.eigvalsh(S)

    # K_v = L^2 + s I is a polynomial of L: lambda_1(K_v) = s (constants),
    # lambda_2(K_v) = lambda_2(L)^2 + s. Choose s so that the 3 eigenvalues
    # s*mu_j(S) are well below lambda_2(K_v)*mu_1(S) (s ~ a soft support).
    from scipy.sparse.linalg import eigsh

    lam_L = np.sort(eigsh(Lg.tocsc(), k=3, sigma=-1e-2, which="LM", return_eigenvectors=False))
    s = 0.1 * lam_L[1] ** 2 * mu[0] / mu[2]
    lam2 = lam_L[1] ** 2 + s
    Kv = (Lg @ Lg).tocsr() + s * sp.eye(n, format="csr")
    sigma = 0.5 * (s * mu[2] + lam2 * mu[0])

    def hessian(variant: int, shift: float):
        d = 1.0 + 0.05 * np.random.default_rng(seed + 1 + variant).random(n)
        # scale rows/cols symmetrically (congruence keeps the inertia) to vary values
        D = sp.diags(d)
        Kvar = (D @ Kv @ D).tocsr()
        H = sp.kron(Kvar, S, format="csr")
        if shift:
            # keep exactly 3 negative eigenvalues under the diagonal scaling: scale
            # the shift by the same congruence, i.e. H - sigma * D^2 (x) I
            H = H - sp.kron(D @ D, shift * np.eye(3), format="csr")
        H = sp.csr_matrix(H)
        H.sum_duplicates()
        H.sort_indices()
        return H

    info = dict(vertices=int(n), triangles=int(len(tri)), edges=int(len(e)), unknowns=3 * int(n),
                lambda2_L=float(lam_L[1]), shift_s=s, sigma_indefinite=float(sigma),
                expected_negative=3)
    return hessian, sigma, info


def _save_problem(path: Path, nodes: int):
    hessian, sigma, info = build_problem(nodes)
    arrays = {}
    for kind, shift in (("spd", 0.0), ("indef", sigma)):
        for v in range(2):
            H = hessian(v, shift)
            if v == 0 and kind == "spd":
                arrays["indptr"], arrays["indices"] = H.indptr, H.indices
            assert np.array_equal(H.indices, arrays["indices"])
            arrays[f"{kind}{v}"] = H.data
    info["nnz"] = int(arrays["indices"].size)
    np.savez(path, **arrays)
    return info


# ------------------------------------------------------------------ the shell's Hessian
#: Intensity of the shell state (just below flat_normal's critical I_c ~ 0.0306).
SHELL_INTENSITY = 0.030
#: Schedule of the run that makes that state (the case's own up to I = 0.025).
SHELL_KEYFRAMES = ("light.keyframes=[{time=0.0,intensity=0.0,psi=0.0,theta=0.0},"
                   "{time=0.025,intensity=0.025,psi=0.0,theta=0.0},"
                   "{time=0.030,intensity=0.030,psi=0.0,theta=0.0}]")
#: Where between lambda_k and lambda_k+1 the shift of the indefinite matrices lies:
#: lambda_k - sigma = -SHELL_GAP_FRACTION (lambda_k+1 - lambda_k), a tiny negative eigenvalue.
SHELL_GAP_FRACTION = 0.01


def _shell_state(nodes: int, state: Path | None, tmp: Path) -> Path:
    """A state.npz of flat_normal on ``nodes`` vertices at SHELL_INTENSITY (run when not given)."""
    if state is not None:
        return state
    out = tmp / "shell_run"
    print(f"running flat_normal ({nodes} vertices) to I = {SHELL_INTENSITY} ...", file=sys.stderr)
    C.run_photoshell(C.FLAT_NORMAL, out, [f"mesh.nodes={nodes}", SHELL_KEYFRAMES])
    return out / "state.npz"


def build_shell_problem(nodes: int, state_file: Path):
    """The shell's Hessians (see the module doc): (arrays for the npz, info)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh

    problem, X, u, t = shell_problem(C.ROOT / C.FLAT_NORMAL, [f"mesh.nodes={nodes}"], state_file)
    pattern = sp.csr_matrix(problem.pattern)
    n = pattern.shape[0]
    H0 = sp.csr_matrix((problem.evaluate(u, t, 2).hessian, pattern.indices, pattern.indptr), shape=(n, n))
    H1 = problem.evaluate(u, t - C.PAPER_STEP, 2).hessian
    lam = np.sort(eigsh(H0.tocsc(), k=3, sigma=0.0, which="LM", return_eigenvectors=False))
    diag = np.flatnonzero(pattern.indices == np.repeat(np.arange(n), np.diff(pattern.indptr)))
    if diag.size != n:
        raise RuntimeError("the Hessian's pattern lacks diagonal entries")
    arrays = {"indptr": pattern.indptr, "indices": pattern.indices, "spd0": H0.data, "spd1": H1}
    sigmas = []
    for k, name in ((0, "indef0"), (1, "indef1")):
        sigma = lam[k] + SHELL_GAP_FRACTION * (lam[k + 1] - lam[k])
        d = H0.data.copy()
        d[diag] -= sigma
        arrays[name] = d
        sigmas.append(float(sigma))
    info = dict(matrix="shell", vertices=int(len(X)), unknowns=int(n), state_intensity=t, smallest_eigenvalues=[float(x) for x in lam],
                diagonal_max=float(np.abs(H0.data[diag]).max()), sigmas=sigmas,
                expected_negative={"spd": 0, "indef": 1, "indef_alt": 2})
    return arrays, info


# ------------------------------------------------------------------ measured-only candidates
class _QdldlCandidate:
    """qdldl: LDL^T without pivoting (AMD). Solver() = ordering + symbolic + numeric; update() = numeric."""

    name = "qdldl"

    def __init__(self, pattern):
        import qdldl

        self._qdldl, self._pattern, self._s = qdldl, sp_csc(pattern), None

    def factorize(self, data):
        A = self._pattern.copy()
        A.data = data
        if self._s is None:
            self._s = self._qdldl.Solver(A)
        else:
            self._s.update(A)

    def solve(self, b):
        return self._s.solve(b)

    def inertia(self):
        d = self._s.factors()[1]
        if not np.all(np.isfinite(d)) or np.any(d == 0):
            return None
        neg = int(np.sum(d < 0))
        return (d.size - neg, neg, 0)

    def close(self):
        self._s = None


class _KvxoptLDLCandidate:
    """CHOLMOD simplicial LDL^T (kvxopt, options['supernodal'] = 0): no pivoting, D's signs."""

    name = "kvxopt-ldl"

    def __init__(self, pattern):
        import kvxopt
        from kvxopt import cholmod

        self._k, self._c = kvxopt, cholmod
        self._n, self._F, self._full = pattern.shape[0], None, sp_csc(pattern)

    def factorize(self, data):
        import scipy.sparse as sp

        A = self._full.copy()
        A.data = data
        low = sp.tril(A, format="coo")
        K = self._k.spmatrix(low.data, low.row.astype(np.int64), low.col.astype(np.int64), (self._n, self._n))
        self._c.options["supernodal"] = 0
        if self._F is None:
            self._F = self._c.symbolic(K, uplo="L")
        try:
            self._c.numeric(K, self._F)
        except (ArithmeticError, ValueError):
            pass   # kvxopt reports the previous call's status (see linear.KvxoptSolver)

    def solve(self, b):
        B = self._k.matrix(np.asfortranarray(b.reshape(self._n, -1)))
        self._c.solve(self._F, B)
        return np.array(B).reshape(b.shape)

    def inertia(self):
        d = self._k.matrix(1.0, (self._n, 1))
        try:
            self._c.solve(self._F, d, sys=6)
        except ArithmeticError:    # broke down (zero pivot)
            return None
        d = 1.0 / np.asarray(d).ravel()
        neg = int(np.sum(d < 0))
        return (d.size - neg, neg, 0)

    def close(self):
        self._F = None


CANDIDATES = {"qdldl": _QdldlCandidate, "kvxopt-ldl": _KvxoptLDLCandidate}


def sp_csc(pattern):
    import scipy.sparse as sp

    return sp.csc_matrix((np.ones(pattern.nnz), pattern.indices, pattern.indptr), shape=pattern.shape)


# ------------------------------------------------------------------ worker
def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def worker(args):
    import scipy.sparse as sp

    from photoshell_cli.solvers import linear

    z = np.load(args.problem)
    n = z["indptr"].size - 1
    pattern = sp.csr_matrix((np.ones(z["indices"].size), z["indices"], z["indptr"]), shape=(n, n))
    kw = {}
    if args.backend == "pardiso":
        linear.set_mkl_threads(args.threads)
        if args.nomatching:
            kw["matching"] = False
    cls = {"pardiso": linear.PardisoSolver, "superlu": linear.SuperLUSolver,
           "cholmod": linear.CholmodSolver, "kvxopt": linear.KvxoptSolver, **CANDIDATES}[args.backend]
    rng = np.random.default_rng(0)
    b = rng.standard_normal(n)
    A0 = sp.csr_matrix((z["spd0"], z["indices"], z["indptr"]), shape=(n, n))
    del A0   # (touch scipy's sparse machinery before the baseline)
    out = {"baseline_rss_mb": round(_rss_mb(), 1)}
    for kind in ("spd", "indef"):
        d0, d1 = z[f"{kind}0"], z[f"{kind}1"]
        t_first, t_num, t_solve, inertia, resid = [], [], [], None, []
        for rep in range(args.repeat):
            t0 = time.perf_counter()
            s = cls(pattern, **kw)
            s.factorize(d0)
            t_first.append(time.perf_counter() - t0)
            for data in (d1, d0):
                t0 = time.perf_counter()
                s.factorize(data)
                t_num.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            x = s.solve(b)
            t_solve.append(time.perf_counter() - t0)
            A = sp.csr_matrix((d0, z["indices"], z["indptr"]), shape=(n, n))
            resid.append(float(np.linalg.norm(A @ x - b) / np.linalg.norm(b)))
            inertia = s.inertia()
            extra = {}
            if args.backend == "pardiso":
                extra = dict(nnz_factor=s.nnz_factor, perturbed_pivots=s.n_perturbed_pivots,
                             matching=s.matching, mkl_threads=linear.get_mkl_threads())
            elif args.backend == "superlu":
                extra = dict(nnz_factor=s.nnz_factor)
            elif args.backend == "kvxopt":
                extra = dict(fallbacks=s.n_fallbacks)
            # the inertia of the second matrix of the kind (d0 was factorised last)
            s.factorize(d1)
            inertia_alt = s.inertia()
            s.close()
            del s
        out[kind] = dict(first_factorize=statistics.median(t_first),
                         numeric_factorize=statistics.median(t_num),
                         solve=statistics.median(t_solve),
                         all_first=t_first, all_numeric=t_num, all_solve=t_solve,
                         residual=max(resid), inertia=list(inertia) if inertia else None,
                         inertia_alt=list(inertia_alt) if inertia_alt else None, **extra)
    out["peak_rss_mb"] = round(_rss_mb(), 1)
    print(json.dumps(out))


# ------------------------------------------------------------------ driver
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=12417)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path, default=RESULTS / "linear.json")
    ap.add_argument("--backends", default=None, help="comma list (default: all available)")
    ap.add_argument("--matrix", choices=("synthetic", "shell"), default="synthetic",
                    help="the bending-like test matrix, or the shell's Hessian (module doc)")
    ap.add_argument("--state", type=Path, default=None,
                    help="with --matrix shell: a state.npz of flat_normal on --nodes vertices")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--backend", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--nomatching", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--problem", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args)

    from photoshell_cli.solvers.linear import available_backends

    import importlib.util

    avail = available_backends() + [c for c, mod in (("qdldl", "qdldl"), ("kvxopt-ldl", "kvxopt"))
                                    if importlib.util.find_spec(mod) is not None]
    wanted = args.backends.split(",") if args.backends else ["pardiso", "kvxopt", "cholmod", "superlu"]
    configs = []
    for b in wanted:
        if b not in avail:
            print(f"skipping {b}: not available here", file=sys.stderr)
            continue
        if b == "pardiso":
            configs += [("pardiso", 1, False), ("pardiso", 2, False), ("pardiso", 2, True)]
        else:
            configs.append((b, 1, False))

    header = C.record("linear")
    with tempfile.TemporaryDirectory() as tmp:
        prob = Path(tmp) / "problem.npz"
        t0 = time.perf_counter()
        if args.matrix == "shell":
            state = _shell_state(args.nodes, args.state, Path(tmp))
            t0 = time.perf_counter()
            arrays, info = build_shell_problem(args.nodes, state)
            info["nnz"] = int(arrays["indices"].size)
            np.savez(prob, **arrays)
        else:
            info = _save_problem(prob, args.nodes)
        info["build_seconds"] = round(time.perf_counter() - t0, 2)
        print(f"matrix: {info['unknowns']} unknowns, nnz {info['nnz']} "
              f"({info['vertices']} vertices), built in {info['build_seconds']} s", file=sys.stderr)
        results = []
        for backend, threads, nomatch in configs:
            label = backend + (f" ({threads} thr{', no matching' if nomatch else ''})"
                               if backend == "pardiso" else "")
            env = dict(os.environ, MKL_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
            cmd = [sys.executable, "-m", "benchmarks.bench_linear", "--worker", "--backend", backend, "--threads",
                   str(threads), "--problem", str(prob), "--repeat", str(args.repeat)]
            if nomatch:
                cmd.append("--nomatching")
            print(f"running {label} ...", file=sys.stderr)
            p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=C.ROOT)
            if p.returncode != 0:
                print(p.stderr, file=sys.stderr)
                results.append(dict(label=label, backend=backend, threads=threads, error=p.stderr[-2000:]))
                continue
            r = json.loads(p.stdout.strip().splitlines()[-1])
            results.append(dict(label=label, backend=backend, threads=threads,
                                matching=not nomatch if backend == "pardiso" else None, **r))

    report = {**header, "matrix": info, "repeat": args.repeat, "results": results}
    C.save(args.out, report)

    print(f"\n{info['unknowns']} unknowns, nnz {info['nnz']}; median of {args.repeat}; "
          f"{C.machine_line(report['machine'])}\n")
    print("| backend | matrix | first factorize (s) | numeric factorize (s) | solve (s) "
          "| rel. residual | inertia (+,-,0) | inertia, 2nd matrix | nnz(factor) | peak RSS - baseline (MB) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        if "error" in r:
            print(f"| {r['label']} | - | error | | | | | | | |")
            continue
        for kind in ("spd", "indef"):
            k = r[kind]
            inert = ",".join(map(str, k["inertia"])) if k["inertia"] else "n/a"
            alt = ",".join(map(str, k["inertia_alt"])) if k.get("inertia_alt") else "n/a"
            print(f"| {r['label']} | {kind} | {k['first_factorize']:.3f} | {k['numeric_factorize']:.3f} "
                  f"| {k['solve']:.4f} | {k['residual']:.1e} | {inert} | {alt} | {k.get('nnz_factor', '')} "
                  f"| {r['peak_rss_mb'] - r['baseline_rss_mb']:.0f} |")
    print(f"\nwritten {C.rel(args.out)}")


if __name__ == "__main__":
    main()
