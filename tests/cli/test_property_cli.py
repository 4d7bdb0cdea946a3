"""``photoshell run`` on random mutations of a small valid case.

Whatever the case file holds, a run ends in one of two ways:

* exit 0, ``summary.json`` says ``complete`` and holds only finite numbers, and
  so do the datasets of ``shell.h5``; nothing on stderr (``-q``);
* a documented non-zero exit (2 case, 3 mesh, 4 convergence, 5 output) with
  exactly one line on stderr, ``photoshell: error: ...``, no traceback, and
  no ``summary.json`` claiming ``complete``.

The runs are in-process (typer's CliRunner), so numba compiles once. Hypothesis
is derandomised: CI sees the same examples every time. Two thirds of the
examples keep every value within what the loader accepts, so that the solver
runs on them (thickness, stiffness, Poisson's ratio, light angles, clamp and
spring sizes, keyframe lists); the others drop keys, change types, write random
strings and give numeric keys any float, including 0, negative, huge, NaN and
infinity. Values of the keys that set the cost of a valid run (mesh size,
step, schedule length, iteration and cut counts) are kept to ranges that make
every run short: a huge mesh or a schedule of 1e300 steps is valid, only slow.
A run longer than ``RUN_TIMEOUT`` fails the test as a hang.
"""

from __future__ import annotations

import copy
import json
import math
import signal
import tempfile
import warnings
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from photoshell_cli.cli.main import app
from photoshell_cli.output.reader import nonfinite_datasets
from photoshell_cli.output.summary import find_nonfinite

#: The documented exit codes of a failed run.
EXIT_CODES = {2: "case", 3: "mesh", 4: "convergence", 5: "output"}
#: A run that takes longer than this is a hang (a valid example here takes < 2 s).
RUN_TIMEOUT = 60
#: The first run compiles the kernels when numba's cache is cold.
COMPILE_TIMEOUT = 900

BASE = {
    "geometry": {"shape": "disc", "radius": 1.0},
    "mesh": {"nodes": 200},
    "material": {"thickness": 0.01, "young": 1.0, "poisson": 0.3},
    "director": {"pattern": "uniform", "angle": 30.0},
    "boundary": {
        "clamp": {"nearest": 5, "point": [0.0, 0.0]},
        "springs": {"stiffness": 1e-4, "nearest": 4, "point": [0.3, 0.0]},
    },
    "light": {
        "step": 0.02,
        "keyframes": [
            {"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0},
            {"time": 0.02, "intensity": 0.02, "psi": 10.0, "theta": 0.0},
            {"time": 0.04, "intensity": 0.05, "psi": 30.0, "theta": 45.0},
        ],
    },
    "solver": {"tolerance": 1e-9, "max_iterations": 30, "max_cuts": 10},
    "output": {"every": 1},
}

SPECIAL = [0.0, -0.0, -1.0, 1.0, 0.5, 1e-300, -1e-300, 1e300, -1e300,
           math.nan, math.inf, -math.inf]
any_float = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True))

#: Values a run accepts, for each numeric key, in ranges that keep a run short.
ACCEPTED = {
    ("mesh", "nodes"): st.integers(20, 300),
    ("light", "step"): st.floats(0.01, 0.1),
    ("light", "min_step"): st.floats(1e-9, 0.01),
    ("light", "max_step"): st.floats(0.02, 10.0),
    ("solver", "max_iterations"): st.integers(1, 40),
    ("solver", "max_cuts"): st.integers(0, 12),
    ("solver", "easy_iterations"): st.integers(0, 40),
    ("output", "every"): st.integers(1, 5),
    ("geometry", "radius"): st.floats(0.02, 100.0),
    ("material", "thickness"): st.floats(1e-5, 0.5),
    ("material", "young"): st.floats(1e-6, 1e6),
    ("material", "poisson"): st.floats(-0.99, 0.5),
    ("director", "angle"): st.floats(-1e6, 1e6),
    ("boundary", "springs", "stiffness"): st.floats(0.0, 1e3),
    ("boundary", "clamp", "nearest"): st.integers(1, 300),
    ("boundary", "springs", "nearest"): st.integers(1, 50),
    ("boundary", "springs", "point", 0): st.floats(-2.0, 2.0),
    ("solver", "tolerance"): st.floats(1e-14, 0.9),
    ("solver", "grow"): st.floats(1.0, 10.0),
}
for _i in range(len(BASE["light"]["keyframes"])):
    ACCEPTED[("light", "keyframes", _i, "intensity")] = st.floats(0.0, 0.2)
    ACCEPTED[("light", "keyframes", _i, "psi")] = st.floats(-360.0, 360.0)
    ACCEPTED[("light", "keyframes", _i, "theta")] = st.floats(-1e6, 1e6)
