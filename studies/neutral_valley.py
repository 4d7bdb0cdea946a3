"""Walking along a neutral valley (``solver.valley_walks``), with and without: the table of
docs/guide/stability.md "Neutral modes".

A buckled cone or cylinder whose orientation is nearly free (a neutral mode: its eigenvalue
within ``spectrum.NEUTRAL`` of zero against the next soft mode's) must sometimes turn a long
way at one load. Newton then crawls along the valley. Each scene below is run twice on one
code version, with ``solver.valley_walks = 0`` (no walks) and with 8 (the default):

* ``flat_angled``: the paper's tilted lamp, cases/flat_angled.toml as committed (psi = 30,
  12417 vertices); ``flat_angled_n3000`` the same at 3000 vertices;
* ``cap_psi30``: the spherical cap (the bowl) under light at psi = 30 degrees, 3000
  vertices (the psi = 30 member of cases/spherical_cap_psi.toml, coarse);
* ``flat_angled_n1000``: cases/flat_angled.toml at 1000 vertices.

From each run without walks the page also reads where the mesh holds the cone's axis and
where it lets go (``pinning``: the orientation mode's eigenvalue at I = PIN_AT, the pinned
state's fold, the jump toward the lamp), and compares the flat disc's hold on three meshes.

A run still going after ``--limit`` seconds (default 1200) is stopped (SIGTERM: it ends after
the step it is in, marked interrupted) and its row says how far it got.

    nice -n 10 python -m studies.neutral_valley          # every run (about 1.5 h here)
    python -m studies.neutral_valley --only flat_angled  # one scene
    python -m studies.neutral_valley --report            # the page block from the JSON

Writes ``studies/results/neutral_valley.json`` and the ``neutral_valley`` block of
docs/guide/stability.md. Runs go to ``results/neutral_valley/NAME_WALKS``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path

from studies import lab as C

ROOT = C.ROOT
OUT = C.RESULTS / "neutral_valley.json"
PAGE = C.GUIDE / "stability.md"
WORK = ROOT / "results" / "neutral_valley"
#: The walks of the "with" run (the schema's default).
WALKS = 8
#: Seconds after which a run is stopped (``--limit``).
LIMIT = 1200.0

#: name -> (case or sweep file, sweep member index or None for a case, --set overrides, what it is)
SCENES = {
    "flat_angled": ("cases/flat_angled.toml", None, [], "flat disc, tilted lamp (psi = 30), 12417 vertices"),
    "flat_angled_n3000": ("cases/flat_angled.toml", None, ["mesh.nodes=3000"],
                          "flat disc, tilted lamp (psi = 30), 3000 vertices"),
    "cap_psi30": ("cases/spherical_cap_psi.toml", 1, ["mesh.nodes=3000"],
                  "spherical cap (bowl), psi = 30, 3000 vertices"),
    "flat_angled_n1000": ("cases/flat_angled.toml", None, ["mesh.nodes=1000"],
                          "flat disc, tilted lamp (psi = 30), 1000 vertices"),
}


def member_folder(name: str, walks: int) -> Path:
    return WORK / f"{name}_walks{walks}"


def arguments(name: str, walks: int, folder) -> list:
    """The photoshell arguments of a member (``run`` for a case, ``sweep --index`` for a sweep)."""
    file, index, sets, _ = SCENES[name]
    overrides = [x for s in (*sets, f"solver.valley_walks={walks}") for x in ("--set", s)]
    if index is None:
        return ["run", file, "-o", folder, *overrides]
    return ["sweep", file, "-o", folder, "--index", str(index), *overrides]


def run(name: str, walks: int, nice: int, limit: float) -> None:
    args = [*arguments(name, walks, member_folder(name, walks)), "-q", "--overwrite"]
    print("photoshell " + " ".join(map(str, args)), flush=True)
    wall, p = C.photoshell(args, nice=nice, stop_after=limit)
    print(f"  exit {p.returncode} in {wall:.0f} s", flush=True)


def facts(name: str, walks: int, limit: float | None = None) -> dict:
    top = member_folder(name, walks)
    if SCENES[name][1] is None:
        runs = [top] if (top / "summary.json").exists() else []
    else:
        runs = sorted(p for p in top.iterdir() if p.is_dir() and (p / "summary.json").exists()) if top.exists() else []
    if not runs:
        return {"status": "missing"}
    s = C.read_summary(runs[0])
    st = s.get("steps", [])
    last = st[-1] if st else {}
    worst = max(st, key=lambda x: x.get("factorizations", 0)) if st else {}
    return {"status": s.get("status"), "reason": s.get("reason") or s.get("error") or "",
            "limit": limit,
            "steps": len(st), "last_intensity": last.get("intensity"), "last_theta": last.get("theta"),
            "factorizations": sum(x.get("factorizations", 0) for x in st),
            "worst_step": {"intensity": worst.get("intensity"), "factorizations": worst.get("factorizations"),
                           "valley_walks": worst.get("valley_walks", 0), "wall_time": worst.get("wall_time")},
            "valley_walks": sum(x.get("valley_walks", 0) for x in st),
            "axis_deg": last.get("axis_direction_deg"), "tracking_error_deg": last.get("tracking_error_deg"),
            "wall_time": s.get("wall_time"), "source_digest": s.get("environment", {}).get("source_digest"),
            "command": C.shown(["photoshell", *arguments(name, walks, C.rel(top))]),
            "vertices": s.get("mesh", {}).get("vertices"), **pinning(s)}


def turned(a: float, b: float) -> float:
    """The angle between two axis directions (degrees, lines mod 180)."""
    return abs(((b - a) + 90.0) % 180.0 - 90.0)


#: An axis that moves more than this in one step has jumped (degrees).
JUMP = 10.0
#: The intensity at which the mesh's hold on the axis is compared (past every scene's critical
#: point, before every fold).
PIN_AT = 0.075


def pinning(summary: dict) -> dict:
    """The mesh-pinned orientation of a buckled sheet, from its steps past the first critical
    point: the softest eigenvalue (the orientation mode's: how firmly the mesh holds the axis)
    and the next mode's at the step nearest I = PIN_AT before the fold; the first step where the softest
    eigenvalue is negative (the pinned state's fold), with its axis; the first step whose axis
    moved more than JUMP degrees (the jump toward the lamp), with the axis before and after."""
    b = C.first(summary)
    if b is None:
        return {}
    past = [x for x in summary.get("steps", []) if x["time"] > b["time"] and x.get("axis_direction_deg") is not None
            and len(x.get("smallest_eigenvalues") or []) > 1]
    if not past:
        return {}
    out = {"critical_intensity": b.get("intensity")}
    jump = next((i for i in range(1, len(past)) if turned(past[i - 1]["axis_direction_deg"],
                                                        past[i]["axis_direction_deg"]) > JUMP), None)
    fold = next((x for x in past if x["smallest_eigenvalues"][0] < 0), None)
    upto = past[:jump] if jump is not None else past
    if fold is not None:
        upto = [x for x in upto if x["time"] < fold["time"]] or upto
    held = min(upto, key=lambda x: abs(x["intensity"] - PIN_AT))
    out["pinning"] = {"intensity": held["intensity"], "eigenvalue": held["smallest_eigenvalues"][0],
                      "next": held["smallest_eigenvalues"][1], "axis_deg": held["axis_direction_deg"]}
    if fold is not None:
        out["fold"] = {"intensity": fold["intensity"], "eigenvalue": fold["smallest_eigenvalues"][0],
                       "axis_deg": fold["axis_direction_deg"]}
    if jump is not None:
        out["jump"] = {"intensity": past[jump]["intensity"], "from_deg": past[jump - 1]["axis_direction_deg"],
                       "to_deg": past[jump]["axis_direction_deg"], "valley_walks": past[jump].get("valley_walks", 0)}
    return out


def fmt(x, spec=".4g"):
    return "—" if x is None else format(x, spec)


def block(data) -> str:
    digests = sorted({m.get("source_digest") for m in data["members"].values() if m.get("source_digest")})
    lines = [f"`python -m studies.neutral_valley`. Machine: {C.machine_line(data['machine'])}; code: source "
             "digest " + ", ".join(f"`{d}`" for d in digests) + ". Each scene twice on that code, without "
             f"walks (`solver.valley_walks = 0`) and with `solver.valley_walks = {WALKS}` (the default). A run "
             "still going after its limit was stopped there (status interrupted).", "",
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
        lines += [f"* {k.replace('|', ', walks ')}: {m['reason']}"
                  + (f" (the limit: {m['limit']:.0f} s)" if m.get("status") == "interrupted" and m.get("limit") else "")
                  for k, m in failed]
    lines += ["", *pinning_block(data)]
    lines += ["", "Commands:", "", "```sh", *[m["command"] for m in data["members"].values() if m.get("command")],
              "```"]
    return "\n".join(lines)


#: One light on three meshes: the flat disc under the tilted lamp (psi = 30, theta = 0) as it
#: rises to I = 1, coarse to fine.
MESH_SERIES = ("flat_angled_n1000", "flat_angled_n3000", "flat_angled")
NUMBER = {2: "two", 3: "three", 4: "four"}


def pinning_block(data) -> list[str]:
    """Where the mesh holds the cone's axis and where it lets go (``pinning`` of each scene's
    run without walks; the jump from the run with walks where the other never made it)."""
    lines = ["**What the valley is.** Past the critical point the cone's axis is held by the mesh, not by "
             "the light: the softest eigenvalue (the orientation mode's) is far below the next mode's. As "
             "the light grows its pull on the axis grows, the softest eigenvalue falls through zero (the "
             "pinned state's fold) and the cone must turn a long way toward the lamp at one load: that turn "
             "is the valley. From the runs above (without walks; the jump from the run with walks where "
             "the run without never made it):", "",
             "| scene | vertices | I_c | held: I, softest eigenvalue, next | fold: I, axis (deg) | "
             "jump: I, axis from -> to (deg), by |", "|---|---|---|---|---|---|"]
    rows = {}
    for name, (_, _, _, what) in SCENES.items():
        m0 = data["members"].get(f"{name}|0", {})
        m8 = data["members"].get(f"{name}|{WALKS}", {})
        if "pinning" not in m0:
            continue
        p, f = m0["pinning"], m0.get("fold")
        j, by = (m0["jump"], "Newton") if "jump" in m0 else (m8.get("jump"), "a valley walk")
        rows[name] = (m0, f, j)
        lines.append(f"| {what} | {m0.get('vertices')} | {fmt(m0.get('critical_intensity'))} | "
                     f"{fmt(p['intensity'])}, {fmt(p['eigenvalue'], '.2g')}, {fmt(p['next'], '.2g')} | "
                     + (f"{fmt(f['intensity'])}, {fmt(f['axis_deg'], '.1f')} | " if f else "none | ")
                     + (f"{fmt(j['intensity'])}, {fmt(j['from_deg'], '.1f')} -> {fmt(j['to_deg'], '.1f')}, {by} |"
                        if j else "none |"))
    series = [n for n in MESH_SERIES if n in rows]
    if len(series) > 1:
        ms = [rows[n][0] for n in series]
        folds = [rows[n][1]["intensity"] if rows[n][1] else None for n in series]
        orders = [math.log(a["pinning"]["eigenvalue"] / b["pinning"]["eigenvalue"]) / math.log(b["vertices"] / a["vertices"])
                  for a, b in itertools.pairwise(ms)]
        lines += ["", "On one light and " + f"{NUMBER.get(len(ms), len(ms))} meshes (" + ", ".join(f"{m['vertices']}" for m in ms)
                  + " vertices: the flat disc under the tilted lamp, at I = "
                  + ", ".join(fmt(m["pinning"]["intensity"], ".3g") for m in ms) + "), the mesh holds the axis "
                  "with a softest eigenvalue of " + ", ".join(fmt(m["pinning"]["eigenvalue"], ".2g") for m in ms)
                  + ", falling as N^-p with p = " + ", ".join(f"{p:.2f}" for p in orders)
                  + " (p = 1 is h^2, h the mesh spacing), while the next mode's barely moves ("
                  + ", ".join(fmt(m["pinning"]["next"], ".2g") for m in ms)
                  + "). The hold is the discretisation's: it falls about as h^2 and extrapolates to zero, and on "
                  "the continuum disc, whose orientation costs nothing but the light's pull, the light "
                  "alone would pick the axis. The pinned state folds at I = "
                  + ", ".join(fmt(x) for x in folds) + ", closer to the critical point on each finer mesh"
                  + (", and the finest run without walks did not get past its fold (it stopped at I = "
                     f"{fmt(ms[-1].get('last_intensity'))}, status {ms[-1]['status']})"
                     if "jump" not in ms[-1] and ms[-1].get("status") != "complete" else "") + "."]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=list(SCENES), help="these scenes only")
    ap.add_argument("--nice", type=int, default=0, help="run each member under nice -n NICE")
    ap.add_argument("--report", action="store_true", help="Do not run; rewrite the page block from the JSON.")
    ap.add_argument("--limit", type=float, default=LIMIT, help="stop a run after this many seconds (SIGTERM)")
    args = ap.parse_args(argv)
    names = args.only or list(SCENES)
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    if not args.report:
        data.update(C.record("neutral_valley"))
        data.setdefault("members", {})
        for name in names:
            for walks in (0, WALKS):
                run(name, walks, args.nice, args.limit)
                data["members"][f"{name}|{walks}"] = facts(name, walks, args.limit)
                C.save(OUT, data)
    # every member's facts again from its run folder where it is there (fields added since it ran)
    for key, m in data.get("members", {}).items():
        name, walks = key.split("|")
        if name in SCENES and facts(name, int(walks))["status"] != "missing":
            data["members"][key] = facts(name, int(walks), m.get("limit"))
    C.splice(PAGE, "neutral_valley", block(data), "studies/neutral_valley.py")
    print(block(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
