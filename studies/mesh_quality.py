"""Quality of the generated meshes: the numbers in docs/guide/meshes.md.

    python -m studies.mesh_quality            # the table (disc and rectangle)
    python -m studies.mesh_quality --sweep    # + dense sweep behind MIN_ANGLE_DEG
    python -m studies.mesh_quality --curved   # + spherical cap / cylindrical shell sweep
    python -m studies.mesh_quality --nodes 100 300   # the table at these sizes only
    python -m studies.mesh_quality --grading  # + the rim-graded disc (mesh.rim_grading)

Columns: nodes requested, vertices produced, min/max angle (degrees), the
isotropy error max|sum(t t^T)/n - I/2| over unit edge vectors t (0 = no
preferred direction; the hexagonal/structured-grid value would be 0 / 0.17),
the same tensor's radial component minus 1/2 in the local polar frame (a
radial/tangential bias of the ring layout; '-' when the mesh is too small to
measure it), and the wall time to build (the first row includes importing
scipy); the machine they were measured on is printed under the table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from studies import lab as C

from photoshell_cli.mesh.generate import (
    MIN_ANGLE_DEG,
    cylindrical_shell,
    disc,
    rectangle,
    spherical_cap,
)
from photoshell_cli.mesh.quality import mesh_quality

NODES = (100, 300, 1000, 3000, 12417, 50000)


def isotropy_error(vertices, triangles) -> float:
    e = np.unique(np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    t = vertices[e[:, 1], :2] - vertices[e[:, 0], :2]
    t /= np.linalg.norm(t, axis=1)[:, None]
    return float(np.abs(t.T @ t / len(t) - 0.5 * np.eye(2)).max())


def polar_anisotropy(vertices, triangles, distance_to_boundary) -> float:
    """M_rr - 1/2 in the local polar frame, edges > 3 spacings from the centre
    and the boundary: the ring layout's possible local radial/tangential bias."""
    e = np.unique(np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    d = vertices[e[:, 1], :2] - vertices[e[:, 0], :2]
    length = np.linalg.norm(d, axis=1)
    h = length.mean()
    m = 0.5 * (vertices[e[:, 1], :2] + vertices[e[:, 0], :2])
    sel = (np.hypot(m[:, 0], m[:, 1]) > 3 * h) & (distance_to_boundary(m) > 3 * h)
    psi = np.arctan2(d[:, 1], d[:, 0]) - np.arctan2(m[:, 1], m[:, 0])
    if sel.sum() < 1000:  # too few rings away from centre and boundary to mean much
        return float("nan")
    return float(0.5 * np.cos(2 * psi[sel]).mean())


def row(name, build):
    t0 = time.perf_counter()
    v, t = build()
    dt = time.perf_counter() - t0
    q = mesh_quality(v, t)
    return q, dt, isotropy_error(v, t), v, t


def table(nodes=NODES) -> None:
    print("| mesh | nodes | vertices | triangles | min angle | max angle "
          "| isotropy err | local M_rr - 1/2 | build time |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    meshes = (
        ("disc r=1", lambda n: disc(1.0, n), lambda m: 1.0 - np.hypot(m[:, 0], m[:, 1])),
        ("rectangle 2x1", lambda n: rectangle(2.0, 1.0, n),
         lambda m: np.minimum(1.0 - np.abs(m[:, 0]), 0.5 - np.abs(m[:, 1]))),
    )
    for name, build, dist in meshes:
        for n in nodes:
            q, dt, iso, v, t = row(name, lambda: build(n))
            loc = polar_anisotropy(v, t, dist)
            print(
                f"| {name} | {n} | {q['vertices']} | {q['triangles']} | {q['min_angle_deg']:.1f} | "
                f"{q['max_angle_deg']:.1f} | {iso:.4f} | {'-' if loc != loc else f'{loc:+.4f}'} | {dt:.2f} s |"
            )
    print(f"\nBuild times on {C.machine_line(C.machine_info())}.")


def sweep() -> None:
    worst = {}
    counts = sorted(set(np.unique(np.round(np.geomspace(20, 20000, 160)).astype(int))))
    for n in counts:
        v, t = disc(1.0, n)
        q = mesh_quality(v, t)
        worst.setdefault("disc", []).append(
            (q["min_angle_deg"], n, abs(q["vertices"] - n) / n, q["max_angle_deg"]))
    for w, h in ((1, 1), (1.5, 1), (2, 1), (3, 1), (5, 1), (10, 1), (1, 3)):
        for n in counts[::4]:
            if n < 60 * max(w / h, h / w):
                continue
            v, t = rectangle(w, h, n)
            q = mesh_quality(v, t)
            worst.setdefault(f"rect {w}x{h}", []).append(
                (q["min_angle_deg"], n, abs(q["vertices"] - n) / n, q["max_angle_deg"]))
    for key, vals in worst.items():
        a, n, _, _ = min(vals)
        amax = max(x[3] for x in vals)
        err_all = max(x[2] for x in vals)
        err = max((x[2] for x in vals if x[1] >= 300), default=float("nan"))
        print(f"{key:12s}: {len(vals):3d} meshes, min angle {a:.2f} deg (nodes={n}), "
              f"max angle {amax:.1f} deg, max count error {100 * err_all:.2f} % "
              f"({100 * err:.2f} % for nodes >= 300)")
    print(f"guaranteed: {MIN_ANGLE_DEG} deg")


def _angles(v, t):
    p = v[t]
    out = []
    for i in range(3):
        a, b = p[:, (i + 1) % 3] - p[:, i], p[:, (i + 2) % 3] - p[:, i]
        out.append(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1)))
    return np.degrees(np.stack(out, axis=1))


