"""``photoshell run``: a case file in, an XDMF time series and a summary out.

The data flow of a run, one layer after the other: the case, its mesh
(:mod:`.mesh.build`), the model (:mod:`.shell`), the path (:mod:`.solvers`),
the outputs (:mod:`.output`). The solvers never write files; they hand every
completed step to a :class:`StepWriter`, which flushes it at once into the run
folder (:mod:`.output.layout` owns its layout and lock, :mod:`.output.run_folder` its
state and summary).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ._signals import stop_flag
from .errors import CaseError, ConvergenceError, DiskSpaceError, OutputError
from .mesh.build import build_mesh
from .output import layout
from .output import run_folder as rf
from .solvers.records import CODES

#: A step this close to the schedule's end (relative to its length) is its last: always written.
LAST_STEP_RTOL = 1e-12

# --------------------------------------------------------------------------- set-up
def build_model(case, vertices, triangles):
    """The :class:`~photoshell_cli.shell.model.ShellModel` of a case on a mesh."""
    from .shell.boundary import clamp_mask, spring_vertices
    from .shell.director import director_field
    from .shell.model import ShellModel

    d = case.data
    vertices = imperfect(vertices, d.get("stability", {}))
    b = d["boundary"]
    clamped = clamp_mask(vertices, b["clamp"], case.source)
    springs = b.get("springs")
    sv = np.empty(0, np.int64)
    k = 0.0
    if springs is not None and springs["stiffness"] > 0.0:
        sv = spring_vertices(vertices, springs, clamped, case.source)
        k = float(springs["stiffness"])
    director = director_field(vertices, triangles, d["director"], case.source) if "director" in d else None
    m = d["material"]
    return ShellModel(vertices, triangles, m["thickness"], m["young"], m["poisson"], clamped,
                      director=director, spring_vertices=sv, spring_stiffness=k, threads=d["solver"]["threads"],
                      bending=d["model"]["bending"])


def case_schedule(case, model):
    """The case's light schedule (:class:`~.shell.light.Schedule`), with its ``light.mask``
    read for the model's triangles when it has one."""
    from .shell.light import Schedule

    L = case.data["light"]
    schedule = Schedule.from_keyframes(L["keyframes"])
    if L.get("mask"):
        from .shell.mask import read_mask

        schedule = schedule.masked(read_mask(L["mask"], len(model.triangles), case.source))
    return schedule


def kernel_key(case) -> tuple:
    """What numba compiles for ``case``, read from the case alone (no mesh): the model's energy
    terms (:func:`.shell.model.energy_terms`) and bending scheme, the coupling, the shadows and
    whether the run is kinetic. Two cases with the same key use the same compiled kernels (a
    mesh file counts as curved: only its vertices would tell)."""
    from .mesh.generate import CURVED_SHAPES
    from .shell.model import energy_terms

    d = case.data
    springs = d["boundary"].get("springs")
    curved = bool(d["mesh"].get("file")) or d["geometry"]["shape"] in CURVED_SHAPES
    terms = energy_terms(curved=curved, director="director" in d, springs=bool(springs and springs["stiffness"] > 0))
    return (*terms, d["model"]["bending"], d["model"]["coupling"], d["light"]["shadows"], "kinetics" in d["light"])


def clamp_motion(case, model):
    """The prescribed motion of the case's clamps (:class:`.shell.boundary.ClampMotion`) on
    the model's regions, or None when no clamp moves."""
    from .shell.boundary import ClampMotion, clamp_regions

    clamp = case.data["boundary"]["clamp"]
    regions = clamp if isinstance(clamp, list) else [clamp]
    if not any("motion" in r for r in regions):
        return None
    return ClampMotion.of_case(clamp, clamp_regions(model.vertices, clamp, case.source))


def path_options(case):
    """The path follower's options from a resolved case (every default is the schema's)."""
    from .solvers.bifurcation import BifurcationOptions
    from .solvers.newton import NewtonOptions
    from .solvers.continuation.options import PathOptions

    d = case.data
    s, L, st = d["solver"], d["light"], d["stability"]
    newton = NewtonOptions(tolerance=s["tolerance"], max_iterations=s["max_iterations"],
                           line_search=s["line_search"], reuse=s["reuse"], valley_walks=s["valley_walks"])
    bif = BifurcationOptions(eigenvalues=st["eigenvalues"], tolerance=st["critical_tolerance"],
                             detect=st["detect"], split=st["split"], sign=st["sign"], switch=st["switch"],
                             refine=st["refine"])
    return PathOptions(step=L["step"], min_step=L["min_step"], max_step=L["max_step"], grow=s["grow"],
                       easy_iterations=s["easy_iterations"], max_cuts=s["max_cuts"], path=s["path"],
                       newton=newton, check_stability=s["check_stability"], eigenvalues=st["eigenvalues"],
                       eigensolver=s["eigensolver"], predictor=s["predictor"],
                       stop_after_split=st["stop"] == "bifurcation", bifurcation=bif,
                       every_step=st["every_step"])


