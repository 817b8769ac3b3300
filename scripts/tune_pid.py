"""Grid search of the PID baseline at 2 kg: the tuning method behind the default pid gains.

    python scripts/tune_pid.py

Minimizes the tracking RMSE (plant output against the reference model, after the first 20 s) of a
60 s nominal run over Kp in {5..80} V/rad, Ki in {0..20} V/(rad s), Kd in {0..10} V s/rad; runs
that diverge are dropped. Prints the eight best.
"""

import itertools

import numpy as np

from genfuzzy.loop import run_online
from genfuzzy.scenarios import scenario_from_mapping


def main() -> None:
    best = []
    for kp, ki, kd in itertools.product([5, 10, 20, 40, 80], [0, 2, 5, 10, 20], [0, 1, 2, 5, 10]):
        pid = {"kp": float(kp), "ki": float(ki), "kd": float(kd)}
        sc = scenario_from_mapping(
            {"duration": 60.0, "controller": "pid", "pid": pid, "angle_bound": 100.0}, "p"
        )
        r = run_online(sc.loop, 0)
        if r.status != "complete":
            continue
        best.append((float(np.sqrt(np.mean((r.theta[400:] - r.yr[400:]) ** 2))), kp, ki, kd))
    best.sort()
    for rmse, kp, ki, kd in best[:8]:
        print(f"Kp {kp:5.1f}  Ki {ki:5.1f}  Kd {kd:5.1f}  RMSE {rmse:.4f} rad")


if __name__ == "__main__":
    main()
