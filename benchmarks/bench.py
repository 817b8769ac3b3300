#!/usr/bin/env python3
"""genfuzzy benchmark: GA generation, online loop, paper run, JIT compile time and scaling.

One run, one thread, ratios measured side by side:

1. ms per GA generation on the peers' task (``../shared/peers/bench_peers.py``: R = 60, n = 6,
   W = 400, population 50, 10 kept, 40 children), genfuzzy beside the peers' plain NumPy, DEAP and
   PyGAD, and the floor (the peers' flop count over this machine's single-core DGEMM rate);
2. online loop ms per sample (``run_online``) at 0, 1, 2, 4 and 8 GA generations per sample;
3. wall time of ``genfuzzy paper --quick`` (and of the full run with ``--full-paper``);
4. numba compile time of ``population_cost``: cold (empty cache), warm (cache loaded), steady;
5. scaling of one population evaluation with W, R and P, and of the online loop with the
   generations per sample, with fitted log-log exponents;
6. the online controllers side by side (the default, the default at one generation per sample,
   the paper's identifier): median, p99 and max ms per sample, and the split of the default's
   sample (:mod:`online_bench`);
7. the default's ms per sample against the window, the rules and the inputs, with exponents;
8. with ``--load-procs N``: a 200 s run with a load change beside N busy processes, the samples
   over dt.

Prints a table on stdout (progress on stderr), writes ``OUT/bench.json`` and ``OUT/scaling.png``.

    python benchmarks/bench.py --out bench-results            # full run (a few minutes)
    python benchmarks/bench.py --out bench-quick --quick        # seconds, for the smoke test
    python benchmarks/bench.py --out bench-online --only-online --load-procs 3   # sections 6-8
"""

import os

# One thread everywhere, before NumPy or numba is imported (as bench_peers.py does).
for _v in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "BLIS_NUM_THREADS",
    "NUMBA_NUM_THREADS",
):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import datetime  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import shlex  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

try:
    from threadpoolctl import threadpool_info, threadpool_limits
except ImportError:  # pragma: no cover - the bench extra installs it
    threadpool_info = threadpool_limits = None

_POOLS = threadpool_limits(limits=1) if threadpool_limits else None  # held for the whole process

from genfuzzy import fuzzy, genetic  # noqa: E402
from genfuzzy.loop import run_online  # noqa: E402
from genfuzzy.scenarios import scenario_from_mapping  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import online_bench  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent  # the repository root
#: The shared peers' benchmark, ../shared/peers beside the repository root; $GENFUZZY_PEERS overrides.
DEFAULT_PEERS = Path(os.environ.get("GENFUZZY_PEERS", ROOT.parent / "shared" / "peers" / "bench_peers.py"))
W_MIN = 1e-3  # widths clipped as the peers do: effective width max(w, 1e-3)
REL_TOL = 1e-12  # genfuzzy's cost against the peers' mse_population
ONLINE_GENERATIONS = (0, 1, 2, 4, 8)  # per sample; 0 = identifier frozen (loop overhead)
SCALING = {
    "W": (100, 200, 400, 800, 1600, 3200),
    "R": (10, 20, 60, 120, 240),
    "P": (20, 50, 100, 200, 400),
}
TARGETS = {"median_ms_at_most": 1.0, "speedup_vs_fastest_peer_at_least": 40.0, "floor_ratio_at_most": 2.0}


def log(*parts) -> None:
    print(*parts, file=sys.stderr, flush=True)


def _shown(path: Path) -> str:
    """``path`` relative to the repository root when it lies beside it (no machine path in the JSON)."""
    try:
        return os.path.relpath(path.resolve(), ROOT)
    except ValueError:  # another drive
        return path.name


