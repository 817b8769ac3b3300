"""
A small seed sweep: what online learning buys
=============================================

:mod:`genfuzzy.sweep` runs one scenario over many seeds and a grid of settings, on local
processes or a Dask cluster, writes each finished task as it goes (so a stopped sweep resumes),
and aggregates median, quartiles and worst per combination. The command line is
``genfuzzy sweep scenario.toml --seeds 0:100 --set identifier.generations_per_sample=0,1 --out DIR``.

Here a short scenario (the mass changes from 2 to 3 kg at 10 s) runs over four seeds with the
identifier frozen after its warm start (0 generations per sample) and learning online (1), in
this process.
"""

import tempfile

import matplotlib.pyplot as plt

from genfuzzy import sweep

base = {
    "duration": 20.0,  # s
    "reference": {"period": 5.0},
    "identifier": {"window": 60, "warm_generations": 5},
    "excitation": {"duration": 20.0},
    "detect": {"holdoff": 5.0},
    "disturbance": [{"time": 10.0, "mass": 3.0}],
}
grid = sweep.parse_grid(["identifier.generations_per_sample=0,1"])
tasks = sweep.expand_tasks(base, seeds=[0, 1, 2, 3], grid=grid, name="short")
with tempfile.TemporaryDirectory() as out:
    aggregate = sweep.run_sweep(tasks, out, workers=1)

labels, finals = [], []
for combination in aggregate["combinations"]:
    final = combination["metrics"]["rmse_final"]
    print(
        f"{combination['combination']}: final RMSE median {final['median']:.4f}, worst {final['worst']:.4f} rad"
    )
    generations = combination["settings"]["identifier.generations_per_sample"]
    labels.append("frozen" if generations == 0 else f"{generations} generation per sample")
    finals.append([task["rmse_final"] for task in combination["per_task"]])

fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
ax.boxplot(finals, tick_labels=labels)
for i, values in enumerate(finals, start=1):
    ax.plot([i] * len(values), values, "o", color="C1", ms=4)
ax.set(yscale="log", ylabel="final-period tracking RMSE (rad)", title="2 -> 3 kg, four seeds each")
plt.show()
