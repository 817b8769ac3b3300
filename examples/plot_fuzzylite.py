"""
Export to the FuzzyLite Language and run it in pyfuzzylite
==========================================================

:func:`genfuzzy.interop.to_fll` writes an identified rule base in the FuzzyLite Language:
triangles with the input scaling folded in (so the engine takes physical units), one output term
per rule (``Linear`` for first-order rules), product conjunction and the weighted-average
defuzzifier, which is genfuzzy's center average. :func:`genfuzzy.interop.from_fll` reads it
back. Here a quickly identified model is exported, loaded into pyfuzzylite, and both engines are
evaluated on the same rows.

Needs the ``fuzzylite`` extra: ``pip install "genfuzzy[fuzzylite]"``.
"""

import fuzzylite as fl
import matplotlib.pyplot as plt
import numpy as np

import genfuzzy
from genfuzzy.identification import regressor_rows, regressor_targets, valid_indices
from genfuzzy.interop import from_fll, to_fll
from genfuzzy.plant import simulate
from genfuzzy.reference import reference_model_output

DT = 0.05  # s
rng = np.random.default_rng(1)
levels = rng.uniform(-18.0, 18.0, size=40)
u = reference_model_output(np.repeat(levels, 40), DT, 3.0, 3)[1:]  # V, 2 s holds, smoothed
y = simulate(genfuzzy.ArmParams(), DT, u)[:-1, 0]
config = genfuzzy.IdentifierConfig()
spec = config.regressor
k = valid_indices(y.size, spec)
X, target = regressor_rows(y, u, k, spec, DT), regressor_targets(u, k, spec)
system = genfuzzy.identify(X, target, config, rng, 10).system

text = to_fll(system, name="arm_inverse")
print("\n".join(text.splitlines()[:14]), "\n...")

engine = fl.FllImporter().from_string(text)
engine.input_values = X  # (N, n) in physical units, like system(X)
engine.process()
u_fuzzylite = engine.output_values[:, 0]
u_genfuzzy = system(X)
print(f"largest difference: {np.max(np.abs(u_fuzzylite - u_genfuzzy)):.2e} V over {len(X)} rows")
print(f"read back: {np.max(np.abs(from_fll(text)(X) - u_genfuzzy)):.2e} V")

fig, ax = plt.subplots(figsize=(5, 5), layout="constrained")
ax.plot(u_genfuzzy, u_fuzzylite, ".", ms=3)
ax.axline((0, 0), slope=1, color="0.6", lw=1)
ax.set(xlabel="genfuzzy output (V)", ylabel="pyfuzzylite output (V)", title="The same rule base, two engines")
plt.show()
