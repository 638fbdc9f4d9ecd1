"""The palm's parallel mechanism: a Sarrus linkage, as pure kinematics, and its link-length
optimisation.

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

Optimisation (``python -m rg_sim.linkage``; the paper used MATLAB's fmincon): minimise the
limb's horizontal footprint over the 40 mm stroke subject to: folded height at most
``FOLD_HEIGHT_MAX_M``; every link at least ``TRANSMISSION_MIN_RAD`` away from the two
singularities (knee straight: the input loses control; coupler horizontal: the platform
loses support) over the stroke; and a resolution bound ``dz/dt <= RESOLUTION_MAX_M_PER_RAD``.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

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


# ------------------------------------------------------------------ optimisation
def _unpack(x) -> Linkage:
    return Linkage(float(x[0]), float(x[1]), float(x[2]), float(x[3]))


def _reach_margin(lk: Linkage) -> float:
    """Positive when the stroke's top lies within reach with the transmission margin."""
    zmax = math.sqrt(max((lk.a_m + lk.b_m) ** 2 - lk.e_m ** 2, 0.0))
    return zmax * math.cos(TRANSMISSION_MIN_RAD) - (lk.z_low_m + STROKE_M) if zmax > 0 else -1.0


def _constraints(x) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return _constraints_raw(x)


def _constraints_raw(x) -> np.ndarray:
    lk = _unpack(x)
    w_low = lk.a_m * math.cos(lk.t_low_rad) - lk.e_m
    if abs(w_low) >= lk.b_m:
        return np.full(3 * SAMPLES + 3, -1.0)
    reach = _reach_margin(lk)
    if reach <= 0:
        return np.concatenate([[reach, FOLD_HEIGHT_MAX_M - lk.z_low_m, lk.z_low_m], np.full(3 * SAMPLES, -1.0)])
    knee_sin, coupler_sin = lk.transmission_margins()
    t = np.linspace(lk.t_low_rad, lk.t_high_rad, SAMPLES)
    jac = lk.jacobian(t)
    s = math.sin(TRANSMISSION_MIN_RAD)
    return np.concatenate([
        [reach, FOLD_HEIGHT_MAX_M - lk.z_low_m, lk.z_low_m],
        knee_sin - s,
        coupler_sin - s,
        (RESOLUTION_MAX_M_PER_RAD - jac) / RESOLUTION_MAX_M_PER_RAD,
    ])


def _objective(x) -> float:
    lk = _unpack(x)
    if _reach_margin(lk) <= 0 or abs(lk.a_m * math.cos(lk.t_low_rad) - lk.e_m) >= lk.b_m:
        return 1.0 + lk.a_m + lk.b_m
    return lk.footprint_m()


def feasible(lk: Linkage, tol: float = 1e-6) -> bool:
    return bool(np.all(_constraints([lk.a_m, lk.b_m, lk.e_m, lk.t_low_rad]) >= -tol))


def optimise(starts: int = 12, seed: int = 0) -> Linkage:
    """Minimise the footprint (scipy SLSQP from several seeded starts); returns the best feasible."""
    rng = np.random.default_rng(seed)
    lo = np.array([b[0] for b in BOUNDS])
    hi = np.array([b[1] for b in BOUNDS])
    best: tuple[float, Linkage] | None = None
    for k in range(starts):
        x0 = np.array(FEASIBLE_START) if k == 0 else lo + rng.random(4) * (hi - lo)
        lk = None
        for margin in CONSTRAINT_MARGINS:  # SLSQP may stop a hair outside: ask for a little more
            with np.errstate(invalid="ignore"):
                res = minimize(_objective, x0, method="SLSQP", bounds=BOUNDS,
                               constraints=[{"type": "ineq", "fun": lambda x, m=margin: _constraints(x) - m}],
                               options={"maxiter": 300, "ftol": 1e-10})
            if feasible(_unpack(res.x)):
                lk = _unpack(res.x)
                break
        if lk is not None:
            f = lk.footprint_m()
            if best is None or f < best[0] - 1e-12:
                best = (f, lk)
    if best is None:
        raise RuntimeError("no feasible linkage found")
    return best[1]


PALM_LINKAGE = Linkage(a_m=0.02267, b_m=0.02318, e_m=0.0, t_low_rad=0.0)
"""The link lengths used by the sim (the optimiser's result, rounded; ``python -m rg_sim.linkage``)."""


def describe(lk: Linkage) -> str:
    t = np.linspace(lk.t_low_rad, lk.t_high_rad, SAMPLES)
    jac = lk.jacobian(t)
    knee_sin, coupler_sin = lk.transmission_margins()
    return "\n".join([
        f"a (input link)   {1e3 * lk.a_m:8.3f} mm",
        f"b (coupler)      {1e3 * lk.b_m:8.3f} mm",
        f"e (hinge offset) {1e3 * lk.e_m:8.3f} mm",
        f"input angle      {math.degrees(lk.t_low_rad):7.2f} .. {math.degrees(lk.t_high_rad):7.2f} deg over the {1e3 * STROKE_M:.0f} mm stroke",
        f"folded height    {1e3 * lk.z_low_m:8.3f} mm",
        f"footprint        {1e3 * lk.footprint_m():8.3f} mm (one limb, horizontal)",
        f"dh/dt            {1e3 * jac.min():7.2f} .. {1e3 * jac.max():7.2f} mm/rad ({1e3 * jac.max() * TICK_RAD:.3f} mm per tick at most)",
        f"min transmission {math.degrees(math.asin(min(knee_sin.min(), 1.0))):7.2f} deg (knee), "
        f"{math.degrees(math.asin(min(coupler_sin.min(), 1.0))):7.2f} deg (coupler)",
        f"feasible         {feasible(lk)}",
    ])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rg_sim.linkage", description="Optimise the palm's Sarrus linkage")
    p.add_argument("--starts", type=int, default=12)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    lk = optimise(args.starts, args.seed)
    print("optimised:")
    print(describe(lk))
    print("\nused by the sim (PALM_LINKAGE):")
    print(describe(PALM_LINKAGE))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
