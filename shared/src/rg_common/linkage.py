"""The palm's parallel mechanism: a Sarrus linkage, as pure kinematics (angle <-> slide), shared
by the sim and the hand_io.

The paper's palm is a one-DoF parallel linkage of six revolute joints, one driven by a
Dynamixel, that folds flat at its lowest position. A Sarrus linkage fits: two limbs, each a
planar chain of three parallel hinges (base - knee - platform), with the two limbs' hinge axes
perpendicular, so the platform can only translate along z. Each limb therefore obeys the
planar relations below; the driven joint is the base hinge of one limb.

In a limb's plane (u outward from the palm axis, z up) the base hinge is at (0, 0), the knee
at ``a (cos t, sin t)`` for input angle ``t``, and the platform hinge at ``(e, z)``: the
coupler of length ``b`` joins knee and platform hinge::

    (a cos t - e)^2 + (z - a sin t)^2 = b^2
    z(t)   = a sin t + s,    s = sqrt(b^2 - (a cos t - e)^2)        (platform above the knee)
    dz/dt  = a cos t + a sin t (a cos t - e) / s
    t(z)   = phi - acos(k / rho),  phi = atan2(z, e), rho = 2 a sqrt(e^2 + z^2),
             k = a^2 + e^2 + z^2 - b^2                              (knee outward branch)

The palm slide is ``h = z(t) - z(t_low) + H_MIN`` with ``H_MIN`` the slide's lower limit, so
``t_low`` (the folded position) maps to the lowest palm position.

The sim drives the palm slide directly (no closed kinematic chain in MuJoCo); the linkage is
applied in software: a slide command goes to the input angle, is rounded to the Dynamixel's
resolution, and comes back as the slide the real linkage would reach (:func:`quantise_slide`).

The link lengths come from an optimisation (``rg lab linkage``, in ``rg_lab.studies.linkage_opt``;
the paper used MATLAB's fmincon): minimise the
limb's horizontal footprint over the 40 mm stroke subject to: folded height at most
``FOLD_HEIGHT_MAX_M``; every link at least ``TRANSMISSION_MIN_RAD`` away from the two
singularities (knee straight: the input loses control; coupler horizontal: the platform
loses support) over the stroke; and a resolution bound ``dz/dt <= RESOLUTION_MAX_M_PER_RAD``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rg_common import hand

STROKE_M = hand.PALM_LIMIT_M[1] - hand.PALM_LIMIT_M[0]
H_MIN_M = hand.PALM_LIMIT_M[0]
DYNAMIXEL_TICKS_PER_REV = 4096
TICK_RAD = 2.0 * math.pi / DYNAMIXEL_TICKS_PER_REV
FOLD_HEIGHT_MAX_M = 0.010
"""'Folds flat': the platform hinge at most this far above the base hinge at the lowest position."""
TRANSMISSION_MIN_RAD = math.radians(12.0)
RESOLUTION_MAX_M_PER_RAD = 0.06
"""At most 0.09 mm of palm travel per Dynamixel tick."""
SAMPLES = 61
"""Input angles sampled along the stroke when checking the constraints."""
BOUNDS = ((0.008, 0.08), (0.008, 0.08), (-0.03, 0.03), (0.0, math.radians(60.0)))
"""a, b, e in metres; t_low in radians."""
CONSTRAINT_MARGINS = (1e-6, 1e-5, 1e-4)
FEASIBLE_START = (0.03, 0.031, 0.0, 0.0)
"""A feasible (not optimal) design the first start begins from; the others are seeded random."""


@dataclass(frozen=True)
class Linkage:
    a_m: float
    """Input (base) link length."""
    b_m: float
    """Coupler length."""
    e_m: float
    """Horizontal offset of the platform hinge from the base hinge (outward positive)."""
    t_low_rad: float
    """Input angle at the lowest (folded) position."""

    # ---------------------------------------------------------- limb kinematics
    def height(self, t):
        """Platform hinge height z(t) above the base hinge (m)."""
        t = np.asarray(t, dtype=float)
        w = self.a_m * np.cos(t) - self.e_m
        return self.a_m * np.sin(t) + np.sqrt(self.b_m ** 2 - w ** 2)

    def height_rate(self, t):
        """dz/dt (m/rad)."""
        t = np.asarray(t, dtype=float)
        w = self.a_m * np.cos(t) - self.e_m
        s = np.sqrt(self.b_m ** 2 - w ** 2)
        return self.a_m * np.cos(t) + self.a_m * np.sin(t) * w / s

    def angle_at_height(self, z):
        """Inverse of :meth:`height` on the knee-outward branch."""
        z = np.asarray(z, dtype=float)
        a, b, e = self.a_m, self.b_m, self.e_m
        rho = 2.0 * a * np.sqrt(e * e + z * z)
        k = a * a + e * e + z * z - b * b
        c = k / rho
        if np.any(np.abs(c) > 1.0 + 1e-12):
            raise ValueError("height out of the linkage's reach")
        return np.arctan2(z, e) - np.arccos(np.clip(c, -1.0, 1.0))

    def knee(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.stack([self.a_m * np.cos(t), self.a_m * np.sin(t)], axis=-1)

    # ---------------------------------------------------------- palm slide
    @property
    def z_low_m(self) -> float:
        return float(self.height(self.t_low_rad))

    @property
    def t_high_rad(self) -> float:
        return float(self.angle_at_height(self.z_low_m + STROKE_M))

    def slide(self, t):
        """Palm slide h (m, the D_base joint) at input angle t."""
        return self.height(t) - self.z_low_m + H_MIN_M

    def input_angle(self, h):
        """Input angle for palm slide h (inverse of :meth:`slide`)."""
        return self.angle_at_height(np.asarray(h, dtype=float) - H_MIN_M + self.z_low_m)

    def jacobian(self, t):
        """dh/dt (m/rad) at input angle t."""
        return self.height_rate(t)

    def footprint_m(self, samples: int = SAMPLES) -> float:
        """Horizontal extent of one limb over the stroke (base hinge, knee, platform hinge)."""
        t = np.linspace(self.t_low_rad, self.t_high_rad, samples)
        u = np.concatenate([self.a_m * np.cos(t), [self.e_m, 0.0]])
        return float(u.max() - min(u.min(), 0.0))

    def transmission_margins(self, samples: int = SAMPLES) -> tuple[np.ndarray, np.ndarray]:
        """(sin of the knee angle's distance from straight, sin of the coupler's elevation) over the stroke."""
        t = np.linspace(self.t_low_rad, self.t_high_rad, samples)
        k = self.knee(t)
        p = np.stack([np.full_like(t, self.e_m), self.height(t)], axis=-1)
        l1 = k / self.a_m
        l2 = (p - k) / self.b_m
        knee_sin = np.abs(l1[:, 0] * l2[:, 1] - l1[:, 1] * l2[:, 0])
        coupler_sin = l2[:, 1]
        return knee_sin, coupler_sin


def quantise_slide(linkage: Linkage, h: float) -> float:
    """The slide the real palm reaches for command h: through the input angle, rounded to a tick."""
    lo, hi = hand.PALM_LIMIT_M
    t = float(linkage.input_angle(min(max(h, lo), hi)))
    tq = round(t / TICK_RAD) * TICK_RAD
    return min(max(float(linkage.slide(tq)), lo), hi)


PALM_LINKAGE = Linkage(a_m=0.02267, b_m=0.02318, e_m=0.0, t_low_rad=0.0)
"""The link lengths used by the sim (the optimiser's result, rounded; ``rg lab linkage``)."""
