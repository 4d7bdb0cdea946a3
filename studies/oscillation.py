"""Self-sustained motion under constant light (docs/report/oscillation.md): the scenes' runs and
the page's numbers and pictures.

Scenes (each a case file, run as ``photoshell`` subprocesses at ``nice -n 10``):

1. ``strip``: the buckled strip under a lamp at psi = 65 with smooth shadows
   (cases/strip_waves.toml, kinetic, I = 8 held) and its steady states against the
   intensity (cases/strip_waves_steady.toml, growth rates at every step), and the same
   steady path at psi = 55 and 75: where the steady states end;
2. ``cantilever``: cases/kinetics_cantilever.toml;
3. ``sunflower``: cases/kinetics_sunflower.toml;
4. ``swivel_hopf``: the pinned sheet of cases/swivel_flat_pinned.toml at 500 vertices under
   the state coupling, I 0 -> 1 at psi = 60: its Hopf point followed in psi over [50, 70]
   (``stability.follow = "hopf"``), and ``swivel_grid``: the sweep
   cases/kinetics_swivel_onset_sweep.toml, kinetic runs of the same sheet at constant I on a
   grid of (psi, I), each watched for a limit cycle, collected with ``--curve`` over the curve.

Runs go to ``results/oscillation/SCENE``; a folder holding a complete run of the same source
digest is reused (``--rerun`` runs again). ``--report`` only draws and writes
``studies/results/oscillation.json``, the blocks of docs/report/oscillation.md between its
``oscillation:*`` markers and docs/report/img/oscillation_*.png. ``--update SCENE ...`` measures
only those scenes' folders again and keeps every other scene's results as the file has them (its
folder need not exist), rewriting the blocks that show them with the pictures already drawn.
A run of some scenes (``--only``) on a machine that lacks the others' folders ends in that
update, not in the full report (which would write the absent scenes as not run).

    python -m studies.oscillation                 # run what is missing, then report
    python -m studies.oscillation --only strip_time swivel_hopf
    python -m studies.oscillation --report
    python -m studies.oscillation --update strip_period_3000   # one scene again, the rest as saved
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from studies import lab as C

ROOT = C.ROOT
RUNS = ROOT / "results" / "oscillation"
IMG = C.REPORT / "img"
PAGE = C.REPORT / "oscillation.md"
RESULTS = C.RESULTS / "oscillation.json"
NICE = 10

SWIVEL = ("mesh.nodes=500", "model.coupling=state")
SWIVEL_RAMP = ("light.keyframes=[{time=0.0,intensity=0.0,psi=60.0,theta=0.0},"
               "{time=1.0,intensity=1.0,psi=60.0,theta=0.0}]")
#: the sweeps: name -> sweep file (the time-run grid around the Hopf curve)
SWEEPS = {"swivel_grid": "cases/kinetics_swivel_onset_sweep.toml"}
#: the run whose Hopf curve the grid is drawn over
GRID_CURVE = "swivel_hopf"


def steady_at(psi: float) -> tuple:
    return (f"light.keyframes=[{{time=0.0,intensity=0.0,psi={psi},theta=0.0}},"
            f"{{time=1.0,intensity=0.0,psi={psi},theta=0.0}},{{time=2.0,intensity=60.0,psi={psi},theta=0.0}}]",
            "stability.follow=none")


#: name -> (case file, overrides)
SCENES = {
    "strip_time": ("cases/strip_waves.toml", ()),
    **{f"strip_time_I{i}": ("cases/strip_waves.toml", (
        "light.keyframes=[{time=0.0,intensity=0.0,psi=65.0,theta=0.0},{time=1.0,intensity=0.0,psi=65.0,theta=0.0},"
        f"{{time=1.5,intensity={i}.0,psi=65.0,theta=0.0}},{{time={end},intensity={i}.0,psi=65.0,theta=0.0}}]",))
       # below the fold: to 30 s (does it settle?); above it: to 7 s, a period of snaps after the first
       for i, end in ((6, "30.0"), (7, "7.0"), (10, "7.0"))},
    # the strip at 3000 vertices (the speed item): run to t = 7, a period of snaps after the
    # first, its cost against the 600-vertex run's over the same stretch
    "strip_period_3000": ("cases/strip_waves.toml", ("mesh.nodes=3000", (
        "light.keyframes=[{time=0.0,intensity=0.0,psi=65.0,theta=0.0},{time=1.0,intensity=0.0,psi=65.0,theta=0.0},"
        "{time=1.5,intensity=8.0,psi=65.0,theta=0.0},{time=7.0,intensity=8.0,psi=65.0,theta=0.0}]"))),
    "strip_steady": ("cases/strip_waves_steady.toml", ()),
    "strip_steady_psi55": ("cases/strip_waves_steady.toml", steady_at(55.0)),
    "strip_steady_psi75": ("cases/strip_waves_steady.toml", steady_at(75.0)),
    "cantilever": ("cases/kinetics_cantilever.toml", ()),
    "sunflower": ("cases/kinetics_sunflower.toml", ()),
    "swivel_hopf": ("cases/swivel_flat_pinned.toml", SWIVEL + (SWIVEL_RAMP, "stability.follow=hopf",
                                                              "stability.follow_range=[50.0, 70.0]")),
}


#: scenes the benchmark stops after this many seconds of wall time (SIGTERM: the run ends
#: after the step it is in, marked interrupted): the path at psi = 55 loses stability
#: mechanically and then crawls (steps of 1e-5 in schedule time, some 700 factorisations
#: each), which says all it has to say within this time
STOP_AFTER = {"strip_steady_psi55": 400.0}


def folder(scene: str) -> Path:
    return RUNS / scene


def fresh(path: Path, rerun: bool) -> dict | None:
    """The summary of a finished run of this source digest in ``path`` (complete or failed), or None."""
    s = C.read_summary(path)
    if rerun or s is None or s.get("status") not in ("complete", "failed"):
        return None
    return s if (s.get("environment") or {}).get("source_digest") == C.source_digest() else None


def sweep_commands(name: str) -> list[str]:
    out = C.rel(folder(name))
    return [f"photoshell sweep {SWEEPS[name]} -o {out} --jobs 1",
            f"photoshell sweep {SWEEPS[name]} -o {out} --collect --curve {C.rel(folder(GRID_CURVE))}"]


def run_sweep(name: str, rerun: bool) -> None:
    out = folder(name)
    args = ["sweep", SWEEPS[name], "-o", out, "--jobs", "1", "-q"] + (["--overwrite"] if rerun else [])
    wall, p = C.photoshell(args, nice=NICE)
    print(f"  {C.rel(out)}: exit {p.returncode} in {wall:.0f} s", flush=True)
    if p.returncode != 0:
        print("   ", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)
    if C.read_summary(folder(GRID_CURVE)) is not None:
        wall, p = C.photoshell(["sweep", SWEEPS[name], "-o", out, "--collect", "--curve", folder(GRID_CURVE)])
        print(f"  collected {C.rel(out)}: exit {p.returncode}", flush=True)


def command(scene: str) -> str:
    case, sets = SCENES[scene]
    extra = " ".join(f"--set '{s}'" if any(ch in s for ch in "[{ ") else f"--set {s}" for s in sets)
    return f"photoshell run {case} -o {C.rel(folder(scene))} {extra}".strip()


def run_scene(scene: str, rerun: bool) -> None:
    out = folder(scene)
    if fresh(out, rerun) is not None:
        print(f"  reuse {C.rel(out)}", flush=True)
        return
    case, sets = SCENES[scene]
    wall, p = C.photoshell(C.run_args(case, out, sets), nice=NICE, stop_after=STOP_AFTER.get(scene))
    print(f"  {C.rel(out)}: exit {p.returncode} in {wall:.0f} s", flush=True)
    if p.returncode != 0:
        print("   ", (p.stderr.strip().splitlines() or ["?"])[-1], flush=True)
    (out / "niceness.json").write_text(json.dumps({"nice": NICE, "wall_time": wall}))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="scenes to run (prefixes of their names)")
    ap.add_argument("--rerun", action="store_true")
    ap.add_argument("--report", action="store_true", help="only measure, draw and write")
    ap.add_argument("--update", nargs="+", metavar="SCENE",
                    help="measure only these scenes' folders again; the rest keep their saved results")
    args = ap.parse_args(argv)
    if args.update:
        from studies import oscillation_report as R

        unknown = [s for s in args.update if s not in SCENES]
        if unknown:
            ap.error(f"--update: no scene {', '.join(unknown)} (scenes: {', '.join(SCENES)})")
        R.update(args.update, SCENES, folder, command, sweep_commands("swivel_grid"), NICE)
        return 0
    from studies import oscillation_report as R

    names = list(SCENES)
    if not args.report:
        names = [s for s in SCENES if not args.only or any(s.startswith(o) for o in args.only)]
        for s in names:
            run_scene(s, args.rerun)
        for s in SWEEPS:
            if not args.only or any(s.startswith(o) for o in args.only):
                run_sweep(s, args.rerun)
        missing = absent(SCENES)
        if missing and R.RESULTS.exists():
            # the other scenes' folders are not here (another machine ran them): measure only
            # what ran, and keep the rest as the results file has them
            print(f"  no run folder for {', '.join(missing)}: updating {', '.join(names)} only", flush=True)
            R.update([n for n in names if n not in missing], SCENES, folder, command, sweep_commands("swivel_grid"),
                     NICE)
            return 0
    R.report(SCENES, folder, command, sweep_commands("swivel_grid"), NICE)
    return 0


def absent(scenes) -> list[str]:
    """The scenes without a run folder holding a summary here."""
    return [s for s in scenes if C.read_summary(folder(s)) is None]


if __name__ == "__main__":
    raise SystemExit(main())
