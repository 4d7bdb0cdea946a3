"""Reading and writing triangle meshes through meshio.

This is the only module that uses meshio, and it imports it inside the
functions, so importing :mod:`photoshell_cli.mesh.io` costs nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from photoshell_cli.errors import MeshError, OutputError
from photoshell_cli.mesh.quality import check_mesh

__all__ = ["output_format", "read_mesh", "write_mesh"]

# Cells that may accompany the triangles and are ignored (gmsh physical
# points and boundary lines, for instance).
_IGNORED_CELLS = {"vertex", "line", "line3"}
# meshio lists several formats for some extensions and takes the first; pick
# the one people mean.
_PREFERRED_FORMAT = {".msh": "gmsh"}


def _suffix(path: Path) -> str:
    """Longest known extension of ``path`` ('.vol.gz' before '.gz'), lower case."""
    import meshio

    suffixes = [s.lower() for s in path.suffixes]
    for i in range(len(suffixes)):
        ext = "".join(suffixes[i:])
        if ext in meshio.extension_to_filetypes:
            return ext
    return ""


def _known_suffix(p: Path) -> str:
    """``p``'s mesh extension; :class:`MeshError` naming the path and the known ones if none."""
    import meshio

    ext = _suffix(p)
    if not ext:
        known = ", ".join(sorted(meshio.extension_to_filetypes))
        raise MeshError(f"{p}: unknown mesh file extension {''.join(p.suffixes) or '(none)'!r} (known: {known})")
    return ext


def _reason(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _meshio_read(p: Path):
    """meshio.read without its side effects: for a file it cannot parse,
    meshio.read prints and calls sys.exit(1); call the readers directly."""
    import contextlib
    import io as _stdio

    import meshio

    ext = _known_suffix(p)
    try:
        from meshio._helpers import reader_map
    except ImportError:  # pragma: no cover - meshio reorganised
        reader_map = {}
    reasons = []
    for fmt in meshio.extension_to_filetypes[ext]:
        try:
            with contextlib.redirect_stdout(_stdio.StringIO()), np.errstate(all="ignore"):
                if fmt in reader_map:
                    return reader_map[fmt](str(p))
                return meshio.read(p, file_format=fmt)  # pragma: no cover
        except (Exception, SystemExit) as exc:  # meshio raises many types
            reasons.append(f"as {fmt}: {_reason(exc)}")
    raise MeshError(f"{p}: cannot read mesh ({'; '.join(reasons)})")


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh from any file meshio reads (.msh, .vtu, .vtk,
    .obj, .stl, .ply, .off, .xdmf, ...).

    Only triangle cells are used; points, lines and vertices (e.g. gmsh
    boundary tags) are ignored; any other surface or volume cell type is an
    error. 2D points get z = 0. The result then goes through
    :func:`~photoshell_cli.mesh.quality.check_mesh` (unreferenced points
    dropped, orientation made consistent, defects reported).

    Returns ``(vertices (n, 3) float64, triangles (m, 3) int64)``; raises
    :class:`MeshError` naming ``path`` if the file is missing, unreadable,
    holds no triangles or fails the check.
    """
    p = Path(path)
    if not p.exists():
        raise MeshError(f"{p}: mesh file not found")
    if p.is_dir():
        raise MeshError(f"{p}: is a folder, not a mesh file")
    mesh = _meshio_read(p)

    blocks = []
    others = set()
    for block in mesh.cells:
        if block.type == "triangle":
            blocks.append(np.asarray(block.data, dtype=np.int64).reshape(-1, 3))
        elif block.type not in _IGNORED_CELLS and len(block.data):
            others.add(block.type)
    if others:
        raise MeshError(
            f"{p}: has {', '.join(sorted(others))} cells; photoshell needs a surface "
            "mesh of linear triangles only"
        )
    if not blocks or sum(len(b) for b in blocks) == 0:
        found = sorted({b.type for b in mesh.cells}) or ["none"]
        raise MeshError(f"{p}: contains no triangle cells (cell types found: {', '.join(found)})")
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise MeshError(f"{p}: points must have 2 or 3 coordinates, got shape {points.shape}")
    return check_mesh(points, np.concatenate(blocks), source=str(p))


def output_format(path) -> str:
    """The meshio format :func:`write_mesh` uses for ``path`` (from its
    extension, e.g. ``"vtu"``, ``"gmsh"`` for .msh); :class:`MeshError` naming
    the path and the extensions allowed if there is none."""
    import meshio

    p = Path(path)
    ext = _known_suffix(p)
    return _PREFERRED_FORMAT.get(ext, meshio.extension_to_filetypes[ext][0])


def write_mesh(path, vertices, triangles, cell_data=None) -> None:
    """Write a triangle mesh; the format follows the extension (.vtu, .vtk,
    .obj, .stl, .ply, .off, .msh (binary gmsh 4.1), .xdmf, ...).

    ``cell_data`` maps names to per-triangle arrays of length ``m`` (any
    trailing shape); formats that cannot hold cell data (e.g. .obj, .stl)
    drop it. Raises :class:`MeshError` for an unknown extension or arrays of
    the wrong shape, :class:`~photoshell_cli.errors.OutputError` if the file
    cannot be written.
    """
    import meshio

    p = Path(path)
    fmt = output_format(p)
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] not in (2, 3):
        raise MeshError(f"{p}: vertices must be an (n, 3) array, got shape {v.shape}")
    if v.shape[1] == 2:
        v = np.column_stack((v, np.zeros(len(v))))
    t = np.asarray(triangles)
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise MeshError(f"{p}: triangles must be an (m, 3) integer array, got shape {t.shape}")
    # (PLY holds 32-bit indices; meshio would print a warning and cast)
    t = t.astype(np.int32 if fmt == "ply" and len(v) < 2**31 else np.int64)
    data = {}
    for name, values in (cell_data or {}).items():
        arr = np.asarray(values)
        if arr.ndim == 0 or len(arr) != len(t):
            raise MeshError(
                f"{p}: cell_data[{name!r}] must have one value per triangle "
                f"({len(t)}), got shape {arr.shape}"
            )
        data[str(name)] = [arr]
    mesh = meshio.Mesh(v, [("triangle", t)], cell_data=data)
    try:
        # (gmsh: meshio's default binary 4.1; its ASCII variant with cell data
        # does not read back)
        if _suffix(p) in _PREFERRED_FORMAT:
            mesh.write(p, file_format=fmt)
        else:  # meshio also handles compression (.vol.gz) from the name
            mesh.write(p)
    except OSError as exc:
        raise OutputError(f"{p}: cannot write mesh ({exc.strerror or exc})") from None
