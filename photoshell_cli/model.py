"""The discrete shell: rest data, boundary conditions, light, and evaluation.

:class:`ShellModel` owns everything that is fixed for a run (mesh, rest data,
sparsity pattern) and evaluates the energy, gradient and Hessian on the free
unknowns for the current light. Terms a case does not use are not built:
without springs the spring kernel is never called (so never compiled); a flat
reference passes ``bbar=None`` and zero intensity passes ``Im=None``, which
numba compiles as specialisations with those terms pruned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import assembly
from .mesh.topology import bending_stencils

#: A reference second fundamental form below this (relative to 1 / edge length)
#: is treated as exactly flat, and the reference-curvature term is dropped.
FLAT_REFERENCE_TOLERANCE = 1e-12


def light_direction(psi_deg: float, theta_deg: float) -> np.ndarray:
    """Propagation direction ``m = (sin psi cos theta, sin psi sin theta, -cos psi)``."""
    psi = math.radians(psi_deg)
    theta = math.radians(theta_deg)
    return np.array([math.sin(psi) * math.cos(theta), math.sin(psi) * math.sin(theta), -math.cos(psi)])


def material_constants(young: float, poisson: float) -> assembly.Material:
    """The three moduli of MODEL.md's energy."""
    return assembly.Material(
        mu=young / (4.0 * (1.0 + poisson)),
        lam=young * poisson / (2.0 * (1.0 - poisson**2)),
        c2=young / (2.0 * (1.0 + poisson)),
    )


def unit_spontaneous_curvature(E1, E2, P, director):
    """``K0 = abar^-1 [E_i . kappa0 E_j]`` per face (F, 2, 2).

    ``director`` is ``None`` (isotropic: ``K0 = Id``) or (F, 3) unit vectors in
    each reference triangle's plane; ``kappa0 = d d - 1/2 dperp dperp``.
    """
    n_faces = len(E1)
    if director is None:
        return np.broadcast_to(np.eye(2), (n_faces, 2, 2)).copy()
    normal = np.cross(E1, E2)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    d = director - np.sum(director * normal, axis=1)[:, None] * normal
    d /= np.linalg.norm(d, axis=1)[:, None]
    dperp = np.cross(normal, d)
    E = np.stack([E1, E2], axis=1)  # (F, 2, 3)
    Ed = np.einsum("fik,fk->fi", E, d)
    Ep = np.einsum("fik,fk->fi", E, dperp)
    M = np.einsum("fi,fj->fij", Ed, Ed) - 0.5 * np.einsum("fi,fj->fij", Ep, Ep)
    return np.einsum("fij,fjk->fik", P, M)


@dataclass
class Evaluation:
    """Energy parts and derivatives at one state (free unknowns)."""

    energy: float
    stretching: float
    bending: float
    springs: float
    gradient: np.ndarray | None = None
    force_scale: np.ndarray | None = None  # sum of |element contributions| per unknown
    hessian_data: np.ndarray | None = None


