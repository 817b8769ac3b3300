"""
Why the regressor reads the reference ahead: the arm answers late
=================================================================

Under a zero-order hold the sampled arm (relative degree 3) answers a voltage through two
sampling zeros: ``y(k+1) = ... + b1 u(k) + b2 u(k-1) + b3 u(k-2)``, with weights close to
(1, 4, 1) / 6 (zeros near -3.73 and -0.27). Their centre of mass is ``u(k-1)``: on average the
arm answers one sample late. An inverse whose rows pair ``y(k)`` with ``u(k-1)`` (the paper's
equation (10), lead 1) and has no past voltages to absorb this makes the arm lag the reference
by one sample; pairing it with ``u(k-2)`` (lead 2) centres the relation, and genfuzzy's default
goes one step further (six lags, lead 3: rows ``y(k..k-5) -> u(k-3)``, the controller reading
the reference three samples ahead, which it knows).

This example computes the weights from the exact discretization of the linearized arm for 1-4 kg
and, on the right, how the outer zero moves with the sample time.
"""

import matplotlib.pyplot as plt
import numpy as np
import scipy.signal

import genfuzzy
from genfuzzy.plant import discretize, linearize, sampling_zeros

DT = 0.05  # s
fig, (ax_weights, ax_zero) = plt.subplots(1, 2, figsize=(9, 3.8), layout="constrained")
for i, mass in enumerate((1.0, 2.0, 3.0, 4.0)):
    params = genfuzzy.ArmParams(mass=mass)
    numerator, _ = scipy.signal.ss2tf(*discretize(*linearize(params), DT), np.zeros((1, 1)))
    b = numerator[0][1:]  # weights of u(k), u(k-1), u(k-2) in y(k+1)
    weights = b / b.sum()
    print(
        f"{mass:g} kg: weights {np.round(weights, 4)}, zeros {np.round(sampling_zeros(params, DT).real, 4)}"
    )
    ax_weights.bar(np.arange(3) + 0.2 * (i - 1.5), weights, width=0.2, label=f"{mass:g} kg")
ax_weights.plot(np.arange(3), np.array([1, 4, 1]) / 6, "k_", ms=30, label="(1, 4, 1) / 6")
ax_weights.set(
    xticks=range(3),
    xticklabels=["u(k)", "u(k-1)", "u(k-2)"],
    ylabel="weight in y(k+1)",
    title=f"How the sampled arm answers (dt = {DT:g} s)",
)
ax_weights.legend(fontsize="small")

steps = np.geomspace(0.01, 0.3, 30)
outer = [sampling_zeros(genfuzzy.ArmParams(), dt)[0].real for dt in steps]
ax_zero.semilogx(steps, outer, "o-", ms=3)
ax_zero.axhline(-2 - np.sqrt(3), color="0.6", ls=":", label="-2 - sqrt(3), the limit as dt -> 0")
ax_zero.axhline(-1, color="C3", lw=1, label="unit circle")
ax_zero.set(xlabel="sample time dt (s)", ylabel="outer sampling zero", title="2 kg: outside the unit circle")
ax_zero.legend(fontsize="small")
plt.show()
