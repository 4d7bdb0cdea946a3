"""Walking along a neutral valley (``solver.valley_walks``), with and without: the table of
docs/stability.md "Neutral modes".

A buckled cone or cylinder whose orientation is nearly free (a neutral mode: its eigenvalue
within ``spectrum.NEUTRAL`` of zero against the next soft mode's) must sometimes turn a long
way at one load. Newton then crawls along the valley. Each scene below is run twice on one
code version, with ``solver.valley_walks = 0`` (the default: no walks) and with 8:

* ``cap_psi30``: the spherical cap (the bowl) under light at psi = 30 degrees, 3000
  vertices (the psi = 30 member of cases/spherical_cap_psi.toml, coarse);
* ``flat_theta90``: the flat disc whose lamp turns from theta = 0 to 90 degrees at I = 1,
  1000 vertices (the theta = 90 member of cases/flat_theta_sweep.toml, coarse).

    nice -n 10 python benchmarks/neutral_valley.py          # every run (about 30 min here)
    python benchmarks/neutral_valley.py --report            # the page block from the JSON

Writes ``benchmarks/results/neutral_valley.json`` and the ``neutral_valley`` block of
docs/stability.md. Runs go to ``results/neutral_valley/NAME_WALKS``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as C  # noqa: E402

ROOT = C.ROOT
OUT = C.RESULTS / "neutral_valley.json"
PAGE = C.DOCS / "stability.md"
WORK = ROOT / "results" / "neutral_valley"
#: The walks of the "with" run (the schema's default is none).
WALKS = 8

#: name -> (sweep file, member index, --set overrides, what it is)
SCENES = {
    "cap_psi30": ("cases/spherical_cap_psi.toml", 1, ["mesh.nodes=3000"],
                  "spherical cap (bowl), psi = 30, 3000 vertices"),
    "flat_theta90": ("cases/flat_theta_sweep.toml", 3, ["mesh.nodes=1000"],
                     "flat disc, lamp turned to theta = 90 at I = 1, 1000 vertices"),
}


def member_folder(name: str, walks: int) -> Path:
    return WORK / f"{name}_walks{walks}"


def run(name: str, walks: int, nice: int) -> None:
    sweep, index, sets, _ = SCENES[name]
    folder = member_folder(name, walks)
    args = ["sweep", sweep, "-o", folder, "--index", str(index), "-q", "--overwrite",
            *[x for s in (*sets, f"solver.valley_walks={walks}") for x in ("--set", s)]]
    print("photoshell " + " ".join(map(str, args)), flush=True)
    wall, p = C.photoshell(args, nice=nice)
    print(f"  exit {p.returncode} in {wall:.0f} s", flush=True)


def facts(name: str, walks: int) -> dict:
    sweep, index, sets, _ = SCENES[name]
    top = member_folder(name, walks)
    runs = sorted(p for p in top.iterdir() if p.is_dir() and (p / "summary.json").exists()) if top.exists() else []
    if not runs:
        return {"status": "missing"}
    s = C.read_summary(runs[0])
    st = s.get("steps", [])
    last = st[-1] if st else {}
    worst = max(st, key=lambda x: x.get("factorizations", 0)) if st else {}
    return {"status": s.get("status"), "reason": s.get("reason") or s.get("error") or "",
            "steps": len(st), "last_intensity": last.get("intensity"), "last_theta": last.get("theta"),
            "factorizations": sum(x.get("factorizations", 0) for x in st),
            "worst_step": {"intensity": worst.get("intensity"), "factorizations": worst.get("factorizations"),
                           "valley_walks": worst.get("valley_walks", 0), "wall_time": worst.get("wall_time")},
            "valley_walks": sum(x.get("valley_walks", 0) for x in st),
            "axis_deg": last.get("axis_direction_deg"), "tracking_error_deg": last.get("tracking_error_deg"),
            "wall_time": s.get("wall_time"), "source_digest": s.get("environment", {}).get("source_digest"),
            "command": C.shown(["photoshell", "sweep", sweep, "-o", C.rel(top), "--index", str(index),
                                *[x for o in (*sets, f"solver.valley_walks={walks}") for x in ("--set", o)]])}


def fmt(x, spec=".4g"):
    return "—" if x is None else format(x, spec)


def block(data) -> str:
    digests = sorted({m.get("source_digest") for m in data["members"].values() if m.get("source_digest")})
    lines = [f"`python benchmarks/neutral_valley.py`. Machine: {C.machine_line(data['machine'])}; code: source "
             "digest " + ", ".join(f"`{d}`" for d in digests) + ". Each scene twice on that code, without "
             f"walks (`solver.valley_walks = 0`, the default) and with `solver.valley_walks = {WALKS}`.", "",
             "| scene | walks | status | last I | steps | factorisations | costliest step: I, factorisations, "
             "walks, s | walks in all | axis (deg) | tracking error (deg) | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (_, _, _, what) in SCENES.items():
        for walks in (0, WALKS):
            m = data["members"].get(f"{name}|{walks}", {"status": "missing"})
            if m["status"] == "missing":
                lines.append(f"| {what} | {walks} | not run | | | | | | | | |")
                continue
            w = m["worst_step"]
            lines.append(f"| {what} | {walks} | {m['status']} | {fmt(m['last_intensity'])} | {m['steps']} | "
                         f"{m['factorizations']} | {fmt(w['intensity'])}, {w['factorizations']}, "
                         f"{w['valley_walks']}, {fmt(w['wall_time'], '.0f')} | {m['valley_walks']} | "
                         f"{fmt(m['axis_deg'], '.1f')} | {fmt(m['tracking_error_deg'], '.1f')} | "
                         f"{fmt(m['wall_time'], '.0f')} |")
    failed = [(k, m) for k, m in data["members"].items() if m.get("status") not in ("complete", "missing")]
    if failed:
        lines += ["", "Why the runs that stopped stopped (`reason` of their summary.json):", ""]
        lines += [f"* {k.replace('|', ', walks ')}: {m['reason']}" for k, m in failed]
    lines += ["", "Commands:", "", "```sh", *[m["command"] for m in data["members"].values() if m.get("command")],
              "```"]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=list(SCENES), help="these scenes only")
    ap.add_argument("--nice", type=int, default=0, help="run each member under nice -n NICE")
    ap.add_argument("--report", action="store_true", help="Do not run; rewrite the page block from the JSON.")
    args = ap.parse_args(argv)
    names = args.only or list(SCENES)
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    if not args.report:
        data.update(C.record("neutral_valley"))
        data.setdefault("members", {})
        for name in names:
            for walks in (0, WALKS):
                run(name, walks, args.nice)
                data["members"][f"{name}|{walks}"] = facts(name, walks)
                C.save(OUT, data)
    C.splice(PAGE, "neutral_valley", block(data), "benchmarks/neutral_valley.py")
    print(block(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
