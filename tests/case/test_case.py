"""Case files: loading, defaults, errors, --set overrides, docs/guide/cases.md."""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from photoshell_cli.case import Case, apply_overrides, load_case, validate
from photoshell_cli.case import schema
from photoshell_cli.errors import CaseError

from helpers import REPO as ROOT  # noqa: E402
EXAMPLE = schema.EXAMPLE_CASE

RESOLVED_EXAMPLE = {
    "geometry": {"shape": "disc", "radius": 1.0, "width": 2.0, "height": 1.3,
                 "curvature_radius": -10.025, "axis": 0.0},
    "mesh": {"nodes": 12417, "file": "", "rim_grading": 1.0},
    "material": {"thickness": 0.003, "young": 1.0, "poisson": 0.4, "photocompliance": 5.4e-5,
                 "penetration_depth": 0.56e-6},
    "model": {"bending": "midedge_average", "coupling": "energy"},
    "boundary": {"clamp": {"nearest": 5, "point": [0.0, 0.0]}},
    "light": {
        "keyframes": [
            {"time": 0.0, "intensity": 0.0, "psi": 0.0, "theta": 0.0},
            {"time": 1.0, "intensity": 1.0, "psi": 0.0, "theta": 0.0},
        ],
        "intensity_unit": "nondimensional",
        "shadows": "none",
        "step": 0.0025,
        "min_step": 1e-6,
        "max_step": 0.05,
    },
    "solver": {
        "tolerance": 1e-9, "max_iterations": 30, "valley_walks": 8, "linear": "auto", "line_search": True,
        "reuse": "exact", "check_stability": True, "predictor": "tangent", "path": "load",
        "max_cuts": 10, "grow": 1.5, "easy_iterations": 4, "threads": 0, "eigensolver": "lobpcg",
    },
    "stability": {
        "eigenvalues": 4, "every_step": False, "critical_tolerance": 1e-5, "detect": 0.02, "split": 0.1, "sign": 1,
        "switch": "mode", "refine": True, "stop": "never", "imperfection": 0.0,
        "imperfection_angle": 0.0,
        "follow": "none",
        "follow_parameter": "psi",
        "follow_range": [0.0, 89.0],
        "follow_step": 4.45,
    },
    "output": {"directory": "", "every": 1},
}


@pytest.fixture
def case_file(tmp_path):
    """Write a case file (the example by default) and return its path."""

    def write(text: str = EXAMPLE, name: str = "x.toml") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return write


def error_of(path, overrides=()) -> str:
    with pytest.raises(CaseError) as info:
        load_case(path, overrides)
    message = str(info.value)
    assert "\n" not in message
    return message


# ------------------------------------------------------------------ loading


def test_example_loads_with_defaults(case_file):
    path = case_file()
    case = load_case(path)
    assert isinstance(case, Case)
    assert case.data == RESOLVED_EXAMPLE
    assert case.source == str(path)
    assert case.get("material.thickness") == 0.003
    assert case.get("light.keyframes[1].intensity") == 1.0
    assert case.get("director.pattern", None) is None
    with pytest.raises(KeyError):
        case.get("director.pattern")


def test_minimal_case_is_only_keyframes(case_file):
    case = load_case(case_file("[light]\nkeyframes = [{ time = 0, intensity = 1, psi = 0, theta = 0 }]\n"))
    assert case.data["geometry"] == RESOLVED_EXAMPLE["geometry"]
    assert case.data["light"]["keyframes"] == [{"time": 0.0, "intensity": 1.0, "psi": 0.0, "theta": 0.0}]


def test_numbers_are_converted(case_file):
    case = load_case(case_file(), ["geometry.radius=2", "mesh.nodes=300.0", "director.pattern=uniform"])
    assert case.data["geometry"]["radius"] == 2.0 and isinstance(case.data["geometry"]["radius"], float)
    assert case.data["mesh"]["nodes"] == 300 and isinstance(case.data["mesh"]["nodes"], int)
    assert case.data["director"] == {"pattern": "uniform", "angle": 0.0, "center": [0.0, 0.0]}


def test_optional_tables(case_file):
    text = EXAMPLE.replace(
        "clamp = { nearest = 5, point = [0.0, 0.0] }",
        "clamp = { box = [-0.1, -0.2, 0.1, 0.2] }\nsprings = { stiffness = 3e-4 }",
    )
    case = load_case(case_file(text))
    assert case.data["boundary"] == {
        "clamp": {"box": [-0.1, -0.2, 0.1, 0.2]},
        "springs": {"stiffness": 3e-4, "nearest": 4, "point": [0.0, 0.0]},
    }
    case = load_case(case_file(), ["boundary.clamp={ radius = 0.25 }"])
    assert case.data["boundary"]["clamp"] == {"radius": 0.25, "center": [0.0, 0.0]}


