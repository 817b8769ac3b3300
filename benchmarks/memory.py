"""Peak memory of long online runs: 1 hour and 4 hours of simulated time at dt = 0.05 s.

    python benchmarks/memory.py [--preset paper] [--hours 1 4] [--out memory.json]

Each run is a fresh interpreter (so the peak resident set size, ``ru_maxrss``, is that run's
alone) running the nominal scenario with the identifier learning online (one generation per
sample). The loop keeps its window in a ring buffer and its per-sample log in preallocated arrays
(11 numbers a sample, about 6 MB per simulated hour), so the peak grows only by that log.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
from genfuzzy.loop import run_online
from genfuzzy.scenarios import scenario_from_mapping
hours, preset, gps = float(sys.argv[1]), sys.argv[2], int(sys.argv[3])
sc = scenario_from_mapping({"duration": hours * 3600.0, "identifier": {"preset": preset, "generations_per_sample": gps}}, "long")
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
res = run_online(sc.loop, 0)
print(json.dumps({"hours": hours, "samples": res.n, "status": res.status, "seconds": time.perf_counter() - t0,
                  "ms_per_sample": res.ms_per_sample, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "rss_before_run_mb": before / 1024}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper", help="identifier preset (paper: 1.2 ms per sample)")
    ap.add_argument("--hours", type=float, nargs="+", default=[1.0, 4.0])
    ap.add_argument("--out", default=None)
    ap.add_argument(
        "--generations-per-sample",
        type=int,
        default=1,
        help="0 freezes the identifier (its state is fixed-size either way: ring buffer, population)",
    )
    args = ap.parse_args(argv)
    rows = []
    for hours in args.hours:
        p = subprocess.run(
            [sys.executable, "-c", CHILD, str(hours), args.preset, str(args.generations_per_sample)],
            capture_output=True,
            text=True,
        )
        if p.returncode != 0:
            print(p.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(
            f"{r['hours']:g} h: {r['samples']} samples, {r['status']}, peak RSS {r['peak_rss_mb']:.1f} MB "
            f"(before the run {r['rss_before_run_mb']:.1f} MB), {r['ms_per_sample']:.2f} ms/sample"
        )
    if len(rows) >= 2:
        ratio = rows[-1]["peak_rss_mb"] / rows[0]["peak_rss_mb"]
        print(f"peak RSS {rows[-1]['hours']:g} h / {rows[0]['hours']:g} h = {ratio:.3f} (target < 1.10)")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(
                {"preset": args.preset, "generations_per_sample": args.generations_per_sample, "runs": rows},
                fh,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
