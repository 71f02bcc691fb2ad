"""Benchmark the CEM neck training: the 1- vs 2-worker speed-up and the full Table-1 wall time.

    .venv/bin/python scripts/bench_cem.py                  # both kernels' cost, 12 paired blocks, 2 x 2 full runs
    .venv/bin/python scripts/bench_cem.py --skip-full      # speed-up only
    .venv/bin/python scripts/bench_cem.py --skip-full --plot docs/img/cem_speedup.png

With the Table-1 generation (batch 50 and the mean, 20 episodes, 200 ticks, 10,000 NPRS
samples): a **cost model** (a score call of K networks costs ``F + s K``, so splitting 51 over
two cores gives at most ``(F + 51 s) / (F + 26 s)``), a **concurrency probe** (one score alone,
then two processes at once), **paired blocks** of generations scored by a 1-worker and then a
2-worker scorer (bit-identical scores; speed-ups of the medians, the 10th percentiles and the
per-generation ratios) and **full runs** of the 500-generation training with 1 and 2 workers
in turn. How each is taken and why, and the figures: docs/policy.md, "Speed".
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import multiprocessing  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from stick_mj.analysis.neck_episodes import KERNELS, EpisodeConfig, NeckEvaluator  # noqa: E402
from stick_mj.planning.neck_policy import arm_lengths, n_params  # noqa: E402
from stick_mj.world.agents import load_agent  # noqa: E402
from train.cem_neck import Args, Scorer, initial_cem, make_evaluator, train  # noqa: E402


def network_size(args: Args) -> int:
    holding, reaching = arm_lengths(load_agent(args.agent), args.holding)
    return n_params(len(holding) + len(reaching) + 2)


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def cost_model(args: Args) -> None:
    """Each episode kernel's score of 1, 26 and 51 networks in one process, wall and CPU time
    (the CPU time is what a loaded host does not inflate), the kernels and sizes taking turns."""
    evaluators = {kernel: NeckEvaluator(load_agent(args.agent), args.holding, args.activation,
                                        EpisodeConfig(ticks=args.ticks, samples=args.samples, kernel=kernel))
                  for kernel in KERNELS}
    thetas = np.random.default_rng(0).uniform(size=(51, network_size(args)))
    runs: dict[tuple[str, int], list[tuple[float, float]]] = {(e, k): [] for e in KERNELS for k in (1, 26, 51)}
    for rep in range(9):  # the sizes take turns, so a slow stretch of the machine hits all three
        for (kernel, k), times in runs.items():
            start, cpu = time.perf_counter(), time.process_time()
            evaluators[kernel].score_seeded(thetas[:k], [0, 1, rep], [0, 2, rep], args.episodes)
            times.append((time.perf_counter() - start, time.process_time() - cpu))
    for kernel in KERNELS:
        seconds = {k: min(w for w, _ in runs[kernel, k]) for k in (1, 26, 51)}
        cpu = {k: min(c for _, c in runs[kernel, k]) for k in (1, 26, 51)}
        for k, t in seconds.items():
            print(f"{kernel} kernel: scoring {k:2d} networks x {args.episodes} episodes in one process: "
                  f"{t * 1e3:6.1f} ms wall, {cpu[k] * 1e3:6.1f} ms CPU (min of 9)")
        s = (cpu[51] - cpu[26]) / 25
        fixed = cpu[26] - 26 * s
        print(f"{kernel} kernel cost model (CPU): F = {fixed * 1e3:.1f} ms per process, s = {s * 1e3:.2f} ms per "
              f"network; two idle cores can give at most {cpu[51] / cpu[26]:.2f}x; {load()}")


def _time_scores(evaluator, thetas: np.ndarray, episodes: int, reps: int, out=None) -> list[float]:
    runs = []
    for rep in range(reps):
        start = time.perf_counter()
        evaluator.score_seeded(thetas, [0, 1, rep], [0, 2, rep], episodes)
        runs.append(time.perf_counter() - start)
    if out is not None:
        out.send(runs)
    return runs


def concurrency_probe(args: Args, reps: int = 8) -> None:
    """The same 26-network score alone, then in two independent processes at once: on idle
    cores both take as long as one alone; a slowdown is the machine's, not the split's."""
    evaluator = make_evaluator(args)
    thetas = np.random.default_rng(0).uniform(size=(26, network_size(args)))
    alone = np.median(_time_scores(evaluator, thetas, args.episodes, reps))
    ctx = multiprocessing.get_context("fork")
    pipes = [ctx.Pipe() for _ in range(2)]
    procs = [ctx.Process(target=_time_scores, args=(evaluator, thetas, args.episodes, reps, w)) for _, w in pipes]
    for proc in procs:
        proc.start()
    together = [np.median(r.recv()) for r, _ in pipes]
    for proc in procs:
        proc.join()
    print(f"concurrency probe: a 26-network score takes {alone * 1e3:.1f} ms alone, "
          f"{' and '.join(f'{t * 1e3:.1f}' for t in together)} ms in two processes at once "
          f"({max(together) / alone:.2f}x); {load()}")


def paired_blocks(args: Args, blocks: int, block: int) -> tuple[np.ndarray, np.ndarray]:
    one = Scorer(dataclasses.replace(args, workers=1))
    two = Scorer(dataclasses.replace(args, workers=2))
    cem = initial_cem(args, network_size(args))
    t1, t2 = [], []
    try:
        for b in range(blocks):
            jobs = []
            for _ in range(block):
                g = cem.generation
                thetas = np.vstack([cem.ask(), cem.mu[None]])
                start = time.perf_counter()
                scores = one(thetas, [args.seed, 1, g], [args.seed, 2, g], args.episodes)
                t1.append(time.perf_counter() - start)
                cem.tell(thetas[:-1], scores[:-1])
                jobs.append((thetas, g, scores))
            for thetas, g, scores in jobs:
                start = time.perf_counter()
                again = two(thetas, [args.seed, 1, g], [args.seed, 2, g], args.episodes)
                t2.append(time.perf_counter() - start)
                if not np.array_equal(again, scores):
                    raise AssertionError(f"generation {g}: 2-worker scores differ from 1-worker scores")
            print(f"block {b + 1}/{blocks}: 1 worker {np.median(t1[-block:]) * 1e3:.1f} ms, "
                  f"2 workers {np.median(t2[-block:]) * 1e3:.1f} ms per generation; {load()}", flush=True)
    finally:
        one.close()
        two.close()
    a, b = np.array(t1), np.array(t2)
    print(f"per generation over {len(a)} paired generations: 1 worker median {np.median(a) * 1e3:.1f} ms "
          f"(p10 {np.percentile(a, 10) * 1e3:.1f}), 2 workers median {np.median(b) * 1e3:.1f} ms "
          f"(p10 {np.percentile(b, 10) * 1e3:.1f})")
    print(f"speed-up 1 -> 2 workers: {np.median(a) / np.median(b):.2f}x (medians), "
          f"{np.percentile(a, 10) / np.percentile(b, 10):.2f}x (10th percentiles), "
          f"{np.median(a / b):.2f}x (median per-generation ratio)")
    return a, b


def plot(one: np.ndarray, two: np.ndarray, block: int, path: Path) -> None:
    """Seconds per generation of the paired blocks, 1 and 2 workers, and their ratio."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stick_mj.infra.atomic import atomic_path

    g = np.arange(len(one))
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, height_ratios=[2, 1])
    for t, label in ((one, "1 worker"), (two, "2 workers")):
        line, = top.plot(g, 1e3 * t, ".-", lw=0.8, ms=3, label=f"{label} (median {1e3 * np.median(t):.1f} ms)")
        top.axhline(1e3 * np.median(t), color=line.get_color(), lw=0.8, ls="--")
    top.set_ylabel("ms per generation")
    top.legend(loc="upper right", fontsize=8)
    top.set_title("CEM generation (51 networks x 20 episodes x 200 ticks): paired blocks", fontsize=10)
    bottom.plot(g, one / two, ".", ms=3, color="k")
    bottom.axhline(1.6, color="tab:red", lw=0.8, ls="--", label="target 1.6x")
    bottom.axhline(np.median(one / two), color="k", lw=0.8, label=f"median {np.median(one / two):.2f}x")
    bottom.set_ylabel("speed-up")
    bottom.set_xlabel(f"generation (blocks of {block}: each scored by both)")
    bottom.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    print(f"wrote {path}")