@dataclass
class ShellModel:
    """A shell on a triangle mesh with its boundary conditions.

    ``vertices`` (N, 3) reference positions, ``triangles`` (F, 3) int64,
    ``clamped`` (N,) bool, ``springs`` optional ``(vertices, stiffness)``.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    thickness: float
    young: float
    poisson: float
    clamped: np.ndarray
    director: np.ndarray | None = None
    spring_vertices: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    spring_stiffness: float = 0.0

    def __post_init__(self):
        X = np.ascontiguousarray(self.vertices, dtype=np.float64)
        tri = np.ascontiguousarray(self.triangles, dtype=np.int64)
        self.vertices = X
        self.triangles = tri
        self.stencil = bending_stencils(tri)
        E1 = X[tri[:, 1]] - X[tri[:, 0]]
        E2 = X[tri[:, 2]] - X[tri[:, 0]]
        abar = np.empty((len(tri), 2, 2))
        abar[:, 0, 0] = np.sum(E1 * E1, axis=1)
        abar[:, 1, 1] = np.sum(E2 * E2, axis=1)
        abar[:, 0, 1] = abar[:, 1, 0] = np.sum(E1 * E2, axis=1)
        det_abar = abar[:, 0, 0] * abar[:, 1, 1] - abar[:, 0, 1] ** 2
        P = np.empty_like(abar)
        P[:, 0, 0] = abar[:, 1, 1] / det_abar
        P[:, 1, 1] = abar[:, 0, 0] / det_abar
        P[:, 0, 1] = P[:, 1, 0] = -abar[:, 0, 1] / det_abar
        self.area = 0.5 * np.sqrt(det_abar)
        t = self.thickness
        self.rest = assembly.Rest(
            E1=E1, E2=E2, P=P, det_abar=det_abar,
            K0=unit_spontaneous_curvature(E1, E2, P, self.director),
            stretch_coef=self.area * t / 4.0,
            bend_coef=self.area * t**3 / 12.0,
            interior=(self.stencil[:, 3:] >= 0).astype(np.uint8),
        )
        self.material = material_constants(self.young, self.poisson)
        clamped = np.asarray(self.clamped, dtype=bool)
        self.clamped = clamped
        free = np.full(len(X), -1, dtype=np.int64)
        free[~clamped] = np.arange(int((~clamped).sum()))
        self.free_vertices = np.flatnonzero(~clamped)
        self.spring_vertices = np.asarray(self.spring_vertices, dtype=np.int64)
        if self.spring_stiffness == 0.0:
            self.spring_vertices = np.empty(0, np.int64)
        self.pattern = assembly.build_pattern(self.stencil, free, self.spring_vertices)
        self.bbar = self._reference_curvature()
        self.set_light(0.0, 0.0, 0.0)

    # -- set-up ------------------------------------------------------------------
    def _reference_curvature(self):
        B = np.empty((len(self.triangles), 2, 2))
        assembly.curvature_fields(self.vertices, np.zeros_like(self.vertices), self.stencil,
                                  self.rest, B)
        h = float(np.median(np.sqrt(self.rest.det_abar)) ** 0.5)  # typical edge length
        if np.max(np.abs(B)) <= FLAT_REFERENCE_TOLERANCE * h:
            return None
        return B

    def terms(self) -> list[str]:
        """The energy terms this model assembles."""
        out = ["stretching", "bending", "light"]
        if self.bbar is not None:
            out.append("reference_curvature")
        if self.director is not None:
            out.append("director")
        if len(self.spring_vertices):
            out.append("springs")
        return out

    @property
    def n_dofs(self) -> int:
        return self.pattern.n_dofs

    def set_light(self, intensity: float, psi_deg: float, theta_deg: float) -> None:
        """Set the light for subsequent evaluations (``I = 0`` prunes the light term)."""
        self.intensity = float(intensity)
        self.direction = light_direction(psi_deg, theta_deg)
        self.Im = None if intensity == 0.0 else self.intensity * self.direction

    def displacement(self, u_free: np.ndarray) -> np.ndarray:
        """Full (N, 3) displacement from the free unknowns (clamped vertices: 0)."""
        U = np.zeros_like(self.vertices)
        U[self.free_vertices] = u_free.reshape(-1, 3)
        return U

    # -- evaluation --------------------------------------------------------------
    def evaluate(self, u_free: np.ndarray, order: int = 2) -> Evaluation:
        """Energy (and gradient for ``order >= 1``, Hessian data for ``order == 2``)."""
        U = self.displacement(u_free)
        n = self.n_dofs
        pat = self.pattern
        grad = np.zeros(n)
        fabs = np.zeros(n)
        data = np.zeros(len(pat.indices)) if order >= 2 else np.zeros(0)
        F = len(self.triangles)
        dens_s = np.empty(F)
        dens_b = np.empty(F)
        Es = assembly.assemble_stretching(self.vertices, U, self.stencil, self.rest, self.material,
                                          pat.free, pat.block, pat.indptr, order, grad, fabs, data, dens_s)
        Eb = assembly.assemble_bending(self.vertices, U, self.stencil, self.rest, self.material,
                                       self.bbar, self.Im, pat.free, pat.block, pat.indptr, order,
                                       grad, fabs, data, dens_b)
        Ek = 0.0
        if len(self.spring_vertices):
            Ek = assembly.assemble_springs(U, self.spring_vertices, float(self.spring_stiffness),
                                           pat.free, pat.spring_block, pat.indptr, order, grad, fabs, data)
        ev = Evaluation(energy=Es + Eb + Ek, stretching=Es, bending=Eb, springs=Ek)
        if order >= 1:
            ev.gradient = grad
            ev.force_scale = fabs
        if order >= 2:
            ev.hessian_data = data
        return ev

    def energy(self, u_free: np.ndarray) -> float:
        return self.evaluate(u_free, order=0).energy

    def hessian_matrix(self, data: np.ndarray):
        """The CSR matrix for Hessian ``data`` (scipy imported here only)."""
        import scipy.sparse as sp

        n = self.n_dofs
        return sp.csr_matrix((data, self.pattern.indices, self.pattern.indptr), shape=(n, n))

    def fields(self, u_free: np.ndarray) -> dict[str, np.ndarray]:
        """Per-face output fields at a state (see docs/output.md)."""
        U = self.displacement(u_free)
        F = len(self.triangles)
        B = np.empty((F, 2, 2))
        assembly.curvature_fields(self.vertices, U, self.stencil, self.rest, B)
        Hc = np.einsum("fij,fjk->fik", self.rest.P, B)
        ev_s = np.empty(F)
        ev_b = np.empty(F)
        pat = self.pattern
        z = np.zeros(0)
        assembly.assemble_stretching(self.vertices, U, self.stencil, self.rest, self.material,
                                     pat.free, pat.block, pat.indptr, 0, z, z, z, ev_s)
        assembly.assemble_bending(self.vertices, U, self.stencil, self.rest, self.material,
                                  self.bbar, self.Im, pat.free, pat.block, pat.indptr, 0, z, z, z, ev_b)
        # principal curvatures: eigenvalues of abar^-1 b (similar to a symmetric matrix)
        tr = Hc[:, 0, 0] + Hc[:, 1, 1]
        det = Hc[:, 0, 0] * Hc[:, 1, 1] - Hc[:, 0, 1] * Hc[:, 1, 0]
        disc = np.sqrt(np.maximum(0.25 * tr**2 - det, 0.0))
        k1 = 0.5 * tr + disc
        k2 = 0.5 * tr - disc
        r = self.vertices + U
        tri = self.triangles
        normal = np.cross(r[tri[:, 1]] - r[tri[:, 0]], r[tri[:, 2]] - r[tri[:, 0]])
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        m_dot_n = normal @ self.direction
        kappa = self.tensor_xy((self.intensity * m_dot_n)[:, None, None] * self.rest.K0)
        return {
            "mean_curvature": 0.5 * tr,
            "gaussian_curvature": det,
            "principal_curvatures": np.stack([k1, k2], axis=1),
            "curvature_tensor": self.tensor_xy(Hc),
            "spontaneous_curvature": kappa,
            "m_dot_n": m_dot_n,
            "stretch_energy_density": self.thickness / 4.0 * ev_s,
            "bending_energy_density": self.thickness**3 / 12.0 * ev_b,
        }

    def mean_curvature_tensor(self, u_free: np.ndarray) -> np.ndarray:
        """Area-averaged curvature tensor (xx, yy, xy) in the reference x-y frame."""
        U = self.displacement(u_free)
        B = np.empty((len(self.triangles), 2, 2))
        assembly.curvature_fields(self.vertices, U, self.stencil, self.rest, B)
        Hc = np.einsum("fij,fjk->fik", self.rest.P, B)
        return self.area @ self.tensor_xy(Hc) / self.area.sum()

    def tensor_xy(self, K):
        """Components (xx, yy, xy) in the reference x-y frame of per-face mixed
        tensors ``K`` (F, 2, 2) given in the covariant basis ``(E1, E2)``.

        The tensor is ``E K abar^-1 E^T`` with ``E = [E1 E2]`` (3 x 2); its x-y
        block is exact for a flat reference in the x-y plane and the projection
        onto that plane for a curved one."""
        E = np.stack([self.rest.E1, self.rest.E2], axis=2)  # (F, 3, 2)
        T = np.einsum("fai,fij,fjk,fbk->fab", E, K, self.rest.P, E)
        return np.stack([T[:, 0, 0], T[:, 1, 1], 0.5 * (T[:, 0, 1] + T[:, 1, 0])], axis=1)
