"""How the spherical cap's critical intensity depends on its radius of curvature.

Our cap of radius of curvature 10.025 (the paper's number) needs more light than
the paper's Table 1 cap (docs/report/validation.md). This script runs the bowl-shaped cap
(``curvature_radius < 0``, cases/spherical_cap.toml) at psi = 0 for several radii
of curvature, and the flat disc on the same mesh (1000 vertices by default; Table 1
shows how far that is from the 12417-vertex crossing), on one or more built-in
meshes (``--nodes``) at the schema's default Poisson's ratio, and writes the block of
docs/report/validation.md between the ``cap_radius`` markers and
``studies/results/cap_radius.json``.

    python -m studies.cap_radius                  # 1000 and 3000 vertices, nu = the default
    python -m studies.cap_radius --radii 10.025 15 --nodes 3000 --poisson 0.3
    python -m studies.cap_radius --report         # the page block from the JSON only
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from studies import lab as C

from photoshell_cli.case.schema import KEYS_BY_PATH

ROOT = C.ROOT
OUT = C.RESULTS / "cap_radius.json"
PAGE = C.REPORT / "validation.md"
PAPER_CAP, PAPER_FLAT = C.PAPER_TABLE1["cap"][0], C.PAPER_TABLE1["flat"][0]
PAPER_RADIUS = C.PAPER_RADIUS
SCHEDULE = [f"light.max_step={C.PAPER_STEP}", "stability.stop=bifurcation"]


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
    return C.first(s)["intensity"], s["wall_time"]


def block(data) -> str:
    every = data["members"]
    flats = data["flat_crossing"]
    sizes = sorted(int(n) for n in flats)
    digests = sorted({r["source_digest"] for r in every if r.get("source_digest")})
    wall = sum(r.get("wall_time", 0.0) for r in every) + sum(data.get("flat_wall_time", {}).values())
    lines = ["#### The cap's radius of curvature", "",
             f"`{data.get('command', 'python -m studies.cap_radius')}`: the bowl at psi = 0, "
             f"nu = {every[0]['poisson']:g}, on the built-in disc of " + " and ".join(map(str, sizes))
             + " vertices, ramped at the paper's step 0.0025 and refined to the crossing. Machine: "
             + (C.machine_line(data["machine"]) if "machine" in data else "not recorded")
             + (f"; code: source digest {', '.join(f'`{d}`' for d in digests)}" if digests else "")
             + (f"; {wall:.0f} s of run wall time" if wall else "") + ".", "",
             "| radius of curvature | vertices | crossing | first split | crossing - flat | paper |",
             "|---|---|---|---|---|---|"]
    for n in sizes:
        lines.append(f"| flat disc | {n} | {flats[str(n)]:.4f} | | | {PAPER_FLAT} |")
    for r in sorted(every, key=lambda r: (r["radius"], r["nodes"])):
        flat = flats[str(r["nodes"])]
        lines.append(f"| {r['radius']:g} | {r['nodes']} | {r['crossing']:.4f} | {r['first_split']:.4f} | "
                     f"{r['crossing'] - flat:.4f} | {PAPER_CAP if abs(r['radius'] - PAPER_RADIUS) < 1e-9 else ''} |")
    finest = max(sizes)
    rows = [r for r in every if r["nodes"] == finest]
    flat = flats[str(finest)]
    if len(sizes) > 1:
        coarse = {r["radius"]: r for r in every if r["nodes"] == min(sizes)}
        moves = [abs(r["crossing"] - coarse[r["radius"]]["crossing"]) for r in rows if r["radius"] in coarse]
        if moves:
            lines += ["", f"From {min(sizes)} to {finest} vertices the crossings move by at most "
                      f"{max(moves):.5f} ({max(moves) / C.PAPER_STEP:.2f} of the schedule's step): the mesh does not "
                      "explain the cap's gap to the paper."]
    pts = [(math.log(r["radius"]), math.log(r["crossing"] - flat)) for r in rows if r["crossing"] > flat]
    if len(pts) >= 2:
        n = len(pts)
        mx, my = sum(p[0] for p in pts) / n, sum(p[1] for p in pts) / n
        slope = sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)
        paper = next((r for r in rows if abs(r["radius"] - PAPER_RADIUS) < 1e-9), None)
        at_paper = "" if paper is None else (
            f" At {PAPER_RADIUS:g} the crossing is {paper['crossing']:.4f} and the first split "
            f"{paper['first_split']:.4f}, {(paper['first_split'] - PAPER_CAP) / C.PAPER_STEP:+.0f} schedule steps from the "
            f"paper's {PAPER_CAP}; the cap's extra light over the flat disc is {paper['crossing'] - flat:.4f} "
            f"against the paper's {PAPER_CAP - PAPER_FLAT:.4f}.")
        matched = radius_at(rows, flat, PAPER_CAP - PAPER_FLAT)
        lines += ["", f"At {finest} vertices the cap's extra light over the flat disc falls like "
                  f"(radius of curvature)^{slope:.2f} (least squares over the rows).{at_paper}"
                  + ("" if matched is None else
                     f" The paper's extra light {PAPER_CAP - PAPER_FLAT:.4f} is this model's at a radius of curvature "
                     f"of about {matched:.1f} (log-log interpolation between the neighbouring rows).")]
    return "\n".join(lines)


def radius_at(rows, flat, extra):
    """The radius of curvature at which the cap's extra light over the flat disc is ``extra``,
    interpolated linearly in log-log between the two rows that bracket it; None outside them."""
    pts = sorted((r["radius"], r["crossing"] - flat) for r in rows if r["crossing"] > flat)
    for (r0, e0), (r1, e1) in zip(pts, pts[1:]):
        if (e0 - extra) * (e1 - extra) <= 0.0 and e0 != e1:
            w = math.log(extra / e0) / math.log(e1 / e0)
            return math.exp(math.log(r0) + w * math.log(r1 / r0))
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--radii", nargs="+", type=float, default=[7.5, 10.025, 12.5, 15.0, 20.0])
    ap.add_argument("--nodes", nargs="+", type=int, default=[1000, 3000])
    ap.add_argument("--poisson", type=float, default=KEYS_BY_PATH["material.poisson"].default)
    ap.add_argument("--workdir", type=Path, default=ROOT / "results" / "cap_radius")
    ap.add_argument("--out", type=Path, default=OUT, help="the JSON")
    ap.add_argument("--page", type=Path, default=PAGE, help="the page whose cap_radius block is written")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        data = json.loads(args.out.read_text())
    else:
        args.workdir.mkdir(parents=True, exist_ok=True)
        data = {**C.record("cap_radius"), "flat_crossing": {}, "flat_wall_time": {}, "members": []}
        for n in args.nodes:
            data["flat_crossing"][str(n)], data["flat_wall_time"][str(n)] = flat_crossing(n, args.poisson, args.workdir)
            data["members"] += [run(r, n, args.poisson, args.workdir) for r in args.radii]
            C.save(args.out, data)
        C.save(args.out, data)
    text = block(data)
    C.splice(args.page, "cap_radius", text, source="studies/cap_radius.py")
    print(text)


if __name__ == "__main__":
    main()
