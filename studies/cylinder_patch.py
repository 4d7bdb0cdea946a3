"""The cylinder isometry patch test under mesh refinement (not a timing).

    python -m studies.cylinder_patch [--nodes 1000,3000,12417,50000] [--angles 0,30,60,90]
    python -m studies.cylinder_patch --nodes 12417 --angles 0:180:15

Rolls the built-in disc onto a cylinder of radius rho = 2 (an isometry) with
its axis at several in-plane angles and compares the discrete bending energy
with D A / (2 rho^2), D = Y t^3 / (12 (1 - nu^2)). The built-in disc is rolled
by ``generate.cylindrical_shell`` (the mesh of the cylindrical-shell scenes),
the hexagonal comparison mesh by the same formula. ``--angles`` is a comma
list or ``start:stop:step`` (stop excluded); the last column names the angle
with the largest error. Also reports the scatter of the per-triangle principal
curvatures on interior triangles (std / 1/rho, at the last angle). The
paper's mid-edge-average bending is not convergent on every mesh family: the
scatter does not fall with refinement and the energy error does not vanish.
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def rolled(X, rho, axis_deg):
    a = math.radians(axis_deg)
    t = np.array([math.cos(a), math.sin(a), 0.0])
    p = np.array([-math.sin(a), math.cos(a), 0.0])
    along, across = X @ t, X @ p
    return (along[:, None] * t + (rho * np.sin(across / rho))[:, None] * p
            + (rho * (1 - np.cos(across / rho)))[:, None] * np.array([0.0, 0.0, 1.0]))


def hex_disc(n):
    """For comparison only: a hexagonal lattice clipped to the unit disc plus a
    ring of boundary points, Delaunay-triangulated (no smoothing; its boundary
    triangles are not quality-controlled like the built-in mesh's)."""
    from scipy.spatial import Delaunay

    h = math.sqrt(math.pi / (n * math.sqrt(3) / 2))
    m = int(1.2 / h) + 2
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    p = np.c_[((i + 0.5 * j) * h).ravel(), (j * h * math.sqrt(3) / 2).ravel()]
    p = p[np.hypot(p[:, 0], p[:, 1]) < 1 - 0.6 * h]
    nb = int(round(2 * math.pi / h))
    a = 2 * math.pi * np.arange(nb) / nb
    p = np.vstack([p, np.c_[np.cos(a), np.sin(a)]])
    tri = Delaunay(p).simplices
    X = np.c_[p, np.zeros(len(p))]
    area = np.cross(X[tri[:, 1]] - X[tri[:, 0]], X[tri[:, 2]] - X[tri[:, 0]])[:, 2]
    tri = tri[np.abs(area) > 1e-12]
    area = area[np.abs(area) > 1e-12]
    tri[area < 0] = tri[area < 0][:, [0, 2, 1]]
    return X, tri


def parse_angles(text):
    """'0,30,60' or 'start:stop:step' (stop excluded) -> list of degrees."""
    if ":" in text:
        start, stop, step = (float(v) for v in text.split(":"))
        n = math.ceil((stop - start) / step - 1e-9)
        return [start + i * step for i in range(max(n, 0))]
    return [float(a) for a in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="1000,3000,12417,50000")
    ap.add_argument("--angles", default="0,30,60,90",
                    help="axis angles in degrees: a comma list or start:stop:step")
    ap.add_argument("--mesh", choices=("builtin", "hex"), default="builtin",
                    help="the built-in disc, or a clipped hexagonal lattice for comparison")
    args = ap.parse_args(argv)
    from photoshell_cli.mesh.generate import cylindrical_shell, disc
    from photoshell_cli.shell.light import DARK
    from photoshell_cli.shell.model import ShellModel

    t, nu, rho = 0.01, 0.3, 2.0
    angles = parse_angles(args.angles)
    print("| nodes | " + " | ".join(f"energy error at {a:g} deg" for a in angles)
          + " | curvature scatter (std rho) | worst angle |")
    print("|---" * (len(angles) + 3) + "|")
    for n in (int(v) for v in args.nodes.split(",")):
        builtin = args.mesh == "builtin"
        X, T = disc(1.0, n) if builtin else hex_disc(n)
        model = ShellModel(X, T, t, 1.0, nu, np.zeros(len(X), bool))
        D = t**3 / (12 * (1 - nu**2))
        exact = D * model.area.sum() / (2 * rho**2)
        errs = []
        for a in angles:
            # Rc = -rho: the edges rise toward +z, like rolled()
            r = cylindrical_shell(1.0, -rho, a, n)[0] if builtin else rolled(X, rho, a)
            u = (r - X).ravel()
            errs.append(model.evaluate(u, DARK, 0).parts["bending"] / exact - 1)
        f = model.fields(u)
        interior = np.all(model.stencil[:, 3:] >= 0, axis=1)
        scatter = float(np.std(f["principal_curvatures"][interior, 0]) * rho)
        worst = int(np.argmax(np.abs(errs)))
        print(f"| {len(X)} | " + " | ".join(f"{100 * e:+.2f} %" for e in errs)
              + f" | {scatter:.3f} | {angles[worst]:g} deg ({100 * errs[worst]:+.2f} %) |")


if __name__ == "__main__":
    main()
