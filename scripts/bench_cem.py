"""Benchmark the CEM neck training: full Table-1 wall time and the 1- vs 2-worker speed-up.

    .venv/bin/python scripts/bench_cem.py                  # speed-up on 40 generations, then the full run
    .venv/bin/python scripts/bench_cem.py --skip-full      # speed-up only

The speed-up runs ``--generations`` Table-1 generations (batch 50, 20 episodes, 200 ticks,
10,000 NPRS samples) with 1 and then 2 workers and compares seconds per generation (the
median and the minimum of the logged per-generation times, which exclude start-up; the
minimum is the generation least disturbed by other processes). The full run is the whole
Table-1 training (500 generations) with ``--workers`` workers, timed end to end including
start-up and the final validation. The load average is printed before and after: other
processes on the machine make the figures noisy, and when the cores are already busy a
second worker cannot speed anything up. So the script also times, in one process, one
generation's scoring of the whole batch (51 networks: 50 candidates and the mean) against
the larger half a 2-worker split gives each worker (26): their ratio is the speed-up two
idle cores would give, less the workers' overhead (the pipes and the main process's own work).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from train.cem_neck import Args, make_evaluator, train  # noqa: E402


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def per_generation(out: Path) -> tuple[float, float]:
    """Median and minimum seconds per generation (the minimum is the least disturbed by load)."""
    with open(out / "log.csv") as f:
        seconds = [float(r["seconds"]) for r in csv.DictReader(f)]
    return statistics.median(seconds), min(seconds)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generations", type=int, default=40, help="generations of the speed-up runs")
    parser.add_argument("--workers", type=int, default=2, help="workers of the full run")
    parser.add_argument("--holding", default="left", choices=["left", "right"])
    parser.add_argument("--skip-full", action="store_true", help="skip the full 500-generation run")
    opts = parser.parse_args()
    print(f"cores: {os.cpu_count()}; {load()}")
    evaluator = make_evaluator(Args(holding=opts.holding))
    thetas = np.random.default_rng(0).uniform(size=(51, 418))
    split = {}
    for k in (51, 26):
        runs = []
        for rep in range(5):
            start = time.perf_counter()
            evaluator.score_seeded(thetas[:k], [0, 1, rep], [0, 2, rep], 20)
            runs.append(time.perf_counter() - start)
        split[k] = min(runs)
        print(f"scoring {k} networks x 20 episodes in one process: {split[k]:.3f} s (min of 5); {load()}")
    print(f"work split over 2 workers: {split[51] / split[26]:.2f}x")
    with tempfile.TemporaryDirectory() as tmp:
        seconds = {}
        for workers in (1, 2):
            out = Path(tmp) / f"w{workers}"
            train(Args(holding=opts.holding, generations=opts.generations, workers=workers, out=out,
                       progress=False, validation_episodes=1))
            seconds[workers] = per_generation(out)
            print(f"{workers} worker(s): {seconds[workers][0]:.3f} s per generation (median of {opts.generations}), "
                  f"{seconds[workers][1]:.3f} s (min); {load()}")
        print(f"speed-up 1 -> 2 workers: {seconds[1][0] / seconds[2][0]:.2f}x (medians), "
              f"{seconds[1][1] / seconds[2][1]:.2f}x (minima)")
        if not opts.skip_full:
            start = time.perf_counter()
            policy = train(Args(holding=opts.holding, workers=opts.workers, out=Path(tmp) / "full", progress=False))
            wall = time.perf_counter() - start
            print(f"full Table-1 training ({opts.holding}, {opts.workers} workers): {wall:.1f} s wall, "
                  f"validation score {policy.score:.1f}; {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
