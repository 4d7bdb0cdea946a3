"""A projector's mask in a kinetic run (shell/mask.TurningMask, ``light.mask`` and
``light.mask_turns``): held, it lights the faces by its weights; turning, it is fixed in the
lamp's frame; its derivative is the transpose of its selection; and a mask of ones is no mask."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import write_file

from photoshell_cli import api
from photoshell_cli.mesh.generate import disc
from photoshell_cli.shell.light import Schedule
from photoshell_cli.shell.mask import TurningMask

KEYFRAMES = [{"time": 0.0, "intensity": 1.0, "psi": 30.0, "theta": 10.0},
             {"time": 1.0, "intensity": 1.0, "psi": 30.0, "theta": 100.0}]


@pytest.fixture(scope="module")
def sheet():
    vertices, triangles = disc(1.0, 1500)
    return vertices[triangles].mean(axis=1), Schedule.from_keyframes(KEYFRAMES)


def test_a_turning_mask_is_fixed_in_the_lamps_frame(sheet):
    """A half-disc lit on the lamp's side at the start is lit on its side a quarter turn later:
    the faces agree but for those along the cut (the nearest face's weight)."""
    c, schedule = sheet
    half = (c[:, 0] > 0).astype(float)             # the lamp starts at theta = 10: turn by 90 in 1 s
    mask = TurningMask(half, c, [0.0, 0.0], schedule, turns=True)
    np.testing.assert_array_equal(mask.at(0.0), half)
    a = np.radians(90.0)
    expected = (c[:, :2] @ np.array([np.cos(a), np.sin(a)]) > 0).astype(float)
    assert np.mean(mask.at(1.0) == expected) > 0.97
    held = TurningMask(half, c, [0.0, 0.0], schedule, turns=False)
    np.testing.assert_array_equal(held.at(1.0), half)


def test_its_derivative_is_the_transpose_of_its_selection(sheet):
    c, schedule = sheet
    rng = np.random.default_rng(2)
    mask = TurningMask(rng.random(len(c)), c, [0.0, 0.0], schedule, turns=True)
    g, w = rng.normal(size=len(c)), rng.random(len(c))
    other = mask.with_weight(w)
    for t in (0.0, 0.37, 1.0):
        assert other.at(t) @ g == pytest.approx(w @ other.pull(t, g), rel=1e-12)


BASE = """\
[geometry]
shape = "disc"
[mesh]
nodes = 200
[material]
thickness = 0.03
[boundary]
clamp = {{ nearest = 5, point = [0.0, 0.0] }}
[light]
step = 0.25
{mask}
keyframes = [
  {{ time = 0.0, intensity = 0.0, psi = 30.0, theta = 0.0 }},
  {{ time = 1.0, intensity = 0.5, psi = 30.0, theta = 90.0 }},
]
[light.kinetics]
tau = 1.0
scheme = "backward_euler"
"""


def test_a_mask_of_ones_is_no_mask_and_a_turning_one_differs_from_a_held_one(tmp_path):
    F = len(disc(1.0, 200)[1])
    np.save(tmp_path / "ones.npy", np.ones(F))
    rng = np.random.default_rng(1)
    np.save(tmp_path / "some.npy", rng.random(F))
    shapes = {}
    for name, mask in (("none", ""), ("ones", 'mask = "ones.npy"\nmask_turns = true'),
                       ("held", 'mask = "some.npy"'), ("turning", 'mask = "some.npy"\nmask_turns = true')):
        write_file(tmp_path, f"{name}.toml", BASE.format(mask=mask))
        shapes[name] = api.run(tmp_path / f"{name}.toml", tmp_path / name).positions()
    np.testing.assert_array_equal(shapes["ones"], shapes["none"])
    assert np.abs(shapes["held"] - shapes["none"]).max() > 1e-3
    assert np.abs(shapes["turning"] - shapes["held"]).max() > 1e-4