def test_poisson_one_half_is_allowed(case_file):
    assert load_case(case_file(), ["material.poisson=0.5"]).get("material.poisson") == 0.5


def test_mesh_file_is_made_absolute(case_file, tmp_path, monkeypatch):
    path = case_file(EXAMPLE.replace("nodes = 12417", 'file = "meshes/m.msh"'))
    assert load_case(path).get("mesh.file") == str(tmp_path / "meshes" / "m.msh")
    elsewhere = tmp_path / "run"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert load_case(path).get("mesh.file") == str(tmp_path / "meshes" / "m.msh")
    # given on the command line: relative to the current directory
    assert load_case(path, ["mesh.file=m2.msh"]).get("mesh.file") == str(elsewhere / "m2.msh")


def test_output_directory(case_file, tmp_path):
    case = load_case(case_file(name="disc.toml"))
    assert case.output_directory(tmp_path) == tmp_path / "results" / "disc"
    case = load_case(case_file(name="disc.toml"), ["output.directory=runs/a"])
    assert case.output_directory(tmp_path) == tmp_path / "runs" / "a"


def test_resolved_case_round_trips(case_file, tmp_path):
    text = EXAMPLE + '[director]\npattern = "azimuthal"\n'
    case = load_case(case_file(text), ["light.step=0.01", "mesh.file=m.msh",
                                       "boundary.springs={stiffness=1e-3, point=[0, 0, 1]}"])
    again = case_file(tomli_w.dumps(case.data), name="resolved.toml")
    assert load_case(again).data == case.data


# ------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "old, new, key, value, allowed",
    [
        ("thickness = 0.003", "thickness = -0.003", "material.thickness", "-0.003", "must be > 0"),
        ("thickness = 0.003", "thickness = 1.5", "material.thickness", "1.5", "< the disc radius"),
        ("thickness = 0.003", "thickness = nan", "material.thickness", "nan", "finite"),
        ("young = 1.0", "young = inf", "material.young", "inf", "finite"),
        ("young = 1.0", "young = true", "material.young", "true", "expected a number"),
        ("poisson = 0.4", "poisson = -1.0", "material.poisson", "-1.0", "(-1, 0.5]"),
        ("poisson = 0.4", "poisson = 0.51", "material.poisson", "0.51", "(-1, 0.5]"),
        ("radius = 1.0", "radius = 0", "geometry.radius", "0", "must be > 0"),
        ('shape = "disc"', 'shape = "circle"', "geometry.shape", "'circle'", "'disc', 'rectangle'"),
        ('shape = "disc"', 'shape = "spherical_cap"\ncurvature_radius = -0.5', "geometry.curvature_radius",
         "-0.5", "|curvature_radius| > geometry.radius (1.0) for a spherical_cap"),
        ('shape = "disc"', 'shape = "cylindrical_shell"\ncurvature_radius = 0.0',
         "geometry.curvature_radius", "0.0", "must be nonzero"),
        ('shape = "disc"', "shape = 3", "geometry.shape", "3", "expected a string"),
        ("nodes = 12417", "nodes = 10", "mesh.nodes", "10", "between 20 and 5000000"),
        ("nodes = 12417", "nodes = 12.5", "mesh.nodes", "12.5", "expected an integer"),
        ("nodes = 12417", "nodes = true", "mesh.nodes", "true", "expected an integer"),
        ("intensity = 1.0, psi", "intensity = 'high', psi", "light.keyframes[1].intensity", "'high'",
         "expected a number"),
        ("intensity = 1.0, psi", "intensity = -1.0, psi", "light.keyframes[1].intensity", "-1.0",
         "must be >= 0"),
        ("time = 1.0", "time = 0.0", "light.keyframes[1].time", "0.0", "previous keyframe"),
        ("step = 0.0025", "step = 0.0025\nmin_step = 0.1", "light.min_step", "0.1", "<= light.step"),
        ("step = 0.0025", "step = 0.0025\nmax_step = 0.001", "light.max_step", "0.001", ">= light.step"),
        ("point = [0.0, 0.0] }", "point = [0.0] }", "boundary.clamp.point", "[0.0]", "2 or 3 numbers"),
        ("point = [0.0, 0.0] }", "point = [0.0, 'a'] }", "boundary.clamp.point[1]", "'a'",
         "expected a number"),
        ("nearest = 5,", "nearest = 0,", "boundary.clamp.nearest", "0", "must be >= 1"),
        ("{ nearest = 5, point = [0.0, 0.0] }", "{ box = [1, 0, 0, 1] }", "boundary.clamp.box",
         "[1, 0, 0, 1]", "xmin < xmax"),
        ("{ nearest = 5, point = [0.0, 0.0] }", "{ radius = 0.2, point = [0, 0] }",
         "boundary.clamp.point", "[0, 0]", "allowed: radius, center"),
        ("{ nearest = 5, point = [0.0, 0.0] }", "{ radius = 0.2, nearest = 3 }",
         "boundary.clamp", "'nearest' and 'radius'", "exactly one of"),
        ("[boundary]", "[boundary]\nsprings = { stiffness = -1.0 }", "boundary.springs.stiffness",
         "-1.0", "must be >= 0"),
        ("[light]", "[solver]\ntolerance = 1.0\n[light]", "solver.tolerance", "1.0", "(0, 1)"),
        ("[light]", "[solver]\nline_search = 1\n[light]", "solver.line_search", "1", "true or false"),
        ("[light]", '[solver]\nlinear = "mumps"\n[light]', "solver.linear", "'mumps'", "'superlu'"),
        ("[light]", "[output]\nevery = 0\n[light]", "output.every", "0", "must be >= 1"),
        ("[light]", '[director]\npattern = "spiral"\n[light]', "director.pattern", "'spiral'",
         "'uniform', 'azimuthal', 'radial'"),
        ("[light]", "[director]\ncenter = [1, 2]\n[light]", "director.pattern", "missing",
         "'uniform'"),
        ("[light]", "[director]\npattern = 'radial'\ncenter = [1, 2, 3]\n[light]", "director.center",
         "[1, 2, 3]", "[x, y]"),
    ],
)
def test_bad_values(case_file, old, new, key, value, allowed):
    assert old in EXAMPLE
    path = case_file(EXAMPLE.replace(old, new, 1))
    message = error_of(path)
    assert message.startswith(f"{path}: {key}: "), message
    assert value in message and allowed in message, message