def imperfect(vertices, stability: dict) -> np.ndarray:
    """The reference shape with the case's saddle imperfection ``z += a (x'^2 - y'^2) / R``."""
    a = float(stability.get("imperfection", 0.0))
    if a == 0.0:
        return vertices
    phi = np.radians(float(stability.get("imperfection_angle", 0.0)))
    c = 0.5 * (vertices[:, :2].max(axis=0) + vertices[:, :2].min(axis=0))
    R = 0.5 * float(np.ptp(vertices[:, :2], axis=0).max())
    x = (vertices[:, 0] - c[0]) * np.cos(phi) + (vertices[:, 1] - c[1]) * np.sin(phi)
    y = -(vertices[:, 0] - c[0]) * np.sin(phi) + (vertices[:, 1] - c[1]) * np.cos(phi)
    out = vertices.copy()
    out[:, 2] += a * (x**2 - y**2) / R
    return out


# --------------------------------------------------------------------------- the run
def run_case(case, directory: Path, *, overwrite=False, resume=False, reporter=None, should_stop=None) -> dict:
    """Run a loaded case into ``directory``; returns the final summary.

    ``reporter`` (optional) gets ``start(schedule, resume_time)``, ``step(entry)``,
    ``event(line)`` and ``stop()`` calls for a progress display. ``should_stop``
    (optional), asked after every step, stops the run there when it returns true, as
    Ctrl-C does: status interrupted, resumable, the reason "stopped by the caller".
    """
    from .case.load import Case
    from .case.units import describe as describe_units
    from .case.units import model_data
    from .mesh.quality import mesh_quality
    from .solvers.cycles import CycleDetector

    t_start, cpu_start = time.perf_counter(), time.process_time()
    watched(case)  # a bad event is the case's error, before anything is written
    folder = open_folder(case, directory, overwrite=overwrite, resume=resume)
    try:
        folder.write_case(case.data)
        given = case
        case = Case(model_data(case.data), case.source)  # lengths and intensities in the model's units
        vertices, triangles = build_mesh(case)
        model = build_model(case, vertices, triangles)
        schedule = case_schedule(case, model)
        problem, follower, solver, options = path_follower(case, model, schedule, clamp_motion(case, model))
        summary = rf.new_summary(str(given.file or given.source), given.data,
                                 model.describe() | describe_units(given.data) | describe_kinetics(case) | describe_shadows(case),
                                 mesh_quality(vertices, triangles), _plain(options), solver.name)
        kinetics = case.data["light"].get("kinetics")
        writer = StepWriter(folder, model, problem, follower, summary, case.data["output"]["every"],
                            reporter, t_start, cpu_start, cycles=None if kinetics is None else CycleDetector(),
                            stop_on_cycle=kinetics is not None and kinetics["limit_cycle"] in ("stop", "shoot"))
        u, t, index = writer.resume() if resume else (None, schedule.start, 0)
        with stop_flag() as flag, writer:
            def stop():
                if flag["stop"] is None and should_stop is not None and should_stop():
                    flag["stop"] = "the caller"
                return flag["stop"] is not None or writer.short is not None or writer.cycle_stop

            try:
                if u is None:
                    u = follower.initial(np.zeros(model.n_dofs), writer.on_step)
                status = layout.INTERRUPTED if stop() else \
                    follower.run(u, t, index, writer.on_step, should_stop=stop)
                if status == layout.COMPLETE and case.data["stability"]["follow"] != "none":
                    onset_curve(case, problem, follower, options, writer)
            except ConvergenceError as exc:
                if case.data["stability"]["follow"] == "fold" and kinetics is None:
                    # a non-potential path ends at its fold (no energy to snap down by): the
                    # fold is followed all the same, the run still failed where it was asked
                    onset_curve(case, problem, follower, options, writer)
                writer.finish(layout.FAILED, str(exc))
                raise
        last = summary["steps"][-1]["index"]
        if status == layout.INTERRUPTED and flag["stop"] is None and writer.short is not None:
            writer.finish(status, f"stopped after step {last}: {writer.short}")  # resumable, but an error
            raise DiskSpaceError(f"{writer.short}: stopped after step {last}; free some space, then continue "
                              "(photoshell run --resume, or the same sweep again)")
        if status == layout.INTERRUPTED and flag["stop"] is None and writer.cycle_stop:
            action = case.data["light"]["kinetics"]["limit_cycle"]
            if action == "shoot":
                shoot_cycle(case, problem, follower, options, writer)
            return writer.finish(layout.COMPLETE, f"stopped after step {last}: the motion settled onto a limit "
                                 f'cycle (light.kinetics.limit_cycle = "{action}")')
        reason = f"stopped by {flag['stop']} after step {last}" if status == layout.INTERRUPTED else follower.stopped
        return writer.finish(status, reason)
    finally:
        folder.release()


