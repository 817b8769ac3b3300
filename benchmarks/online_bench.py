"""The online controller's time per sample: side by side, its split, its growth and under load.

Imported by ``bench.py`` (sections 6-8), which pins every thread pool to one thread first:

6. ``controller``: the default controller, the previous defaults, the default at one generation
   per sample and the paper's identifier, one after another in one process on the nominal
   scenario, in three rounds (each round runs every controller once, so the machine's drift
   reaches them alike); each sample's wall time (medians over the rounds of the median and p99,
   the largest max, the samples over dt), and, from another run of the default with timers
   around its parts, where a sample's time goes;
7. ``growth``: the default's median ms per sample against the window length, the rules and the
   inputs (angle lags), one changed at a time, with log-log exponents;
8. ``load``: a 200 s run with a mass change at 60 s while ``--load-procs`` busy processes run
   beside it: the samples over dt.
"""

from __future__ import annotations

import multiprocessing as mp
import time

import numpy as np

from genfuzzy import consequents, identification, online
from genfuzzy.loop import LoopConfig, run_online
from genfuzzy.scenarios import scenario_from_mapping

#: The controllers of section 6: name -> identifier settings over the default.
CONTROLLERS = {
    "default": {},
    "previous_default": {"online_full_fits": 8},
    "without_sliding_sums": {},
    "every_child_fitted": {"online_full_fits": 40},
    "one_generation": {"generations_per_sample": 1},
    "paper_identifier": {"preset": "paper"},
}
#: The controllers run without the sliding sums (every fit passes over the window's rows): the
#: default without them, and the default before the children's screen.
UNSLID = ("without_sliding_sums", "every_child_fitted")
GROWTH = {"window": (100, 200, 400, 800, 1600), "rules": (5, 10, 20, 40), "inputs": (4, 5, 6, 7, 8)}
#: The parts of a sample timed in section 6 (functions the identifier calls, by module attribute).
PARTS = {
    "least_squares": (identification, "fit_linear_keep"),
    "survivors_from_sums": (identification, "_refit"),
    "sums_slide": (consequents.SlidingStats, "slide"),
    "screen": (identification, "fit_outputs_given_slopes"),
    "ga_ask": (identification, "ask"),
    "ga_tell": (identification, "tell"),
}
#: The parts whose chromosomes are counted (for the floor): the argument holding them.
COUNTED = {"least_squares": 0, "survivors_from_sums": 1, "screen": 0}


def _mapping(quick: bool, identifier: dict | None = None) -> dict:
    """The nominal scenario of sections 6-8: 40 s with 20 warm generations (quick: 1 s, 2)."""
    ident = {"warm_generations": 2 if quick else 20} | (identifier or {})
    if quick:
        return {
            "duration": 1.0,
            "reference": {"period": 1.0},
            "excitation": {"duration": 25.0},
            "identifier": ident,
        }
    return {"duration": 40.0, "identifier": ident}


def _run(mapping: dict, name: str, sliding: bool = True) -> dict:
    scenario = scenario_from_mapping(mapping, name=name)
    online.OnlineIdentifier.sliding = sliding
    try:
        result = run_online(scenario.loop, scenario.seed)
    finally:
        online.OnlineIdentifier.sliding = True
    ms = result.sample_times.summary()
    return {
        "samples": result.n,
        "status": result.status,
        "ms_per_sample": result.ms_per_sample,
        "median_ms": ms.get("sample_ms_median"),
        "p99_ms": ms.get("sample_ms_p99"),
        "max_ms": ms.get("sample_ms_max"),
        "samples_over_dt": ms.get("overrun_samples"),
        "dt_ms": scenario.loop.dt * 1e3,
    }