def test_section_must_be_a_table(case_file):
    path = case_file("mesh = 3\n" + EXAMPLE.replace("[mesh]\nnodes = 12417\n", ""))
    assert error_of(path) == f"{path}: mesh: expected a table, got 3"


def test_missing_keyframe_key(case_file):
    path = case_file(EXAMPLE.replace(", theta = 0.0 },\n]", " },\n]"))
    message = error_of(path)
    assert message.startswith(f"{path}: light.keyframes[1].theta: required key is missing")


def test_missing_and_empty_keyframes(case_file):
    path = case_file(EXAMPLE.split("keyframes")[0])
    assert error_of(path).startswith(f"{path}: light.keyframes: required key is missing")
    assert "at least 1" in error_of(case_file(), ["light.keyframes=[]"])


@pytest.mark.parametrize(
    "old, new, key, guess",
    [
        ("thickness = 0.003", "thicknes = 0.003", "material.thicknes", "material.thickness"),
        ("[material]", "[materal]", "materal", "material"),
        ("radius = 1.0", "thickness = 1.0", "geometry.thickness", "material.thickness"),
        ("step = 0.0025", "tolerance = 1e-8", "light.tolerance", "'light.kinetics.tolerance' or 'solver.tolerance'"),
        ("point = [0.0, 0.0] }", "piont = [0.0, 0.0] }", "boundary.clamp.piont", "boundary.clamp.point"),
        ("{ nearest = 5, point = [0.0, 0.0] }", "{ radis = 0.25 }", "boundary.clamp.radis",
         "boundary.clamp.radius"),
        ("intensity = 1.0, psi", "intensty = 1.0, psi", "light.keyframes[1].intensty",
         "light.keyframes[1].intensity"),
    ],
)
def test_unknown_key_suggestion(case_file, old, new, key, guess):
    path = case_file(EXAMPLE.replace(old, new, 1))
    message = error_of(path)
    assert message.startswith(f"{path}: {key}: "), message
    if guess:
        quoted = guess if guess.startswith("'") else repr(guess)
        assert f"unknown key; did you mean {quoted}?" in message


