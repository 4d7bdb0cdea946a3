"""The paper's Table 1: critical intensities of the flat disc and the spherical cap.

Runs ``photoshell run`` for each member (geometry x psi x mesh x Poisson's
ratio x cap sign) with the overrides of ``cases/table1_flat.toml`` /
``cases/table1_cap.toml`` (the same members ``photoshell sweep`` expands), reads
each member's ``summary.json`` and writes

* ``studies/results/table1.json``: every member's numbers (and the source digest of
  the code that ran it);
* the Table 1 section of ``docs/report/validation.md`` (between the ``table1`` markers).

A member whose folder already holds a complete summary is not run again, so
the script resumes after an interruption and ``--report`` alone rebuilds the
page from what is there.

    python -m studies.table1                              # everything (hours)
    python -m studies.table1 --nodes 3000 --psi 0 30      # a subset
    python -m studies.table1 --report                     # the page only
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


def report(results, machine, command=None):
    """The markdown section of docs/report/validation.md."""
    tolerances = [r["tolerance"] for r in results if r.get("tolerance")]
    refined = f", I_c refined to {max(tolerances):.2g} on the symmetric branch" if tolerances else ""
    digests = sorted({r["source_digest"] for r in results if r.get("source_digest")})
    scheme = "" if BENDING["scheme"] == KEYS_BY_PATH["model.bending"].default else f" ({BENDING['scheme']} bending)"
    lines = [f"## Table 1: critical intensities{scheme}", "",
             "Regenerate: `" + (command or "python -m studies.table1"
                                + ("" if not scheme else f" --bending {BENDING['scheme']}"))
             + "` (runs every missing member, then writes this "
             "section; `--report` only rewrites it). Members: `cases/table1_flat.toml` and "
             "`cases/table1_cap.toml` (each runnable with `photoshell sweep`), intensity ramped from 0 "
             f"at the paper's step {STEP}{refined} (docs/guide/stability.md).", "",
             f"Machine: {C.machine_line(machine)}."
             + (f" Code: source digest {', '.join(f'`{d}`' for d in digests)} (summary.json "
                "`environment.source_digest` of the members)." if digests else ""), "",
             "*crossing*: the refined intensity at which the smallest eigenvalue of the symmetric branch "
             "crosses zero. *split*: the first step of the schedule whose shape anisotropy "
             "(k1 - k2)/(|k1| + |k2|) of the mean curvature tensor exceeds 10 %, the paper's criterion "
             "(it judged the split by eye on the same schedule). *I_c cos psi*: the crossing's "
             "vertical component.", ""]
    by = {tuple(r["key"]): r for r in results}
    nodes_all = sorted({r["key"][2] for r in results}, reverse=True)
    for geometry, sign in (("flat", 1), ("cap", 1), ("cap", -1)):
        rows = [r for r in results if r["key"][0] == geometry and r["key"][4] == sign and r["key"][3] == MAIN_NU]
        if not rows:
            continue
        title = {"flat": "Flat disc", "cap": "Spherical cap"}[geometry]
        if geometry == "cap":
            title += " bulging toward the lamp (curvature_radius = +10.025)" if sign > 0 else \
                " bulging away from the lamp (curvature_radius = -10.025)"
        lines += [f"### {title}, nu = {MAIN_NU:g}", "",
                  "| psi | paper | " + " | ".join(f"crossing ({n})" for n in nodes_all) + " | "
                  + " | ".join(f"split ({n})" for n in nodes_all) + f" | I_c cos psi ({nodes_all[0]}) |"
                  + f" split - paper, steps ({nodes_all[0]}) |",
                  "|---|---|" + "---|" * (2 * len(nodes_all) + 2)]
        for psi in (0, 15, 30, 45, 60):
            cells = [str(psi), fmt(PAPER[geometry][psi])]
            for n in nodes_all:
                m = by.get((geometry, psi, n, MAIN_NU, sign), {})
                none = m.get("status") == "complete" and m.get("crossing") is None
                cell = fmt(m.get("crossing"))
                if none:
                    cell = "no crossing found*" if m.get("first_split") else f"none up to {END[geometry]}"
                cells.append(cell)
            for n in nodes_all:
                cells.append(fmt(by.get((geometry, psi, n, MAIN_NU, sign), {}).get("first_split")))
            top = by.get((geometry, psi, nodes_all[0], MAIN_NU, sign), {}).get("crossing")
            cells.append(fmt(None if top is None else top * math.cos(math.radians(psi))))
            split = by.get((geometry, psi, nodes_all[0], MAIN_NU, sign), {}).get("first_split")
            cells.append("—" if split is None else f"{int(round((split - PAPER[geometry][psi]) / STEP)):+d}")
            lines.append("| " + " | ".join(cells) + " |")
        if any("no crossing found" in line for line in lines[-6:]):
            lines.append("")
            lines.append("\\* The path split, but the symmetric branch, with the critical modes the analysis "
                         "held, stayed stable as far as it was followed (summary.json: a `no_crossing` record).")
        lines.append("")
    nus = sorted({r["key"][3] for r in results})
    if len(nus) > 1:
        lines += ["### Poisson's ratio", "",
                  "| geometry | psi | nodes | " + " | ".join(f"crossing nu={nu:g}" for nu in nus) + " | "
                  + " | ".join(f"split nu={nu:g}" for nu in nus) + " | paper |",
                  "|---|---|---|" + "---|" * (2 * len(nus) + 1)]
        keys = sorted({(r["key"][0], r["key"][1], r["key"][2], r["key"][4]) for r in results
                       if r["key"][3] != MAIN_NU})
        for g, psi, n, sign in keys:
            cells = [g + ("" if g == "flat" else (" up" if sign > 0 else " down")), str(psi), str(n)]
            cells += [fmt(by.get((g, psi, n, nu, sign), {}).get("crossing")) for nu in nus]
            cells += [fmt(by.get((g, psi, n, nu, sign), {}).get("first_split")) for nu in nus]
            cells.append(fmt(PAPER[g][psi]))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += classical(by, nodes_all, nus)
    lines += reading(by, nodes_all, nus)
    lines += ["### Cost", "",
              "| member | vertices | steps | wall time (s) | of which analysis (s) | status |",
              "|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {member_name(*r['key'])} | {r.get('vertices', '—')} | {r.get('steps', '—')} | "
                     f"{fmt(r.get('wall_time'), 0)} | {fmt(r.get('analysis_time'), 0)} | {r['status']} |")
    total = sum(r.get("wall_time") or 0.0 for r in results)
    lines += ["", f"In all: {len(results)} members, {total:,.0f} s of run wall time."]
    return "\n".join(lines) + "\n"


def classical_threshold(nu, thickness=0.003, radius=1.0):
    """The natural-curvature disc threshold (Mansfield 1962; Seffen & McMahon 2007):
    kappa R^2 / t = 8 / (1 + nu)^(3/2) for a plate of membrane stiffness Y t; the
    threshold goes like sqrt(bending / membrane stiffness), and this model's membrane
    term carries t/4, so the threshold doubles. Under normal light the natural
    curvature is I (K0 = Id, m.n = -1), so this is an intensity."""
    return 2.0 * 8.0 * thickness / ((1.0 + nu) ** 1.5 * radius**2)


def classical(by, nodes_all, nus):
    """Our crossings against the classical threshold."""
    out = ["### Against the classical theory", "",
           "A free disc with uniform natural curvature kappa leaves the axisymmetric bowl at "
           "kappa R^2 / t = 8 / (1 + nu)^(3/2) (Mansfield 1962; Seffen & McMahon 2007) for the plate "
           "energy with membrane stiffness Y t. The threshold scales like the square root of bending over "
           "membrane stiffness; this model's membrane term carries t/4 (docs/report/derivation.md, kept as the paper "
           "writes it), so here kappa_c R^2 / t = 16 / (1 + nu)^(3/2). Under light the natural "
           "curvature is I |m.n| (K0 = Id), so the threshold is an intensity, and under slanted light "
           "it applies to I_c cos psi. `studies/table1.py: classical_threshold`, t = 0.003, R = 1.", "",
           "| nu | classical I_c | nodes | crossing, psi = 0 | ours / classical | I_c cos psi, psi = 15..60 / classical |",
           "|---|---|---|---|---|---|"]
    for nu in nus:
        ref = classical_threshold(nu)
        for n in nodes_all:
            m = by.get(("flat", 0, n, nu, 1), {})
            if m.get("crossing") is None:
                continue
            slanted = [by[("flat", p, n, nu, 1)]["crossing"] * math.cos(math.radians(p)) / ref
                       for p in (15, 30, 45, 60) if by.get(("flat", p, n, nu, 1), {}).get("crossing")]
            cell = f"{min(slanted):.3f} .. {max(slanted):.3f}" if slanted else "—"
            out.append(f"| {nu:g} | {ref:.4f} | {n} | {m['crossing']:.4f} | {m['crossing'] / ref:.3f} | {cell} |")
    ratios = [(nu, by[("flat", 0, n, nu, 1)]["crossing"] / classical_threshold(nu)) for nu in nus
              for n in nodes_all if by.get(("flat", 0, n, nu, 1), {}).get("crossing") is not None]
    if ratios:
        r = [x for _, x in ratios]
        per_nu = [max(x for v, x in ratios if v == nu) for nu in nus if any(v == nu for v, _ in ratios)]
        grows = len(per_nu) > 1 and all(b > a for a, b in itertools.pairwise(per_nu))
        psi0 = [by[("flat", 0, n, MAIN_NU, 1)]["crossing"] for n in nodes_all
                if by.get(("flat", 0, n, MAIN_NU, 1), {}).get("crossing") is not None]
        mesh = (f" The mesh does not explain it: the psi = 0 crossing at nu = {MAIN_NU:g} changes by "
                f"{100 * (max(psi0) - min(psi0)) / min(psi0):.2f} % over {len(psi0)} meshes (above, and "
                "docs/report/accuracy.md)." if len(psi0) > 1 else "")
        out += ["", f"Our crossings lie {100 * (min(r) - 1):.1f} to {100 * (max(r) - 1):.1f} % above "
                "the classical threshold" + (", and the gap grows with nu." if grows else ".") + mesh
                + " Not settled here: the theory's free disc against our centre clamp, "
                "its approximate (polynomial) deflection against the full solution, and its small-strain "
                "plate against the finite strains of the model.", ""]
    return out


def reading(by, nodes_all, nus):
    """Sentences computed from the members: convergence, the cos psi law, Poisson's ratio."""
    out = ["### Reading the table", ""]
    psis = (0, 15, 30, 45, 60)
    names = {("flat", 1): "flat disc", ("cap", -1): "cap (bowl)"}

    def crossing(g, p, n, nu, sign):
        return by.get((g, p, n, nu, sign), {}).get("crossing")

    for (g, sign), name in names.items():
        for fine, coarse in zip(nodes_all, nodes_all[1:]):
            diffs = [abs(crossing(g, p, fine, MAIN_NU, sign) - crossing(g, p, coarse, MAIN_NU, sign)) for p in psis
                     if crossing(g, p, fine, MAIN_NU, sign) is not None and crossing(g, p, coarse, MAIN_NU, sign) is not None]
            if diffs:
                out.append(f"* **Mesh convergence, {name}.** Between {coarse} and {fine} vertices the crossing "
                           f"moves by at most {max(diffs):.5f} in intensity over {len(diffs)} psi, "
                           f"{max(diffs) / STEP:.2f} of the schedule's step {STEP}.")
    for (g, sign), name in names.items():
        vert = [(p, crossing(g, p, nodes_all[0], MAIN_NU, sign) * math.cos(math.radians(p))) for p in psis
                if crossing(g, p, nodes_all[0], MAIN_NU, sign) is not None]
        if len(vert) >= 2:
            v = [x for _, x in vert]
            spread = 100 * (max(v) - min(v)) / min(v)
            verdict = ("the paper's remark that the vertical component stays nearly constant holds" if spread < 2
                       else f"it rises from {vert[0][1]:.4f} at psi = {vert[0][0]} to {vert[-1][1]:.4f} at "
                            f"psi = {vert[-1][0]}: nearly constant, but less so than the flat disc's")
            out.append(f"* **I_c cos psi** ({name}, {nodes_all[0]} vertices, nu = {MAIN_NU:g}, psi = "
                       f"{', '.join(str(p) for p, _ in vert)}) stays within {min(v):.5f} .. {max(v):.5f} "
                       f"({spread:.1f} %); {verdict}.")
    for nu in nus:
        for (g, sign), name in names.items():
            rows = [(p, n) for p in psis for n in sorted({k[2] for k in by if k[0] == g and k[3] == nu})
                    if by.get((g, p, n, nu, sign), {}).get("first_split") is not None]
            if rows:
                err = [(by[(g, p, n, nu, sign)]["first_split"] - PAPER[g][p]) / STEP for p, n in rows]
                hits = sum(abs(e) < 0.5 for e in err)
                within = sum(abs(e) < 1.5 for e in err)
                out.append(f"* **nu = {nu:g}, {name}**: the first split step equals the paper's value in {hits} "
                           f"of {len(rows)} members and is within one step in {within}; it is "
                           f"{min(err):+.0f} to {max(err):+.0f} steps from the paper.")
    return out + [""]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--geometry", nargs="+", default=["flat", "cap"], choices=["flat", "cap"])
    ap.add_argument("--psi", nargs="+", type=float, default=[0, 15, 30, 45, 60])
    ap.add_argument("--nodes", nargs="+", type=int, default=[12417, 6000, 3000])
    ap.add_argument("--poisson", nargs="+", type=float, default=[MAIN_NU, 0.3, 0.5])
    ap.add_argument("--cap-sign", nargs="+", type=int, default=[1, -1], choices=[1, -1])
    ap.add_argument("--workdir", type=Path, default=ROOT / "results" / "table1")
    ap.add_argument("--out", type=Path, default=C.RESULTS / "table1.json")
    ap.add_argument("--page", type=Path, default=C.REPORT / "validation.md",
                    help="the page whose table1 section is written")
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
    C.splice(args.page, "table1" if args.bending == KEYS_BY_PATH["model.bending"].default else f"table1_{args.bending}",
             report(members, machine, data.get("command")), source="studies/table1.py")
    print(f"wrote {C.rel(args.out)} and the Table 1 section of {C.rel(args.page)}")


if __name__ == "__main__":
    main()