def angle_family(problem, name: str):
    """``p -> problem`` with every keyframe's angle ``name`` ("psi" or "theta") set to ``p``:
    the family an onset is followed in (the model and everything else the same)."""
    import dataclasses

    base = problem.schedule

    def family(p):
        schedule = dataclasses.replace(base, **{name: np.full_like(getattr(base, name), float(p))})
        return type(problem)(problem.model, schedule, problem.motion, problem.shadows)

    return family


#: ``stability.follow`` -> (the path's record kind, its words)
ONSETS = {"hopf": ("hopf", "Hopf point"), "fold": ("fold", "fold")}


def onset_curve(case, problem, follower, options, writer) -> None:
    """Follow the path's first onset of the kind ``stability.follow`` (a Hopf point, its
    first loss of stability; or a fold) in ``stability.follow_parameter`` over
    ``stability.follow_range``, both ways from the case's value, into one ``hopf_curve`` or
    ``fold_curve`` record (solvers/continuation/hopf.py, fold.py); a path without one gets a
    note in its reason."""
    from .solvers.continuation import fold as fd
    from .solvers.continuation import hopf as hp

    st = case.data["stability"]
    what = st["follow"]
    name, (a, b), step = st["follow_parameter"], st["follow_range"], st["follow_step"]
    kind, words = ONSETS[what]
    found = [e for e in follower.events if e.kind == kind and getattr(e, "state", None) is not None
             and (kind != "hopf" or e.direction == "loss")]
    if not found:
        writer.note(f"stability.follow = {what!r}: no {words} on the path to follow")
        return
    own = float(getattr(problem.schedule, name)[0])
    family = angle_family(problem, name)
    backend = linear_solver(case, problem.pattern, unsymmetric=True).name
    curve = hp.CurveOptions(step=step, min_step=step / 64, max_step=4 * step)
    if writer.reporter is not None and hasattr(writer.reporter, "event"):
        writer.reporter.event(f"following the {words} at I = {writer.describe(found[0].time)['intensity']:.6g} "
                              f"in {name} over [{a:g}, {b:g}]")
    ends = [end for end in (b, a) if end != own]
    try:
        if what == "hopf":
            start, opts = hp.HopfStart.from_record(found[0]), hp.HopfOptions(newton=options.newton, solver=backend)
            halves = [hp.follow_hopf(family, (own, end), start, opts, curve) for end in ends]
        else:
            start, opts = fd.FoldStart.from_record(found[0]), fd.FoldOptions(newton=options.newton, solver=backend)
            halves = [fd.follow_fold(family, (own, end), start, opts, curve) for end in ends]
    except ConvergenceError as exc:
        writer.note(f"stability.follow = {what!r}: the path's {words} could not be located again: {exc}")
        return
    points = sorted({q.parameter: q for h in halves for q in h.points}.values(), key=lambda q: q.parameter)
    parts = [(h.stop, end) for h, end in zip(halves, ends)]
    note = "; ".join(h.note for h in halves)
    wall = float(sum(h.wall_time for h in halves))
    if what == "hopf":
        bt = next((h.bogdanov_takens for h in halves if h.bogdanov_takens is not None), None)
        merged = hp.HopfCurveResult(points, halves[0].stop, note, wall_time=wall, parts=parts,
                                    bogdanov_takens=bt).record()
    else:
        merged = fd.FoldCurveResult(points, halves[0].stop, note, wall_time=wall, parts=parts).record()
    for h, end in zip(halves, ends):
        if h.stop == "correction_failed":   # why, in words, for the reader of the run's reason
            writer.note(f"the {words} curve toward {name} = {end:g}: {h.note}")
    merged.parameter_name = f"light.{name}"
    if writer.reporter is not None and hasattr(writer.reporter, "event"):
        writer.reporter.event(describe_bifurcation(merged.to_dict(writer.describe)))
    follower.events.append(merged)
    writer.flush()


