"""Quality of the generated meshes: the numbers in docs/meshes.md.

    python benchmarks/mesh_quality.py            # the table (disc and rectangle)
    python benchmarks/mesh_quality.py --sweep    # + dense sweep behind MIN_ANGLE_DEG

Columns: nodes requested, vertices produced, min/max angle (degrees), the
isotropy error max|sum(t t^T)/n - I/2| over unit edge vectors t (0 = no
preferred direction; the hexagonal/structured-grid value would be 0 / 0.17),
and the wall time to build.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from photoshell_cli.mesh.generate import MIN_ANGLE_DEG, disc, rectangle  # noqa: E402
from photoshell_cli.mesh.quality import mesh_quality  # noqa: E402

NODES = (100, 300, 1000, 3000, 12417, 50000)


def isotropy_error(vertices, triangles) -> float:
    e = np.unique(np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    t = vertices[e[:, 1], :2] - vertices[e[:, 0], :2]
    t /= np.linalg.norm(t, axis=1)[:, None]
    return float(np.abs(t.T @ t / len(t) - 0.5 * np.eye(2)).max())


def row(name, build):
    t0 = time.perf_counter()
    v, t = build()
    dt = time.perf_counter() - t0
    q = mesh_quality(v, t)
    return q, dt, isotropy_error(v, t)


def table() -> None:
    print("| mesh | nodes | vertices | triangles | min angle | max angle | isotropy err | build time |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, build in (("disc r=1", lambda n: disc(1.0, n)), ("rectangle 2x1", lambda n: rectangle(2.0, 1.0, n))):
        for n in NODES:
            q, dt, iso = row(name, lambda: build(n))
            print(
                f"| {name} | {n} | {q['vertices']} | {q['triangles']} | {q['min_angle_deg']:.1f} | "
                f"{q['max_angle_deg']:.1f} | {iso:.4f} | {dt:.2f} s |"
            )


def sweep() -> None:
    worst = {}
    counts = sorted(set(np.unique(np.round(np.geomspace(20, 20000, 160)).astype(int))))
    for n in counts:
        v, t = disc(1.0, n)
        q = mesh_quality(v, t)
        worst.setdefault("disc", []).append((q["min_angle_deg"], n, abs(q["vertices"] - n) / n))
    for w, h in ((1, 1), (1.5, 1), (2, 1), (3, 1), (5, 1), (10, 1), (1, 3)):
        for n in counts[::4]:
            if n < 60 * max(w / h, h / w):
                continue
            v, t = rectangle(w, h, n)
            q = mesh_quality(v, t)
            worst.setdefault(f"rect {w}x{h}", []).append((q["min_angle_deg"], n, abs(q["vertices"] - n) / n))
    for key, vals in worst.items():
        a, n, _ = min(vals)
        big = [(c, nn) for _, nn, c in vals if nn >= 300]
        err = max(big)[0] if big else float("nan")
        print(f"{key:12s}: {len(vals):3d} meshes, min angle {a:.2f} deg (nodes={n}), "
              f"max count error for nodes>=300: {100 * err:.2f} %")
    print(f"guaranteed: {MIN_ANGLE_DEG} deg")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", action="store_true", help="also run the dense sweep")
    args = ap.parse_args()
    table()
    if args.sweep:
        sweep()