class _Timers:
    """Wall time spent inside module functions, by wrapping them where the identifier calls them."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.counts: dict[str, int] = {}  # chromosomes through a counted function
        self._undo = []
        self.inside = 0  # > 0 inside a wrapped "learn": only then do the other timers count

    def wrap(self, module, attr: str, name: str, gate: bool = False, count=None) -> None:
        """Time ``module.attr`` as ``name``; ``count(args)``: the chromosomes of a call."""
        fn = getattr(module, attr)

        def timed(*args, **kwargs):
            if not (gate or self.inside):
                return fn(*args, **kwargs)
            if count is not None:
                self.counts[name] = self.counts.get(name, 0) + count(args)
            t0 = time.perf_counter()
            self.inside += gate
            try:
                return fn(*args, **kwargs)
            finally:
                self.inside -= gate
                self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

        setattr(module, attr, timed)
        self._undo.append((module, attr, fn))

    def restore(self) -> None:
        for module, attr, fn in reversed(self._undo):
            setattr(module, attr, fn)


def _split(quick: bool) -> dict:
    """ms per sample of each part of the default's sample (timers around the functions)."""
    timers = _Timers()
    timers.wrap(online.OnlineIdentifier, "learn", "learning", gate=True)
    for name, (owner, attr) in PARTS.items():
        arg = COUNTED.get(name)
        timers.wrap(owner, attr, name, count=None if arg is None else (lambda args, i=arg: len(args[i])))
    try:
        scenario = scenario_from_mapping(_mapping(quick), name="bench-split")
        result = run_online(scenario.loop, scenario.seed)
    finally:
        timers.restore()
    n = max(result.n, 1)
    parts = {k: 1e3 * timers.seconds.get(k, 0.0) / n for k in PARTS}
    learning = 1e3 * timers.seconds.get("learning", 0.0) / n
    parts["rest_of_learning"] = learning - sum(parts.values())
    parts["rest_of_sample"] = result.ms_per_sample - learning
    return {
        "ms_per_sample": result.ms_per_sample,
        "parts_ms": parts,
        "chromosomes_per_sample": {k: timers.counts.get(k, 0) / n for k in COUNTED},
        "note": "mean ms per sample, inside the identifier's learn (the least squares passing over "
        "the window's rows, the survivors refitted from their sliding sums, the sums' slide, the "
        "children's screen, the GA's ask and tell, the rest of learning: decoding, the detector, "
        "the prior) and outside it (the "
        "plant, the sensor, histories, the controller's query, logging); the warm start is not "
        "in a sample; the timers add about a microsecond per call",
    }


#: Rounds of section 6: every controller once per round, in turn, so a drift of the machine's
#: speed (up to a third within minutes on a shared host) reaches them all alike.
ROUNDS = 3


def _rounds(runs: list) -> dict:
    """One controller's runs over the rounds: medians of their medians, p99s and means; the
    largest max; the samples over dt of all rounds."""

    def med(key: str) -> float:
        return float(np.median([r[key] for r in runs]))

    return {
        **runs[0],
        "samples": sum(r["samples"] for r in runs),
        "ms_per_sample": med("ms_per_sample"),
        "median_ms": med("median_ms"),
        "p99_ms": med("p99_ms"),
        "max_ms": max(r["max_ms"] for r in runs),
        "samples_over_dt": sum(r["samples_over_dt"] for r in runs),
        "round_medians_ms": [r["median_ms"] for r in runs],
    }


def bench_controller(quick: bool, log) -> dict:
    rounds: dict[str, list] = {name: [] for name in CONTROLLERS}
    for k in range(1 if quick else ROUNDS):
        for name, identifier in CONTROLLERS.items():
            run = _run(_mapping(quick, identifier=identifier), f"bench-{name}", name not in UNSLID)
            rounds[name].append(run)
            log(f"[6] round {k + 1} {name}: median {run['median_ms']:.3f} ms, p99 {run['p99_ms']:.3f} ms")
    runs = {name: _rounds(r) for name, r in rounds.items()}
    split = _split(quick)
    log(f"[6] split {split['parts_ms']}")
    default = LoopConfig()
    floor = bench_floor(
        split["chromosomes_per_sample"],
        default.identifier.n_rules,
        default.identifier.n_inputs,
        default.window,
    )
    log(f"[6] floor {floor['floor_ms']:.3f} ms, units {floor['units_us']}")
    d, o = runs["default"], runs["paper_identifier"]
    floor["floor_over_paper_identifier_median"] = floor["floor_ms"] / o["median_ms"]
    return {
        "scenario": _mapping(quick),
        "rounds": 1 if quick else ROUNDS,
        "controllers": CONTROLLERS,
        "without_sliding_sums": list(UNSLID),
        "runs": runs,
        "split": split,
        "floor": floor,
        "default_over_paper_identifier_median": d["median_ms"] / o["median_ms"],
        "targets": {
            "median_at_most_2ms": bool(d["median_ms"] <= 2.0),
            "p99_at_most_5ms": bool(d["p99_ms"] <= 5.0),
            "median_at_most_paper_identifier": bool(d["median_ms"] <= o["median_ms"]),
        },
    }


def _best_us(fn, number: int, repeat: int = 7) -> float:
    """The fastest of ``repeat`` means over ``number`` calls of ``fn``, in us."""
    fn()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return 1e6 * best


