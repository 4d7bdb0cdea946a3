"""How the spherical cap's critical intensity depends on its radius of curvature.

Our cap of radius of curvature 10.025 (the paper's number) needs more light than
the paper's Table 1 cap (docs/report/validation.md). This script runs the bowl-shaped cap
(``curvature_radius < 0``, cases/spherical_cap.toml) at psi = 0 for several radii
of curvature, and the flat disc on the same mesh (1000 vertices by default; Table 1
shows how far that is from the 12417-vertex crossing), on one or more built-in
meshes (``--nodes``) at the schema's default Poisson's ratio, and writes the block of
docs/report/validation.md between the ``cap_radius`` markers (tables and numbers; its provenance
in the ``cap_radius:provenance`` block at the page's foot) and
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


def findings(data) -> dict:
    """What the rows show, as numbers: ``mesh_move`` (the largest change of a crossing between the
    coarsest and the finest mesh; None on one mesh) and, on the finest mesh, ``exponent`` (the
    least-squares slope of log(crossing - flat) against log(radius of curvature); None below two
    rows), and at the paper's radius ``split_steps`` (the first split's distance from the paper's
    entry, in schedule steps) and ``extra`` (crossing - flat), and ``matched`` (the radius whose
    extra light is the paper's, :func:`radius_at`)."""
    every, flats = data["members"], data["flat_crossing"]
    sizes = sorted(int(n) for n in flats)
    finest = max(sizes)
    rows = [r for r in every if r["nodes"] == finest]
    flat = flats[str(finest)]
    out = {"finest": finest, "coarsest": min(sizes), "mesh_move": None, "exponent": None, "split_steps": None,
           "extra": None, "paper_extra": PAPER_CAP - PAPER_FLAT,
           "matched": radius_at(rows, flat, PAPER_CAP - PAPER_FLAT)}
    if len(sizes) > 1:
        coarse = {r["radius"]: r for r in every if r["nodes"] == min(sizes)}
        moves = [abs(r["crossing"] - coarse[r["radius"]]["crossing"]) for r in rows if r["radius"] in coarse]
        out["mesh_move"] = max(moves) if moves else None
    pts = [(math.log(r["radius"]), math.log(r["crossing"] - flat)) for r in rows if r["crossing"] > flat]
    if len(pts) >= 2:
        mx, my = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
        out["exponent"] = sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)
    paper = next((r for r in rows if abs(r["radius"] - PAPER_RADIUS) < 1e-9), None)
    if paper is not None:
        out["split_steps"] = round((paper["first_split"] - PAPER_CAP) / C.PAPER_STEP)
        out["extra"] = paper["crossing"] - flat
    return out


def table(header, rows) -> str:
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                      *("| " + " | ".join(map(str, r)) + " |" for r in rows)])


def block(data) -> str:
    """The ``cap_radius`` block: every member, then what the rows show (:func:`findings`)."""
    every, flats = data["members"], data["flat_crossing"]
    rows = [["flat disc", n, f"{flats[str(n)]:.4f}", "", "", PAPER_FLAT] for n in sorted(int(n) for n in flats)]
    for r in sorted(every, key=lambda r: (r["radius"], r["nodes"])):
        flat = flats[str(r["nodes"])]
        rows.append([f"{r['radius']:g}", r["nodes"], f"{r['crossing']:.4f}", f"{r['first_split']:.4f}",
                     f"{r['crossing'] - flat:.4f}", PAPER_CAP if abs(r["radius"] - PAPER_RADIUS) < 1e-9 else ""])
    out = [table(["radius of curvature", "vertices", "crossing", "first split", "crossing - flat", "paper"], rows)]
    f = findings(data)
    items = []
    if f["mesh_move"] is not None:
        items += [(f"largest change of a crossing, {f['coarsest']} -> {f['finest']} vertices", f"{f['mesh_move']:.5f}"),
                  ("the same, in schedule steps", f"{f['mesh_move'] / C.PAPER_STEP:.2f}")]
    if f["exponent"] is not None:
        items.append((f"exponent of the radius of curvature in crossing - flat ({f['finest']} vertices)",
                      f"{f['exponent']:.2f}"))
    if f["split_steps"] is not None:
        items += [(f"first split - paper at {PAPER_RADIUS:g} (schedule steps)", f"{f['split_steps']:+d}"),
                  (f"crossing - flat at {PAPER_RADIUS:g} ({f['finest']} vertices)", f"{f['extra']:.4f}")]
    items.append(("paper's cap - flat, psi = 0", f"{f['paper_extra']:.4f}"))
    if f["matched"] is not None:
        items.append(("radius of curvature at the paper's cap - flat (log-log interpolation)", f"{f['matched']:.1f}"))
    out.append(table(["item", "value"], items))
    return "\n\n".join(out)


def provenance(data) -> str:
    """The ``cap_radius:provenance`` block: the command, the machine, the code and the compute."""
    every = data["members"]
    digests = sorted({r["source_digest"] for r in every if r.get("source_digest")})
    wall = sum(r.get("wall_time", 0.0) for r in every) + sum(data.get("flat_wall_time", {}).values())
    command = data.get("command", "python -m studies.cap_radius")
    items = [("regenerate (runs every missing member)", f"`{command}`"),
             ("rewrite the block from the results file", "`python -m studies.cap_radius --report`"),
             ("results file", f"`{C.rel(OUT)}`"),
             ("machine", C.machine_line(data["machine"]) if "machine" in data else "not recorded"),
             ("source digest (`photoshell_cli`, every member's)", ", ".join(f"`{d}`" for d in digests) or "—"),
             ("Poisson's ratio", f"{every[0]['poisson']:g}"),
             ("schedule step", f"{C.PAPER_STEP}"),
             ("runs", len(every) + len(data.get("flat_wall_time", {}))),
             ("run wall time, all runs (s)", f"{wall:.0f}")]
    return table(["item", "value"], items)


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
    C.splice(args.page, "cap_radius:provenance", provenance(data), source="studies/cap_radius.py")
    print(text)


if __name__ == "__main__":
    main()