def test_unknown_key_without_suggestion(case_file):
    message = error_of(case_file(EXAMPLE.replace("[light]", "[light]\nzzzzzz = 1", 1)))
    assert "light.zzzzzz: unknown key; allowed here: keyframes, intensity_unit, kinetics, shadows, shadow_width, mask, mask_turns, step, min_step, max_step" in message


def test_malformed_toml(case_file):
    path = case_file(EXAMPLE.replace("young = 1.0", "young = = 1.0"))
    message = error_of(path)
    assert message.startswith(f"{path}: invalid TOML: ") and "line 8" in message, message


def test_unreadable_files(case_file, tmp_path):
    assert "cannot read case file" in error_of(tmp_path / "nope.toml")
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'[output]\ndirectory = "\xe9"\n')
    assert error_of(path).startswith(f"{path}: invalid TOML: not UTF-8")


# ---------------------------------------------------------------- overrides


def test_overrides(case_file):
    path = case_file()
    case = load_case(path, [
        "material.thickness=0.002",
        "geometry.shape=rectangle",  # a bare string
        "light.keyframes[1].intensity=0.5",
        "light.keyframes[2]={time=2, intensity=1, psi=45, theta=90}",  # appended
        "solver.line_search=false",
    ])
    assert case.get("material.thickness") == 0.002
    assert case.get("geometry.shape") == "rectangle"
    assert case.get("light.keyframes[1].intensity") == 0.5
    assert case.get("light.keyframes[2]") == {"time": 2.0, "intensity": 1.0, "psi": 45.0, "theta": 90.0}
    assert case.get("solver.line_search") is False

    whole = "light.keyframes=[{time=0,intensity=0,psi=0,theta=0},{time=1,intensity=2,psi=0,theta=0}]"
    case = load_case(path, [whole])
    assert [k["intensity"] for k in case.data["light"]["keyframes"]] == [0.0, 2.0]

    # string keys take the text as it is unless quoted
    case = load_case(path, ["output.directory=2024-01-01", 'mesh.file="a b.msh"'])
    assert case.get("output.directory") == "2024-01-01"
    assert case.get("mesh.file").endswith("a b.msh")


def test_apply_overrides_copies():
    raw = tomllib.loads(EXAMPLE)
    before = copy.deepcopy(raw)
    out = apply_overrides(raw, ["director.pattern=radial", "boundary.clamp.point[0]=0.5"])
    assert raw == before
    assert out["director"] == {"pattern": "radial"}
    assert out["boundary"]["clamp"]["point"] == [0.5, 0.0]


@pytest.mark.parametrize(
    "override, expected",
    [
        ("material.thicknes=0.1", "--set: material.thicknes: unknown key; did you mean 'material.thickness'?"),
        ("light.keyframes[1].intensty=1",
         "--set: light.keyframes[1].intensty: unknown key; did you mean 'light.keyframes[1].intensity'?"),
        ("solver.step=1", "--set: solver.step: unknown key; did you mean 'light.step'?"),
        ("light.keyframes[5].time=3", "--set: light.keyframes[5].time: index 5 out of range"),
        ("material.thickness", "--set: expected dotted.key=value, got 'material.thickness'"),
        ("material..thickness=1", "--set: malformed key"),
        ("material.thickness=-1", "--set: material.thickness: must be > 0, got -1"),
        ("light.keyframes[0].psi=nan", "--set: light.keyframes[0].psi: must be a finite number, got nan"),
        ("geometry.curvature_radius=0", "--set: geometry.curvature_radius: must be nonzero"),
    ],
)
def test_override_errors(case_file, override, expected):
    assert error_of(case_file(), [override]).startswith(expected)


def test_override_errors_without_a_file():
    with pytest.raises(CaseError, match=r"^--set: material\.thicknes: unknown key"):
        apply_overrides({}, ["material.thicknes=1"])
    with pytest.raises(CaseError, match=r"^batch\.csv: mesh\.nodes: cannot set: mesh is not a table"):
        apply_overrides({"mesh": 3}, ["mesh.nodes=100"], source="batch.csv")


# ------------------------------------------------------------ property test

VALID = tomllib.loads(
    EXAMPLE
    + '[director]\npattern = "uniform"\nangle = 10.0\n'
    + "[solver]\nmax_iterations = 10\n"
)
VALID["boundary"]["springs"] = {"stiffness": 3e-4, "nearest": 4, "point": [0.0, 0.0]}