def shoot_cycle(case, problem, follower, options, writer) -> None:
    """The periodic orbit through a kinetic run's last state by shooting (solvers/shooting.py),
    from the settled cycle's period; its period, multipliers and costs fill in the last
    ``limit_cycle`` record. A shooting that fails leaves the record as detected, with a note."""
    from .solvers.names import SHOOT_STEPS
    from .solvers.shooting import shoot

    cycle = writer.cycles.records[-1]
    u, t = follower.here
    template = problem.step(follower.history, u, t)
    if writer.reporter is not None and hasattr(writer.reporter, "event"):
        writer.reporter.event(f"shooting the periodic orbit of period {cycle.period:.6g} ({SHOOT_STEPS} steps)")
    try:
        orbit = shoot(template, cycle.period, options.newton, u=u, t=t, steps=SHOOT_STEPS,
                      solver_factory=lambda: linear_solver(case, problem.pattern, unsymmetric=True))
    except ConvergenceError as exc:
        writer.note(f"shooting the limit cycle failed: {exc}")
        return
    writer.cycles.records[-1] = cycle.with_orbit(orbit)
    if not orbit.converged:
        writer.note(f"shooting the limit cycle did not converge: {orbit.reason}")
    writer.flush()


def path_follower(case, model, schedule, motion=None):
    """``(problem, follower, solver, options)``: the static model's path follower, or the
    time integrator of a case with ``[light.kinetics]``. ``motion``: the clamps' prescribed
    motion, whose keyframe times inside the schedule are landing points as the light's are."""
    L = case.data["light"]
    options = path_options(case)
    kinetics = L.get("kinetics")
    span = {"start": schedule.start, "end": schedule.end, "landings": landing_points(schedule, motion)}
    if kinetics is None:
        problem = static_problem(case, model, schedule, motion)
        follower, solver = static_follower(case, model, problem, options)
        return problem, follower, solver, options
    from .shell.kinetics import KineticShellProblem
    from .solvers.kinetic import Integrator

    width = {"shadow_width": L["shadow_width"]} if L["shadows"] == "smooth" else {}
    mask = None
    if schedule.weight is not None:   # the kinetic steps light the faces by the mask themselves
        mask, schedule = kinetic_mask(case, model, schedule, schedule.weight), schedule.masked(None)
    problem = KineticShellProblem(model, schedule, kinetics["tau"], kinetics["law"], L["shadows"], motion,
                                  mask=mask, **width)
    # each step is state-coupled (docs/report/derivation.md "Photo-kinetics"): its Jacobian factorised as a
    # general matrix, its mechanical Hessian as a symmetric one
    solver = linear_solver(case, problem.pattern, unsymmetric=True)
    integrator = Integrator(problem, solver, options, mechanical_solver=linear_solver(case, problem.pattern),
                            scheme=kinetics["scheme"], tolerance=kinetics.get("tolerance"), **span)
    return problem, integrator, solver, options


def kinetic_mask(case, model, schedule, weight):
    """A kinetic run's mask (:class:`~.shell.mask.TurningMask`) of the weights ``weight`` (F,),
    turning with the lamp about the clamp point when ``light.mask_turns`` says so."""
    from .shell.mask import TurningMask

    X = model.vertices
    clamped = np.asarray(model.clamped, bool)
    centre = X[clamped].mean(axis=0) if np.any(clamped) else X.mean(axis=0)
    return TurningMask(weight, X[model.triangles].mean(axis=1), centre, schedule,
                       case.data["light"].get("mask_turns", False))


def landing_points(schedule, motion=None) -> np.ndarray:
    """The loads a path lands on: the schedule's keyframe times and the clamps' motion's inside it."""
    if motion is None:
        return schedule.times
    inside = motion.times[(motion.times > schedule.start) & (motion.times < schedule.end)]
    return np.unique(np.concatenate([schedule.times, inside]))


def static_problem(case, model, schedule, motion=None):
    """The static problem of a case without kinetics: a :class:`~.shell.problem.ShellProblem`
    (``model.coupling = "energy"``) or a :class:`~.shell.problem.StateShellProblem` (with its
    smooth shadows, if the case has them)."""
    from .shell.problem import ShellProblem, StateShellProblem

    L = case.data["light"]
    if case.data["model"]["coupling"] == "state":
        shadows = None
        if L["shadows"] == "smooth":
            from .shell.shading import SmoothShadows

            shadows = SmoothShadows(model, L["shadow_width"])
        return StateShellProblem(model, schedule, motion, shadows)
    return ShellProblem(model, schedule, motion)


