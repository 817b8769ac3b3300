"""Peak memory of long online runs: 1 hour and 4 hours of simulated time at dt = 0.05 s.

    python benchmarks/memory.py [--preset default] [--hours 1 4] [--generations-per-sample 1]
                                [--log stream|memory] [--out docs/results/memory.json]

Each run is a fresh interpreter (so the peak resident set size, ``ru_maxrss``, is that run's
alone) doing what ``genfuzzy run`` does for the nominal scenario: the run, its summary, its time
series CSV and its figures, in a temporary folder. ``--log stream`` (the default, and what the CLI
does) streams the per-sample log to the CSV in chunks and keeps in memory only the summary's
per-period accumulators and every ``log_every``-th sample for the figures (at most 20,000 with
``log_every`` unset); ``--log memory`` keeps every sample in memory and writes the CSV at the end
(the library's default for ``run_online``), for comparison. ``peak_rss_loop_mb`` is the peak at the
run's last sample, before the summary and the figures (whose rendering of the whole run grows with
the periods drawn in the same width). The JSON (``--out``) is rewritten after each run, so a long
measurement that is stopped keeps the runs it finished.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, os, resource, sys, tempfile, time
from genfuzzy.experiments import run_scenario
from genfuzzy.scenarios import scenario_from_mapping
hours, preset, gps, log = float(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
sc = scenario_from_mapping({"duration": hours * 3600.0, "identifier": {"preset": preset, "generations_per_sample": gps}}, "long")
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
loop_peak = []
def last_sample(k, n):
    if k == n - 1:  # the peak through the loop, before the summary and the figures
        loop_peak.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
t0 = time.perf_counter()
with tempfile.TemporaryDirectory() as out:
    res, summary = run_scenario(sc, out, stream=(log == "stream"), callback=last_sample)
    csv_mb = os.path.getsize(os.path.join(out, "long.csv")) / 2**20
print(json.dumps({"hours": hours, "samples": res.n, "status": res.status, "seconds": time.perf_counter() - t0,
                  "ms_per_sample": res.ms_per_sample, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "rss_before_run_mb": before / 1024, "peak_rss_loop_mb": loop_peak[0] if loop_peak else None, "log": log, "log_every": res.log_every,
                  "samples_in_memory": int(res.t.size), "csv_mb": csv_mb, "rmse_final": summary["rmse_final"]}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="default", help="identifier preset: default or paper")
    ap.add_argument("--hours", type=float, nargs="+", default=[1.0, 4.0])
    ap.add_argument("--out", default=None, help="JSON file, rewritten after each run")
    ap.add_argument(
        "--generations-per-sample",
        type=int,
        default=1,
        help="0 freezes the identifier (its state is fixed-size either way: ring buffer, population)",
    )
    ap.add_argument("--log", choices=("stream", "memory"), default="stream", help="the per-sample log's sink")
    args = ap.parse_args(argv)
    rows = []
    data = {"preset": args.preset, "generations_per_sample": args.generations_per_sample, "log": args.log}
    for hours in args.hours:
        p = subprocess.run(
            [
                sys.executable,
                "-c",
                CHILD,
                str(hours),
                args.preset,
                str(args.generations_per_sample),
                args.log,
            ],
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
            f"(before the run {r['rss_before_run_mb']:.1f} MB, through the loop {r['peak_rss_loop_mb'] or 0:.1f} MB), "
            f"{r['ms_per_sample']:.2f} ms/sample, "
            f"log {r['log']} (every {r['log_every']} in memory), CSV {r['csv_mb']:.1f} MB",
            flush=True,
        )
        if len(rows) >= 2:
            data["ratio"] = rows[-1]["peak_rss_mb"] / rows[0]["peak_rss_mb"]
            if rows[-1]["peak_rss_loop_mb"] and rows[0]["peak_rss_loop_mb"]:
                data["loop_ratio"] = rows[-1]["peak_rss_loop_mb"] / rows[0]["peak_rss_loop_mb"]
        if args.out:
            with open(args.out, "w") as fh:
                json.dump({**data, "runs": rows}, fh, indent=2)
                fh.write("\n")
    if len(rows) >= 2:
        print(
            f"peak RSS {rows[-1]['hours']:g} h / {rows[0]['hours']:g} h = {data['ratio']:.3f} (target < 1.10)"
            + (f", through the loop {data['loop_ratio']:.3f}" if "loop_ratio" in data else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