scalars = st.one_of(
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.5, 1e-12, -0.0, 20, 1e300]),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["disc", "rectangle", "spherical_cap", "uniform", "radial", "auto", ""]),
    st.none(),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)
names = st.one_of(st.text(max_size=10), st.sampled_from(
    [k.name for k in schema.KEYS] + list(schema.SECTIONS) + ["nearest", "radius", "box", "time"]))


def _locations(node, path=()):
    """Every (container, key) pair in a nested case dict."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for k, v in items:
        out.append((node, k))
        if isinstance(v, (dict, list)):
            out += _locations(v, (*path, k))
    return out


@st.composite
def mutated_cases(draw):
    case = copy.deepcopy(VALID)
    for _ in range(draw(st.integers(1, 4))):
        where = _locations(case)
        container, key = draw(st.sampled_from(where))
        action = draw(st.sampled_from(["delete", "replace", "insert"]))
        if action == "delete":
            del container[key]
        elif action == "replace":
            container[key] = draw(values)
        else:
            target = container[key] if isinstance(container[key], (dict, list)) else container
            if isinstance(target, dict):
                target[draw(names)] = draw(values)
            else:
                target.append(draw(values))
        if not case:
            break
    return case


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_cases())
def test_mutated_cases_load_or_raise_case_error(raw):
    try:
        data = validate(raw, source="m.toml")
    except CaseError as exc:
        message = str(exc)
        assert message.startswith("m.toml: ") and "\n" not in message
        return
    # a clean load is a fixed point and can be written as TOML
    assert validate(tomllib.loads(tomli_w.dumps(data)), source="m.toml") == data
    assert all(math.isfinite(x) for x in _numbers(data))


def _numbers(node):
    if isinstance(node, dict):
        node = list(node.values())
    if isinstance(node, list):
        return [x for v in node for x in _numbers(v)]
    return [node] if isinstance(node, float) else []


override_keys = st.one_of(
    st.text(max_size=20),
    st.sampled_from(schema.dotted_keys() + ["light.keyframes[1]", "light.keyframes[2].time",
                                             "boundary.clamp.point[2]", "director.center[0]"]),
)
def _override_text(v) -> str:
    """``v`` as TOML text, or nothing where TOML has no way to write it (a None inside)."""
    try:
        return schema.toml_inline(v)
    except TypeError:
        return ""


override_values = st.one_of(st.text(max_size=12), values.map(_override_text))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(override_keys, override_values), max_size=3))
def test_random_overrides_apply_or_raise_case_error(pairs):
    try:
        raw = apply_overrides(VALID, [f"{k}={v}" for k, v in pairs])
        validate(raw)
    except CaseError as exc:
        assert "\n" not in str(exc)


# --------------------------------------------------------------------- docs


def test_docs_are_up_to_date():
    committed = (ROOT / "docs" / "guide" / "cases.md").read_text(encoding="utf-8")
    assert committed == schema.markdown(), (
        "docs/guide/cases.md is stale: run python -m photoshell_cli.case.schema --markdown > docs/guide/cases.md"
    )


def test_docs_command_and_example(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    result = subprocess.run(
        [sys.executable, "-m", "photoshell_cli.case.schema", "--markdown"],
        capture_output=True, text=True, env=env, check=True,
    )
    assert result.stdout == schema.markdown() and result.stderr == ""
    assert EXAMPLE in result.stdout
    for key in schema.KEYS:
        assert f"`{key.name}`" in result.stdout


KEYFRAMES = 'keyframes = [{ time = 0.0, intensity = 0.0, psi = 0.0, theta = 0.0 }]\n'


@pytest.mark.parametrize("light, expected", [
    ("step = 0.004\n", 20 * 0.004),                              # a load path: 20 steps
    ("step = 0.004\nmax_step = 0.01\n", 0.01),                   # as given
    ("step = 0.5\n[light.kinetics]\ntau = 5.0\nscheme = \"backward_euler\"\n", 0.5),  # its own step
    ("step = 0.5\n[light.kinetics]\ntau = 5.0\n", 5.0),           # adaptive TR-BDF2: up to tau
    ("step = 8.0\n[light.kinetics]\ntau = 5.0\n", 8.0),           # ... and at least the step
])
def test_the_largest_step_defaults_to_twenty_steps_on_a_load_path_only(tmp_path, light, expected):
    case = tmp_path / "c.toml"
    case.write_text("[light]\n" + KEYFRAMES + light)
    assert load_case(case).get("light.max_step") == pytest.approx(expected)
