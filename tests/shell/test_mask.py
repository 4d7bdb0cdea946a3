"""``light.mask`` (shell/mask.py, run.py's case_schedule): a projector's weight per face.

A mask of ones is no mask (the same steps to the last bit); a mask lights each face by
``I w``: under the energy coupling at a small intensity (the bowl linear in ``I w``) a uniform
mask of 1/2 is half the intensity, so its rim height is half the unmasked one's; a mask
read from .csv is the one read from .npy; and a mask that is no weights per face is a
CaseError naming ``light.mask``."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import small_case_text

from photoshell_cli import api
from photoshell_cli.errors import CaseError
from photoshell_cli.shell.mask import read_mask

#: The small case's light, low enough that the bowl is linear in I w (to 1e-9 here).
END = 1e-5


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mask")
    (folder / "case.toml").write_text(small_case_text(end=END, step=END))
    plain = api.run(folder / "case.toml", folder / "plain", overrides={"solver.tolerance": 1e-12})
    F = len(plain.triangles)
    np.save(folder / "ones.npy", np.ones(F))
    np.savetxt(folder / "half.csv", np.full(F, 0.5), delimiter=",")
    np.save(folder / "half.npy", np.full(F, 0.5))
    out = {"plain": plain}
    for name in ("ones.npy", "half.csv", "half.npy"):
        out[name] = api.run(folder / "case.toml", folder / name.replace(".", "_"),
                            overrides={"solver.tolerance": 1e-12, "light.mask": str(folder / name)})
    return folder, out


def test_a_mask_of_ones_is_no_mask(runs):
    _, out = runs
    np.testing.assert_array_equal(out["ones.npy"].positions(), out["plain"].positions())


def test_a_uniform_mask_of_one_half_halves_the_bowl(runs):
    _, out = runs
    plain, half = out["plain"].series("rim_height")[-1], out["half.npy"].series("rim_height")[-1]
    assert abs(half / plain - 0.5) < 1e-6
    np.testing.assert_array_equal(out["half.csv"].positions(), out["half.npy"].positions())
    assert out["half.npy"].case["light"]["mask"].endswith("half.npy")


def test_a_mask_that_is_no_weights_per_face_names_the_key(tmp_path):
    np.save(tmp_path / "table.npy", np.ones((4, 2)))
    with pytest.raises(CaseError, match=r"^case.toml: light.mask: must hold \(F,\) weights"):
        read_mask(str(tmp_path / "table.npy"), 4, "case.toml")
    np.save(tmp_path / "nan.npy", np.array([0.5, np.nan]))
    with pytest.raises(CaseError, match="light.mask: weight 1 is not finite"):
        read_mask(str(tmp_path / "nan.npy"), 2, "case.toml")
    np.save(tmp_path / "negative.npy", np.array([0.5, -0.1]))
    with pytest.raises(CaseError, match=r"light.mask: weight 1 is -0.1, outside \[0, 1\]"):
        read_mask(str(tmp_path / "negative.npy"), 2, "case.toml")
