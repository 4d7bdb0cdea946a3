"""Helpers shared by the tests (importable from any test folder: pyproject.toml puts
tests/ on the path)."""

from __future__ import annotations

from collections import namedtuple
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
CASES = REPO / "cases"
INVALID = TESTS / "data" / "invalid"

#: The small case the tests run: the flat disc of cases/flat_normal.toml, coarse, a short ramp.
SMALL_CASE = """\
[geometry]
shape = "disc"
radius = 1.0
[mesh]
nodes = {nodes}
[material]
thickness = 0.01
[boundary]
clamp = {{ nearest = {clamp}, point = [0.0, 0.0] }}
[light]
step = {step}
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = {psi!r}, theta = {theta!r} }},
  {{ time = {end!r}, intensity = {end!r}, psi = {psi!r}, theta = {theta!r} }},
]
"""


def small_case_text(*, nodes=200, step=0.02, end=0.04, psi=0.0, theta=0.0, clamp=5, extra="") -> str:
    """The text of the small case; ``extra`` is appended (it continues the ``[light]``
    table until it opens another)."""
    return SMALL_CASE.format(nodes=nodes, step=step, end=float(end), psi=float(psi), theta=float(theta),
                             clamp=clamp) + extra


#: The base case of the design tests: the isotropic disc (t = 0.02) clamped at its 5
#: central vertices, the light ramped to ``{end}`` at ``psi``.
DESIGN_BASE = """\
[geometry]
shape = "disc"
[mesh]
nodes = {nodes}
[material]
thickness = 0.02
[solver]
tolerance = 1e-12
[light]
step = {step}
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = {psi}, theta = 20.0 }},
  {{ time = {end}, intensity = {end}, psi = {psi}, theta = 20.0 }},
]
"""


def write_file(folder, name, text) -> Path:
    """``text`` written to ``folder/name``; returns its path."""
    path = Path(folder) / name
    path.write_text(text)
    return path


def check_png(path, min_colours: int = 20, *, size: tuple[int, int] | None = None) -> np.ndarray:
    """The picture at ``path``, checked to be an RGB(A) image (of ``size`` = (width, height)
    pixels when given, else at least 400 x 200) with at least ``min_colours`` colours (not
    blank); returns its pixels."""
    import matplotlib.image

    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4), img.shape
    if size is None:
        assert img.shape[0] > 200 and img.shape[1] > 400, img.shape
    else:
        assert (img.shape[1], img.shape[0]) == tuple(size), img.shape
    colours = np.unique(img.reshape(-1, img.shape[2]), axis=0)
    assert len(colours) >= min_colours, len(colours)  # not a single colour, not blank
    return img


def written_path(result) -> Path:
    """The file a successful command wrote: the last line it printed."""
    assert result.exit_code == 0, result.output
    return Path(result.output.strip().splitlines()[-1])


def one_error_line(result, code=None) -> str:
    """The one line ``photoshell: error: ...`` a failed command printed (and no traceback),
    its exit code ``code`` when given (else any but 0)."""
    assert result.exit_code != 0 if code is None else result.exit_code == code, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("photoshell: error:"), result.output
    assert "Traceback" not in result.output
    return lines[0]


def write_small_case(folder, name="small.toml", **kw) -> Path:
    """The small case (:func:`small_case_text`'s keywords) written to ``folder/name``."""
    path = Path(folder) / name
    path.write_text(small_case_text(**kw))
    return path


def make_model(mesh, *, thickness=0.01, poisson=0.3, clamp=3, director=None, springs=0, stiffness=0.0,
               threads=1):
    """A :class:`ShellModel` on ``mesh`` clamped at the ``clamp`` vertices nearest the centre."""
    from photoshell_cli.shell.boundary import nearest
    from photoshell_cli.shell.model import ShellModel

    X, T = mesh
    clamped = np.zeros(len(X), bool)
    if clamp:
        clamped[nearest(X, [0.0, 0.0], clamp)] = True
    sv = nearest(X, [0.3, 0.2], springs, exclude=clamped) if springs else np.empty(0, np.int64)
    return ShellModel(X, T, thickness, 1.0, poisson, clamped, director=director,
                      spring_vertices=sv, spring_stiffness=stiffness, threads=threads)


class SigtermAtStep:
    """A progress reporter that sends this process SIGTERM once step ``index`` is reported,
    as Ctrl-C or a cluster's scheduler would stop a run."""

    def __init__(self, index):
        self.index = index

    def start(self, schedule, resume_time=None):
        pass

    def step(self, entry):
        import os
        import signal

        if entry["index"] == self.index:
            os.kill(os.getpid(), signal.SIGTERM)

    def stop(self):
        pass


def light(intensity=0.0, psi=0.0, theta=0.0):
    from photoshell_cli.shell.light import Light

    return Light.of(intensity, psi, theta)


def directional_errors(f, g, u, v, steps):
    """|central difference of f along v - g(u).v| for each step h."""
    exact = float(g(u) @ v)
    return np.array([abs((f(u + h * v) - f(u - h * v)) / (2 * h) - exact) for h in steps]), exact


def observed_order(steps, errors):
    """Slope of log(error) against log(h) (least squares)."""
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


def follower_for(model, keyframes, *, solver="superlu", monitor=True, overrides=()):
    """A :class:`~photoshell_cli.solvers.continuation.follower.Follower` of ``model`` under ``keyframes``, with
    the case schema's defaults for every option (``overrides``: ``"dotted.key=value"``)."""
    from photoshell_cli.case.load import Case, apply_overrides, validate
    from photoshell_cli.run import path_options
    from photoshell_cli.shell.light import Schedule
    from photoshell_cli.shell.observables import ShapeMonitor
    from photoshell_cli.shell.problem import ShellProblem
    from photoshell_cli.solvers.linear import make_solver
    from photoshell_cli.solvers.continuation.follower import Follower

    schedule = Schedule.from_keyframes(keyframes)
    case = Case(validate(apply_overrides({"light": {"keyframes": list(keyframes)}}, overrides)), "<test>")
    problem = ShellProblem(model, schedule)
    return Follower(problem, make_solver(solver, problem.pattern), path_options(case), start=schedule.start,
                    end=schedule.end, landings=schedule.times, monitor=ShapeMonitor(model) if monitor else None)


#: what ``shutil.disk_usage`` returns
DiskUsage = namedtuple("DiskUsage", "total used free")


class FillingDisk:
    """``shutil.disk_usage`` of a disk of ``capacity`` bytes that holds only the run folder
    ``folder``: its free space falls as the run writes."""

    def __init__(self, folder, capacity):
        self.folder, self.capacity = folder, capacity

    def __call__(self, path):
        used = sum(f.stat().st_size for f in self.folder.rglob("*") if f.is_file())
        return DiskUsage(self.capacity, used, max(self.capacity - used, 0))
