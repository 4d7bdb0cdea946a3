"""How the spherical cap's critical intensity depends on its radius of curvature.

Our cap of radius of curvature 10.025 (the paper's number) needs more light than
the paper's Table 1 cap (docs/validation.md). This script runs the bowl-shaped cap
(``curvature_radius < 0``, cases/spherical_cap.toml) at psi = 0 for several radii
of curvature, and the flat disc on the same mesh (1000 vertices by default; Table 1
shows how far that is from the 12417-vertex crossing), and writes the block of
docs/validation.md between the ``cap_radius`` markers and
``benchmarks/results/cap_radius.json``.

    python benchmarks/cap_radius.py
    python benchmarks/cap_radius.py --radii 10.025 15 --nodes 3000
    python benchmarks/cap_radius.py --report        # the page block from the JSON only
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.ROOT
OUT = C.RESULTS / "cap_radius.json"
PAGE = C.DOCS / "validation.md"
PAPER_CAP, PAPER_FLAT = 0.0575, 0.0325  # Table 1, psi = 0
#: The paper's radius of curvature of the cap.
PAPER_RADIUS = 10.025
SCHEDULE = ["light.max_step=0.0025", "stability.stop=bifurcation"]


def ramp(end) -> str:
    return f"light.keyframes=[{{time=0,intensity=0,psi=0,theta=0}},{{time={end},intensity={end},psi=0,theta=0}}]"


def member(case, folder, sets) -> dict:
    """The summary of a run (reused when complete); raises when the run left none."""
    s = C.run_member(ROOT / case, folder, sets)[0]
    if s is None:
        raise SystemExit(f"{C.rel(folder)}: the run wrote no summary")
    return s


def run(radius, nodes, poisson, workdir: Path) -> dict:
    sets = [f"mesh.nodes={nodes}", f"geometry.curvature_radius={-radius}", f"material.poisson={poisson}",
            ramp(0.25), *SCHEDULE]
    s = member("cases/spherical_cap.toml", workdir / f"cap_R{radius:g}_n{nodes}_nu{poisson:g}", sets)
    b = C.first(s) or C.first(s, "no_crossing") or {}
    return {"radius": radius, "nodes": nodes, "poisson": poisson, "crossing": b.get("intensity"),
            "first_split": b.get("first_split_intensity"), "wall_time": s["wall_time"],
            "source_digest": s["environment"].get("source_digest")}


def flat_crossing(nodes, poisson, workdir: Path) -> float:
    sets = [f"mesh.nodes={nodes}", f"material.poisson={poisson}", ramp(0.1), *SCHEDULE]
    s = member(C.FLAT_NORMAL, workdir / f"flat_n{nodes}_nu{poisson:g}", sets)
    return C.first(s)["intensity"]


def block(data) -> str:
    rows = data["members"]
    flat = data["flat_crossing"]
    lines = ["#### The cap's radius of curvature", "",
             f"`python benchmarks/cap_radius.py`: the bowl at psi = 0, {rows[0]['nodes']} vertices, "
             f"nu = {rows[0]['poisson']:g}; the flat disc's crossing on the same mesh is {flat:.4f}.", "",
             "| radius of curvature | crossing | first split | crossing - flat | paper |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['radius']:g} | {r['crossing']:.4f} | {r['first_split']:.4f} | "
                     f"{r['crossing'] - flat:.4f} | {PAPER_CAP if abs(r['radius'] - PAPER_RADIUS) < 1e-9 else ''} |")
    pts = [(math.log(r["radius"]), math.log(r["crossing"] - flat)) for r in rows if r["crossing"] > flat]
    if len(pts) >= 2:
        n = len(pts)
        mx, my = sum(p[0] for p in pts) / n, sum(p[1] for p in pts) / n
        slope = sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)
        match = min(rows, key=lambda r: abs(r["first_split"] - PAPER_CAP))
        paper = next((r for r in rows if abs(r["radius"] - PAPER_RADIUS) < 1e-9), None)
        at_paper = "" if paper is None else (
            f"; at {PAPER_RADIUS:g} the first split is {paper['first_split']:.4f}, "
            + ("more" if paper["first_split"] > PAPER_CAP else "less") + " light than the paper's")
        lines += ["", f"The cap's extra light over the flat disc falls like (radius of curvature)^{slope:.2f} "
                  f"(least squares over the rows). The paper's first split {PAPER_CAP} is closest to this mesh's "
                  f"first split at radius of curvature {match['radius']:g} ({match['first_split']:.4f}){at_paper}. "
                  f"Paper: cap minus flat = {PAPER_CAP - PAPER_FLAT:.4f}."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--radii", nargs="+", type=float, default=[7.5, 10.025, 12.5, 15.0, 20.0])
    ap.add_argument("--nodes", type=int, default=1000)
    ap.add_argument("--poisson", type=float, default=0.3)
    ap.add_argument("--workdir", type=Path, default=ROOT / "results" / "cap_radius")
    ap.add_argument("--out", type=Path, default=OUT, help="the JSON")
    ap.add_argument("--page", type=Path, default=PAGE, help="the page whose cap_radius block is written")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        data = json.loads(args.out.read_text())
    else:
        args.workdir.mkdir(parents=True, exist_ok=True)
        data = {**C.record("cap_radius"), "flat_crossing": flat_crossing(args.nodes, args.poisson, args.workdir),
                "members": [run(r, args.nodes, args.poisson, args.workdir) for r in args.radii]}
        C.save(args.out, data)
    text = block(data)
    C.splice(args.page, "cap_radius", text, source="benchmarks/cap_radius.py")
    print(text)


if __name__ == "__main__":
    main()
