"""
An online run with a load change
================================

The loop of the paper's Fig. 4, sample by sample: measure the arm, push the newest row into the
identifier's sliding window, run GA generations on it, copy the best rule base into the
controller, apply its voltage. Here the mass at the end of the link changes from 2 kg to 3 kg at
t = 30 s, and the controller re-learns while it tracks.

The run is short so that the example takes seconds: a 10 s reference period, a 200-row window
(10 s), a 30-generation warm start and one GA generation per sample (the default runs two). The
change detector rests for its first 30 s (the warm-start model meeting closed-loop data is no
change of the plant), so the load changes at 30 s. The paper's full-length runs (200 s, 20 s
periods) are ``genfuzzy paper``.
"""

import matplotlib.pyplot as plt
import numpy as np

import genfuzzy
from genfuzzy.loop import Disturbance
from genfuzzy.reference import ReferenceConfig

config = genfuzzy.LoopConfig(
    duration=50.0,  # s
    reference=ReferenceConfig(period=10.0),  # square wave +-1 rad through (2/(s+2))^3
    disturbances=(Disturbance(time=30.0, changes={"mass": 3.0}),),  # kg, from 2 kg
    window=200,  # rows in the identifier's window
    warm_generations=30,  # offline generations on excitation data before the loop
    generations_per_sample=1,
)
result = genfuzzy.run_online(config, rng=0)
print(f"{result.n} samples, {result.ms_per_sample:.1f} ms per sample, detections at {result.detections} s")

error = np.angle(np.exp(1j * (result.theta - result.yr)))  # tracking error as a pose (rad)
fig, (ax_angle, ax_error, ax_voltage) = plt.subplots(3, 1, figsize=(8, 6), sharex=True, layout="constrained")
ax_angle.plot(result.t, result.yr, color="0.6", lw=2, label="reference model output")
ax_angle.plot(result.t, result.theta, color="C0", lw=1, label="arm angle")
ax_angle.set(ylabel="rad", title="2 -> 3 kg at t = 30 s")
ax_angle.legend(loc="lower left", fontsize="small")
ax_error.plot(result.t, error, color="C3", lw=1)
ax_error.set(ylabel="error (rad)")
ax_voltage.plot(result.t, result.u, color="C2", lw=1)
ax_voltage.set(ylabel="voltage (V)", xlabel="time (s)")
for ax in (ax_angle, ax_error, ax_voltage):
    ax.axvline(30.0, color="k", ls=":", lw=1)
plt.show()