def _cpu() -> tuple[float, float]:
    """CPU seconds (user + system) of this process and of its ended children (the workers)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, children.ru_utime + children.ru_stime


def full_runs(args: Args, repeats: int) -> None:
    """The whole training in turn with 1 and 2 workers, its wall time beside the CPU time of the
    main process and of the worker: on two idle cores the wall time is about the larger."""
    wall: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(repeats):  # 1, 2, 1, 2, ...: a slow stretch of the host hits both
            for workers, walls in wall.items():
                start, (own, children) = time.perf_counter(), _cpu()
                out = Path(tmp) / f"w{workers}_{rep}"
                policy = train(dataclasses.replace(args, workers=workers, out=out, progress=False))
                walls.append(time.perf_counter() - start)
                own_end, children_end = _cpu()
                print(f"full Table-1 training ({args.holding}, {workers} worker(s)): {walls[-1]:.1f} s wall, "
                      f"CPU {own_end - own:.1f} s main + {children_end - children:.1f} s worker, "
                      f"validation score {policy.score:.1f}; {load()}", flush=True)
    pairs = ", ".join(f"{a / b:.2f}x" for a, b in zip(wall[1], wall[2], strict=True))
    print(f"full-run speed-up 1 -> 2 workers: {min(wall[1]) / min(wall[2]):.2f}x (fastest runs); "
          f"per pair {pairs}")


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--blocks", type=positive, default=12, help="paired blocks of the speed-up measurement")
    parser.add_argument("--block", type=positive, default=10, help="generations per block")
    parser.add_argument("--holding", default="left", choices=["left", "right"])
    parser.add_argument("--skip-full", action="store_true", help="skip the full 500-generation runs")
    parser.add_argument("--full-repeats", type=positive, default=2, help="full runs per worker count")
    parser.add_argument("--plot", type=Path, help="write a PNG of the paired blocks' per-generation times here")
    opts = parser.parse_args()
    args = Args(holding=opts.holding)
    print(f"cores: {os.cpu_count()}; {load()}")
    try:
        cost_model(args)
        concurrency_probe(args)
        one, two = paired_blocks(args, opts.blocks, opts.block)
        if opts.plot:
            plot(one, two, opts.block, opts.plot)
        if not opts.skip_full:
            full_runs(args, opts.full_repeats)
    except KeyboardInterrupt:  # the scorers' workers are closed on the way out
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
