"""The measures and tables of studies/design.py on fabricated designs: a director's angle
error modulo a half turn, the quadric fitted to a shape (exact on a quadric), whether a scene
met the issue's target, and the tables that say so."""

from __future__ import annotations

import math

import numpy as np

from studies import design as D


def test_a_director_and_its_reverse_are_one_angle():
    e = D.angle_error(np.array([45.0, 225.0, 44.0, 134.0, -44.0, 136.0]), 45.0)
    np.testing.assert_allclose(e, [0.0, 0.0, -1.0, 89.0, -89.0, -89.0])   # -44 = 136 - 180


def test_the_fitted_quadric_of_a_quadric_is_exact():
    rng = np.random.default_rng(3)
    ref = np.column_stack([rng.uniform(-1, 1, 400), rng.uniform(-1, 1, 400), np.zeros(400)])
    k1, k2, angle = 0.0125, 0.008, 30.0
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    xp, yp = ref[:, 0] * c + ref[:, 1] * s, -ref[:, 0] * s + ref[:, 1] * c
    shape = ref.copy()
    shape[:, 2] = 0.5 * (k1 * xp**2 + k2 * yp**2) + 0.01 * ref[:, 0] + 0.002
    fit = D.quadratic_fit(ref, shape)
    assert abs(fit["k1"] - k1) < 1e-12 and abs(fit["k2"] - k2) < 1e-12
    assert abs(fit["angle"] - angle) < 1e-8 and fit["residual"] < 1e-14
    assert abs(fit["mean"] - (k1 + k2) / 2) < 1e-12
    saddle = ref.copy()
    saddle[:, 2] = 0.025 * (ref[:, 0] ** 2 - ref[:, 1] ** 2)
    fit = D.quadratic_fit(ref, saddle)
    assert abs(fit["k1"] - 0.05) < 1e-12 and abs(fit["k2"] + 0.05) < 1e-12 and abs(fit["mean"]) < 1e-12
    assert abs(fit["angle"]) < 1e-8 or abs(fit["angle"] - 180.0) < 1e-8


def fabricated(objective, **more):
    n = len(objective)
    return {"status": "complete", "iterations": n, "unknowns": 5858, "mesh": {"vertices": 3000},
            "designed": "director angle per face",
            "objective": objective, "best": int(np.argmin(objective)), "factorizations": 300, "adjoint_solves": 60,
            "wall_time": 120.0, "later_iteration": {"newton_iterations": 2.0, "factorizations": 3.0,
                                                    "wall_time": 1.5}} | more


def test_a_scene_meets_the_target_only_by_a_fall_within_the_iterations():
    assert D.met(fabricated([1.0, 0.1, 0.005])).startswith("yes (200 of 100 within 2)")
    assert D.met(fabricated([1.0, 0.5, 0.02])).startswith("no (50 of 100 within 2)")
    late = [1.0] * 51 + [1e-4]                 # the fall comes at iteration 51: too late
    assert D.met(fabricated(late)).startswith("no (1 of 100 within 50)")
    # scene 4 asks for constant light's tracking error halved
    assert D.met(fabricated([3.0, 2.0, 1.4]), "tracking").startswith("yes (2.14 of 2 within 2)")
    assert D.met(fabricated([3.0, 2.0, 1.6]), "tracking_mask").startswith("no (1.88 of 2 within 2)")