#: Keys whose value sets the cost of a valid run (mesh size, number of steps,
#: iterations): they get accepted values or ones the loader rejects, never any
#: float (a huge mesh or a schedule of 1e300 steps is valid, only slow).
COSTLY = {("mesh", "nodes"), ("light", "step"), ("light", "min_step"), ("light", "max_step"),
          ("solver", "max_iterations"), ("solver", "max_cuts"), ("solver", "easy_iterations"),
          ("output", "every")}
REJECTED = st.sampled_from([-1, -(10**30), -1.0, -1e300, 2.5, math.nan, math.inf, -math.inf])
times = st.one_of(st.floats(-0.05, 0.1), st.sampled_from([math.nan, math.inf, -math.inf]))
#: Choices a run accepts for the string and bool keys.
CHOICES = {
    ("geometry", "shape"): st.sampled_from(["disc", "rectangle"]),
    ("director", "pattern"): st.sampled_from(["uniform", "azimuthal", "radial"]),
    ("solver", "linear"): st.sampled_from(["auto", "superlu", "pardiso"]),
    ("solver", "line_search"): st.booleans(),
    ("solver", "reuse_factorization"): st.booleans(),
    ("solver", "check_stability"): st.booleans(),
    ("solver", "predictor"): st.booleans(),
}
#: Keys that may be left out of a valid case (they have defaults).
OPTIONAL = [("director",), ("boundary", "springs"), ("boundary", "clamp"), ("geometry",),
            ("material", "thickness"), ("material", "poisson"), ("solver",), ("light", "step")]
#: Paths never dropped or replaced by another type: without them the built-in
#: mesh has its default size (12417 vertices), too slow for this test.
KEEP = {("mesh",), ("mesh", "nodes")}

texts = st.one_of(st.text(max_size=12), st.sampled_from(
    ["disc", "rectangle", "spherical_cap", "torus", "uniform", "radial", "azimuthal",
     "auto", "superlu", "pardiso", "", "nan", "1e-3", "true"]))
other_types = st.one_of(
    st.booleans(), texts, st.integers(-3, 3), any_float,
    st.lists(st.floats(-1, 1), max_size=3), st.just({"x": 1.0}), st.just([]), st.just({}))


@st.composite
def any_keyframe(draw):
    """A keyframe with any values, sometimes one key short."""
    frame = {"time": draw(times), "intensity": draw(st.one_of(st.floats(0.0, 0.05), any_float)),
             "psi": draw(st.one_of(st.floats(-180, 180), any_float)),
             "theta": draw(st.one_of(st.floats(-360, 360), any_float))}
    if draw(st.integers(0, 9)) == 0:
        del frame[draw(st.sampled_from(sorted(frame)))]
    return frame


@st.composite
def valid_keyframes(draw):
    """One to four keyframes a run accepts, within 0.1 of schedule time."""
    t = sorted(set(draw(st.lists(st.floats(0.0, 0.1), min_size=1, max_size=4))))
    return [{"time": ti, "intensity": draw(st.floats(0.0, 0.2)), "psi": draw(st.floats(-360.0, 360.0)),
             "theta": draw(st.floats(-360.0, 360.0))} for ti in t]