def static_follower(case, model, problem, options=None):
    """``(follower, solver)``: the path follower of the static ``problem`` (a
    :class:`~.shell.problem.ShellProblem` or :class:`~.shell.problem.StateShellProblem` of
    ``model`` under the case's schedule) with the case's options, linear solvers, shape monitor
    and events, from the schedule's start to its end."""
    from .shell.observables import ShapeMonitor
    from .solvers.continuation.follower import Follower

    options = path_options(case) if options is None else options
    schedule = problem.schedule
    landings = landing_points(schedule, problem.motion)
    extra = {}
    if not problem.potential:
        # a non-potential problem: its Jacobian factorised as a general matrix, its
        # mechanical Hessian (the stability) as a symmetric one
        extra["mechanical_solver"] = linear_solver(case, problem.pattern)
        solver = linear_solver(case, problem.pattern, unsymmetric=True)
    else:
        solver = linear_solver(case, problem.pattern)
    follower = Follower(problem, solver, options, start=schedule.start, end=schedule.end, landings=landings,
                        monitor=ShapeMonitor(model, None if problem.motion is None else problem.boundary),
                        events=crossing_events(case, model, problem), **extra)
    return follower, solver


#: The numbers of a step, besides the shape's (:data:`.shell.observables.STEP_SCALARS`), that
#: an event may watch.
LIGHT_SCALARS = ("intensity", "psi", "theta")


def watched(case) -> list[tuple[dict, str, int | None]]:
    """The case's ``[[events.crossing]]`` as ``(entry, name, index)``, each observable
    checked (``name[index]`` for an entry of a list); a CaseError names the key."""
    import re

    from .case.load import format_value
    from .shell.observables import STEP_LISTS, STEP_SCALARS

    entries = case.data.get("events", {}).get("crossing", [])
    if entries and "kinetics" in case.data["light"]:
        raise CaseError("events are watched on the static path, not yet in a kinetic run ([light.kinetics])",
                        file=case.source, key="events.crossing")
    stability = case.data["stability"]
    eigenvalues = stability["eigenvalues"] if case.data["solver"]["check_stability"] else 0
    out = []
    for i, entry in enumerate(entries):
        text = entry["observable"]
        m = re.fullmatch(r"([A-Za-z_]+)(?:\[(\d+)\])?", text)
        name, index = (m.group(1), None if m.group(2) is None else int(m.group(2))) if m else (text, None)
        if index is None:
            ok = name in STEP_SCALARS or name in LIGHT_SCALARS or name == "energy"
        elif name == "smallest_eigenvalues":
            ok = index < eigenvalues
        else:
            ok = name in STEP_LISTS and index < STEP_LISTS[name]
        if not m or not ok:
            lists = [f"{k}[0..{n - 1}]" for k, n in STEP_LISTS.items()]
            if eigenvalues:
                lists.append(f"smallest_eigenvalues[0..{eigenvalues - 1}]")
            raise CaseError(f"not a number a step records, got {format_value(text)}; one of "
                            f"{', '.join((*STEP_SCALARS, *LIGHT_SCALARS, 'energy', *lists))}",
                            file=case.source, key=f"events.crossing[{i}].observable")
        out.append((entry, name, index))
    return out


def crossing_events(case, model, problem) -> list:
    """The case's user events (:class:`.solvers.continuation.events.Crossing`), each measuring
    its observable on a point of the path."""
    from .shell.observables import step_observables
    from .solvers.continuation.events import Crossing

    def measure_of(name, index):
        if name == "smallest_eigenvalues":
            return lambda p: float(p.spectrum.eigenvalues[index]) if p.spectrum is not None and \
                len(p.spectrum.eigenvalues) > index else float("nan")
        if name == "energy":
            return lambda p: float(p.result.evaluation.energy)
        if name in LIGHT_SCALARS:
            k = LIGHT_SCALARS.index(name)
            return lambda p: float(problem.schedule.at(p.t)[k])

        def shape(p):
            light, boundary = problem.light(p.t), problem.boundary(p.t)
            value = step_observables(model, p.u, model.fields(p.u, light, boundary), light, boundary)[name]
            value = value if index is None else value[index]
            return float("nan") if value is None else float(value)
        return shape

    tolerance = case.data["stability"]["critical_tolerance"]
    return [Crossing(e["name"], measure_of(name, index), e["value"], tolerance=tolerance, direction=e["direction"],
                     stop=e["stop"], needs_spectrum=name == "smallest_eigenvalues", observable=e["observable"])
            for e, name, index in watched(case)]