def test_the_tracking_table_compares_each_design_with_constant_light():
    constant = {"rms_deg": 48.0, "start_error_deg": 70.0, "final_error_deg": -80.0, "axis_turn_deg": 2.0, "without_axis": 0,
                "snaps": 1, "wall_time": 90.0}
    r = fabricated([3.0, 2.5, 1.2], iterations=3,
                   tracking={"rms_deg": [48.0, 44.0, 30.0], "window": [6.0, 12.0], "snaps": [1, 1, 2], "steps": 62,
                             "variable": {"keyframes": [2, 3]}, "intensities": [0.5, 2.0],
                             "runs": {"constant": constant, "tracking": None}})
    m = fabricated([3.0, 2.0], iterations=2,
                   tracking={"rms_deg": [48.0, 35.0], "window": [6.0, 12.0], "snaps": [1, 1], "steps": 62,
                             "variable": {"kind": "light_weight"}, "mask": {"mean": 0.4, "dark": 0.5, "lit": 0.3},
                             "runs": {"constant": constant, "tracking_mask": dict(constant, rms_deg=20.0)}})
    text = D.tracking_block({"tracking": r, "tracking_mask": m})
    assert "| constant light (both designs' iteration 0) | 3 | 48 | 1 |  |  |" in text
    assert "| tracking (iteration 2 of 2) | 1.2 | 30 | 2 | 0.4 | yes |" in text
    assert "| tracking_mask (iteration 1 of 1) | 2 | 35 | 1 | 0.667 | no |" in text
    assert "| tracking: designed intensities, keyframes 2, 3 | 0.5, 2 |" in text
    assert "| tracking_mask: the mask's mean weight; area dark (< 0.05), lit (> 0.95) | 0.4; 50 %, 30 % |" in text
    assert "| constant light | 48 | 70 | -80 | 2 | 0 | 1 | 90 |" in text
    assert "| tracking: designed case | not run |" in text and "| tracking_mask: designed case | 20 | 70 | -80 |" in text
    assert "| tracking | not run |" in D.tracking_block({"tracking": {"status": "not run"}})


def test_the_tables_say_what_was_measured_and_what_was_not_run():
    res = {"recover_director": fabricated([0.02, 1e-3, 1e-9], angle_rms=[25.0, 3.0, 0.03],
                                          angle_max=[25.0, 9.0, 0.1], distance_rms=[0.02, 4e-3, 4e-6]),
           "saddle": {"status": "not run"},
           "elliptic_bowl": fabricated([4e-3, 2e-5], target={"surface": "paraboloid", "k1": 0.0125, "k2": 0.008,
                                                              "angle": 30.0},
                                       fit={"k1": 0.0124, "k2": 0.0081, "mean": 0.01025,
                                                           "angle": 29.5, "residual": 1e-5},
                                       mask={"min": 0.0, "max": 1.0, "mean": 0.51, "at_bounds": 0.12})}
    text = D.scenes_block(res)
    assert "| saddle | not run |" in text
    assert "| recover_director | director angle per face (5858) | 3000 | 2 | 0.02 | 1e-09 | yes (2e+07 of 100 within 2) |" \
        in text
    rec = D.recover_block(res)
    assert "| 2 | 1e-09 | 4e-06 | 0.03 | 0.1 |" in rec
    assert "| within 2 degrees rms | yes |" in rec
    assert "| saddle | not run |" in D.saddle_block(res)
    bowl = D.bowl_block(res)
    assert "| target | 0.0125 | 0.008 | 0.0103 | 30 | 1.25 | 0 |" in bowl
    assert "| faces at a bound (0 or 1) | 12 % |" in bowl


def disc(rings: int):
    r = np.concatenate([[0.0], *[np.full(6 * k, k / rings) for k in range(1, rings + 1)]])
    t = np.concatenate([[0.0], *[np.linspace(0, 2 * np.pi, 6 * k, endpoint=False) for k in range(1, rings + 1)]])
    from scipy.spatial import Delaunay

    ref = np.column_stack([r * np.cos(t), r * np.sin(t), np.zeros_like(r)])
    return ref, Delaunay(ref[:, :2]).simplices


def lifted(ref, z):
    out = ref.copy()
    out[:, 2] = z
    return out


def test_the_mean_curvature_averaged_over_a_disc_from_its_rim_slope():
    """On triangulated discs: a paraboloid's (k1 + k2) / 2 to O(h) (the rim faces' gradient is
    the slope at their centroids, a third of an element inside the rim), the error halving
    with h; a saddle's zero and a plane's zero, whatever its tilt, to round-off."""
    errors = []
    for rings in (24, 48):
        ref, T = disc(rings)
        x, y = ref[:, 0], ref[:, 1]
        bowl = D.mean_curvature_average(ref, lifted(ref, 0.5 * (0.0125 * x**2 + 0.008 * y**2)), T)
        errors.append(abs(bowl - 0.01025) / 0.01025)
        assert abs(D.mean_curvature_average(ref, lifted(ref, 0.025 * (x**2 - y**2)), T)) < 1e-4 * 0.05
        assert abs(D.mean_curvature_average(ref, lifted(ref, 0.3 * x - 0.2 * y + 1.0), T)) < 1e-13
    assert errors[0] < 0.03 and 1.7 < errors[0] / errors[1] < 2.3, errors
