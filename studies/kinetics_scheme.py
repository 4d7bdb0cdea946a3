"""The kinetic time schemes on the step response: steps, work and rim-height error.

``cases/kinetics_step.toml`` as written (3000 vertices, light on at t = 0 at I = 1e-4,
off at t = 5 tau, tau = 1 s): backward Euler at its ``light.step`` = 0.05 tau, and
adaptive TR-BDF2 (the default scheme) at a few ``light.kinetics.tolerance``. For each:
the steps of the whole case (0 to 10 s) and of its rise (t <= 5 s), the tries the error
control rejected, the sparse factorisations, the wall time, and the largest rim-height
error over the rise relative to the static rim height.

The error is measured against two references, both recorded:

* ``linear``: the linear response ``rim_static (1 - exp(-t / tau))``, ``rim_static`` the
  state-coupled static equilibrium at the same light (``cases/flat_normal.toml`` at one
  keyframe, ``model.coupling = "state"``: the kinetic run's steady state);
* ``reference`` (the one the goal is judged on): TR-BDF2 at ``REFERENCE_TOLERANCE`` over
  the rise; between its steps its small departure from the linear response (the geometric
  nonlinearity and its own error) is interpolated linearly.

Each run is a ``photoshell`` subprocess at ``nice -n 10``. It writes
``studies/results/kinetics_scheme.json`` and two blocks of ``docs/report/performance.md``:
``kinetics:scheme`` (the reference and the table of the runs) and, at the page's foot,
``kinetics:scheme:provenance`` (``--report``: both from the JSON alone).

    python -m studies.kinetics_scheme
    python -m studies.kinetics_scheme --report
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from studies import lab as C

CASE = "cases/kinetics_step.toml"
STATIC_CASE = "cases/flat_normal.toml"
NICE = 10
#: the light goes off here (s); the error is measured on the rise, t <= RISE_END
RISE_END = 5.0
TAU = 1.0
#: the static reference: the same disc at the step's intensity, state-coupled
STATIC_SETS = ("mesh.nodes=3000", "model.coupling=state",
               "light.keyframes=[{time=0.0,intensity=1e-4,psi=0.0,theta=0.0}]")
#: the reference run: TR-BDF2 this tight, over the rise only
REFERENCE_TOLERANCE = 1e-7
RISE_SETS = ("light.keyframes=[{time=0.0,intensity=1e-4,psi=0.0,theta=0.0},"
             "{time=5.0,intensity=1e-4,psi=0.0,theta=0.0}]",)
TOLERANCES = (1e-3, 1e-4, 3e-5, 1e-5)
RESULT = C.RESULTS / "kinetics_scheme.json"


def _run(folder, case, sets):
    wall, p = C.photoshell(C.run_args(case, folder, sets), nice=NICE)
    print(f"  {C.rel(folder)}: exit {p.returncode} in {wall:.0f} s", flush=True)
    if p.returncode != 0:
        raise RuntimeError((p.stderr.strip().splitlines() or ["?"])[-1])
    return wall, C.read_summary(folder)


def _linear(t):
    return 1.0 - np.exp(-np.asarray(t) / TAU)


def measure(name, summary, wall, rim_static, reference, command) -> dict:
    steps = summary["steps"][1:]  # step 0 is the start
    rise = [s for s in steps if s["time"] <= RISE_END * (1 + 1e-12)]
    t = np.array([s["time"] for s in rise])
    ratio = np.array([s["rim_height"] for s in rise]) / rim_static
    err_linear = np.abs(ratio - _linear(t))
    err_reference = np.abs(ratio - (_linear(t) + np.interp(t, *reference)))
    return {
        "name": name, "command": command, "scheme": summary["model"]["kinetics"]["scheme"],
        "tolerance": summary["model"]["kinetics"].get("tolerance"),
        "steps": len(steps), "steps_rise": len(rise),
        "rejected_steps": sum(s.get("rejected_steps", 0) for s in steps),
        "step_cuts": sum(s["step_cuts"] for s in steps),
        "factorizations": sum(s["factorizations"] for s in summary["steps"]),
        "newton_iterations": sum(s["newton_iterations"] for s in steps),
        "wall_time": wall, "end_time": summary["steps"][-1]["time"],
        "max_error_vs_reference": float(err_reference.max()),
        "max_error_vs_linear": float(err_linear.max()),
        "error_at_tau_vs_linear": float(np.interp(TAU, t, ratio) - _linear(TAU)) if t[0] <= TAU else None,
    }


#: The block of docs/report/performance.md that holds the runs, and the one at the page's foot
#: that holds their provenance.
BLOCK, PROVENANCE_BLOCK = "kinetics:scheme", "kinetics:scheme:provenance"


def report(data: dict) -> str:
    """The block of docs/report/performance.md: the reference, then the table of the runs
    (numbers only; the page's prose around it is written by hand)."""
    ref = data["reference"]
    L = [C.kv_table([("case", f"`{data['case']}`"), ("static rim height", f"{data['rim_static']:.5g}"),
                     ("reference: TR-BDF2 tolerance", f"{ref['tolerance']:g}"),
                     ("reference: largest departure from 1 - exp(-t/tau)", f"{ref['max_departure_from_linear']:.1e}"),
                     ("rise (s)", f"0 to {RISE_END:g}")], ("quantity", "value")), "",
         "| run | steps (rise) | rejected | factorisations | wall (s) | error |", "|---|---|---|---|---|---|"]
    for r in data["runs"]:
        L.append(f"| {r['name']} | {r['steps']} ({r['steps_rise']}) | {r['rejected_steps']} | {r['factorizations']} "
                 f"| {r['wall_time']:.0f} | {r['max_error_vs_reference']:.1e} |")
    return "\n".join(L)


def provenance(data: dict) -> str:
    """The runs' code, machine, niceness and the commands that regenerate the block."""
    return C.kv_table([
        ("runs", "`python -m studies.kinetics_scheme`"),
        ("block from the JSON only", "`python -m studies.kinetics_scheme --report`"),
        ("commit", f"`{(data['git'].get('commit') or '?')[:7]}`"),
        ("source digest (`photoshell_cli`)", f"`{data['source_digest']}`"),
        ("machine", C.machine_line(data["machine"])),
        ("niceness", f"{NICE} (a shared machine)")], ("kinetic steps", "value"))


def write_blocks(data: dict) -> None:
    page = C.REPORT / "performance.md"
    C.splice(page, BLOCK, report(data), "studies/kinetics_scheme.py")
    C.splice(page, PROVENANCE_BLOCK, provenance(data), "studies/kinetics_scheme.py")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/photoshell_kinetics_scheme",
                    help="folder for the runs (outside the repository)")
    ap.add_argument("--report", action="store_true", help="the performance.md block from the JSON only")
    a = ap.parse_args(argv)
    if a.report:
        import json

        write_blocks(json.loads(RESULT.read_text()))
        return 0
    out = Path(a.out)
    data = C.record("kinetics_scheme")
    print("static reference", flush=True)
    _, static = _run(out / "static", STATIC_CASE, STATIC_SETS)
    rim_static = static["steps"][-1]["rim_height"]
    print("TR-BDF2 reference", flush=True)
    ref_sets = (f"light.kinetics.tolerance={REFERENCE_TOLERANCE!r}", *RISE_SETS)
    wall, ref = _run(out / "reference", CASE, ref_sets)
    rt = np.array([s["time"] for s in ref["steps"]])
    departure = np.array([s["rim_height"] for s in ref["steps"]]) / rim_static - _linear(rt)
    reference = (rt, departure)
    data.update(case=CASE, rim_static=rim_static, static_command=C.shown(C.run_args(STATIC_CASE, "OUT", STATIC_SETS)),
                reference={"tolerance": REFERENCE_TOLERANCE, "steps": len(ref["steps"]) - 1, "wall_time": wall,
                           "max_departure_from_linear": float(np.abs(departure).max()),
                           "command": C.shown(C.run_args(CASE, "OUT", ref_sets))},
                runs=[])
    plans = [("backward_euler dt=0.05", ("light.kinetics.scheme=backward_euler",))]
    plans += [(f"tr_bdf2 tolerance={tol:g}", (f"light.kinetics.tolerance={tol!r}",)) for tol in TOLERANCES]
    for name, sets in plans:
        print(name, flush=True)
        wall, s = _run(out / name.replace(" ", "_").replace("=", ""), CASE, sets)
        row = measure(name, s, wall, rim_static, reference, C.shown(C.run_args(CASE, "OUT", sets)))
        data["runs"].append(row)
        print(f"    {row['steps']} steps ({row['steps_rise']} on the rise), {row['rejected_steps']} rejected, "
              f"{row['factorizations']} factorisations, {wall:.0f} s; max error {row['max_error_vs_reference']:.2e} "
              f"(reference), {row['max_error_vs_linear']:.2e} (linear)", flush=True)
        C.save(RESULT, data)
    C.save(RESULT, data)
    write_blocks(data)
    print(f"wrote {C.rel(RESULT)} and docs/report/performance.md")
    return 0 if all(math.isfinite(r["max_error_vs_reference"]) for r in data["runs"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
