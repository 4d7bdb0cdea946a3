"""The paper's Table 1: critical intensities of the flat disc and the spherical cap.

Runs ``photoshell run`` for each member (geometry x psi x mesh x Poisson's
ratio x cap sign) with the overrides of ``cases/table1_flat.toml`` /
``cases/table1_cap.toml`` (the same members ``photoshell sweep`` expands), reads
each member's ``summary.json`` and writes

* ``studies/results/table1.json``: every member's numbers (and the source digest of
  the code that ran it);
* the blocks ``table1:NAME`` of ``docs/report/validation.md`` (``table1_SCHEME:NAME`` for another
  bending scheme; :func:`blocks`): tables and numbers only, the page's prose around them written
  by hand, the cost and provenance blocks at the page's foot.

A member whose folder already holds a complete summary is not run again, so
the script resumes after an interruption and ``--report`` alone rebuilds the
page from what is there.

    python -m studies.table1                              # everything (hours)
    python -m studies.table1 --nodes 3000 --psi 0 30      # a subset
    python -m studies.table1 --report                     # the page's blocks only
    python -m studies.table1 --nodes 300 --psi 0 --geometry flat --workdir results/smoke \
           --out results/smoke/table1.json --page results/smoke/validation.md   # a smoke test
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

from studies import lab as C

from photoshell_cli.case.schema import KEYS_BY_PATH

ROOT = C.ROOT
PAPER = C.PAPER_TABLE1
END = {"flat": 0.15, "cap": 0.25}
BASE = {"flat": "cases/flat_normal.toml", "cap": "cases/spherical_cap.toml"}
STEP = C.PAPER_STEP
#: The main table's Poisson's ratio: the schema's default (docs/report/derivation.md); the others go to a side table.
MAIN_NU = KEYS_BY_PATH["material.poisson"].default
#: The results file of the default invocation.
DEFAULT_OUT = C.RESULTS / "table1.json"
#: The bending scheme of the members (``--bending``; the schema's default, the paper's, unless asked).
BENDING = {"scheme": KEYS_BY_PATH["model.bending"].default}


def member_name(geometry, psi, nodes, poisson, sign):
    s = f"{geometry}_psi{psi:g}_n{nodes}_nu{poisson:g}"
    s += "_down" if geometry == "cap" and sign < 0 else ""
    return s + ("" if BENDING["scheme"] == KEYS_BY_PATH["model.bending"].default else f"_{BENDING['scheme']}")


def overrides(geometry, psi, nodes, poisson, sign):
    end = END[geometry]
    kf = (f"light.keyframes=[{{time=0,intensity=0,psi={psi},theta=0}},"
          f"{{time={end},intensity={end},psi={psi},theta=0}}]")
    out = [kf, f"light.max_step={STEP}", "stability.stop=bifurcation", f"mesh.nodes={nodes}",
           f"material.poisson={poisson}"]
    if geometry == "cap":
        out.append(f"geometry.curvature_radius={sign * 10.025}")
    if BENDING["scheme"] != KEYS_BY_PATH["model.bending"].default:
        out.append(f"model.bending={BENDING['scheme']}")
    return out


def run_member(workdir: Path, key, timeout):
    return C.run_member(ROOT / BASE[key[0]], workdir / member_name(*key), overrides(*key), timeout=timeout)[0]


def extract(s):
    if s is None:
        return {"status": "missing"}
    loss = C.first(s)
    out = {"status": s["status"], "wall_time": s["wall_time"], "steps": len(s["steps"]),
           "backend": s["environment"]["linear_solver"], "vertices": s["mesh"]["vertices"],
           "source_digest": s["environment"].get("source_digest")}
    other = C.first(s, "no_crossing")
    if loss is None and other is not None:
        out.update(first_split=other.get("first_split_intensity"), note=other.get("note"))
    if loss is not None:
        out.update(crossing=loss["intensity"], tolerance=loss["tolerance"],
                   first_split=loss.get("first_split_intensity"),
                   eigenvalues=loss["critical_eigenvalues"][:2], gap=loss.get("eigenvalue_gap"),
                   mode_direction=loss["mode_direction_deg"], constraint_force=loss["constraint_force"],
                   analysis_time=loss["wall_time"])
    return out


def fmt(x, digits=4):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


#: The geometries, by (geometry, cap sign): their blocks' names and the names the tables give them.
#: The cap bulging away from the lamp (curvature_radius < 0) is the project's bowl.
SHAPES = {("flat", 1): ("flat", "flat disc"), ("cap", -1): ("cap_down", "cap (bowl)"),
          ("cap", 1): ("cap_up", "cap (dome)")}
PSIS = (0, 15, 30, 45, 60)


def table(header, rows) -> str:
    """A markdown table: the header's cells, then one line per row."""
    return "\n".join(["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                      *("| " + " | ".join(map(str, r)) + " |" for r in rows)])


def crossing_cell(m, geometry) -> str:
    """A member's crossing as the tables print it; a complete member without one says why."""
    if m.get("status") == "complete" and m.get("crossing") is None:
        return "split, no crossing" if m.get("first_split") else f"none up to {END[geometry]}"
    return fmt(m.get("crossing"))


def steps_from_paper(split, paper) -> int:
    """How many steps of the paper's schedule a split lies after (+) or before (-) the paper's entry."""
    return int(round((split - paper) / STEP))


def main_table(by, geometry, sign, nodes_all) -> str:
    """One geometry at the main Poisson's ratio: the paper, the crossings and splits per mesh,
    the vertical component on the finest mesh, and the split's distance from the paper."""
    top = nodes_all[0]
    header = (["psi (deg)", "paper", "paper cos psi"] + [f"crossing ({n})" for n in nodes_all]
              + [f"split ({n})" for n in nodes_all] + [f"I_c cos psi ({top})", f"split - paper, steps ({top})"])
    rows = []
    for psi in PSIS:
        paper = PAPER[geometry][psi]
        m = {n: by.get((geometry, psi, n, MAIN_NU, sign), {}) for n in nodes_all}
        crossing, split = m[top].get("crossing"), m[top].get("first_split")
        rows.append([psi, fmt(paper), fmt(paper * math.cos(math.radians(psi)))]
                    + [crossing_cell(m[n], geometry) for n in nodes_all]
                    + [fmt(m[n].get("first_split")) for n in nodes_all]
                    + [fmt(None if crossing is None else crossing * math.cos(math.radians(psi))),
                       "—" if split is None else f"{steps_from_paper(split, paper):+d}"])
    return table(header, rows)


def poisson_table(results, by, nus) -> str:
    header = (["geometry", "psi (deg)", "vertices"] + [f"crossing nu={nu:g}" for nu in nus]
              + [f"split nu={nu:g}" for nu in nus] + ["paper"])
    keys = sorted({(r["key"][0], r["key"][1], r["key"][2], r["key"][4]) for r in results if r["key"][3] != MAIN_NU})
    rows = []
    for g, psi, n, sign in keys:
        rows.append([g + ("" if g == "flat" else (" up" if sign > 0 else " down")), psi, n]
                    + [fmt(by.get((g, psi, n, nu, sign), {}).get("crossing")) for nu in nus]
                    + [fmt(by.get((g, psi, n, nu, sign), {}).get("first_split")) for nu in nus]
                    + [fmt(PAPER[g][psi])])
    return table(header, rows)


def classical_threshold(nu, thickness=0.003, radius=1.0):
    """The natural-curvature disc threshold (Mansfield 1962; Seffen & McMahon 2007):
    kappa R^2 / t = 8 / (1 + nu)^(3/2) for a plate of membrane stiffness Y t; the
    threshold goes like sqrt(bending / membrane stiffness), and this model's membrane
    term carries t/4, so the threshold doubles. Under normal light the natural
    curvature is I (K0 = Id, m.n = -1), so this is an intensity."""
    return 2.0 * 8.0 * thickness / ((1.0 + nu) ** 1.5 * radius**2)


def classical_rows(by, nodes_all, nus) -> list[list]:
    """The flat disc's crossings against the classical threshold, one row per nu and mesh:
    ``[nu, threshold, vertices, crossing at psi = 0, its ratio, (least, most) ratio of
    I_c cos psi over psi = 15..60 or None]``."""
    rows = []
    for nu in nus:
        ref = classical_threshold(nu)
        for n in nodes_all:
            c0 = by.get(("flat", 0, n, nu, 1), {}).get("crossing")
            if c0 is None:
                continue
            slanted = [by[("flat", p, n, nu, 1)]["crossing"] * math.cos(math.radians(p)) / ref
                       for p in PSIS[1:] if by.get(("flat", p, n, nu, 1), {}).get("crossing")]
            rows.append([nu, ref, n, c0, c0 / ref, (min(slanted), max(slanted)) if slanted else None])
    return rows


def classical_gap(by, nodes_all, nus) -> dict | None:
    """What the classical table shows: the least and the most excess of the psi = 0 crossing over
    the threshold (%), whether the excess grows with nu (each nu's largest against the next's),
    and how much the psi = 0 crossing at the main nu changes over the meshes (%). None without rows."""
    rows = classical_rows(by, nodes_all, nus)
    if not rows:
        return None
    excess = [100 * (r[4] - 1) for r in rows]
    per_nu = [max(100 * (r[4] - 1) for r in rows if r[0] == nu) for nu in nus if any(r[0] == nu for r in rows)]
    psi0 = [r[3] for r in rows if r[0] == MAIN_NU]
    return {"least": min(excess), "most": max(excess),
            "grows_with_nu": len(per_nu) > 1 and all(b > a for a, b in itertools.pairwise(per_nu)),
            "mesh_change": 100 * (max(psi0) - min(psi0)) / min(psi0) if len(psi0) > 1 else None,
            "meshes": len(psi0)}


def classical(by, nodes_all, nus) -> str:
    """The classical table, then what it shows (:func:`classical_gap`)."""
    rows = [[f"{nu:g}", f"{ref:.4f}", n, f"{c0:.4f}", f"{ratio:.3f}",
             "—" if sl is None else f"{sl[0]:.3f} .. {sl[1]:.3f}"] for nu, ref, n, c0, ratio, sl in
            classical_rows(by, nodes_all, nus)]
    out = [table(["nu", "classical I_c", "vertices", "crossing, psi = 0", "ours / classical",
                  "I_c cos psi / classical, psi = 15..60"], rows)]
    gap = classical_gap(by, nodes_all, nus)
    if gap is not None:
        items = [("crossing above the classical threshold, least (%)", f"{gap['least']:.1f}"),
                 ("crossing above the classical threshold, most (%)", f"{gap['most']:.1f}"),
                 ("the excess grows with nu", "yes" if gap["grows_with_nu"] else "no")]
        if gap["mesh_change"] is not None:
            items += [(f"psi = 0 crossing at nu = {MAIN_NU:g}: change over the meshes (%)", f"{gap['mesh_change']:.2f}"),
                      ("meshes", gap["meshes"])]
        out.append(table(["item", "value"], items))
    return "\n\n".join(out)


def mesh_moves(by, nodes_all, geometry, sign) -> list[dict]:
    """Between each pair of neighbouring meshes, the largest change of the crossing over the psi
    at the main nu: ``{"coarse", "fine", "psi", "largest", "steps"}`` (steps of the schedule)."""
    out = []
    for fine, coarse in zip(nodes_all, nodes_all[1:]):
        diffs = []
        for p in PSIS:
            a = by.get((geometry, p, fine, MAIN_NU, sign), {}).get("crossing")
            b = by.get((geometry, p, coarse, MAIN_NU, sign), {}).get("crossing")
            if a is not None and b is not None:
                diffs.append(abs(a - b))
        if diffs:
            out.append({"coarse": coarse, "fine": fine, "psi": len(diffs), "largest": max(diffs),
                        "steps": max(diffs) / STEP})
    return out


def vertical_component(by, nodes, geometry, sign) -> dict | None:
    """I_c cos psi over the psi on one mesh at the main nu: its least, its most, their spread
    (% of the least), and its values at the first and the last psi. None below two psi."""
    vert = [(p, by[(geometry, p, nodes, MAIN_NU, sign)]["crossing"] * math.cos(math.radians(p))) for p in PSIS
            if by.get((geometry, p, nodes, MAIN_NU, sign), {}).get("crossing") is not None]
    if len(vert) < 2:
        return None
    v = [x for _, x in vert]
    return {"psi": [p for p, _ in vert], "least": min(v), "most": max(v),
            "spread": 100 * (max(v) - min(v)) / min(v), "first": vert[0], "last": vert[-1]}


def split_against_paper(by, geometry, sign, nu) -> dict | None:
    """The first split of every member (psi x mesh) at ``nu`` against the paper's entry, in steps
    of the schedule: how many members, how many on the paper's step, how many within one step,
    the least and the most, and in how many members the crossing lies above the split. None when
    no member has a split."""
    members = [(k, r) for k, r in by.items()
               if k[0] == geometry and k[4] == sign and k[3] == nu and r.get("first_split") is not None]
    if not members:
        return None
    err = [steps_from_paper(r["first_split"], PAPER[geometry][k[1]]) for k, r in members]
    return {"members": len(err), "on": sum(e == 0 for e in err), "within_one": sum(abs(e) <= 1 for e in err),
            "least": min(err), "most": max(err),
            "crossing_above": sum(r.get("crossing") is not None and r["crossing"] > r["first_split"]
                                  for _, r in members)}


def reading(by, nodes_all, nus) -> str:
    """The tables' summaries: mesh convergence, the vertical component, the splits against the paper."""
    shapes = [(g, sign, name) for (g, sign), (_, name) in SHAPES.items()
              if any(k[0] == g and k[4] == sign for k in by)]
    moves = [[name, f"{m['coarse']} -> {m['fine']}", m["psi"], f"{m['largest']:.5f}", f"{m['steps']:.2f}"]
             for g, sign, name in shapes for m in mesh_moves(by, nodes_all, g, sign)]
    vert = [(name, vertical_component(by, nodes_all[0], g, sign)) for g, sign, name in shapes]
    vert = [[name, nodes_all[0], f"{MAIN_NU:g}", ", ".join(map(str, v["psi"])), f"{v['least']:.5f}",
             f"{v['most']:.5f}", f"{v['spread']:.1f}"] for name, v in vert if v is not None]
    splits = [(nu, name, split_against_paper(by, g, sign, nu)) for nu in nus for g, sign, name in shapes]
    splits = [[f"{nu:g}", name, s["members"], s["on"], s["within_one"], f"{s['least']:+d}", f"{s['most']:+d}",
               s["crossing_above"]] for nu, name, s in splits if s is not None]
    out = []
    if moves:
        out.append(table(["geometry", "vertices", "psi compared", "largest change of the crossing",
                          "in schedule steps"], moves))
    if vert:
        out.append(table(["geometry", "vertices", "nu", "psi (deg)", "I_c cos psi, least", "I_c cos psi, most",
                          "spread (%)"], vert))
    if splits:
        out.append(table(["nu", "geometry", "members", "split on the paper's step", "within one step",
                          "split - paper, least (steps)", "split - paper, most (steps)",
                          "crossing above the split"], splits))
    return "\n\n".join(out)


def cost(results) -> str:
    return table(["member", "vertices", "steps", "wall time (s)", "of which analysis (s)", "status"],
                 [[member_name(*r["key"]), r.get("vertices", "—"), r.get("steps", "—"), fmt(r.get("wall_time"), 0),
                   fmt(r.get("analysis_time"), 0), r["status"]] for r in results])


def provenance(results, machine, command, out) -> str:
    """Where the numbers come from: the commands, the results file, the machine, the code, the
    refinement of the crossings and the compute."""
    tolerances = [r["tolerance"] for r in results if r.get("tolerance")]
    digests = sorted({r["source_digest"] for r in results if r.get("source_digest")})
    scheme = "" if BENDING["scheme"] == KEYS_BY_PATH["model.bending"].default else f" --bending {BENDING['scheme']}"
    rewrite = ("python -m studies.table1 --report" + scheme
               + ("" if out is None or Path(out).resolve() == DEFAULT_OUT.resolve() else f" --out {C.rel(out)}"))
    items = [("regenerate (runs every missing member)", f"`{command or 'python -m studies.table1' + scheme}`"),
             ("rewrite the blocks from the results file", f"`{rewrite}`")]
    if out is not None:
        items.append(("results file", f"`{C.rel(out)}`"))
    items += [("machine", C.machine_line(machine)),
              ("source digest (`photoshell_cli`, every member's)", ", ".join(f"`{d}`" for d in digests) or "—"),
              ("`model.bending`", f"`{BENDING['scheme']}`"),
              ("schedule step", f"{STEP}")]
    if tolerances:
        items.append(("crossing refined to", f"{max(tolerances):.2g}"))
    items += [("members", len(results)),
              ("run wall time, all members (s)", f"{sum(r.get('wall_time') or 0.0 for r in results):,.0f}")]
    return table(["item", "value"], items)


def blocks(results, machine, command=None, out=None) -> dict[str, str]:
    """The generated blocks of docs/report/validation.md, by name (the page's markers are
    ``table1:NAME``, ``table1_SCHEME:NAME`` for another bending scheme): tables and numbers only.
    ``flat``, ``cap_down`` (``cap_up``): each geometry at the main nu; ``poisson``: the other nu;
    ``classical``: against the classical threshold; ``reading``: the tables' summaries; ``cost``
    and ``provenance``: for the page's foot. A block without members is left out."""
    by = {tuple(r["key"]): r for r in results}
    nodes_all = sorted({r["key"][2] for r in results}, reverse=True)
    nus = sorted({r["key"][3] for r in results})
    out_blocks = {}
    for (geometry, sign), (name, _) in SHAPES.items():
        if any(k[0] == geometry and k[4] == sign and k[3] == MAIN_NU for k in by):
            out_blocks[name] = main_table(by, geometry, sign, nodes_all)
    if len(nus) > 1:
        out_blocks["poisson"] = poisson_table(results, by, nus)
    if classical_rows(by, nodes_all, nus):
        out_blocks["classical"] = classical(by, nodes_all, nus)
    text = reading(by, nodes_all, nus)
    if text:
        out_blocks["reading"] = text
    out_blocks["cost"] = cost(results)
    out_blocks["provenance"] = provenance(results, machine, command, out)
    return out_blocks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--geometry", nargs="+", default=["flat", "cap"], choices=["flat", "cap"])
    ap.add_argument("--psi", nargs="+", type=float, default=[0, 15, 30, 45, 60])
    ap.add_argument("--nodes", nargs="+", type=int, default=[12417, 6000, 3000])
    ap.add_argument("--poisson", nargs="+", type=float, default=[MAIN_NU, 0.3, 0.5])
    ap.add_argument("--cap-sign", nargs="+", type=int, default=[1, -1], choices=[1, -1])
    ap.add_argument("--workdir", type=Path, default=ROOT / "results" / "table1")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--page", type=Path, default=C.REPORT / "validation.md",
                    help="the page whose table1 blocks are written")
    ap.add_argument("--timeout", type=float, default=3 * 3600)
    ap.add_argument("--report", action="store_true", help="Do not run; rebuild the page from --out.")
    ap.add_argument("--merge", nargs="*", type=Path, default=[],
                    help="Results of other invocations (their --out) to merge into --out first.")
    ap.add_argument("--bending", default=BENDING["scheme"],
                    help="model.bending of every member (its own page section and member folders)")
    args = ap.parse_args(argv)
    BENDING["scheme"] = args.bending

    saved = json.loads(args.out.read_text()) if args.out.exists() else {}
    previous = list(saved.get("members", []))
    for extra in args.merge:
        previous += json.loads(extra.read_text())["members"]
    results = {tuple(r["key"]): r for r in previous}
    data = saved if args.report else {**saved, **C.record("table1")}
    if not args.report:
        keys = []
        for g, psi, n, nu in itertools.product(args.geometry, args.psi, args.nodes, args.poisson):
            for sign in (args.cap_sign if g == "cap" else [1]):
                keys.append((g, int(psi), n, nu, sign))
        args.workdir.mkdir(parents=True, exist_ok=True)
        for i, key in enumerate(keys):
            print(f"[{i + 1}/{len(keys)}] {member_name(*key)}", flush=True)
            r = extract(run_member(args.workdir, key, args.timeout))
            r["key"] = list(key)
            results[key] = r
            C.save(args.out, {**data, "members": list(results.values())})  # after every member
    members = sorted(results.values(), key=lambda r: (r["key"][0], r["key"][4], r["key"][3], r["key"][1],
                                                       -r["key"][2]))
    machine = data.get("machine") or C.machine_info()
    if args.merge:
        C.save(args.out, {**data, "members": members})
    prefix = "table1" if args.bending == KEYS_BY_PATH["model.bending"].default else f"table1_{args.bending}"
    made = blocks(members, machine, data.get("command"), args.out)
    for name, text in made.items():
        C.splice(args.page, f"{prefix}:{name}", text, source="studies/table1.py")
    print(("" if args.report and not args.merge else f"wrote {C.rel(args.out)}; ")
          + f"wrote the blocks {', '.join(f'{prefix}:{n}' for n in made)} of {C.rel(args.page)}")


if __name__ == "__main__":
    main()