def cap_maps(nodes: int = 12417) -> None:
    """How three disc-to-sphere maps deform the disc's triangles (rim radius 1):
    the largest change of a triangle angle, and the rim's stretch ratio
    (radial / circumferential: 1 = isotropic)."""
    print("| map | Rc | max angle change | min angle | rim stretch ratio | size rim / centre |")
    print("|---|---:|---:|---:|---:|---:|")
    for rc in (10.025, 2.0):
        phi = np.arcsin(1.0 / rc)
        maps = {
            # planar radius, (s -> horizontal distance, height), rim stretch ratio, size ratio
            "stereographic (used)": (2.0 / (1.0 + np.sqrt(1.0 - 1.0 / rc**2)),
                                     lambda s: (s / (1 + (s / (2 * rc)) ** 2),
                                                -2 * rc * (s / (2 * rc)) ** 2 / (1 + (s / (2 * rc)) ** 2)),
                                     1.0, 1.0 / (1.0 + np.tan(phi / 2) ** 2)),
            "azimuthal equidistant": (rc * phi, lambda s: (rc * np.sin(s / rc), rc * (np.cos(s / rc) - 1)),
                                      phi / np.sin(phi), 1.0),
            "vertical (orthographic)": (1.0, lambda s: (s, -(s * s) / (rc + np.sqrt(rc * rc - s * s))),
                                        1.0 / np.cos(phi), 1.0),
        }
        for name, (q, f, stretch, size) in maps.items():
            flat, t = disc(q, nodes)
            s = np.hypot(flat[:, 0], flat[:, 1])
            h, z = f(s)
            scale = np.divide(h, s, out=np.ones_like(s), where=s > 0)
            v = np.column_stack((flat[:, 0] * scale, flat[:, 1] * scale, z))
            change = np.abs(_angles(v, t) - _angles(flat, t)).max()
            print(f"| {name} | {rc:g} | {change:.2f} deg | {_angles(v, t).min():.2f} deg | "
                  f"{stretch:.4f} | {size:.4f} |")


def curved_sweep() -> None:
    counts = sorted(set(np.unique(np.round(np.geomspace(20, 20000, 40)).astype(int))))
    cases = [(f"cap Rc={rc:g}", (lambda rc: lambda n: spherical_cap(1.0, rc, n))(rc))
             for rc in (10.025, -10.025, 2.0, 1.1, 1.01)]
    cases += [(f"cylinder Rc={rc:g} axis={a:g}",
               (lambda rc, a: lambda n: cylindrical_shell(1.0, rc, a, n))(rc, a))
              for rc in (10.025, 2.0, 0.5, 0.33) for a in (0.0, 30.0)]
    for name, build in cases:
        vals = []
        for n in counts:
            v, t = build(n)
            q = mesh_quality(v, t)
            vals.append((q["min_angle_deg"], n, q["max_angle_deg"]))
        a, n, _ = min(vals)
        big = min(x for x in vals if x[1] >= 300)
        print(f"{name:28s}: {len(vals)} meshes, min angle {a:.2f} deg (nodes={n}), "
              f"{big[0]:.2f} deg for nodes >= 300, max angle {max(x[2] for x in vals):.1f} deg")
    cap_maps()


def radial_spacing(v, t, band) -> float:
    """Mean radial extent of the radial-ish edges (within 30 degrees of radial) whose midpoints
    lie at a radius in ``band``."""
    e = np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    d = v[e[:, 1], :2] - v[e[:, 0], :2]
    m = 0.5 * (v[e[:, 1], :2] + v[e[:, 0], :2])
    r = np.hypot(m[:, 0], m[:, 1])
    radial = np.abs(np.sum(d * m, axis=1)) / np.maximum(r, 1e-300)
    sel = (r >= band[0]) & (r < band[1]) & (radial > np.cos(np.radians(30.0)) * np.linalg.norm(d, axis=1))
    return float(radial[sel].mean())


def grading(nodes=(1000, 3000, 12417, 50000), grades=(1.0, 0.7, 0.4, 0.25)) -> None:
    """The rim-graded disc: its angles and the radial spacing at the rim against the centre's."""
    print("| rim_grading | nodes | min angle | max angle | radial spacing, outer 3 % / inner 10 % |")
    print("|---:|---:|---:|---:|---:|")
    for q in grades:
        for n in nodes:
            v, t = disc(1.0, n, q)
            m = mesh_quality(v, t)
            ratio = radial_spacing(v, t, (0.97, 1.01)) / radial_spacing(v, t, (0.0, 0.1))
            print(f"| {q:g} | {n} | {m['min_angle_deg']:.1f} | {m['max_angle_deg']:.1f} | {ratio:.3f} |")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", action="store_true", help="also run the dense sweep")
    ap.add_argument("--curved", action="store_true",
                    help="also sweep the spherical cap and cylindrical shell, and compare cap maps")
    ap.add_argument("--nodes", nargs="+", type=int, default=list(NODES), help="mesh.nodes of the table's rows")
    ap.add_argument("--grading", action="store_true", help="also tabulate the rim-graded disc")
    args = ap.parse_args()
    table(args.nodes)
    if args.grading:
        grading()
    if args.sweep:
        sweep()
    if args.curved:
        curved_sweep()
