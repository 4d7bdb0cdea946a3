"""``photoshell run``: a case file in, an XDMF time series and a summary out.

This module ties the library together (case -> mesh -> model -> load
stepping) and owns the output folder. The solvers never write files; they
hand every completed step to :class:`RunOutput`, which flushes it at once:

* ``shell.xdmf`` + ``shell.h5``: the deformed shape and fields per written step;
* ``summary.json``: rewritten after every step (always valid JSON), ``status``
  ``running`` -> ``complete`` / ``interrupted`` / ``failed``;
* ``case.toml``: the resolved case; ``state.npz``: the last equilibrium, for
  ``--resume``; ``.lock`` while a run writes the folder.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import signal
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from . import __version__
from .errors import CaseError, ConvergenceError, OutputError

SUMMARY = "summary.json"
STATE = "state.npz"
LOCK = ".lock"
RESOLVED_CASE = "case.toml"


# --------------------------------------------------------------------------- set-up
def build_mesh(case) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and triangles (F, 3) of a case's mesh."""
    d = case.data
    if d["mesh"].get("file"):
        from .errors import MeshError
        from .mesh.io import read_mesh

        try:
            return read_mesh(d["mesh"]["file"])
        except MeshError as exc:
            raise MeshError(f"{case.source}: mesh.file: {exc}") from None
    from .mesh import generate

    g = d["geometry"]
    if g["shape"] == "disc":
        return generate.disc(g["radius"], d["mesh"]["nodes"])
    if g["shape"] == "rectangle":
        return generate.rectangle(g["width"], g["height"], d["mesh"]["nodes"])
    if g["shape"] == "spherical_cap":
        return generate.spherical_cap(g["radius"], g["curvature_radius"], d["mesh"]["nodes"])
    if g["shape"] == "cylindrical_shell":
        return generate.cylindrical_shell(g["radius"], g["curvature_radius"], g["axis"],
                                          d["mesh"]["nodes"])
    raise CaseError(f"unknown shape, got {g['shape']!r}", file=case.source, key="geometry.shape")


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
                      director=director, spring_vertices=sv, spring_stiffness=k, threads=d["solver"]["threads"])


def path_options(case):
    """The path follower's options from a resolved case (every default is the schema's)."""
    from .solvers.bifurcation import BifurcationOptions
    from .solvers.newton import NewtonOptions
    from .solvers.path import PathOptions

    d = case.data
    s, L, st = d["solver"], d["light"], d["stability"]
    newton = NewtonOptions(tolerance=s["tolerance"], max_iterations=s["max_iterations"],
                           line_search=s["line_search"], reuse=s["reuse"])
    bif = BifurcationOptions(eigenvalues=st["eigenvalues"], tolerance=st["critical_tolerance"],
                             detect=st["detect"], split=st["split"], sign=st["sign"], switch=st["switch"],
                             refine=st["refine"])
    return PathOptions(step=L["step"], min_step=L["min_step"], max_step=L["max_step"], grow=s["grow"],
                       easy_iterations=s["easy_iterations"], max_cuts=s["max_cuts"], path=s["path"],
                       newton=newton, check_stability=s["check_stability"], eigenvalues=st["eigenvalues"],
                       eigensolver=s["eigensolver"], predictor=s["predictor"],
                       stop_after_split=st["stop"] == "bifurcation", bifurcation=bif)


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