def load_peers(path: Path):
    """bench_peers.py as a module (its import pins thread pools to 1, as here)."""
    if not path.is_file():
        raise SystemExit(f"--peers: no such file {str(path)!r}")
    spec = importlib.util.spec_from_file_location("bench_peers", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_peers"] = module
    spec.loader.exec_module(module)
    return module


@contextlib.contextmanager
def peers_settings(bp, **values):
    """Temporarily change bench_peers' module settings (W, R, POP) read by make_data/make_population."""
    old = {k: getattr(bp, k) for k in values}
    for k, v in values.items():
        setattr(bp, k, v)
    try:
        yield
    finally:
        for k, v in old.items():
            setattr(bp, k, v)


def summarize(seconds) -> dict:
    ms = [s * 1e3 for s in seconds]
    return {"median_ms": statistics.median(ms), "min_ms": min(ms), "max_ms": max(ms), "n": len(ms)}


def time_call(fn, budget_s: float, min_reps: int = 3, max_reps: int = 1000) -> dict:
    """Median wall time of ``fn()``: two warm-up calls, then as many as fit in ``budget_s``."""
    fn()
    t0 = time.perf_counter()
    fn()
    estimate = max(time.perf_counter() - t0, 1e-7)
    reps = int(min(max_reps, max(min_reps, budget_s / estimate)))
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return summarize(ts)


def rel_diff(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def slope(x, y) -> float:
    """Exponent k of y ~ x**k: least-squares line through the log values."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def genfuzzy_cost(genes, Xn, t, n_rules, n_inputs):
    """genfuzzy's cost of gene rows in the peers' layout, widths clipped at W_MIN like the peers."""
    c, w, y = fuzzy.decode(genes, n_rules, n_inputs)
    np.maximum(w, W_MIN, out=w)
    return fuzzy.population_cost(c, w, y, Xn, t)


# ----------------------------------------------------------------------------------------------
# 1. ms per GA generation on the peers' task
# ----------------------------------------------------------------------------------------------


def peers_ga_config(bp) -> genetic.GAConfig:
    """genfuzzy's GA with the peers' operators: roulette on 1/(1+MSE), alpha per gene, 0.3/sqrt(G)."""
    cfg = genetic.GAConfig(
        population=bp.POP,
        elite=bp.ELITE,
        selection="roulette",
        weighting="inverse",
        alpha_low=bp.ALPHA_LO,
        alpha_high=bp.ALPHA_HI,
        alpha_per="gene",
        mutation_rate=0.3,
        mutation_per="gene_sqrt",
        mutation_scale=1.0,
        mutation_distribution="gaussian",
    )
    if not math.isclose(bp.PM, cfg.mutation_rate / math.sqrt(bp.NG), rel_tol=1e-15):
        raise SystemExit(f"peers' mutation probability {bp.PM} is not 0.3 / sqrt({bp.NG})")
    return cfg


def genfuzzy_generations(bp, Xn, t, G0, warmup: int, gens: int, repeats: int):
    """Time ``repeats`` runs of warmup + gens generations from G0 (same seed: the same work each time).

    Returns the timings of every timed generation (total and its ask / cost / tell parts), the final
    state and the last children batch with its cost, for the check against the peers.
    """
    cfg = peers_ga_config(bp)
    R, n = bp.R, bp.N_IN
    cost0, _ = genfuzzy_cost(G0, Xn, t, R, n)
    parts = {"total": [], "ask": [], "cost": [], "tell": []}
    unfired_total = 0
    for _ in range(repeats):
        state = genetic.init_state(G0, cost0, cfg, sigma=bp.SIGMA)
        rng = np.random.default_rng(bp.GA_SEED)
        for g in range(warmup + gens):
            t0 = time.perf_counter()
            children = genetic.ask(state, cfg, rng)
            t1 = time.perf_counter()
            cost, unfired = genfuzzy_cost(children, Xn, t, R, n)
            t2 = time.perf_counter()
            state = genetic.tell(state, children, cost, cfg)
            t3 = time.perf_counter()
            if g >= warmup:
                parts["total"].append(t3 - t0)
                parts["ask"].append(t1 - t0)
                parts["cost"].append(t2 - t1)
                parts["tell"].append(t3 - t2)
                unfired_total += int(unfired.sum())
    return parts, state, children, cost, unfired_total


def bench_generation(bp, args) -> dict:
    Xn, t, _, _ = bp.make_data()
    G0 = bp.make_population(Xn, t)
    log(f"[1] data X {Xn.shape}, population {G0.shape}")

    # Same cost for the same genes: the initial population, then the children of the last generation.
    cost0, unfired0 = genfuzzy_cost(G0, Xn, t, bp.R, bp.N_IN)
    ref0 = bp.mse_population(G0, Xn, t)
    parts, state, kids, kids_cost, unfired_run = genfuzzy_generations(
        bp, Xn, t, G0, args.warmup, args.gens, args.repeats
    )
    kids_ref = bp.mse_population(kids, Xn, t)
    # genfuzzy's output where no rule fires is the nearest rule's, the peers' is 0: compare where all fire.
    _, unfired_kids = genfuzzy_cost(kids, Xn, t, bp.R, bp.N_IN)
    ok0, okk = unfired0 == 0, unfired_kids == 0
    check = {
        "initial_population_max_rel_diff": rel_diff(cost0[ok0], ref0[ok0]),
        "last_children_max_rel_diff": rel_diff(kids_cost[okk], kids_ref[okk]),
        "chromosomes_compared": int(ok0.sum() + okk.sum()),
        "chromosomes_with_unfired_samples": int((~ok0).sum() + (~okk).sum()),
        "unfired_samples_during_timed_generations": unfired_run,
        "tolerance": REL_TOL,
    }
    worst = max(check["initial_population_max_rel_diff"], check["last_children_max_rel_diff"])
    assert worst <= REL_TOL, f"genfuzzy's cost differs from the peers' mse_population by {worst:.3g} (rel)"
    check["pass"] = True

    out = {"check_vs_peers_mse_population": check, "ms_per_generation": {}, "detail": {}, "skipped": {}}
    gf = summarize(parts["total"])
    out["ms_per_generation"]["genfuzzy"] = gf["median_ms"]
    out["detail"]["genfuzzy"] = gf | {
        "repeats": args.repeats,
        "best_mse_end": state.best_cost,
        "breakdown_median_ms": {k: summarize(v)["median_ms"] for k, v in parts.items() if k != "total"},
    }
    log(f"[1] genfuzzy {gf['median_ms']:.3f} ms/generation")

    if args.skip_peers:
        out["skipped"]["numpy"] = out["skipped"]["deap"] = out["skipped"]["pygad"] = "--skip-peers"
    else:
        peers = [("numpy", bp.NumpyGA, "numpy"), ("deap", bp.DeapGA, "deap"), ("pygad", bp.PygadGA, "pygad")]
        for name, cls, module in peers:
            if importlib.util.find_spec(module) is None:
                out["skipped"][name] = f"{module} not installed"
                log(f"[1] {name}: skipped ({module} not installed)")
                continue
            log(f"[1] {name} ...")
            imp = cls(G0, Xn, t)
            if name == "pygad":  # PyGAD owns its loop: gaps between on_generation callbacks, as the peers
                gaps, _ = imp.run(args.peer_warmup + args.peer_gens + 1)
                ts = list(gaps[args.peer_warmup :])
                best = float(1.0 / imp.ga.last_generation_fitness.max() - 1.0)
            else:
                ts, _ = bp.time_generations(imp, args.peer_warmup, args.peer_gens)
                best = imp.best()
            s = summarize(ts)
            out["ms_per_generation"][name] = s["median_ms"]
            out["detail"][name] = s | {"best_mse_end": best}
            log(f"[1] {name} {s['median_ms']:.2f} ms/generation")

    log("[1] single-core DGEMM rate ...")
    gf_best, gf_median, gf_n = bp.measure_gflops(**({"n": 1024, "reps": 3} if args.quick else {}))
    floor_ms = bp.FLOPS_PER_GENERATION / (gf_best * 1e9) * 1e3
    out["floor"] = {
        "floor_ms": floor_ms,
        "gflops_single_core": gf_best,
        "gflops_median": gf_median,
        "matmul_n": gf_n,
        "flops_per_generation": bp.FLOPS_PER_GENERATION,
    }
    gmed = out["ms_per_generation"]["genfuzzy"]
    peer_ms = {k: v for k, v in out["ms_per_generation"].items() if k != "genfuzzy"}
    cost_ms = out["detail"]["genfuzzy"]["breakdown_median_ms"]["cost"]
    ratios = {"genfuzzy_over_floor": gmed / floor_ms, "population_cost_only_over_floor": cost_ms / floor_ms}
    if peer_ms:
        fastest = min(peer_ms, key=peer_ms.get)
        ratios |= {"fastest_peer": fastest, "fastest_peer_over_genfuzzy": peer_ms[fastest] / gmed}
        ratios |= {f"{k}_over_genfuzzy": v / gmed for k, v in peer_ms.items()}
    out["ratios"] = ratios
    out["targets"] = {
        "median_ms_at_most_1": bool(gmed <= TARGETS["median_ms_at_most"]),
        "speedup_vs_fastest_peer_at_least_40": (
            bool(ratios["fastest_peer_over_genfuzzy"] >= TARGETS["speedup_vs_fastest_peer_at_least"])
            if peer_ms
            else None
        ),
        "within_2x_of_floor": bool(ratios["genfuzzy_over_floor"] <= TARGETS["floor_ratio_at_most"]),
    }
    out["settings"] = {
        "R": bp.R,
        "n": bp.N_IN,
        "W": bp.W,
        "population": bp.POP,
        "elite": bp.ELITE,
        "children": bp.NCHILD,
        "genes": bp.NG,
        "warmup": args.warmup,
        "timed_generations": args.gens,
        "peer_warmup": args.peer_warmup,
        "peer_timed_generations": args.peer_gens,
        "genfuzzy_generation": "genetic.ask + fuzzy.population_cost(decode(children, 60, 6), widths "
        "clipped at 1e-3) + genetic.tell; GAConfig roulette/inverse, alpha per "
        "gene U(-0.25, 1.25), mutation gene_sqrt 0.3, Gaussian, sigma = peers' SIGMA",
    }
    return out


# ----------------------------------------------------------------------------------------------
# 2. online loop ms per sample
# ----------------------------------------------------------------------------------------------


def online_mapping(gens: int, quick: bool, identifier: dict | None = None) -> dict:
    """The nominal scenario: 40 s at dt = 0.05 s (quick: 0.5 s), window 400, ``gens`` per sample."""
    ident = {"warm_generations": 2 if quick else 20, "window": 400, "generations_per_sample": gens}
    ident |= identifier or {}
    if quick:
        return {
            "duration": 0.5,
            "reference": {"period": 0.5},
            "excitation": {"duration": 25.0},
            "identifier": ident,
        }
    return {"duration": 40.0, "identifier": ident}


# Identifier variants timed at 1 generation per sample beside the default. Each is a list of key
# sets tried in order (the identifier's options are still moving); the first that validates is run.
VARIANTS = {
    "paper_identifier": ({"preset": "paper"},),  # pure GA, the paper's regressor and GA preset
    "default_pure_ga": ({"mode": "ga"}, {"mode": "ga", "consequent": "constant"}),  # no least squares
}


def identifier_summary(loop) -> dict:
    ident = loop.identifier
    return {k: getattr(ident, k, None) for k in ("mode", "consequent", "n_rules", "n_inputs")} | {
        "ga_preset_weighting": getattr(ident.ga, "weighting", None)
    }


def budget_stop(budget_s: float | None):
    """A ``run_online`` stop poll that ends the run ``budget_s`` after its first sample (None: never)."""
    first = []

    def stop() -> str:
        now = time.perf_counter()
        if not first:
            first.append(now)
        if budget_s is not None and now - first[0] > budget_s:
            return f"bench time budget of {budget_s:g} s"
        return ""

    return stop


def online_run(mapping: dict, name: str, budget_s: float | None = None) -> tuple[dict, float]:
    scenario = scenario_from_mapping(mapping, name=name)
    result = run_online(scenario.loop, scenario.seed, stop=budget_stop(budget_s))
    dt = scenario.loop.dt
    return {
        "samples_planned": scenario.loop.n_samples,
        "reason": result.reason,
        "generations_per_sample": scenario.loop.generations_per_sample,
        "ms_per_sample": result.ms_per_sample,
        "real_time_ratio": dt * 1e3 / result.ms_per_sample,
        "samples": result.n,
        "loop_seconds": result.loop_seconds,
        "total_seconds": result.seconds,
        "status": result.status,
        "identifier": identifier_summary(scenario.loop),
    }, dt


def bench_online(args) -> dict:
    runs = {}
    for g in ONLINE_GENERATIONS:
        runs[str(g)], dt = online_run(online_mapping(g, args.quick), f"bench-gps{g}", args.online_budget)
        log(
            f"[2] {g} generation(s)/sample: {runs[str(g)]['ms_per_sample']:.3f} ms/sample "
            f"({runs[str(g)]['status']})"
        )
    dt_ms = dt * 1e3
    gs = [g for g in ONLINE_GENERATIONS if g > 0]
    ms = [runs[str(g)]["ms_per_sample"] for g in gs]
    per_gen, intercept = (float(v) for v in np.polyfit(gs, ms, 1))
    fit = math.floor((dt_ms - intercept) / per_gen) if per_gen > 0 else None
    variants = {}
    for name, candidates in VARIANTS.items():
        variant = {"errors": []}
        for keys in candidates:
            try:
                run = online_run(online_mapping(1, args.quick, keys), f"bench-{name}", args.online_budget)
                variant |= run[0]
            except ValueError as exc:
                variant["errors"].append(f"{keys}: {exc}")
                continue
            variant["keys"] = keys
            log(f"[2] {name} {keys}, 1 generation/sample: {variant['ms_per_sample']:.3f} ms/sample")
            break
        variants[name] = variant
    return {
        "scenario": online_mapping(1, args.quick),
        "generations_per_sample_series": list(ONLINE_GENERATIONS),
        "budget_s": args.online_budget,
        "dt_s": dt,
        "runs": runs,
        "linear_fit_ms": {"per_generation": per_gen, "intercept": intercept, "over": gs},
        "smallest_online_dt_s": runs["1"]["ms_per_sample"] / 1e3,
        "generations_per_sample_fitting_dt": fit,
        "generations_per_sample_fitting_dt_note": "floor((dt - intercept) / per_generation) of the linear "
        "fit ms_per_sample = intercept + per_generation * g; "
        "negative: not even one fits",
        "variants_1_generation": variants,
    }


# ----------------------------------------------------------------------------------------------
# 3. genfuzzy paper
# ----------------------------------------------------------------------------------------------


def genfuzzy_command() -> list:
    script = Path(sys.executable).parent / "genfuzzy"
    if script.is_file():
        return [str(script)]
    found = shutil.which("genfuzzy")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from genfuzzy.cli import main; sys.exit(main())"]


def bench_paper(quick_flag: bool, workers: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="genfuzzy-bench-paper-") as tmp:
        cmd = genfuzzy_command() + ["paper", "--out", str(Path(tmp) / "paper"), "--workers", str(workers)]
        if quick_flag:
            cmd.append("--quick")
        log(f"[3] {' '.join(cmd[1:]).replace(tmp, 'TMP')} ...")
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        seconds = time.perf_counter() - t0
    res = {
        "command": "genfuzzy " + " ".join(cmd[1:]).replace(tmp, "TMP"),
        "seconds": seconds,
        "returncode": proc.returncode,
        "workers": workers,
    }
    if proc.returncode != 0:
        res["stderr_tail"] = proc.stderr[-2000:]
        log(f"[3] FAILED (exit {proc.returncode}): {proc.stderr[-500:]}")
    log(f"[3] {seconds:.1f} s")
    return res


# ----------------------------------------------------------------------------------------------
# 4. JIT compile time, cold and warm cache
# ----------------------------------------------------------------------------------------------

_JIT_CHILD = r"""
import json, os, sys, time
t0 = time.perf_counter()
import numpy as np
from genfuzzy import fuzzy
import_s = time.perf_counter() - t0
rng = np.random.default_rng(0)
P, R, n, W = 40, 60, 6, 400
x = rng.random((W, n))
t = rng.normal(0.0, 5.0, W)
c = x[np.linspace(0, W - 1, R).astype(int)][None] + rng.normal(0, 0.02, (P, R, n))
w = rng.uniform(0.6, 1.4, (P, R, n))
y = rng.normal(0.0, 5.0, (P, R))
t0 = time.perf_counter()
fuzzy.population_cost(c, w, y, x, t)
first_s = time.perf_counter() - t0
reps = int(sys.argv[1])
ts = []
for _ in range(reps):
    t0 = time.perf_counter()
    fuzzy.population_cost(c, w, y, x, t)
    ts.append(time.perf_counter() - t0)
ts.sort()
print(json.dumps({"import_s": import_s, "first_call_s": first_s, "steady_ms": 1e3 * ts[len(ts) // 2]}))
"""


def bench_jit(args) -> dict:
    reps = 5 if args.quick else 200
    with tempfile.TemporaryDirectory(prefix="genfuzzy-bench-numba-") as cache:
        env = os.environ.copy() | {"NUMBA_CACHE_DIR": cache}
        out = {}
        for label in ("cold", "warm"):
            t0 = time.perf_counter()
            proc = subprocess.run(
                [sys.executable, "-c", _JIT_CHILD, str(reps)],
                capture_output=True,
                text=True,
                env=env,
                check=False,
            )
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise RuntimeError(f"JIT child ({label}) failed:\n{proc.stderr}")
            out[label] = json.loads(proc.stdout.strip().splitlines()[-1]) | {"process_wall_s": wall}
            if label == "cold":
                out["cache_files_written"] = sum(1 for p in Path(cache).rglob("*") if p.is_file())
            log(f"[4] {label}: first call {out[label]['first_call_s']:.3f} s")
    out["steady_ms"] = out["warm"]["steady_ms"]
    out["note"] = (
        "first call of fuzzy.population_cost (P=40, R=60, n=6, W=400, uniform random inputs) "
        "in a fresh interpreter; cold: NUMBA_CACHE_DIR empty (compiles, writes the cache); "
        "warm: same dir (loads it); steady: median of later calls in the warm process"
    )
    return out


# ----------------------------------------------------------------------------------------------
# 5. scaling of one population evaluation
# ----------------------------------------------------------------------------------------------


def bench_scaling(bp, args, online: dict) -> dict:
    budget = 0.01 if args.quick else 0.5
    base = {"W": bp.W, "R": bp.R, "P": bp.NCHILD}
    series = {}
    datasets = {}

    def data(W):
        if W not in datasets:
            with peers_settings(bp, W=W):
                Xn, t, _, _ = bp.make_data()
            datasets[W] = (Xn, t)
        return datasets[W]

    for axis, values in SCALING.items():
        points = []
        for v in values:
            cfg = base | {axis: v}
            Xn, t = data(cfg["W"])
            with peers_settings(bp, W=cfg["W"], R=cfg["R"], POP=cfg["P"]):
                genes = bp.make_population(Xn, t)
            c, w, y = fuzzy.decode(genes, cfg["R"], bp.N_IN)
            np.maximum(w, W_MIN, out=w)
            s = time_call(lambda c=c, w=w, y=y, Xn=Xn, t=t: fuzzy.population_cost(c, w, y, Xn, t), budget)
            points.append({axis: v, "ms": s["median_ms"], "min_ms": s["min_ms"], "reps": s["n"]})
            log(f"[5] {axis} = {v}: {s['median_ms']:.3f} ms")
        series[axis] = {
            "points": points,
            "exponent": slope([p[axis] for p in points], [p["ms"] for p in points]),
            # the minimum is robust to preemption on a shared machine; medians are the headline
            "exponent_of_min": slope([p[axis] for p in points], [p["min_ms"] for p in points]),
            "fixed": {k: base[k] for k in base if k != axis},
        }
    gs = [g for g in ONLINE_GENERATIONS if g > 0]
    pts = [{"generations_per_sample": g, "ms": online["runs"][str(g)]["ms_per_sample"]} for g in gs]
    series["generations_per_sample"] = {
        "points": pts,
        "exponent": slope(gs, [p["ms"] for p in pts]),
        "fixed": {"W": 400, "what": "online ms per sample (item 2)"},
    }
    return {
        "series": series,
        "quantity": "median ms of one fuzzy.population_cost call on P chromosomes; online: ms per sample",
        "data": "bench_peers.make_data with its window length W set to each value (the same plant, "
        "excitation and [0, 1] min/max normalization, just longer), and make_population with "
        "its R and POP set (centers at evenly spaced window samples + N(0, 0.02), widths "
        "U(0.6, 1.4), outputs t + N(0, 1))",
        "fit": "np.polyfit(log x, log ms, 1)[0] over every point of the series (exponent: medians; "
        "exponent_of_min: minima, less sensitive to other load)",
    }


# ----------------------------------------------------------------------------------------------


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as fh:
        for line in fh:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    from importlib.metadata import PackageNotFoundError, version

    def ver(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    pools = []
    if threadpool_info:
        pools = [
            {"api": p["user_api"], "lib": p["internal_api"], "num_threads": p["num_threads"]}
            for p in threadpool_info()
        ]

    def git(*cmd):
        try:
            proc = subprocess.run(["git", *cmd], capture_output=True, text=True, cwd=HERE.parent, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return proc.stdout.strip() if proc.returncode == 0 else None

    status = git("status", "--porcelain", "--", "src")
    return {
        "git_commit": git("rev-parse", "--short", "HEAD"),
        "src_modified_files": None if status is None else len(status.splitlines()),
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "python": platform.python_version(),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "load_average_1min": os.getloadavg()[0],
        "versions": {k: ver(k) for k in ("genfuzzy", "numpy", "numba", "deap", "pygad", "threadpoolctl")},
        "threads": {
            "env": {
                v: os.environ.get(v)
                for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
            },
            "threadpools": pools,
        },
    }


def fmt(v, digits=3):
    return "-" if v is None else (f"{v:.{digits}f}" if isinstance(v, float) else str(v))


def table(res: dict) -> str:
    lines = []
    gen = res["generation"]
    lines.append("1. one GA generation, peers' task (R=60, n=6, W=400, P=50, 40 children), median ms")
    for k, v in gen["ms_per_generation"].items():
        d = gen["detail"][k]
        lines.append(f"   {k:<10} {v:10.3f}   (min {d['min_ms']:.3f}, n {d['n']})")
    for k, why in gen["skipped"].items():
        lines.append(f"   {k:<10} {'skipped':>10}   ({why})")
    fl = gen["floor"]
    lines.append(
        f"   {'floor':<10} {fl['floor_ms']:10.3f}   ({fl['gflops_single_core']:.1f} GFLOP/s, one core)"
    )
    b = gen["detail"]["genfuzzy"]["breakdown_median_ms"]
    lines.append(
        f"   genfuzzy parts: ask {b['ask']:.3f}, population_cost {b['cost']:.3f}, tell {b['tell']:.3f}"
    )
    r = gen["ratios"]
    if "fastest_peer" in r:
        lines.append(
            f"   fastest peer ({r['fastest_peer']}) / genfuzzy = {r['fastest_peer_over_genfuzzy']:.1f}x"
            f"   (target >= {TARGETS['speedup_vs_fastest_peer_at_least']:.0f}x)"
        )
    lines.append(
        f"   genfuzzy / floor = {r['genfuzzy_over_floor']:.2f}   (target <= {TARGETS['floor_ratio_at_most']})"
    )
    lines.append(f"   population_cost alone / floor = {r['population_cost_only_over_floor']:.2f}")
    lines.append(f"   genfuzzy <= 1 ms: {gen['targets']['median_ms_at_most_1']}")
    ck = gen["check_vs_peers_mse_population"]
    lines.append(
        f"   cost vs peers' mse_population: max rel diff "
        f"{max(ck['initial_population_max_rel_diff'], ck['last_children_max_rel_diff']):.2e} "
        f"over {ck['chromosomes_compared']} chromosomes (tol {ck['tolerance']:g})"
    )
    on = res["online"]
    lines.append(f"2. online loop (W=400, dt={on['dt_s']} s), ms per sample")
    for g, run in on["runs"].items():
        lines.append(
            f"   {g} gen/sample {run['ms_per_sample']:10.3f}   real-time ratio dt/ms "
            f"{run['real_time_ratio']:7.1f}   ({run['samples']} of {run['samples_planned']} samples, "
            f"{run['status']})"
        )
    fit = on["linear_fit_ms"]
    ident = on["runs"]["1"]["identifier"]
    lines.append(
        f"   identifier: mode {ident['mode']}, consequent {ident['consequent']}, "
        f"R {ident['n_rules']}, n {ident['n_inputs']}"
    )
    for name, v in on["variants_1_generation"].items():
        if "ms_per_sample" in v:
            lines.append(
                f"   {name} {v['keys']} (mode {v['identifier']['mode']}, n {v['identifier']['n_inputs']}), "
                f"1 gen/sample: {v['ms_per_sample']:.3f} ms/sample, ratio {v['real_time_ratio']:.1f}"
            )
        else:
            lines.append(f"   {name}: not run ({'; '.join(v['errors'])[:200]})")
    lines.append(
        f"   fit: {fit['intercept']:.3f} ms + {fit['per_generation']:.3f} ms per generation; "
        f"smallest online dt {on['smallest_online_dt_s'] * 1e3:.2f} ms; "
        f"generations per sample in dt = {on['dt_s']} s: {fmt(on['generations_per_sample_fitting_dt'])}"
    )
    lines.append("3. genfuzzy paper wall time")
    for k, p in res["paper"].items():
        state = "" if p.get("returncode") == 0 else f"  FAILED (exit {p.get('returncode')})"
        lines.append(
            f"   {k:<10} {p['seconds']:10.1f} s   ({p['command']}){state}"
            if "seconds" in p
            else f"   {k:<10} skipped ({p['skipped']})"
        )
    j = res["jit"]
    if "skipped" in j:
        lines.append(f"4. JIT: skipped ({j['skipped']})")
    else:
        lines.append("4. JIT, first population_cost call in a fresh interpreter")
        lines.append(
            f"   cold cache {j['cold']['first_call_s']:.3f} s, warm cache {j['warm']['first_call_s']:.3f} s, "
            f"steady {j['steady_ms']:.3f} ms (import genfuzzy.fuzzy {j['warm']['import_s']:.3f} s)"
        )
    lines.append("5. scaling (median ms; exponent k of ms ~ x**k)")
    for axis, s in res["scaling"]["series"].items():
        key = next(k for k in s["points"][0] if k not in ("ms", "reps"))
        pts = ", ".join(f"{p[key]}: {p['ms']:.3g}" for p in s["points"])
        k_min = f" (of minima {s['exponent_of_min']:.2f})" if "exponent_of_min" in s else ""
        lines.append(f"   {axis:<22} k = {s['exponent']:5.2f}{k_min}   [{pts}]")
    lines += online_bench.online_table(res)
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="directory for bench.json and scaling.png")
    ap.add_argument(
        "--peers",
        type=Path,
        default=DEFAULT_PEERS,
        help="path of bench_peers.py (default: ../shared/peers/bench_peers.py beside the repository "
        "root, or $GENFUZZY_PEERS)",
    )
    ap.add_argument(
        "--quick", action="store_true", help="tiny repetition counts (seconds); numbers are noise"
    )
    ap.add_argument("--skip-peers", action="store_true", help="do not time NumPy, DEAP and PyGAD")
    ap.add_argument("--skip-paper", action="store_true", help="do not run genfuzzy paper")
    ap.add_argument("--skip-jit", action="store_true", help="do not measure compile time")
    ap.add_argument("--full-paper", action="store_true", help="also time the full genfuzzy paper (minutes)")
    ap.add_argument(
        "--paper-workers",
        type=int,
        default=1,
        help="--workers of genfuzzy paper (default 1: one core like the rest)",
    )
    ap.add_argument(
        "--online-budget",
        type=float,
        default=None,
        help="s of loop per online run before it is stopped (default 60, quick: none); ms per sample "
        "is then over the samples done",
    )
    ap.add_argument("--gens", type=int, default=None, help="timed genfuzzy generations per repeat (30)")
    ap.add_argument("--warmup", type=int, default=None, help="warm-up generations per repeat (3)")
    ap.add_argument("--repeats", type=int, default=None, help="genfuzzy runs from the same start (20)")
    ap.add_argument("--peer-gens", type=int, default=None, help="timed generations per peer (30)")
    ap.add_argument("--peer-warmup", type=int, default=None, help="peer warm-up generations (3)")
    ap.add_argument(
        "--skip-controller", action="store_true", help="do not time the online controllers (sections 6, 7)"
    )
    ap.add_argument(
        "--load-procs",
        type=int,
        default=0,
        help="busy processes beside the 200 s run under load (section 8; default 0: not run)",
    )
    ap.add_argument(
        "--load-command",
        default=None,
        help='a command run beside a second 200 s run (section 8), e.g. "python -m pytest -q"',
    )
    ap.add_argument(
        "--only-online", action="store_true", help="sections 6-8 only, written to OUT/online.json"
    )
    args = ap.parse_args(argv)
    defaults = {
        "gens": (5, 30),
        "warmup": (1, 3),
        "repeats": (1, 20),
        "peer_gens": (2, 30),
        "peer_warmup": (1, 3),
    }
    for key, (quick, full) in defaults.items():
        if getattr(args, key) is None:
            setattr(args, key, quick if args.quick else full)
        if getattr(args, key) < (0 if "warmup" in key else 1):
            ap.error(f"--{key.replace('_', '-')} must be >= {0 if 'warmup' in key else 1}")

    if args.online_budget is None and not args.quick:
        args.online_budget = 60.0
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    bp = load_peers(args.peers)
    started = time.perf_counter()
    res = {
        "command": "python benchmarks/bench.py " + shlex.join(sys.argv[1:] if argv is None else argv),
        "machine": machine(),
        "quick": args.quick,
        "peers_path": _shown(args.peers),
    }
    if args.only_online:
        return only_online(args, out_dir, res, started)
    res["generation"] = bench_generation(bp, args)
    res["online"] = bench_online(args)
    res["paper"] = {}
    if args.skip_paper:
        res["paper"]["quick"] = {"skipped": "--skip-paper"}
    else:
        res["paper"]["quick"] = bench_paper(True, args.paper_workers)
        if args.full_paper:
            res["paper"]["full"] = bench_paper(False, args.paper_workers)
    res["jit"] = {"skipped": "--skip-jit"} if args.skip_jit else bench_jit(args)
    res["scaling"] = bench_scaling(bp, args, res["online"])
    _online_sections(args, res, started, controller=not args.skip_controller)

    (out_dir / "bench.json").write_text(json.dumps(res, indent=2) + "\n")
    spec = importlib.util.spec_from_file_location("genfuzzy_bench_plot", HERE / "plot.py")
    plot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plot)
    plot.plot_scaling(res["scaling"], out_dir / "scaling.png")
    print(table(res))
    print(f"wrote {out_dir / 'bench.json'} and {out_dir / 'scaling.png'} ({res['seconds']:.0f} s)")
    return 0


def _online_sections(args, res: dict, started: float, controller: bool = True) -> None:
    """Sections 6 and 7 (with ``controller``) and 8 (beside --load-procs busy processes and beside
    --load-command, each if given), then the run's end: load average and seconds."""
    if controller:
        res["controller"] = online_bench.bench_controller(args.quick, log)
        res["growth"] = online_bench.bench_growth(args.quick, log)
    if args.load_procs > 0:
        res["load"] = online_bench.bench_load(args.quick, args.load_procs, log)
    if args.load_command:
        command = shlex.split(args.load_command)
        res["load_command"] = online_bench.bench_load(args.quick, 0, log, command=command)
    res["machine"]["load_average_1min_end"] = os.getloadavg()[0]
    res["seconds"] = time.perf_counter() - started


def only_online(args, out_dir: Path, res: dict, started: float) -> int:
    """Sections 6-8 alone, written to ``OUT/online.json``."""
    _online_sections(args, res, started)
    (out_dir / "online.json").write_text(json.dumps(res, indent=2) + "\n")
    print("\n".join(online_bench.online_table(res)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
