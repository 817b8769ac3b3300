"""A structured least-squares inverse beside the fuzzy inverse controller (not a floor).

    python scripts/inverse_floor.py --out docs/results/identification/inverse-floor.json

The exact-model inverse (the baseline of ``genfuzzy compare``) evaluates equation (1) on the true
parameters and on the reference model's exact derivatives between samples. An inverse learned from
samples sees only the sampled angle. This script fits an inverse of genfuzzy's row structure with
nothing to learn online: rows ``y(k), ..., y(k - L + 1)`` (in difference coordinates, angle
wrapped) -> ``u(k - lead)``, with features that contain the arm's inverse exactly in continuous
time (the differences, and ``sin``/``cos`` of the angle times the first two differences, as in
equation (1)), fitted by least squares to the exact-model inverse's own closed-loop data (200 s
of the default square-wave reference at the given mass, dt 0.05 s), then used as a feedforward
controller exactly as genfuzzy's inverse is (the reference read ``lead`` samples ahead). It
reports the voltage fit error and the tracking RMSE over the last period next to the exact-model
inverse's.

Under a zero-order hold the voltage is not a function of the sampled angles alone (each sample
of the angle answers a weighted mix of three voltages), so the fit error does not go to zero
however many lags are used. The script was written as a floor for genfuzzy's learned inverse of
the same rows; it is not one: genfuzzy's first-order fuzzy model, refitted online on its own
closed-loop data, ends below it (six lags, lead 3: 0.0006-0.0037 rad at 3 kg against this fit's
0.0052; README, honest notes). Its features are the limit, not the sampled rows.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from genfuzzy.identification import RegressorSpec, regressor_rows
from genfuzzy.plant import ArmParams, SingleLinkArm, inverse_coefficients
from genfuzzy.reference import ReferenceConfig, reference_derivatives, reference_trajectory

DT = 0.05
DURATION = 200.0


def _exact_voltage(params, d) -> float:
    """Equation (1) with the true parameters on the reference derivatives d = (th, d1, d2, d3)."""
    c3, c2, c1, c0 = inverse_coefficients(d[0], params)
    return float(c3 * d[3] + c2 * d[2] + c1 * d[1] + c0)


def features(rows: np.ndarray) -> np.ndarray:
    """Equation (1)'s terms in the row's coordinates: differences, gravity and the cos(theta)
    velocity term, plus the angle products with the first two differences and a constant."""
    th = rows[:, 0]
    d = rows[:, 1:]
    return np.column_stack(
        [
            d,
            np.cos(th) * rows[:, 1],
            np.sin(th),
            np.cos(th),
            np.ones_like(th),
            np.sin(th) * rows[:, 1],
            np.sin(th) * rows[:, 2],
            np.cos(th) * rows[:, 2],
        ]
    )


def closed_loop(params: ArmParams, n: int, control) -> tuple[np.ndarray, np.ndarray]:
    arm = SingleLinkArm(params, DT)
    y = np.zeros(n)
    u = np.zeros(n)
    for k in range(n):
        y[k] = arm.state[0]
        u[k] = control(k)
        arm.step(u[k])
    return y, u


def floor(mass: float, lags: int, lead: int) -> dict:
    params = ArmParams(mass=mass)
    ref = ReferenceConfig()
    n = int(round(DURATION / DT))
    _, yr = reference_trajectory(ref, DT, n + lead - 1)
    derivs = reference_derivatives(ref, DT, n)
    y_ex, u_ex = closed_loop(params, n, lambda k: _exact_voltage(params, derivs[k]))
    spec = RegressorSpec(
        y_lags=tuple(range(lags)), u_lags=(), coordinates="differences", wrap=True, lead=lead
    )
    k = np.arange(lags, n)
    X = regressor_rows(y_ex, u_ex, k, spec, DT)
    target = u_ex[k - lead]
    w, *_ = np.linalg.lstsq(features(X), target, rcond=None)
    fit = float(np.sqrt(np.mean((features(X) @ w - target) ** 2)))
    pad = lags + 2
    yr_h = np.concatenate([np.zeros(pad), yr])
    zeros = np.zeros_like(yr_h)

    def inverse(i: int) -> float:
        row = regressor_rows(yr_h, zeros, np.array([pad + i + lead]), spec, DT)
        return float((features(row) @ w)[0])

    y_fit, _ = closed_loop(params, n, inverse)
    last = int(round(ref.period / DT))
    rmse = float(np.sqrt(np.mean((y_fit - yr[:n])[-last:] ** 2)))
    exact = float(np.sqrt(np.mean((y_ex - yr[:n])[-last:] ** 2)))
    return {
        "mass": mass,
        "lags": lags,
        "lead": lead,
        "fit_rmse_V": fit,
        "target_std_V": float(np.std(target)),
        "tracking_rmse_last_period": rmse,
        "exact_inverse_rmse_last_period": exact,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--masses", default="1,3,4", help="comma list of plant masses (kg)")
    ap.add_argument("--out", type=Path, default=None, help="JSON file for the table")
    args = ap.parse_args(argv)
    masses = [float(m) for m in args.masses.split(",")]
    configs = [(4, 1), (4, 2), (4, 3), (6, 3), (8, 4)]  # (lags, lead); genfuzzy's default is (4, 2)
    rows = []
    print(
        "| mass (kg) | lags | lead | voltage fit RMSE (V) | tracking RMSE, last period (rad) | exact inverse (rad) |"
    )
    print("|---|---|---|---|---|---|")
    for mass in masses:
        for lags, lead in configs:
            r = floor(mass, lags, lead)
            rows.append(r)
            print(
                f"| {mass:g} | {lags} | {lead} | {r['fit_rmse_V']:.3f} | {r['tracking_rmse_last_period']:.4f} "
                f"| {r['exact_inverse_rmse_last_period']:.5f} |",
                flush=True,
            )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"dt": DT, "duration": DURATION, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
