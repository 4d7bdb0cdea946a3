"""Physical units: a resolved case in metres and W/m^2 turned into the model's units.

With ``[units] length = L`` (metres per model length) every key the schema
gives the unit ``"L"`` is in metres and is divided by ``L``; a spring's
stiffness (N/m with ``material.young`` in Pa) becomes ``k / L``, so that the
model's energies are joules divided by ``L^3``. A mesh file's coordinates are
in metres too (:func:`..mesh.build.mesh_scale`). With ``light.intensity_unit = "W/m2"`` each
keyframe's intensity becomes the paper's ``I = alpha L I_phys``, where

    alpha = (12 c_p / t^3) |integral_{-t/2}^{t/2} exp(-(t/2 - z)/d) z dz|

(the paper's appendix; ``t`` the physical thickness, ``c_p`` the
photocompliance, ``d`` the penetration depth), evaluated in closed form for
any ``d / t``. The schema's unit column is the one owner of which key is a
length.
"""

from __future__ import annotations

import copy
import math

from . import schema


def photo_alpha(photocompliance: float, depth: float, thickness: float) -> float:
    """``|alpha|`` (m/W): the spontaneous curvature per intensity of a sheet of
    ``thickness`` (m) whose light decays over ``depth`` (m) from its lit face.

    ``integral_0^t exp(-u/d) (t/2 - u) du = (1 - e)(t d / 2 - d^2) + t d e`` with
    ``e = exp(-t/d)`` (``u = t/2 - z``). For ``t < d`` its terms cancel (it
    vanishes like ``t^3 / (12 d)``), so there its Taylor series is summed instead."""
    t, d = float(thickness), float(depth)
    x = t / d
    if x < 1.0:  # the bracket is d^2 f(x), f = sum_{k>=3} (-1)^(k+1) (k - 2) x^k / (2 k!)
        term, f, k = x**3 / 6.0, 0.0, 3
        while True:
            add = (k - 2) * term / 2.0
            f += add
            if abs(add) <= 1e-17 * abs(f):
                break
            k += 1
            term *= -x / k
        bracket = d * d * f
    else:
        bracket = -math.expm1(-x) * (t * d / 2.0 - d * d) + t * d * math.exp(-x)
    return 12.0 * photocompliance / t**3 * abs(bracket)


def _scale_lengths(table: dict, keys, factor: float) -> None:
    for key in keys:
        name = key.name
        if name not in table:
            continue
        if key.unit == "L":
            v = table[name]
            table[name] = [x * factor for x in v] if isinstance(v, list) else v * factor
        elif key.type == "clamp":  # one region or an array of them, each with its motion
            regions = table[name] if isinstance(table[name], list) else [table[name]]
            for region in regions:
                _scale_lengths(region, schema.CLAMP_KEYS, factor)
                for frame in region.get("motion", []):
                    _scale_lengths(frame, schema.MOTION_KEYS, factor)
        elif key.path in schema.SUBKEYS and isinstance(table[name], dict):
            _scale_lengths(table[name], schema.SUBKEYS[key.path], factor)


def model_data(data: dict) -> dict:
    """The resolved case ``data`` in the model's units (a copy; ``data`` itself when it
    has no ``[units]`` and its intensities are non-dimensional)."""
    units = data.get("units")
    if units is None:
        return data
    out = copy.deepcopy(data)
    L = float(units["length"])
    for section, table in out.items():
        if isinstance(table, dict):
            _scale_lengths(table, schema.section_keys(section), 1.0 / L)
    springs = out["boundary"].get("springs")
    if springs is not None:
        springs["stiffness"] = springs["stiffness"] / L
    if out["light"]["intensity_unit"] == "W/m2":
        scale = intensity_scale(data)
        for kf in out["light"]["keyframes"]:
            kf["intensity"] = kf["intensity"] / scale
    return out


def _alpha(data: dict) -> float:
    m = data["material"]
    return photo_alpha(m["photocompliance"], m["penetration_depth"], m["thickness"])


def intensity_scale(data: dict) -> float:
    """``I_bar = 1 / (alpha L)`` (W/m^2): the physical intensity of ``I = 1``."""
    return 1.0 / (_alpha(data) * float(data["units"]["length"]))


def describe(data: dict) -> dict:
    """What summary.json ``model`` records of the units (empty without ``[units]``): the
    length, alpha (m/W) and the intensity scale (W/m^2) of the case's material."""
    units = data.get("units")
    if units is None:
        return {}
    return {"length_unit": float(units["length"]), "alpha": _alpha(data), "intensity_scale": intensity_scale(data),
            "intensity_unit": data["light"]["intensity_unit"]}
