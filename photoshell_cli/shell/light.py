"""The light: its direction, its state at one moment, and the schedule over time.

A :class:`Light` is what one evaluation of the shell needs: the intensity and
the propagation direction ``m`` (docs/guide/model.md). A :class:`Schedule` is the case's
keyframes of (time, intensity, psi, theta), linear between keyframes; it maps
the path parameter (the schedule's time) to a light, and gives the rate at
which ``I m`` changes along the segment ahead, which the tangent predictor of
the path following needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


def light_direction(psi_deg: float, theta_deg: float) -> np.ndarray:
    """Propagation direction ``m = (sin psi cos theta, sin psi sin theta, -cos psi)``."""
    psi = math.radians(psi_deg)
    theta = math.radians(theta_deg)
    return np.array([math.sin(psi) * math.cos(theta), math.sin(psi) * math.sin(theta), -math.cos(psi)])


def direction_derivatives(psi_deg: float, theta_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """``(dm/dpsi, dm/dtheta)`` per degree."""
    psi = math.radians(psi_deg)
    theta = math.radians(theta_deg)
    k = math.pi / 180.0
    dpsi = k * np.array([math.cos(psi) * math.cos(theta), math.cos(psi) * math.sin(theta), math.sin(psi)])
    dtheta = k * np.array([-math.sin(psi) * math.sin(theta), math.sin(psi) * math.cos(theta), 0.0])
    return dpsi, dtheta


class Light(NamedTuple):
    """The light of one evaluation: intensity ``I`` and unit propagation direction ``m``.

    A kinetic time step (:mod:`.kinetics`) adds two per-face arrays: the face's
    spontaneous curvature is then ``(offset + weight I (m . n_f)) K0`` instead of
    ``I (m . n_f) K0``. Both None (the static model) cost nothing."""

    intensity: float
    direction: np.ndarray
    weight: np.ndarray | None = None
    offset: np.ndarray | None = None

    @classmethod
    def of(cls, intensity: float, psi_deg: float = 0.0, theta_deg: float = 0.0) -> "Light":
        return cls(float(intensity), light_direction(psi_deg, theta_deg))

    @property
    def vector(self) -> np.ndarray | None:
        """``I m``, or None without light (the energy then has no light term)."""
        return None if self.intensity == 0.0 else self.intensity * self.direction


DARK = Light(0.0, np.array([0.0, 0.0, -1.0]))


@dataclass(frozen=True)
class Schedule:
    """Keyframes of the light; angles in degrees. ``weight`` (F,) (optional): a projector's
    mask, each face lit by ``I w_f`` (``0 <= w_f <= 1``) at every time; None costs nothing."""

    times: np.ndarray
    intensity: np.ndarray
    psi: np.ndarray
    theta: np.ndarray
    weight: np.ndarray | None = None

    @classmethod
    def from_keyframes(cls, keyframes):
        kf = list(keyframes)
        return cls(
            np.array([k["time"] for k in kf], float),
            np.array([k["intensity"] for k in kf], float),
            np.array([k["psi"] for k in kf], float),
            np.array([k["theta"] for k in kf], float),
        )

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def at(self, t: float) -> tuple[float, float, float]:
        """Light (intensity, psi, theta) at schedule time ``t``."""
        if len(self.times) == 1:
            return float(self.intensity[0]), float(self.psi[0]), float(self.theta[0])
        return (
            float(np.interp(t, self.times, self.intensity)),
            float(np.interp(t, self.times, self.psi)),
            float(np.interp(t, self.times, self.theta)),
        )

    def intensity_weights(self, t: float) -> np.ndarray:
        """``phi`` (K,) with the intensity at ``t`` the keyframes' ``phi @ intensity``: the
        interpolation :meth:`at` makes (linear between keyframes, held beyond them), the
        derivative of the intensity at ``t`` by each keyframe's."""
        phi = np.zeros(len(self.times))
        if len(self.times) == 1 or t <= self.times[0]:
            phi[0] = 1.0
        elif t >= self.times[-1]:
            phi[-1] = 1.0
        else:
            k = int(np.searchsorted(self.times, t, side="right")) - 1
            span = self.times[k + 1] - self.times[k]
            a = (t - self.times[k]) / span if span > 0 else 1.0
            phi[k], phi[k + 1] = 1.0 - a, a
        return phi

    def light(self, t: float) -> Light:
        light = Light.of(*self.at(t))
        return light if self.weight is None else light._replace(weight=self.weight)

    def masked(self, weight) -> "Schedule":
        """This schedule with the mask ``weight`` (F,) (None: none)."""
        import dataclasses

        w = None if weight is None else np.asarray(weight, dtype=float)
        return dataclasses.replace(self, weight=w)

    def _segment(self, t: float, ahead: bool) -> int | None:
        """Index ``k`` of the segment ``[times[k], times[k+1]]`` holding ``t`` (the one
        starting at ``t`` when ``t`` is a keyframe and ``ahead``), or None outside."""
        n = len(self.times)
        if n < 2:
            return None
        side = "right" if ahead else "left"
        k = int(np.searchsorted(self.times, t, side=side)) - 1
        if k < 0 or k >= n - 1:
            k = min(max(k, 0), n - 2)
            if not self.times[k] <= t <= self.times[k + 1]:
                return None
        return k

    def rates(self, t: float, ahead: bool = True) -> tuple[float, float, float]:
        """``(dI/dt, dpsi/dt, dtheta/dt)`` on the segment ahead of ``t`` (behind it
        when ``ahead`` is False); zero outside the schedule."""
        k = self._segment(t, ahead)
        if k is None:
            return 0.0, 0.0, 0.0
        dt = self.times[k + 1] - self.times[k]
        return (float((self.intensity[k + 1] - self.intensity[k]) / dt),
                float((self.psi[k + 1] - self.psi[k]) / dt),
                float((self.theta[k + 1] - self.theta[k]) / dt))

    def vector_rate(self, t: float, ahead: bool = True) -> np.ndarray:
        """``d(I m)/dt`` (3,) at ``t`` on the segment ahead (or behind)."""
        I, psi, theta = self.at(t)
        dI, dpsi, dtheta = self.rates(t, ahead)
        m = light_direction(psi, theta)
        m_psi, m_theta = direction_derivatives(psi, theta)
        return dI * m + I * (dpsi * m_psi + dtheta * m_theta)
