"""The one JIT switch: GENFUZZY_DISABLE_JIT=1 turns every compiled kernel off, the plant's included.

A subprocess with the switch set computes the same numbers as this process (compiled): every
kernel user must take its Python path there (numba is never imported) and agree with the
compiled path to rounding (the GA bit for bit, its kernels doing the NumPy operators' arithmetic).
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import genfuzzy._jit as jit

#: Run in both processes: the numbers every kernel user computes, and which path it took.
COMPUTE = r"""
import json, sys
import numpy as np
import genfuzzy._jit as jit
import genfuzzy._jit.plant
from genfuzzy import consequents, fuzzy, genetic
from genfuzzy.plant import ArmParams, SingleLinkArm


def compute():
    rng = np.random.default_rng(5)
    P, R, n, N = 3, 7, 4, 60
    c = rng.uniform(0.0, 1.0, (P, R, n))
    w = rng.uniform(0.2, 0.9, (P, R, n))
    y = rng.normal(0.0, 2.0, (P, R))
    a = rng.normal(0.0, 1.0, (P, R, n))
    x = rng.uniform(-0.1, 1.1, (N, n))
    t = np.sin(3.0 * x[:, 0]) + x[:, 1]
    out = {}
    out["evaluate_population"] = fuzzy.evaluate_population(c, w, y, x)
    out["population_cost"] = fuzzy.population_cost(c, w, y, x, t)[0]
    out["evaluate_linear"] = fuzzy.evaluate_linear(c, w, y, a, x)
    out["fit_outputs"] = np.concatenate([v.ravel() for v in consequents.fit_outputs(c, w, y, x, t, 1e-3)])
    out["fit_linear"] = np.concatenate([v.ravel() for v in consequents.fit_linear(c, w, y, a, x, t, 1e-3)])
    # the kernels themselves (their Python twins with numba off), beside the dispatch
    out["cost_kernel"] = jit.fuzzy.cost_jit(c, w, y, x, t)[0]
    out["evaluate_linear_kernel"] = jit.fuzzy.evaluate_linear_jit(c, w, y, a, x)[0]
    none = np.empty((0, 0, 0))
    fitted = jit.consequents.fit_linear_jit(c, w, x, t, np.ones(N), y, a, 1e-3, 1.0, np.empty(0), none, none)
    out["fit_linear_kernel"] = np.concatenate([v.ravel() for v in fitted])
    config = genetic.GAConfig(population=8, elite=2)
    genes = rng.uniform(-0.8, 0.8, (8, 5))
    state = genetic.init_state(genes, np.sum(genes**2, axis=1), config, sigma=0.1, lower=-0.9, upper=0.9)
    ga_rng = np.random.default_rng(2)
    children = []
    for _ in range(3):
        kids = genetic.ask(state, config, ga_rng)
        state = genetic.tell(state, kids, np.sum(kids**2, axis=1), config)
        children.append(kids.ravel())
    out["genetic"] = np.concatenate(children + [state.genes.ravel(), state.cost])
    arm = SingleLinkArm(ArmParams(mass=2.0), 0.05)
    out["plant"] = np.array([arm.step(v) for v in 20.0 * np.sin(np.arange(40) / 3.0)])
    kernels = {
        "fuzzy": jit.fuzzy.cost_jit,
        "consequents": jit.consequents.fit_linear_jit,
        "genetic": jit.genetic.breed,
        "plant": jit.plant.rk4_scalar,
    }
    return {
        "numbers": {k: np.asarray(v, dtype=float).tolist() for k, v in out.items()},
        "switch": {
            "_jit": jit.HAVE_NUMBA,
            "fuzzy": fuzzy._kernels.HAVE_NUMBA,
            "consequents": consequents.HAVE_NUMBA,
            "genetic": genetic.HAVE_NUMBA,
        },
        "compiled": {k: hasattr(f, "py_func") for k, f in kernels.items()},
        "numba_imported": "numba" in sys.modules,
    }
"""


def _compiled_run() -> dict:
    scope: dict = {}
    exec(COMPUTE, scope)  # noqa: S102 - the fixed code above, run here as in the subprocess
    return scope["compute"]()


def _python_run() -> dict:
    env = dict(os.environ, GENFUZZY_DISABLE_JIT="1")
    code = COMPUTE + "\nprint(json.dumps(compute()))\n"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not jit.HAVE_NUMBA, reason="this process runs with the JIT off")
def test_disable_jit_reaches_every_kernel_user_with_the_same_numbers():
    compiled = _compiled_run()
    python = _python_run()
    assert all(compiled["switch"].values()) and all(compiled["compiled"].values())
    assert python["switch"] == dict.fromkeys(compiled["switch"], False)
    assert python["compiled"] == dict.fromkeys(compiled["compiled"], False)
    assert python["numba_imported"] is False  # no module imports numba behind the switch
    assert python["numbers"].keys() == compiled["numbers"].keys()
    for name, value in compiled["numbers"].items():
        np.testing.assert_allclose(python["numbers"][name], value, rtol=1e-10, atol=1e-12, err_msg=name)
    assert python["numbers"]["genetic"] == compiled["numbers"]["genetic"]  # bit for bit


def test_njit_without_numba_returns_the_function(monkeypatch):
    monkeypatch.setattr(jit, "HAVE_NUMBA", False)

    def f(v):
        return v + 1

    assert jit.njit(f) is f
    assert jit.njit(inline="always")(f) is f
    assert jit.njit(parallel=True)(f) is f