def describe_kinetics(case) -> dict:
    """summary.json ``model.kinetics`` (empty for a static case)."""
    L = case.data["light"]
    k = L.get("kinetics")
    if k is None:
        return {}
    scheme = {"scheme": k["scheme"]} | ({"tolerance": k["tolerance"]} if "tolerance" in k else {})
    return {"kinetics": {"tau": k["tau"], "law": k["law"], "shadows": L["shadows"]} | scheme}


def describe_shadows(case) -> dict:
    """summary.json ``model.shadows`` (empty without shadows): the mode and a smooth step's width."""
    L = case.data["light"]
    if L["shadows"] == "none":
        return {}
    width = {"shadow_width": L["shadow_width"]} if L["shadows"] == "smooth" else {}
    return {"shadows": {"mode": L["shadows"]} | width}


def open_folder(case, directory: Path, *, overwrite: bool, resume: bool) -> rf.RunFolder:
    """The run folder, opened for writing; an error names the key or option that chose it."""
    import os

    try:
        return rf.RunFolder(directory, overwrite=overwrite, resume=resume)
    except OutputError as exc:
        if Path(os.path.abspath(directory)) == case.output_directory():
            raise type(exc)(f"{case.source}: output.directory: {exc}") from None
        raise type(exc)(f"--output: {exc}") from None


def linear_solver(case, pattern, *, unsymmetric=False):
    """The case's sparse factorisation (``solver.linear``) on the Hessian's pattern (of a
    non-symmetric Jacobian with ``unsymmetric``)."""
    from .solvers.linear import BackendError, make_solver
    from .solvers.unsymmetric import make_unsymmetric_solver

    try:
        return (make_unsymmetric_solver if unsymmetric else make_solver)(case.data["solver"]["linear"], pattern)
    except BackendError as exc:
        raise CaseError(str(exc), file=case.source, key="solver.linear") from None


#: The step observables (shell/observables.py) a kinetic run's limit-cycle detector watches:
#: the shape's scalars but its in-plane directions and the signed tilt toward the light (angles
#: that wrap, which would read as a jump, or that a vertical light leaves undefined), the two
#: principal curvatures and the raised centroid's three coordinates (which tell a buckle up from
#: one down: a snapping strip's anisotropy repeats twice a cycle).
CYCLE_SCALARS = ("rim_height", "max_displacement", "anisotropy", "mean_m_dot_n", "normal_tilt_deg")
#: The step lists the detector watches, entry by entry (``name[i]``).
CYCLE_LISTS = ("mean_principal_curvatures", "raised_centroid")


def cycle_values(entry: dict) -> dict:
    """A step's summary entry as the limit-cycle detector's observables (solvers/cycles.py)."""
    out = {k: entry.get(k) for k in CYCLE_SCALARS}
    for name in CYCLE_LISTS:
        for i, k in enumerate(entry.get(name) or ()):
            out[f"{name}[{i}]"] = k
    return out


