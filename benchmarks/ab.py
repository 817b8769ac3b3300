#!/usr/bin/env python3
"""Side by side: two source trees of genfuzzy timed in one run, fresh processes alternating.

Measurements (``--measure``, any of):

* ``generation``: bench.py section 1, one GA generation on the peers' task (warm-up 3, 30 timed
  generations, 20 repeats, no peers): median ms and its ask / population_cost / tell parts;
* ``online``: a default ``run_online`` (``LoopConfig(duration=...)``, seed 0): median ms per
  sample (gaps between the per-sample callbacks), the mean over the loop, the ms per sample spent
  in the GA's ``ask`` (timed inside the same run, so its share of a sample is robust to load), and
  a digest of the run's voltages and angles: equal digests show both trees computed the same run;
* ``ask``: one ``genetic.ask`` of the default identifier's GA on its chromosome length (the
  online loop's GA step without the cost), median of 20 batches of 200 calls.

Each round runs every measurement once per tree, trees alternating; the summary is the median
over the rounds. On a shared machine only such interleaved comparisons mean something.

    mkdir old && git archive main src | tar -x -C old
    python benchmarks/ab.py old/src src --rounds 5 --measure generation online
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The shared peers' benchmark, ../shared/peers beside the repository root; $GENFUZZY_PEERS overrides.
DEFAULT_PEERS = Path(
    os.environ.get("GENFUZZY_PEERS", HERE.parent.parent / "shared" / "peers" / "bench_peers.py")
)

GENERATION = r"""
import importlib.util, json, os, sys, types
sys.path.insert(0, sys.argv[1])
spec = importlib.util.spec_from_file_location("bench", sys.argv[2])
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)
import genfuzzy
assert genfuzzy.__file__.startswith(sys.argv[1]), genfuzzy.__file__
bp = bench.load_peers(bench.Path(sys.argv[3]))
args = types.SimpleNamespace(warmup=3, gens=30, repeats=20, skip_peers=True, quick=True, peer_warmup=3, peer_gens=30)
out = bench.bench_generation(bp, args)
d = out["detail"]["genfuzzy"]
print(json.dumps({"ms": d["median_ms"], "parts": d["breakdown_median_ms"], "digest": repr(d["best_mse_end"]),
                  "load": os.getloadavg()[0]}))
"""

ONLINE = r"""
import hashlib, json, os, statistics, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import genfuzzy
assert genfuzzy.__file__.startswith(sys.argv[1]), genfuzzy.__file__
import genfuzzy.identification as identification
from genfuzzy.loop import LoopConfig, run_online
gaps, last, in_ask = [], [None], [0.0]
ask = identification.ask
def timed_ask(*args):
    t0 = time.perf_counter()
    children = ask(*args)
    in_ask[0] += time.perf_counter() - t0
    return children
identification.ask = timed_ask  # the identifier's GA step, timed inside the run
def tick(k, n):
    now = time.perf_counter()
    if last[0] is None:
        in_ask[0] = 0.0  # the warm start's generations are not the loop's
    else:
        gaps.append(now - last[0])
    last[0] = now
result = run_online(LoopConfig(duration=float(sys.argv[2])), 0, callback=tick)
digest = hashlib.sha256(np.concatenate([result.u, result.y]).tobytes()).hexdigest()[:16]
print(json.dumps({"ms": 1e3 * statistics.median(gaps),
                  "parts": {"mean": result.ms_per_sample, "ask": 1e3 * in_ask[0] / len(gaps)},
                  "digest": digest, "load": os.getloadavg()[0]}))
"""

ASK = r"""
import json, os, statistics, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import genfuzzy
assert genfuzzy.__file__.startswith(sys.argv[1]), genfuzzy.__file__
from genfuzzy import genetic
from genfuzzy.identification import IdentifierConfig
cfg = IdentifierConfig()
G = cfg.n_genes  # the default identifier's chromosome
rng = np.random.default_rng(1)
genes = rng.uniform(0.0, 1.0, (cfg.ga.population, G))
state = genetic.init_state(genes, rng.exponential(1.0, cfg.ga.population), cfg.ga, sigma=0.02, lower=0.0, upper=1.0)
ga_rng = np.random.default_rng(2)
for _ in range(200):
    genetic.ask(state, cfg.ga, ga_rng)
ts = []
for _ in range(20):
    t0 = time.perf_counter()
    for _ in range(200):
        children = genetic.ask(state, cfg.ga, ga_rng)
    ts.append((time.perf_counter() - t0) / 200)
print(json.dumps({"ms": 1e3 * statistics.median(ts), "parts": {"genes": G}, "digest": repr(float(children.sum())),
                  "load": os.getloadavg()[0]}))
"""


def child(name: str, src: str, args) -> list[str]:
    if name == "generation":
        return [sys.executable, "-c", GENERATION, src, str(HERE / "bench.py"), str(args.peers)]
    if name == "ask":
        return [sys.executable, "-c", ASK, src]
    return [sys.executable, "-c", ONLINE, src, str(args.duration)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old", type=Path, help="src directory of the first tree")
    ap.add_argument("new", type=Path, help="src directory of the second tree")
    ap.add_argument("--rounds", type=int, default=5, help="measurements per tree (default 5)")
    ap.add_argument(
        "--measure",
        nargs="+",
        choices=("generation", "online", "ask"),
        default=["generation"],
        help="what to time (default: generation)",
    )
    ap.add_argument("--duration", type=float, default=30.0, help="s of online run (default 30)")
    ap.add_argument(
        "--peers",
        type=Path,
        default=DEFAULT_PEERS,
        help="bench_peers.py for the generation measurement (default: ../shared/peers beside the "
        "repository, or $GENFUZZY_PEERS)",
    )
    args = ap.parse_args(argv)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    runs = {(m, t): [] for m in args.measure for t in ("old", "new")}
    for _ in range(args.rounds):
        for measure in args.measure:
            for tree in ("old", "new"):
                src = str(getattr(args, tree).resolve())
                done = subprocess.run(child(measure, src, args), env=env, capture_output=True, text=True)
                if done.returncode:
                    sys.exit(f"{measure} on {tree} failed:\n{done.stderr[-3000:]}")
                r = json.loads(done.stdout.strip().splitlines()[-1])
                runs[measure, tree].append(r)
                parts = " ".join(f"{k} {v:.3f}" for k, v in r["parts"].items())
                print(
                    f"{measure:<10} {tree}  {r['ms']:.3f} ms  ({parts})  {r['digest']}  load {r['load']:.2f}",
                    flush=True,
                )
    for measure in args.measure:
        medians = {}
        for tree in ("old", "new"):
            rs = runs[measure, tree]
            medians[tree] = statistics.median(r["ms"] for r in rs)
            parts = {k: statistics.median(r["parts"][k] for r in rs) for k in rs[0]["parts"]}
            digests = sorted({r["digest"] for r in rs})
            print(
                f"{measure:<10} {tree} median {medians[tree]:.3f} ms, "
                + ", ".join(f"{k} {v:.3f}" for k, v in parts.items())
                + f"; digest {' '.join(digests)}"
            )
        print(f"{measure:<10} new / old = {medians['new'] / medians['old']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
