#!/usr/bin/env python3
"""Side by side: bench.py section 1 (one GA generation on the peers' task) for two source trees.

Runs ``bench.bench_generation`` (warm-up 3, 30 timed generations, 20 repeats, no peers) in a fresh
process per measurement, alternating the trees, and prints each run and the median of the medians
with its ask / population_cost / tell parts. On a shared machine only such interleaved comparisons
mean something.

    git archive main src | tar -x -C /tmp/old
    python benchmarks/ab_generation.py /tmp/old/src src --rounds 5
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = r"""
import importlib.util, json, os, sys, types
sys.path.insert(0, sys.argv[1])
spec = importlib.util.spec_from_file_location("bench", sys.argv[2])
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)
import genfuzzy
assert genfuzzy.__file__.startswith(sys.argv[1]), genfuzzy.__file__
bp = bench.load_peers(bench.DEFAULT_PEERS)
args = types.SimpleNamespace(warmup=3, gens=30, repeats=20, skip_peers=True, quick=True, peer_warmup=3, peer_gens=30)
out = bench.bench_generation(bp, args)
d = out["detail"]["genfuzzy"]
print(json.dumps({"median_ms": d["median_ms"], "parts": d["breakdown_median_ms"], "best": d["best_mse_end"],
                  "check": out["check_vs_peers_mse_population"], "load": os.getloadavg()[0]}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old", type=Path, help="src directory of the first tree")
    ap.add_argument("new", type=Path, help="src directory of the second tree")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    runs = {"old": [], "new": []}
    for _ in range(args.rounds):
        for name in ("old", "new"):
            src = str(getattr(args, name).resolve())
            cmd = [sys.executable, "-c", CHILD, src, str(HERE / "bench.py")]
            done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            r = json.loads(done.stdout.strip().splitlines()[-1])
            runs[name].append(r)
            parts = " ".join(f"{k} {v:.3f}" for k, v in r["parts"].items())
            print(f"{name}  {r['median_ms']:.3f} ms  ({parts})  load {r['load']:.2f}", flush=True)
    for name, rs in runs.items():
        parts = {k: statistics.median(r["parts"][k] for r in rs) for k in rs[0]["parts"]}
        total = statistics.median(r["median_ms"] for r in rs)
        best = {r["best"] for r in rs}
        print(
            f"{name} median {total:.3f} ms, "
            + ", ".join(f"{k} {v:.3f}" for k, v in parts.items())
            + f"; best {best}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
