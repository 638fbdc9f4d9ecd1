"""The palm linkage's link-length optimisation (research; the map itself is
:mod:`rg_common.linkage`): ``rg lab linkage``.

Minimise the limb's horizontal footprint over the 40 mm stroke (scipy SLSQP from several seeded
starts) subject to the constraints listed in :mod:`rg_common.linkage`.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.optimize import minimize

from rg_common.linkage import (
    BOUNDS,
    CONSTRAINT_MARGINS,
    FEASIBLE_START,
    FOLD_HEIGHT_MAX_M,
    PALM_LINKAGE,
    RESOLUTION_MAX_M_PER_RAD,
    SAMPLES,
    STROKE_M,
    TICK_RAD,
    TRANSMISSION_MIN_RAD,
    Linkage,
)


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
    p = argparse.ArgumentParser(prog="rg lab linkage", description="Optimise the palm's Sarrus linkage")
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
