"""
A scenario file of your own
===========================

A scenario file (TOML) holds only what differs from the defaults; every key is checked before
anything runs, and a misspelled key or an out-of-range value is a ``ValueError`` that names it.
The command line runs the same file with ``genfuzzy run my-scenario.toml --out DIR``.

Here: a sine reference instead of the paper's square wave, and the viscous friction doubled at
t = 20 s; the change detector rests for 10 s after the start instead of 30. The run is kept short (see :ref:`sphx_glr_auto_examples_plot_load_change.py`).
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import genfuzzy

SCENARIO = """
duration = 40.0                # s

[reference]
shape = "sine"                 # amplitude * sin(2 pi t / period)
period = 10.0                  # s

[identifier]
window = 200                   # rows (10 s at dt = 0.05 s)
warm_generations = 30
generations_per_sample = 1

[detect]
holdoff = 10.0                 # s

[[disturbance]]
time = 20.0                    # s
friction = 1.0                 # N m s/rad, from 0.5
"""

with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "sine-friction.toml"
    path.write_text(SCENARIO)
    scenario = genfuzzy.load_scenario(path)  # named after the file: "sine-friction"
    result, summary = genfuzzy.run_scenario(scenario)  # no out_dir: nothing written

for key in ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s", "catch_samples"):
    print(f"{key:18s} {summary[key]}")

# %%
# The summary holds the tracking RMSE of every full reference period, the quantity the metrics
# (nominal, after the change, final, recovery) are read from.

starts, rmse = np.array(summary["period_rmse"]).T
fig, (ax_run, ax_periods) = plt.subplots(2, 1, figsize=(8, 5), layout="constrained")
ax_run.plot(result.t, result.yr, color="0.6", lw=2, label="reference model output")
ax_run.plot(result.t, result.theta, color="C0", lw=1, label="arm angle")
ax_run.axvline(20.0, color="k", ls=":", lw=1)
ax_run.set(xlabel="time (s)", ylabel="rad", title=f"{scenario.name}: friction doubled at 20 s")
ax_run.legend(loc="lower left", fontsize="small")
ax_periods.bar(starts, rmse, width=8.0, align="edge", color="C0")
ax_periods.set(xlabel="period start (s)", ylabel="tracking RMSE (rad)", yscale="log")
plt.show()