def source_digest() -> str:
    """SHA-1 (12 hex digits) of every Python source of the installed package: which code
    produced a run, also for an install without git."""
    import hashlib

    root = Path(__file__).resolve().parent
    h = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def environment(backend: str) -> dict:
    """What produced a run: versions of photoshell, Python and the dependencies."""
    from importlib import metadata

    deps = {}
    for name in ("numpy", "scipy", "numba", "llvmlite", "meshio", "h5py", "pypardiso", "mkl", "typer", "rich"):
        try:
            deps[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return {
        "photoshell": __version__,
        "source_digest": source_digest(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "dependencies": deps,
        "linear_solver": backend,
        "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR", ""),
    }


# --------------------------------------------------------------------------- output folder
class RunOutput:
    """The output folder of one run: lock, XDMF series, summary, state."""

    def __init__(self, directory: Path, *, overwrite: bool, resume: bool):
        self.dir = Path(directory)
        self.resume = resume
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{self.dir}: cannot create the output folder ({exc.strerror})") from None
        if not os.access(self.dir, os.W_OK | os.X_OK):
            raise OutputError(f"{self.dir}: the output folder is not writable")
        existing = (self.dir / SUMMARY).exists() or (self.dir / "shell.xdmf").exists()
        if existing and not (overwrite or resume):
            raise OutputError(f"{self.dir}: holds a previous result; pass --overwrite to replace it "
                              "or --resume to continue it")
        if resume and not (self.dir / STATE).exists():
            raise OutputError(f"{self.dir}: nothing to resume (no {STATE}); run without --resume")
        self._lock()

    def _lock(self):
        path = self.dir / LOCK
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pid = path.read_text().strip() if path.exists() else "?"
            alive = False
            try:
                os.kill(int(pid), 0)
                alive = True
            except (ValueError, ProcessLookupError, PermissionError):
                alive = False
            if alive:
                raise OutputError(f"{self.dir}: another run (pid {pid}) is writing this folder") from None
            path.unlink(missing_ok=True)  # a stale lock of a killed run
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        self._locked = True

    def release(self):
        if getattr(self, "_locked", False):
            (self.dir / LOCK).unlink(missing_ok=True)
            self._locked = False

    def write_summary(self, summary: dict):
        from .output.summary import write_json_atomic

        write_json_atomic(self.dir / SUMMARY, summary)

    def write_state(self, state: dict, index: int):
        """The follower's state after step ``index`` (everything the next step needs)."""
        tmp = self.dir / (STATE + ".tmp.npz")
        np.savez(tmp, index=index, **state)
        os.replace(tmp, self.dir / STATE)

    def read_state(self) -> tuple[dict, int]:
        try:
            with np.load(self.dir / STATE) as z:
                data = {k: z[k].copy() for k in z.files}
        except (OSError, ValueError) as exc:
            raise OutputError(f"{self.dir / STATE}: cannot read the state to resume ({exc})") from None
        if "meta" not in data:
            raise OutputError(f"{self.dir / STATE}: written by an older photoshell; it cannot be resumed "
                              "(run again with --overwrite)")
        return data, int(data.pop("index"))


@contextmanager
def stop_on_signals():
    """SIGINT / SIGTERM set a flag: the run stops cleanly after the current step."""
    flag = {"stop": None}

    def handler(signum, frame):
        if flag["stop"] is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C stops at once
        flag["stop"] = signal.Signals(signum).name

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, handler)
        except ValueError:  # not in the main thread
            pass
    try:
        yield flag
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


