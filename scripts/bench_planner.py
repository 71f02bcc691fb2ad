"""Benchmark of the batched kinematic planner against the speed targets of docs/planner.md, on one core.

    .venv/bin/python scripts/bench_planner.py [--agents 1000] [--ticks 200] [--repeats 200]

Prints:
- batched planner ticks for ``--agents`` two-arm agents (agent-ticks per second; target
  >= 1,000,000 for GD), for ``gd`` and the blended ``nprs-gd`` step, float64 and float32;
- one NPRS solve of 10,000 samples for chain4 (median and best of ``--repeats``; target
  <= 1.5 ms), and one NPRS replan of the whole two-arm batch (what the CEM does per episode).

The machine is shared: the load average is printed with the figures.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, before numpy loads its BLAS

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from stick_mj.planning.neck_goals import default_neck_goal  # noqa: E402
from stick_mj.planning.planner import Planner, initial_pose, make_controller  # noqa: E402
from stick_mj.world.agents import chain4, two_arm  # noqa: E402
from stick_mj.world.kinematics import Rooting  # noqa: E402


def two_arm_batch(controller: str, batch: int, dtype: type, seed: int = 0) -> Planner:
    agent = two_arm()
    rooting = Rooting(agent, "left_hand", dtype=dtype)
    rng = np.random.default_rng(seed)
    planner = Planner(rooting, make_controller(controller, agent), batch=batch)
    pivot = np.zeros((batch, 2))
    planner.set_state(np.tile(initial_pose(rooting), (batch, 1)), pivot, 1)
    hand = rng.uniform([-0.1, -0.6], [0.6, 0.6], (batch, 2))  # the original's left-holding region
    planner.set_task([("neck", default_neck_goal(agent)(pivot, hand, 1)), ("right_hand", hand)])
    planner.replan(rng)
    return planner


def bench_ticks(controller: str, batch: int, ticks: int, dtype: type, rounds: int = 3) -> tuple[float, float, float]:
    """Agent-ticks per second: median and best of ``rounds`` episodes of ``ticks`` ticks, and
    at the fastest single tick (the least disturbed by other jobs on a shared machine)."""
    rates, fastest = [], math.inf
    for r in range(rounds):
        planner = two_arm_batch(controller, batch, dtype, seed=r)
        planner.step()  # warm-up
        start = time.perf_counter()
        for _ in range(ticks):
            t = time.perf_counter()
            planner.step()
            fastest = min(fastest, time.perf_counter() - t)
        rates.append(batch * ticks / (time.perf_counter() - start))
    return float(np.median(rates)), float(np.max(rates)), batch / fastest


def bench_nprs_chain4(repeats: int, samples: int) -> tuple[float, float]:
    agent = chain4()
    rooting = Rooting(agent, "left_hand")
    planner = Planner(rooting, make_controller("nprs-gd", agent, n_samples=samples))
    planner.set_state(np.array([[-2.0, 0.0, 2.0, 0.0]]), np.array([[0.0, -0.1]]), 1)
    planner.set_task([("right_hand", np.array([[-0.19, 0.59]]))])
    rng = np.random.default_rng(0)
    for _ in range(10):
        planner.replan(rng)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        planner.replan(rng)
        times.append(time.perf_counter() - t)
    return float(np.median(times)), float(np.min(times))


def bench_nprs_batch(batch: int, dtype: type) -> float:
    planner = two_arm_batch("nprs-gd", batch, dtype)
    rng = np.random.default_rng(1)
    t = time.perf_counter()
    planner.replan(rng)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=1000)
    ap.add_argument("--ticks", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--samples", type=int, default=10_000)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine: figures are noisy)")
    for controller in ("gd", "nprs-gd"):
        for dtype in (np.float64, np.float32):
            med, best, tick = bench_ticks(controller, args.agents, args.ticks, dtype)
            print(f"{controller:8s} {np.dtype(dtype).name}: {args.agents} two-arm agents x {args.ticks} ticks: "
                  f"median {med / 1e6:.2f}, best {best / 1e6:.2f}, fastest tick {tick / 1e6:.2f} M agent-ticks/s")
    med, best = bench_nprs_chain4(args.repeats, args.samples)
    print(f"NPRS chain4, {args.samples} samples, one solve: median {med * 1e3:.3f} ms, best {best * 1e3:.3f} ms")
    for dtype in (np.float64, np.float32):
        t = min(bench_nprs_batch(args.agents, dtype) for _ in range(3))
        print(f"NPRS two_arm replan of {args.agents} agents ({np.dtype(dtype).name} planner), {args.samples} "
              f"samples per stage: best of 3 {t * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
