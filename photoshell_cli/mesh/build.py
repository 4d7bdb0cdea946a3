"""A case's mesh: its ``mesh.file``, or the generator of its ``geometry.shape``."""

from __future__ import annotations

import numpy as np

from ..errors import CaseError, MeshError
from . import generate
from .io import read_mesh


def mesh_scale(data: dict) -> float:
    """The factor a mesh file's coordinates are multiplied by (``1 / units.length``: a file
    in metres becomes a mesh in units of the case's length; 1 without ``[units]``)."""
    units = data.get("units")
    return 1.0 if units is None else 1.0 / float(units["length"])


def _disc(g, m):
    return generate.disc(g["radius"], m["nodes"], m["rim_grading"])


def _rectangle(g, m):
    return generate.rectangle(g["width"], g["height"], m["nodes"])


def _spherical_cap(g, m):
    return generate.spherical_cap(g["radius"], g["curvature_radius"], m["nodes"], m["rim_grading"])


def _cylindrical_shell(g, m):
    return generate.cylindrical_shell(g["radius"], g["curvature_radius"], g["axis"], m["nodes"], m["rim_grading"])


#: ``geometry.shape`` -> the generator of its mesh from the geometry and mesh tables.
GENERATORS = {"disc": _disc, "rectangle": _rectangle, "spherical_cap": _spherical_cap,
              "cylindrical_shell": _cylindrical_shell}


def build_mesh(case) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and triangles (F, 3) of a loaded case's mesh."""
    d = case.data
    if d["mesh"].get("file"):
        try:
            vertices, triangles = read_mesh(d["mesh"]["file"])
        except MeshError as exc:
            raise MeshError(f"{case.source}: mesh.file: {exc}") from None
        scale = mesh_scale(d)
        return (vertices * scale if scale != 1.0 else vertices), triangles
    g = d["geometry"]
    try:
        generator = GENERATORS[g["shape"]]
    except KeyError:
        raise CaseError(f"unknown shape, got {g['shape']!r}", file=case.source, key="geometry.shape") from None
    return generator(g, d["mesh"])