def bench_floor(per_sample: dict, rules: int, inputs: int, rows: int) -> dict:
    """What the default's sample would cost if it were only its three largest kernels, each at
    the rate of the library or kernel that does it here, with no bookkeeping at all: per fully
    fitted chromosome the BLAS product of its rule-pair firing products with the monomials and
    a LAPACK Cholesky factorization of its R (n + 1) unknowns; per survivor refitted from its
    sums the factorization; per screened child its firing alone (the screen's compiled kernel,
    float32). ``per_sample``: the chromosomes of each part per sample (from the split's run);
    ``rules``, ``inputs``, ``rows``: the default's rule base and window.

    A lower bound of this design on this machine: what a sample costs at the default's evaluation
    budget however the rest is written.
    """
    from scipy.linalg import lapack

    rng = np.random.default_rng(0)
    npairs, m = rules * (rules + 1) // 2, inputs + 1
    nq = -(-(m * (m + 1) // 2) // 8) * 8  # the fit's padded monomial columns
    pairs, monomials, out = rng.random((npairs, rows)), rng.random((rows, nq)), np.empty((npairs, nq))
    k = rules * m
    z = rng.standard_normal((rows, k))
    gram = z.T @ z + np.eye(k)
    p32, m32, o32 = (a.astype(np.float32) for a in (pairs, monomials, out))
    units = {
        "pair_product": _best_us(lambda: np.dot(pairs, monomials, out), 200),
        "cholesky": _best_us(lambda: lapack.dpotrf(gram), 200),
        "screen_firing": _screen_firing_us(rng, rules, inputs, rows),
    }
    single = _best_us(lambda: np.dot(p32, m32, o32), 200)

    def floor_ms(product_us: float) -> float:
        return 1e-3 * (
            per_sample["least_squares"] * (product_us + units["cholesky"])
            + per_sample["survivors_from_sums"] * units["cholesky"]
            + per_sample["screen"] * units["screen_firing"]
        )

    return {
        "floor_ms": floor_ms(units["pair_product"]),
        "units_us": units,
        "pair_product_float32_us": single,
        "floor_ms_float32_product": floor_ms(single),
        "chromosomes_per_sample": per_sample,
        "shape": {"rules": rules, "inputs": inputs, "rows": rows, "unknowns": k},
        "note": "per sample: least_squares x (pair_product + cholesky) + survivors_from_sums x "
        "cholesky + screen x screen_firing; each unit the best mean of 7 repeats (the Cholesky "
        "through scipy's LAPACK wrapper, a microsecond of call included); "
        "floor_ms_float32_product: the same with the pair product in single precision (SGEMM)",
    }


def _screen_firing_us(rng, rules: int, inputs: int, rows: int) -> float:
    """us per child of the screen's firing kernel alone (float32, 40 children, widths 1.5 on
    inputs in [-1, 1], so that every rule fires on almost every row, as the online rules do)."""
    from genfuzzy._jit import HAVE_NUMBA
    from genfuzzy._jit.consequents import _screen_firing

    if not HAVE_NUMBA:
        return float("nan")
    from numba import njit

    @njit
    def loop(C, W, XT, f, tot, reps):
        for r in range(reps):
            _screen_firing(C, W, XT, r % C.shape[0], f, tot)

    f32 = np.float32
    C = rng.uniform(-0.5, 0.5, (40, rules, inputs)).astype(f32)
    W = np.full((40, rules, inputs), 1.5, dtype=f32)
    XT = rng.uniform(-1, 1, (inputs, rows)).astype(f32)
    f, tot = np.empty((rules, rows), dtype=f32), np.empty(rows, dtype=f32)
    return _best_us(lambda: loop(C, W, XT, f, tot, 400), 5) / 400


def _growth_identifier(axis: str, value: int) -> dict:
    if axis == "window":
        return {"window": value}
    if axis == "rules":
        return {"rules": value}
    return {"y_lags": list(range(value))}


def bench_growth(quick: bool, log) -> dict:
    series = {}
    values = {k: v[:2] for k, v in GROWTH.items()} if quick else GROWTH
    for axis, points in values.items():
        rows = []
        for v in points:
            mapping = _mapping(quick, identifier={"warm_generations": 2} | _growth_identifier(axis, v))
            if not quick:
                mapping |= {"duration": 5.0, "reference": {"period": 5.0}}
            r = _run(mapping, f"bench-growth-{axis}-{v}")
            rows.append(
                {axis: v, "median_ms": r["median_ms"], "p99_ms": r["p99_ms"], "samples": r["samples"]}
            )
            log(f"[7] {axis} = {v}: median {r['median_ms']:.3f} ms")
        x = np.log([r[axis] for r in rows])
        series[axis] = {
            "points": rows,
            "exponent": float(np.polyfit(x, np.log([r["median_ms"] for r in rows]), 1)[0]),
        }
    return {
        "series": series,
        "quantity": "median wall ms per sample of the default controller (a 5 s nominal run, 2 warm "
        "generations), one setting changed at a time from window 400, 10 rules, 6 inputs",
        "fit": "np.polyfit(log x, log median ms, 1)[0]",
    }


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    x = 0.0
    while time.perf_counter() < end:
        x += 1.0


def bench_load(quick: bool, procs: int, log, command: list | None = None) -> dict:
    """The 200 s run with a load change beside ``procs`` busy processes, or beside ``command``
    (e.g. the test suite: ``python -m pytest -q``) started 20 s before it and stopped after."""
    import subprocess

    mapping = {"duration": 200.0, "disturbance": [{"time": 60.0, "mass": 1.0}]}
    if quick:
        mapping = _mapping(True) | {"disturbance": [{"time": 0.5, "mass": 1.0}]}
    ctx = mp.get_context("spawn")
    workers = [ctx.Process(target=_busy, args=(30.0 if quick else 900.0,), daemon=True) for _ in range(procs)]
    for w in workers:
        w.start()
    beside = None
    if command:
        beside = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.0 if quick else 20.0)
    try:
        r = _run(mapping, "bench-load")
    finally:
        for w in workers:
            w.terminate()
            w.join()
        if beside is not None:
            beside.terminate()
            beside.wait()
    what = f"`{' '.join(command)}`" if command else f"{procs} busy processes"
    log(f"[8] beside {what}: {r['samples_over_dt']} of {r['samples']} samples over dt")
    return {"scenario": mapping, "busy_processes": procs, "command": command, "run": r}


def online_table(res: dict) -> list:
    """Lines of sections 6-8 for bench.py's table."""
    lines = []
    c = res.get("controller")
    if c:
        lines.append(
            f"6. online controller, wall ms per sample ({c['scenario']['duration']:g} s nominal run)"
        )
        for name, r in c["runs"].items():
            rounds = ", ".join(f"{v:.2f}" for v in r.get("round_medians_ms", []))
            lines.append(
                f"   {name:<22} median {r['median_ms']:7.3f}  p99 {r['p99_ms']:7.3f}  max {r['max_ms']:7.3f}"
                f"   over dt {r['samples_over_dt']} of {r['samples']}   round medians [{rounds}]"
            )
        parts = ", ".join(f"{k} {v:.3f}" for k, v in c["split"]["parts_ms"].items())
        lines.append(f"   split of the default's sample (mean ms): {parts}")
        fl = c.get("floor")
        if fl:
            units = ", ".join(f"{k} {v:.1f} us" for k, v in fl["units_us"].items())
            per = ", ".join(f"{k} {v:.1f}" for k, v in fl["chromosomes_per_sample"].items())
            lines.append(
                f"   floor (its kernels alone, no bookkeeping): {fl['floor_ms']:.3f} ms = "
                f"{fl['floor_over_paper_identifier_median']:.2f}x the paper identifier's median "
                f"({fl['floor_ms_float32_product']:.3f} ms with a float32 pair product); "
                f"chromosomes per sample: {per}; units: {units}"
            )
        lines.append(
            f"   default / paper identifier median = {c['default_over_paper_identifier_median']:.1f}x; "
            f"targets {c['targets']}"
        )
    g = res.get("growth")
    if g:
        lines.append("7. growth of the default's median ms per sample (exponent k of ms ~ x**k)")
        for axis, s in g["series"].items():
            pts = ", ".join(f"{p[axis]}: {p['median_ms']:.3g}" for p in s["points"])
            lines.append(f"   {axis:<8} k = {s['exponent']:5.2f}   [{pts}]")
    for ld in (res.get("load"), res.get("load_command")):
        if ld:
            r = ld["run"]
            what = " ".join(ld["command"]) if ld.get("command") else f"{ld['busy_processes']} busy processes"
            lines.append(
                f"8. under load (beside {what}): {r['samples_over_dt']} of {r['samples']} samples over "
                f"dt = {r['dt_ms']:g} ms; median {r['median_ms']:.3f}, p99 {r['p99_ms']:.3f}, max "
                f"{r['max_ms']:.3f} ms"
            )
    return lines