class StepWriter:
    """Writes each completed step at once: the series (every ``every``-th step and the
    last), the state for resume, the summary entry with its observables; and tells the
    reporter. As a context manager it closes the series (and stops the reporter).

    ``cycles`` (a kinetic run): the :class:`~.solvers.cycles.CycleDetector` each step's
    observables are handed to, under the load of its time (the light and the clamps); its
    limit cycles join the summary's ``bifurcations``; ``stop_on_cycle``: ``cycle_stop`` is
    true once the cycle is settled."""

    def __init__(self, folder, model, problem, follower, summary, every, reporter, t_start, cpu_start=0.0, *,
                 cycles=None, stop_on_cycle=False):
        self.folder, self.model, self.problem, self.follower = folder, model, problem, follower
        self.schedule = problem.schedule
        self.summary, self.every, self.reporter, self.t_start = summary, int(every), reporter, t_start
        self.cpu_start = cpu_start
        self.fixed = model.clamped.astype(np.int32)
        self.series = None
        self.reported = 0
        self.notes: list[str] = []
        self.resume_time = None
        #: why the disk may not hold the next step (RunFolder.space_short), or None
        self.short = None
        self._series_step = 0  # the most a step has added to the series (bytes)
        self.modes = None      # the critical modes' series, opened at the first mode
        self.cycles, self.stop_on_cycle = cycles, bool(stop_on_cycle)
        self.reported_cycles = 0

    def describe(self, t) -> dict:
        intensity, psi, theta = self.schedule.at(t)
        return {"intensity": intensity, "psi": psi, "theta": theta}

    def resume(self):
        """The state of an interrupted run: ``(u, t, index)``; the summary and series cut to it."""
        state, index = self.folder.read_state()
        u, t = self.follower.restore(state)
        self.resume_time = t
        old = self.folder.previous_summary()
        self.summary["steps"] = [r for r in old.get("steps", []) if r["index"] <= index]
        # every earlier segment: the one resumed and those it resumed itself
        for k in ("wall_time", "cpu_time"):
            self.summary[k + "_before_resume"] = float(old.get(k, 0.0)) + float(old.get(k + "_before_resume", 0.0))
        for entry in self.summary["steps"]:  # the detector sees the steps before again
            self._watch(entry)
        self.reported = len(self.follower.events)
        self.reported_cycles = 0 if self.cycles is None else len(self.cycles.records)
        self._open_series().truncate(sum(1 for r in self.summary["steps"] if r.get("written")))
        kept = [e.mode_index for e in self.follower.events if getattr(e, "mode_index", None) is not None]
        if kept:
            self._open_modes().truncate(max(kept) + 1)
        return u, t, index

    def _open_modes(self):
        if self.modes is None:
            self.modes = self.folder.modes(self.model.triangles, resume=self.resume_time is not None)
        return self.modes

    def _write_modes(self):
        """Each new record with a critical mode (a Hopf point's) as a grid of the modes'
        series: the state there, the mode's real and imaginary parts as vertex vectors
        (the largest displacement of the two 1)."""
        for e in self.follower.events:
            mode, state = getattr(e, "mode", None), getattr(e, "state", None)
            if mode is None or state is None or getattr(e, "mode_index", 0) is not None:
                continue
            series = self._open_modes()
            m = self.model
            re, im = m.displacement(np.real(mode)), m.displacement(np.imag(mode))
            scale = max(float(np.max(np.linalg.norm(re, axis=1))), float(np.max(np.linalg.norm(im, axis=1))))
            scale = scale if scale > 0 else 1.0
            e.mode_index = series.n_steps
            series.write_step(float(e.mode_index), m.vertices + m.displacement(state, self._boundary(getattr(e, "time", None))),
                              {"mode_real": re / scale, "mode_imag": im / scale, "fixed": self.fixed})

    def _open_series(self):
        if self.series is None:
            self.series = self.folder.series(self.model.triangles)
        return self.series

    def __enter__(self):
        self._open_series()
        if self.reporter is not None:
            self.reporter.start(self.schedule, resume_time=self.resume_time)
        return self

    def __exit__(self, *exc):
        if self.reporter is not None:
            self.reporter.stop()
        self.series.close()
        if self.modes is not None:
            self.modes.close()

    def _boundary(self, t):
        """The clamped vertices' displacement at ``t`` (None: at rest)."""
        boundary = getattr(self.problem, "boundary", None)
        return None if boundary is None or t is None or not np.isfinite(t) else boundary(t)

    def _watch(self, entry):
        """Hand a step's observables to the limit-cycle detector, under the load of its time."""
        if self.cycles is None:
            return
        t = entry["time"]
        boundary = self._boundary(t)
        load = np.concatenate([self.schedule.at(t), np.zeros(0) if boundary is None else np.ravel(boundary)])
        self.cycles.observe(t, cycle_values(entry), load=load)

    @property
    def cycle_stop(self) -> bool:
        """Should the run end here: its motion settled onto a limit cycle, and the case says stop?"""
        return self.stop_on_cycle and self.cycles is not None and self.cycles.settled

    def _events(self) -> list:
        return [*self.follower.events, *(() if self.cycles is None else self.cycles.records)]

    def on_step(self, rec, u):
        from .shell.observables import step_observables

        history = getattr(self.follower, "history", None)
        model, light = self.model, self.problem.output_light(rec.time, history)
        boundary = self._boundary(rec.time)
        fields = model.fields(u, light, boundary)
        entry = rec.as_dict() | self.describe(rec.time) | step_observables(model, u, fields, light, boundary)
        last = rec.time >= self.schedule.end - LAST_STEP_RTOL * max(self.schedule.end - self.schedule.start, 1.0)
        entry["written"] = bool(rec.index % self.every == 0 or last)
        before = self.folder.file_bytes()
        if entry["written"]:
            U = model.displacement(u, boundary)
            cells = dict(fields) | ({"director": model.director} if model.director is not None else {}) \
                | self.problem.cell_fields(history)
            points = {"displacement": U, "fixed": self.fixed} | model.vertex_fields(fields)
            self.series.write_step(rec.path_time, model.vertices + U, points, cells)
        self._write_modes()
        self.folder.write_state(self.follower.state_arrays(), rec.index)
        self._watch(entry)
        self.summary["steps"].append(entry)
        self._write()
        self._check_space(before)
        if self.reporter is not None:
            self.reporter.step(entry)
            new = self.follower.events[self.reported:]
            if self.cycles is not None:
                new = [*new, *self.cycles.records[self.reported_cycles:]]
                self.reported_cycles = len(self.cycles.records)
            for e in new:
                if hasattr(self.reporter, "event"):
                    self.reporter.event(describe_bifurcation(e.to_dict(self.describe)))
            self.reported = len(self.follower.events)

    def _check_space(self, before: dict[str, int]) -> None:
        """After a step: will the disk hold the next one? The series grows by a step; the
        state and the summary are rewritten whole, through a temporary copy."""
        after = self.folder.file_bytes()
        self._series_step = max(self._series_step, after[layout.H5] + after[layout.XDMF] - before[layout.H5] - before[layout.XDMF])
        self.short = self.folder.space_short(self._series_step + after[layout.STATE] + after[layout.SUMMARY])

    def _write(self):
        self.summary["bifurcations"] = [e.to_dict(self.describe) for e in self._events()]
        self.summary["wall_time"] = time.perf_counter() - self.t_start
        self.summary["cpu_time"] = time.process_time() - self.cpu_start
        self.folder.write_summary(self.summary)

    def note(self, text: str) -> None:
        """A line the run's reason will end with (something asked for that did not happen)."""
        self.notes.append(text)

    def flush(self) -> None:
        """Write the summary now (records added after the last step)."""
        self._write()

    def finish(self, status: str, reason: str) -> dict:
        if self.notes:
            reason = "; ".join([reason, *self.notes]) if reason else "; ".join(self.notes)
        self.summary["status"], self.summary["reason"] = status, reason
        if status != layout.FAILED:
            self.summary["finished"] = rf.now()
        self._write()
        return self.summary