def _leaves(node, path=()):
    """Paths of every value in a nested case (tables and arrays included)."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for k, v in items:
        out.append((*path, k))
        if isinstance(v, (dict, list)):
            out += _leaves(v, (*path, k))
    return out


def _set(case, path, value=None, *, drop=False) -> bool:
    """Set (or drop) the value at ``path``; False if an earlier mutation removed its table."""
    node = case
    for k in path[:-1]:
        try:
            node = node[k]
        except (KeyError, IndexError, TypeError):
            return False
    key = path[-1]
    if isinstance(node, list) and not (isinstance(key, int) and key < len(node)):
        return False
    if not isinstance(node, (dict, list)) or (drop and key not in (node if isinstance(node, dict) else range(len(node)))):
        return False
    if drop:
        del node[key]
    else:
        node[key] = value
    return True


@st.composite
def mutated_cases(draw):
    """The base case with one to three mutations, and a description of them.

    Two thirds of the examples stay within what the loader accepts (so the
    solver runs on them); the others may break anything."""
    case = copy.deepcopy(BASE)
    done = []
    accepted = draw(st.sampled_from([True, True, False]))
    numeric = sorted(ACCEPTED, key=str)
    for _ in range(draw(st.integers(1, 3))):
        if accepted:
            kind = draw(st.sampled_from(["number"] * 4 + ["choice", "drop", "keyframes"]))
            if kind == "number":
                path = draw(st.sampled_from(numeric))
                value = draw(ACCEPTED[path])
            elif kind == "choice":
                path = draw(st.sampled_from(sorted(CHOICES)))
                value = draw(CHOICES[path])
            elif kind == "keyframes":
                path, value = ("light", "keyframes"), draw(valid_keyframes())
            else:
                path = draw(st.sampled_from(OPTIONAL))
        else:
            kind = draw(st.sampled_from(["number"] * 2 + ["drop", "retype", "string", "keyframes"]))
            if kind == "number":
                path = draw(st.sampled_from(numeric))
                value = draw(st.one_of(ACCEPTED[path], REJECTED if path in COSTLY else any_float))
            elif kind == "keyframes":
                path, value = ("light", "keyframes"), draw(st.lists(any_keyframe(), max_size=4))
            else:
                leaves = [p for p in _leaves(case) if p not in KEEP]
                if not leaves:
                    break
                path = draw(st.sampled_from(leaves))
                value = draw(other_types if kind == "retype" else texts)
        if kind == "drop":
            if _set(case, path, drop=True):
                done.append(f"drop {'.'.join(map(str, path))}")
        elif _set(case, path, value):
            done.append(f"{'.'.join(map(str, path))} = {value!r}")
    return case, done


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout("the run took too long")


def _check_run(case: dict, what: list[str], folder: Path, timeout: int = RUN_TIMEOUT):
    path = folder / "m.toml"
    path.write_text(tomli_w.dumps(case))
    out = folder / "out"
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = CliRunner().invoke(app, ["run", str(path), "-o", str(out), "-q"])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    context = f"mutations {what}\nexit {res.exit_code}\nstderr: {res.stderr}"
    assert not isinstance(res.exception, _Timeout), f"{context}\na hang: no result after {timeout} s"
    if res.exc_info is not None and not isinstance(res.exception, SystemExit):
        import traceback

        context += "\n" + "".join(traceback.format_exception(*res.exc_info))
    assert "Traceback" not in res.output, context
    # A warning would be one more line on a user's stderr.
    shown = [f"{w.category.__name__}: {w.message}" for w in caught
             if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning))]
    assert not shown, f"{context}\nwarnings: {shown}"
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    if res.exit_code == 0:
        assert res.stderr == "", context
        assert summary is not None and summary["status"] == "complete", context
        assert find_nonfinite(summary) == [], f"{context}\nnon-finite: {find_nonfinite(summary)}"
        assert nonfinite_datasets(out / "shell.h5") == [], context
        return "complete"
    assert res.exit_code in EXIT_CODES, context
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("photoshell: error: "), context
    assert summary is None or summary["status"] != "complete", context
    return EXIT_CODES[res.exit_code]


@pytest.fixture(scope="module")
def compiled():
    """Run the base case once (compiling the kernels if the cache is cold)."""
    with tempfile.TemporaryDirectory() as tmp:
        return _check_run(copy.deepcopy(BASE), [], Path(tmp), timeout=COMPILE_TIMEOUT)


def test_the_base_case_runs(compiled):
    assert compiled == "complete"


@pytest.mark.slow
@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutated_cases())
def test_mutated_cases_run_or_fail_cleanly(compiled, drawn):
    case, what = drawn
    with tempfile.TemporaryDirectory() as tmp:
        event(_check_run(case, what, Path(tmp)))
