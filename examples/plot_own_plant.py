"""
A plant of your own
===================

The online loop talks to a plant through a small protocol (:class:`genfuzzy.plant.Plant`):
``reset(rng) -> y0``, ``step(u) -> y`` one sample later, ``dt``, ``input_limits``,
``change(changes)`` for a scheduled change of parameters, and ``params``, ``output``,
``last_input``. Here a heated tank written in a few lines (a first-order lag with a
heater: ``tau dT/dt = K u - T``, exact over each held sample) is controlled by the
genetic-fuzzy inverse; its heater gain drops by a third at 20 s. A plant that names no
``runaway_rate`` has no catch (the arm's brake for a swing over the top), and one whose output is
no angle (no ``wraps``) is not wrapped. The run is short (a few
generations of warm start) so that the page builds quickly; ``docs/plants.md`` has the
three library plants over five seeds.
"""

import math

import matplotlib.pyplot as plt

from genfuzzy.identification import ExcitationConfig
from genfuzzy.loop import Disturbance, LoopConfig, run_online
from genfuzzy.reference import ReferenceConfig


class HeatedTank:
    """Temperature above ambient (K) of a tank heated by u in [0, 10] V."""

    def __init__(self, dt=0.05, gain=2.0, tau=1.5):
        self.dt, self.input_limits = dt, (0.0, 10.0)
        self.nominal = {"gain": gain, "tau": tau}
        self.reset(None)

    def reset(self, rng):
        self.params, self.output, self.last_input = dict(self.nominal), 10.0, 5.0
        return self.output

    def step(self, u):
        self.last_input = u = min(max(u, 0.0), 10.0)
        a = math.exp(-self.dt / self.params["tau"])
        self.output = a * self.output + (1 - a) * self.params["gain"] * u
        return self.output

    def change(self, changes):
        self.params = {**self.params, **changes}


config = LoopConfig(
    plant=HeatedTank(),
    duration=40.0,
    reference=ReferenceConfig(offset=10.0, amplitude=3.0, period=10.0, bandwidth=1.0),
    excitation=ExcitationConfig(center=5.0, level=5.0, duration=20.0),
    warm_generations=10,
    window=100,
    disturbances=(Disturbance(20.0, {"gain": 1.33}),),
)
result = run_online(config, 0)

fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 4.5))
ax1.plot(result.t, result.yr, "k--", lw=1, label="reference model")
ax1.plot(result.t, result.theta, lw=1.2, label="temperature")
ax1.axvline(20.0, color="0.6", lw=0.8)
ax1.set_ylabel("K above ambient")
ax1.legend(loc="lower right", fontsize=8)
ax2.plot(result.t, result.u, lw=1)
ax2.set_ylabel("heater (V)")
ax2.set_xlabel("time (s)")
ax1.set_title("Genetic-fuzzy inverse on a plant of a few lines (heater gain -1/3 at 20 s)")
fig.tight_layout()
