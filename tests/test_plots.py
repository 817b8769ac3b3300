"""Figures leave the caller's matplotlib as they found it: no backend switch, no pyplot."""

import os
import subprocess
import sys
import textwrap

# Run in a fresh interpreter whose backend is "pdf" (headless, not Agg): importing genfuzzy and
# drawing a figure, a sweep figure and an animation must keep it, and must not import pyplot.
SCRIPT = textwrap.dedent("""
    import sys
    import tempfile
    from pathlib import Path

    import numpy as np

    import genfuzzy
    from genfuzzy import plots
    from genfuzzy.animation import animate_run

    assert "matplotlib.pyplot" not in sys.modules, "import genfuzzy imported pyplot"
    out = Path(tempfile.mkdtemp())
    plots.plot_cost_history({"best cost": [3.0, 2.0, 1.0]}, out / "cost.png")
    agg = {
        "seeds": [0, 1],
        "combinations": [
            {
                "combination": "base",
                "per_task": [{"rmse_final": 0.01}, {"rmse_final": 0.02}],
                "metrics": {"rmse_final": {"missing": 0}},
            }
        ],
    }
    plots.plot_sweep(agg, out / "sweep.png")
    csv = out / "run.csv"
    t = np.arange(5) * 0.05
    rows = ["time,reference_output,angle,voltage"] + [f"{x},{np.sin(x)},{np.cos(x)},1.0" for x in t]
    csv.write_text("\\n".join(rows) + "\\n")
    animate_run(csv, out / "run.gif", max_frames=4)
    for name in ("cost.png", "sweep.png", "run.gif"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "cost.png").read_bytes()[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    assert "matplotlib.pyplot" not in sys.modules, "a figure imported pyplot"
    import matplotlib

    print(matplotlib.get_backend())
""")


def test_import_and_figures_keep_the_callers_backend():
    env = {**os.environ, "MPLBACKEND": "pdf"}
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().lower() == "pdf"