# --------------------------------------------------------------------------- the run
def run_case(case, directory: Path, *, overwrite=False, resume=False, reporter=None) -> dict:
    """Run a loaded case into ``directory``; returns the final summary.

    ``reporter`` (optional) gets ``start(schedule)``, ``step(record)`` and
    ``stop()`` calls for a progress display.
    """
    import tomli_w

    from .mesh.quality import mesh_quality
    from .output.xdmf import XdmfTimeSeries
    from .shell.light import Schedule
    from .shell.observables import ShapeMonitor, step_observables
    from .shell.problem import ShellProblem
    from .solvers.linear import BackendError, make_solver
    from .solvers.path import Follower

    t_start = time.perf_counter()
    d = case.data
    try:
        out = RunOutput(directory, overwrite=overwrite, resume=resume)
    except OutputError as exc:
        if Path(os.path.abspath(directory)) == case.output_directory():
            raise OutputError(f"{case.source}: output.directory: {exc}") from None
        raise OutputError(f"--output: {exc}") from None
    try:
        if resume and (out.dir / RESOLVED_CASE).exists():
            import tomllib

            previous = tomllib.loads((out.dir / RESOLVED_CASE).read_text())
            if _without_output(previous) != _without_output(d):
                raise OutputError(f"{out.dir}: --resume with a case that differs from the one this folder "
                                  f"was run with ({RESOLVED_CASE}); use --overwrite to start again")
        (out.dir / RESOLVED_CASE).write_text(tomli_w.dumps(d))

        vertices, triangles = build_mesh(case)
        model = build_model(case, vertices, triangles)
        schedule = Schedule.from_keyframes(d["light"]["keyframes"])
        problem = ShellProblem(model, schedule)
        try:
            solver = make_solver(d["solver"]["linear"], problem.pattern)
        except BackendError as exc:
            raise CaseError(str(exc), file=case.source, key="solver.linear") from None
        options = path_options(case)
        follower = Follower(problem, solver, options, start=schedule.start, end=schedule.end,
                            landings=schedule.times, monitor=ShapeMonitor(model))

        def describe(t):
            I, psi, theta = schedule.at(t)
            return {"intensity": I, "psi": psi, "theta": theta}

        summary = {
            "photoshell_version": __version__,
            "status": "running",
            "reason": "",
            "case_file": str(Path(case.source).resolve()),
            "case": d,
            "model": {
                "thickness": model.thickness, "young": model.young, "poisson": model.poisson,
                "shear_modulus": model.material.shear, "lame_modulus": model.material.lame,
                "bending_modulus": model.material.bending,
                "clamped_vertices": [int(v) for v in np.flatnonzero(model.clamped)],
                "spring_vertices": [int(v) for v in model.spring_vertices],
                "spring_stiffness": model.spring_stiffness,
                "terms": model.terms(),
                "free_unknowns": model.n_dofs,
                "threads": model.threads,
            },
            "mesh": mesh_quality(vertices, triangles),
            "solver": {"backend": solver.name, **_plain(options)},
            "environment": environment(solver.name),
            "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "steps": [],
            "bifurcations": [],
            "wall_time": 0.0,
        }
        every = int(d["output"]["every"])
        fixed = model.clamped.astype(np.int32)

        if resume:
            state, index = out.read_state()
            u, t = follower.restore(state)
            old = _read_json(out.dir / SUMMARY)
            summary["steps"] = [r for r in old.get("steps", []) if r["index"] <= index]
            summary["wall_time_before_resume"] = float(old.get("wall_time", 0.0))
            series = XdmfTimeSeries(out.dir, triangles, mode="a")
            series.truncate(sum(1 for r in summary["steps"] if r.get("written")))
        else:
            series = XdmfTimeSeries(out.dir, triangles, mode="w")
        reported = [len(follower.events)]

        def on_step(rec, u):
            light = schedule.light(rec.time)
            fields = model.fields(u, light)
            entry = rec.as_dict()
            entry.update(describe(rec.time))
            entry.update(step_observables(model, u, fields, light))
            is_last = rec.time >= schedule.end - 1e-12 * max(schedule.end - schedule.start, 1.0)
            write = rec.index % every == 0 or is_last
            entry["written"] = bool(write)
            if write:
                U = model.displacement(u)
                cells = dict(fields)
                if model.director is not None:
                    cells["director"] = model.director
                series.write_step(rec.path_time, model.vertices + U, {"displacement": U, "fixed": fixed}, cells)
            out.write_state(follower.state(), rec.index)
            summary["steps"].append(entry)
            summary["bifurcations"] = [e.to_dict(describe) for e in follower.events]
            summary["wall_time"] = time.perf_counter() - t_start
            out.write_summary(summary)
            if reporter is not None:
                reporter.step(entry)
                for b in summary["bifurcations"][reported[0]:]:
                    if hasattr(reporter, "event"):
                        reporter.event(describe_bifurcation(b))
                reported[0] = len(summary["bifurcations"])

        if reporter is not None:
            reporter.start(schedule, resume_time=t if resume else None)
        status = "complete"
        with stop_on_signals() as flag:
            try:
                if not resume:
                    u = follower.initial(np.zeros(model.n_dofs), on_step)
                    t, index = schedule.start, 0
                    if flag["stop"]:
                        status = "interrupted"
                if status != "interrupted":
                    status = follower.run(u, t, index, on_step, should_stop=lambda: flag["stop"] is not None)
            except ConvergenceError as exc:
                summary["status"] = "failed"
                summary["reason"] = str(exc)
                summary["bifurcations"] = [e.to_dict(describe) for e in follower.events]
                summary["wall_time"] = time.perf_counter() - t_start
                out.write_summary(summary)
                raise
            finally:
                if reporter is not None:
                    reporter.stop()
                series.close()
        summary["status"] = status
        summary["reason"] = f"stopped by {flag['stop']} after step {summary['steps'][-1]['index']}" \
            if status == "interrupted" else follower.stopped
        summary["finished"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        summary["wall_time"] = time.perf_counter() - t_start
        out.write_summary(summary)
        return summary
    finally:
        out.release()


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
        return f"back to a bowl at I = {b['intensity']:.6g} (hysteresis {b['hysteresis']})"
    if kind == "fold":
        return (f"fold at I = {b['intensity']:.6g} (bracket {b['tolerance']:.1g} in time): smallest eigenvalue "
                f"{b['smallest_eigenvalue']:.3g}")
    if kind == "snap":
        return (f"snap at I = {b['intensity']:.6g} (theta {b['theta']:.4g} deg, {b['how']}): largest jump "
                f"{b['jump']:.3g}, energy {b['energy_before']:.4g} -> {b['energy_after']:.4g}")
    return f"{kind}: {b.get('note', '')}"


def _without_output(d: dict) -> dict:
    """The resolved case less what may differ between a run and its resume."""
    return {k: v for k, v in d.items() if k != "output"} | {"output": {"every": d["output"]["every"]}}


def _read_json(path: Path) -> dict:
    import json

    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: cannot read the previous summary ({exc})") from None
