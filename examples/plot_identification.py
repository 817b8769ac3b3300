"""
Identification: the paper's configuration and the default
==========================================================

The identifier learns the arm's *inverse* offline: from rows of measured angles to the voltage
that produced them (the series-parallel identifier of the paper's equation (10)). This example
excites the arm with a smooth random voltage, builds the rows, and trains two configurations on
the same data:

* the paper's: its regressor (four angle lags and two past voltages), 60 constant rules, a pure
  genetic algorithm with its printed settings (``IdentifierConfig.paper()``);
* genfuzzy's default: the angle and its first five backward differences, lead 3, ten
  first-order rules whose outputs are solved by least squares for every chromosome (hybrid).

Both are then validated on a second, fresh excitation. The generations are few (the paper runs
1800); the full study is ``python scripts/identification_study.py``.
"""

import time

import matplotlib.pyplot as plt
import numpy as np

import genfuzzy
from genfuzzy.identification import regressor_rows, regressor_targets, valid_indices
from genfuzzy.plant import simulate
from genfuzzy.reference import reference_model_output

DT = 0.05  # s
rng = np.random.default_rng(0)


def excitation(rng, duration=120.0):
    """Random levels in +-18 V held 1-3 s, smoothed by (3/(s+3))^3: the warm start's signal."""
    n = int(duration / DT)
    holds = rng.uniform(1.0, 3.0, size=int(duration))  # enough levels for the duration
    levels = rng.uniform(-18.0, 18.0, size=holds.size)
    raw = levels[np.searchsorted(np.cumsum(holds), np.arange(n) * DT, side="right")]
    return reference_model_output(raw, DT, 3.0, 3)[1:]  # V, shape (n,)


def rows(config, u):
    """Regressor rows X (N, n) and targets (N,) of one excitation, as the identifier builds them."""
    y = simulate(genfuzzy.ArmParams(), DT, u)[:-1, 0]  # angle y(k) before u(k) acts
    spec = config.regressor
    k = valid_indices(y.size, spec)
    return regressor_rows(y, u, k, spec, DT), regressor_targets(u, k, spec), k * DT


u_train, u_val = excitation(rng), excitation(rng)
configs = {
    "paper's configuration (200 generations)": (genfuzzy.IdentifierConfig.paper(), 200),
    "default (20 generations)": (genfuzzy.IdentifierConfig(), 20),
}
fig, axes = plt.subplots(len(configs), 1, figsize=(8, 5.5), sharex=True, layout="constrained")
for ax, (label, (config, generations)) in zip(axes, configs.items(), strict=True):
    X, target, _ = rows(config, u_train)
    Xv, target_v, tv = rows(config, u_val)
    started = time.perf_counter()
    result = genfuzzy.identify(X, target, config, rng, generations)
    nrmse = np.sqrt(np.mean((result.system(Xv) - target_v) ** 2)) / np.std(target_v)
    print(f"{label}: validation NRMSE {nrmse:.3f} ({time.perf_counter() - started:.1f} s)")
    ax.plot(tv, target_v, color="0.6", lw=2, label="voltage applied, u(k - lead)")
    ax.plot(tv, result.system(Xv), color="C0", lw=1, label="identified inverse")
    ax.set(title=f"{label}: validation NRMSE {nrmse:.3f}", ylabel="V", xlim=(0, 40))
axes[0].legend(loc="upper right", fontsize="small")
axes[-1].set_xlabel("time on the validation excitation (s)")
plt.show()