def _plain(options) -> dict:
    """A dataclass of options (nested) as a plain dict for the summary."""
    from dataclasses import asdict

    return asdict(options)


def describe_bifurcation(b: dict) -> str:
    """One line for the progress display."""
    kind = b["kind"]
    if kind == "loss_of_stability":
        lam = b["critical_eigenvalues"]
        return (f"critical point at I = {b['intensity']:.6g} (bracket {b['tolerance']:.1g} in time); smallest "
                f"eigenvalues {lam[0]:.3g}, {lam[1]:.3g}; mode curls across {b['mode_direction_deg']:.1f} deg"
                if len(lam) > 1 else f"critical point at I = {b['intensity']:.6g}")
    if kind == "return":
        h = b.get("hysteresis")
        return f"back to a bowl at I = {b['intensity']:.6g}" + ("" if h is None else f" (hysteresis {h:.3g} in I)")
    if kind == "fold":
        return (f"fold at I = {b['intensity']:.6g} (bracket {b['tolerance']:.1g} in time): smallest eigenvalue "
                f"{b['smallest_eigenvalue']:.3g}")
    if kind == "crossing":
        how = "" if b["located"] else " (between two steps)"
        return (f"event {b['name']!r}: {b['observable']} {b['direction']} through {b['value']:g} at "
                f"I = {b['intensity']:.6g}{how}" + ("; the run stops" if b["stop"] else ""))
    if kind == "limit_cycle":
        amplitude = b["amplitudes"].get(b["observable"], float("nan"))
        return (f"limit cycle at I = {b['intensity']:.6g}: period {b['period']:.6g}, timed by {b['observable']} "
                f"(its amplitude {amplitude:.3g}), after {b['cycles']} cycles")
    if kind == "snap":
        return (f"snap at I = {b['intensity']:.6g} (theta {b['theta']:.4g} deg, {b['how']}): largest jump "
                f"{b['jump']:.3g}, energy {b['energy_before']:.4g} -> {b['energy_after']:.4g}")
    if kind == "hopf":
        how = "" if b.get("located", True) else " (between two steps)"
        return (f"Hopf point ({b['direction']}) at I = {b['intensity']:.6g}{how}: frequency "
                f"{b['frequency']:.4g} per unit time of the relaxation")
    if kind in ("hopf_curve", "fold_curve"):
        p = b.get("parameter") or []
        span = f" over {b.get('parameter_name', 'p')} in [{min(p):.4g}, {max(p):.4g}]" if p else ""
        stops = ", ".join(f"toward {e:g}: {c}" for c, e in zip(b.get("stops", []), b.get("toward", [])))
        return f"{'Hopf' if kind == 'hopf_curve' else 'fold'} curve: {len(p)} points{span}; {stops}"
    return f"{kind}: {CODES.get(b.get('code', ''), '')}"


