"""``photoshell mesh CASE [-o FILE] [--set key=value ...]``: build a case's
mesh, print its quality, optionally write it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ._common import CaseArg, SetOpt, error_boundary


def describe(case) -> str:
    """One line saying where the case's mesh comes from."""
    d = case.data
    if d["mesh"].get("file"):
        return f"file {d['mesh']['file']}"
    g = d["geometry"]
    shape = g["shape"]
    if shape == "rectangle":
        return f"rectangle {g['width']:g} x {g['height']:g}, {d['mesh']['nodes']} nodes wanted"
    text = f"{shape}, radius {g['radius']:g}"
    if shape in ("spherical_cap", "cylindrical_shell"):
        text += f", curvature radius {g['curvature_radius']:g}"
    if shape == "cylindrical_shell":
        text += f", axis {g['axis']:g} deg"
    return text + f", {d['mesh']['nodes']} nodes wanted"


def quality_lines(vertices, triangles) -> list[tuple[str, str]]:
    """(label, value) rows of the report."""
    import numpy as np

    from ..mesh.quality import boundary_loops, mesh_quality

    q = mesh_quality(vertices, triangles)
    rows = [
        ("vertices", f"{q['vertices']}"),
        ("triangles", f"{q['triangles']}"),
        ("min angle", f"{q['min_angle_deg']:.2f} deg"),
        ("max angle", f"{q['max_angle_deg']:.2f} deg"),
        ("edge length", f"{q['edge_length_min']:.4g} .. {q['edge_length_max']:.4g} "
                        f"(mean {q['edge_length_mean']:.4g})"),
        ("area", f"{q['area']:.6g}"),
        ("boundary length", f"{q['boundary_length']:.6g}"),
        ("boundary loops", f"{boundary_loops(triangles)}"),
        ("Euler characteristic", f"{q['euler_characteristic']}"),
    ]
    z = np.abs(np.asarray(vertices)[:, 2])
    if z.max() > 0.0:
        rows.append(("max |z|", f"{z.max():.6g}"))
    return rows


@error_boundary
def mesh_command(
    case: CaseArg,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="Write the mesh to FILE; the format follows the extension "
        "(.vtu, .msh, .obj, .stl, .xdmf, .ply, .vtk, ...).", metavar="FILE",
        show_default=False)] = None,
    set_: SetOpt = None,
):
    """Build a case's mesh (from its geometry section or mesh.file), print its quality and
    optionally write it."""
    from ..case import load_case
    from ..errors import MeshError, OutputError
    from ..mesh.io import output_format, write_mesh
    from ..mesh.build import build_mesh

    if output is not None:
        try:
            output_format(output)  # before the (possibly long) build
        except MeshError as exc:
            raise OutputError(f"--output: {exc}") from None
    from ..case.load import Case
    from ..case.units import model_data
    from ..mesh.build import mesh_scale

    loaded = load_case(case, list(set_ or []))
    vertices, triangles = build_mesh(Case(model_data(loaded.data), loaded.source))
    rows = [("mesh", describe(loaded))] + quality_lines(vertices, triangles)
    if output is not None:
        # in the case's own length unit (metres with [units]), so the case reads it back as it is
        write_mesh(output, vertices / mesh_scale(loaded.data), triangles)
        rows.append(("written", str(output)))
    width = max(len(label) for label, _ in rows)
    typer.echo("\n".join(f"{label:<{width}}  {value}" for label, value in rows))
