"""The report's grid (``stick-mj experiment``: 7 configurations x 2 backends x 20 seeds = 280
runs) with the local engine and with Ray on this machine: wall time side by side.

    nice -n 10 .venv/bin/python scripts/bench_sweep.py --out results/bench_sweep            # 280 runs each
    nice -n 10 .venv/bin/python scripts/bench_sweep.py --seeds 5 --out results/bench_sweep  # 70 runs each

Each engine runs the same grid from scratch into ``OUT/<engine>/`` with ``--workers`` runs
at a time (Ray: a new local instance of that many CPUs, its start-up and shutdown counted).
Printed first: the time to start and stop a local Ray instance alone (the fixed part of
Ray's overhead). Per engine: wall time, wall time x workers / runs (the machine's cost of one run),
the mean of the runs' own wall times, and the overhead against the local engine; then
whether the rows are the same (wall time aside) and the load average before and after (the
machine is shared: a load above the worker count slows both engines, unevenly).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0 .. N-1 (20: the report's 280 runs)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="runs at a time")
    parser.add_argument("--engines", nargs="+", default=["local", "ray"], choices=["local", "ray"])
    parser.add_argument("--out", type=Path, required=True, help="folder for one sweep folder per engine")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from stick_mj.commands.engines import ray_cluster
    from stick_mj.commands.sweep import report_sweep, run_sweep

    sweep, notes = report_sweep(args.seeds, "standard")
    for note in notes:
        print(note)
    runs = len(sweep.jobs())
    args.out.mkdir(exist_ok=True)
    results = {}
    print(f"{runs} runs per engine, {args.workers} workers; load average {os.getloadavg()[0]:.1f} before")
    if "ray" in args.engines:
        start = time.perf_counter()
        with ray_cluster(workers=args.workers):
            pass
        print(f"ray: starting and stopping a local instance alone: {time.perf_counter() - start:.1f} s", flush=True)
    for engine in args.engines:
        out = args.out / engine
        if (out / "runs.csv").exists():
            (out / "runs.csv").unlink()  # from scratch
        start = time.perf_counter()
        rows, _ = run_sweep(sweep, out, engine=engine, workers=args.workers, command=f"bench_sweep {engine}")
        wall = time.perf_counter() - start
        results[engine] = (wall, rows)
        print(f"{engine}: {wall:.1f} s wall, load average {os.getloadavg()[0]:.1f}", flush=True)
    print()
    print("| engine | runs | failed | wall s | wall s x workers / run | mean run wall s | vs local |")
    print("|---|---|---|---|---|---|---|")
    base = results.get("local", (None,))[0]
    for engine, (wall, rows) in results.items():
        failed = sum(r["status"] == "failed" for r in rows)
        mean = sum(r["wall_time_s"] or 0.0 for r in rows) / max(1, len(rows) - failed)
        versus = f"{(wall / base - 1):+.1%}" if base else "-"
        print(f"| {engine} | {len(rows)} | {failed} | {wall:.1f} | {wall * args.workers / runs:.2f} | {mean:.2f} "
              f"| {versus} |")
    if len(results) == 2:
        a, b = ([{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows] for _, rows in results.values())
        print(f"\nsame rows (wall time aside): {'yes' if a == b else 'NO'}")
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
