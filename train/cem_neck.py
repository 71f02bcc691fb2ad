"""Train a neck policy with the cross-entropy method (report 3.9, Table 1; the original's CEM).

    python -m train.cem_neck --holding left --out runs/left      # Table 1, all cores
    python -m train.cem_neck --holding left --out runs/left --resume

One generation: the optimiser proposes ``batch_size`` parameter vectors; every candidate (and
the current mean, logged as ``mu_score``) plays the **same** ``episodes`` seeded episodes
(paired evaluation; the original drew fresh unseeded episodes); all candidates x episodes run
in lockstep through the batched kinematic planner (:mod:`stick_mj.analysis.neck_episodes`), split by candidate over
``workers`` processes. The episode goals of generation ``g`` come from the seed sequence
``(seed, 1, g)`` and the planner's samples from ``(seed, 2, g)``, so they do not depend on the
number of workers, and a run resumed from a checkpoint (which holds the optimiser's mean,
sigma and generator state) ends with the same weights as one never interrupted.

Outputs in ``--out``: ``log.csv`` and ``log.rrd`` (per generation: best, mean, elite mean,
mu score, sigma), ``checkpoint.json`` (every ``checkpoint_every`` generations, at the end and
on Ctrl-C) and ``{holding}.safetensors``, the final mean scored on ``validation_episodes``
held-out seeded episodes.
"""

from __future__ import annotations

import os

import train

if __name__ == "__main__":  # before the imports below: a signal while numpy and MuJoCo load
    train.exit_on_signals("train.cem_neck")

# one BLAS thread per process: the parallelism is the worker processes
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import csv  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from multiprocessing.connection import Connection  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from stick_mj.analysis.neck_episodes import EpisodeConfig, NeckEvaluator  # noqa: E402
from stick_mj.infra import interrupt  # noqa: E402
from stick_mj.infra.atomic import write_text  # noqa: E402
from stick_mj.infra.exceptions import PolicyError, field_error  # noqa: E402
from stick_mj.infra.interrupt import worker_signals  # noqa: E402
from stick_mj.infra.io_policy import SEED_RANGE, WORKERS_RANGE, make_output_dir  # noqa: E402
from stick_mj.infra.jsonfile import read_json  # noqa: E402
from stick_mj.planning.cem import CEM  # noqa: E402
from stick_mj.planning.neck_policy import ACTIVATIONS, HOLDING_SIDES, NeckPolicy, arm_lengths, n_params  # noqa: E402
from stick_mj.world.agents import load_agent  # noqa: E402
from train import arguments  # noqa: E402
from train.arguments import Range, arg  # noqa: E402

CHECKPOINT_FORMAT = "stick_mj.cem_checkpoint/1"
INITS = ("uniform", "zeros")
LOG_FIELDS = ("generation", "best", "mean", "elite_mean", "mu_score", "sigma", "seconds")


@dataclass
class Args:
    """Training arguments. Defaults: report Table 1 and the original's episode (``examples/reach_ohc_nn_ceo.rs``)."""

    holding: str = arg("left", "which hand holds the pivot: left or right", choices=HOLDING_SIDES)
    generations: int = arg(500, "CEM generations", range=Range(1, 1_000_000))
    batch_size: int = arg(50, "candidates per generation", range=Range(2, 10_000))
    episodes: int = arg(20, "episodes per candidate per generation (shared goals)", range=Range(1, 10_000))
    ticks: int = arg(200, "planner ticks per episode", range=Range(1, 100_000))
    elite_frac: float = arg(0.25, "fraction of the batch kept as elites", range=Range(0, 1, lo_open=True))
    initial_std: float = arg(1.0, "initial sigma of every parameter", range=Range(0, 1e3, lo_open=True))
    noise_factor: float = arg(1.0, "extra sigma noise_factor / (generation + 1)", range=Range(0, 1e3))
    samples: int = arg(10_000, "NPRS samples per arm (shared by the batch)", range=Range(1, 1_000_000))
    activation: str = arg("leaky_relu", "leaky_relu (0.1, the original) or relu", choices=tuple(ACTIVATIONS))
    init: str = arg("uniform", "initial mean: uniform (the original's U[0, 1)) or zeros", choices=INITS)
    agent: str = arg("two_arm", "agent preset or JSON file (a two-arm couple)")
    workers: int = arg(min(os.cpu_count() or 1, WORKERS_RANGE[1]), "worker processes (default: all cores)",
                       range=Range(*WORKERS_RANGE))
    seed: int = arg(0, "seed of the optimiser, the goals and the planner", range=Range(*SEED_RANGE))
    out: Path = arg(Path("runs/cem_neck"), "directory for weights, logs, checkpoints")
    resume: bool = arg(False, "continue from OUT/checkpoint.json")
    checkpoint_every: int = arg(25, "generations between checkpoints", range=Range(1, 1_000_000))
    validation_episodes: int = arg(200, "held-out episodes scoring the final mean", range=Range(1, 100_000))
    progress: bool = arg(True, "show a progress bar (--no-progress to hide)")


# arguments a resumed run may change; every other one must match the checkpoint
RESUMABLE = {"generations", "workers", "out", "resume", "checkpoint_every", "progress"}


def parse_args(argv: list[str] | None = None) -> tuple[Args, set[str]]:
    """The dataclass from the command line, and the names of the flags that were given."""
    return arguments.parse(Args, "python -m train.cem_neck", __doc__.split("\n\n")[0], argv)


def check_args(args: Args) -> None:
    """Every argument within its documented range and choices (:mod:`train.arguments`)."""
    arguments.check(args, "train.cem_neck")


def args_to_json(args: Args) -> dict:
    return arguments.to_dict(args)


def policy_args(args: Args) -> dict:
    """The training arguments a weights file records: all but the output folder, a local path
    that says nothing about the network."""
    return {k: v for k, v in args_to_json(args).items() if k != "out"}


# --- evaluation, in the main process or in workers ----------------------------------------

def make_evaluator(args: Args) -> NeckEvaluator:
    return NeckEvaluator(load_agent(args.agent), args.holding, args.activation,
                         EpisodeConfig(ticks=args.ticks, samples=args.samples))


def _serve(conn: Connection, evaluator: NeckEvaluator, parent_end: Connection) -> None:
    """A worker: score each ``(thetas, episode_seed, sample_seed, n_episodes)`` it is sent
    until it is sent ``None`` or the main process is gone; reply ``(True, scores)`` or
    ``(False, exception)``."""
    worker_signals()  # Ctrl-C and SIGTERM are the main process's to handle
    parent_end.close()  # the fork's copy: with it open, the main process's exit would never reach recv
    try:
        while (job := conn.recv()) is not None:
            try:
                conn.send((True, evaluator.score_seeded(*job)))
            except Exception as exc:  # noqa: BLE001 - handed to the main process, which raises it
                conn.send((False, exc))
    except (EOFError, OSError):  # the main process ended
        pass
    conn.close()


class Scorer:
    """Scores a batch of parameter vectors on one generation's episodes, split over workers.

    ``workers - 1`` persistent processes are forked once, each with a copy of the evaluator
    (so its planner caches survive between generations); the main process scores one share
    itself. A generation sends each worker only its share of the parameters and the seeds
    (a few tens of kB through a pipe) and reads back its scores: no pool, no queue threads.
    """

    def __init__(self, args: Args):
        self.args = args
        self.evaluator = make_evaluator(args)
        self.workers: list[tuple[multiprocessing.process.BaseProcess, Connection]] = []
        ctx = multiprocessing.get_context("fork")  # workers start in milliseconds, modules shared
        try:
            for _ in range(args.workers - 1):
                mine, theirs = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(theirs, self.evaluator, mine), daemon=True)
                proc.start()
                theirs.close()
                self.workers.append((proc, mine))
        except BaseException:  # an interrupt while forking: stop the ones started
            self.close()
            raise

    def __call__(self, thetas: np.ndarray, episode_seed: list[int], sample_seed: list[int],
                 n_episodes: int) -> np.ndarray:
        chunks = np.array_split(thetas, min(len(self.workers) + 1, len(thetas)))
        # the main process takes the first (never smaller) share: the workers' shares start
        # a pipe send and a wake-up later
        sent = [conn for _, conn in self.workers[: len(chunks) - 1]]
        for conn, chunk in zip(sent, chunks[1:], strict=True):
            conn.send((chunk, episode_seed, sample_seed, n_episodes))
        scores = [self.evaluator.score_seeded(chunks[0], episode_seed, sample_seed, n_episodes)]
        for conn in sent:
            ok, result = conn.recv()
            if not ok:
                raise result
            scores.append(result)
        return np.concatenate(scores)

    def close(self) -> None:
        for _, conn in self.workers:
            try:
                conn.send(None)
            except OSError:  # the worker is already gone
                pass
        for proc, conn in self.workers:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
            conn.close()
        self.workers = []


# --- checkpoints and logs -----------------------------------------------------------------

def save_checkpoint(path: Path, args: Args, cem_state: dict, rows: list[dict]) -> None:
    state = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in cem_state.items()}
    rows = [r for r in rows if r["generation"] < cem_state["generation"]]
    write_text(path, json.dumps({"format": CHECKPOINT_FORMAT, "args": args_to_json(args), "cem": state,
                                 "log": rows}))


def load_checkpoint(path: Path) -> dict:
    source = str(path)
    if not path.exists() and not path.is_symlink():
        raise field_error(PolicyError, source, "file", source, "no checkpoint to resume from")
    try:
        data = read_json(path, PolicyError, source)
    except PolicyError as exc:
        raise PolicyError(f"unreadable checkpoint: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise field_error(PolicyError, source, "format", data.get("format") if isinstance(data, dict) else data,
                          f"expected {CHECKPOINT_FORMAT!r}")
    for key, kind, name in (("args", dict, "object"), ("cem", dict, "object"), ("log", list, "list")):
        if key not in data:
            raise field_error(PolicyError, source, key, None, "missing")
        if not isinstance(data[key], kind):
            raise field_error(PolicyError, source, key, data[key], f"must be a JSON {name}")
    for i, row in enumerate(data["log"]):
        if not isinstance(row, dict) or set(row) != set(LOG_FIELDS) or isinstance(row["generation"], bool) \
                or not isinstance(row["generation"], int):
            raise field_error(PolicyError, source, f"log[{i}]", row, f"must be a row of {', '.join(LOG_FIELDS)}")
    return data


def checkpoint_cem(state: dict, size: int, source: str) -> CEM:
    """The optimiser a checkpoint holds, checked: ``size`` finite means and positive finite sigmas."""
    try:
        cem = CEM.from_state_dict(state)
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise field_error(PolicyError, source, "cem", type(exc).__name__, f"not an optimiser state ({exc})") from None
    if cem.mu.shape != (size,) or cem.sigma.shape != (size,):
        raise field_error(PolicyError, source, "cem.mu", cem.mu.size, f"the network needs {size}")
    if not (np.all(np.isfinite(cem.mu)) and np.all(np.isfinite(cem.sigma)) and np.all(cem.sigma >= 0)):
        raise field_error(PolicyError, source, "cem", "mu/sigma", "must be finite (sigma non-negative)")
    if cem.generation < 0:
        raise field_error(PolicyError, source, "cem.generation", cem.generation, "must be non-negative")
    return cem


def resumed_args(args: Args, given: set[str], checkpoint: dict, source: str) -> Args:
    """The checkpoint's arguments, with the ones a resumed run may change taken from the command line."""
    return arguments.resumed(args, given, checkpoint["args"], RESUMABLE, source)


class CsvLog:
    """``log.csv``, rewritten atomically after every generation from a buffer that each row
    is formatted into once: re-formatting every row each time grows with the run (2.2 ms
    for 500 rows, against 0.6 ms per write for the file itself)."""

    def __init__(self, path: Path, rows: list[dict]):
        self.path = path
        self.buffer = io.StringIO()
        self.writer = csv.DictWriter(self.buffer, fieldnames=LOG_FIELDS, lineterminator="\n")
        self.writer.writeheader()
        self.writer.writerows(rows)

    def append(self, row: dict) -> None:
        self.writer.writerow(row)

    def write(self) -> None:
        write_text(self.path, self.buffer.getvalue())


class RerunLog:
    """Per-generation scalars to an .rrd file (written beside, renamed on close)."""

    def __init__(self, path: Path, app: str):
        import rerun as rr

        self.rr = rr
        self.path = path
        self.tmp = path.with_name(f".{path.name}.partial")
        self.rec = rr.RecordingStream(app)
        self.rec.save(str(self.tmp))

    def log(self, row: dict) -> None:
        self.rec.set_time("generation", sequence=int(row["generation"]))
        for key in ("best", "mean", "elite_mean", "mu_score", "sigma"):
            self.rec.log(f"cem/{key}", self.rr.Scalars(float(row[key])))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
        os.replace(self.tmp, self.path)


# --- the loop -----------------------------------------------------------------------------

def initial_cem(args: Args, size: int) -> CEM:
    """The optimiser of a new run over ``size`` network parameters."""
    if args.init == "uniform":
        mu0 = np.random.default_rng([args.seed, 0]).uniform(0.0, 1.0, size)  # the original's U[0, 1)
    else:
        mu0 = np.zeros(size)
    return CEM(mu0, args.initial_std, elite_frac=args.elite_frac, noise_factor=args.noise_factor,
               batch_size=args.batch_size, seed=args.seed)


def train(args: Args, given: set[str] | None = None) -> NeckPolicy:
    """Run (or resume) one training; write the outputs into ``args.out``; return the policy."""
    given = set() if given is None else given
    checkpoint_path = args.out / "checkpoint.json"
    rows: list[dict] = []
    if args.resume:
        checkpoint = load_checkpoint(checkpoint_path)
        args = resumed_args(args, given, checkpoint, str(checkpoint_path))
    check_args(args)
    agent = load_agent(args.agent)
    hl, rl = arm_lengths(agent, args.holding)
    size = n_params(len(hl) + len(rl) + 2)
    if args.resume:
        cem = checkpoint_cem(checkpoint["cem"], size, str(checkpoint_path))
        rows = [r for r in checkpoint["log"] if r["generation"] < cem.generation]
    else:
        cem = initial_cem(args, size)
    make_output_dir(args.out, "--out")

    scorer = Scorer(args)
    try:
        return _run(args, cem, rows=rows, scorer=scorer, checkpoint_path=checkpoint_path, hl=hl, rl=rl)
    finally:
        scorer.close()  # also on an error or an interrupt: no worker is left running


def _run(args: Args, cem: CEM, *, rows: list[dict], scorer: Scorer, checkpoint_path: Path,
         hl: tuple[float, ...], rl: tuple[float, ...]) -> NeckPolicy:
    from tqdm import tqdm

    rerun_log = RerunLog(args.out / "log.rrd", f"stick_mj_cem_neck_{args.holding}")
    state = cem.state_dict()
    bar = tqdm(total=args.generations, initial=cem.generation, desc=f"cem {args.holding}", unit="gen",
               disable=not args.progress, dynamic_ncols=True)
    try:
        for row in rows:
            rerun_log.log(row)
        csv_log = CsvLog(args.out / "log.csv", rows)
        while cem.generation < args.generations:
            g = cem.generation
            state = cem.state_dict()  # what Ctrl-C saves: the run as of the last whole generation
            start = time.perf_counter()
            thetas = cem.ask()
            scores = scorer(np.vstack([thetas, cem.mu[None]]), [args.seed, 1, g], [args.seed, 2, g], args.episodes)
            stats = cem.tell(thetas, scores[:-1])
            rows.append({"generation": g, "best": stats.best, "mean": stats.mean, "elite_mean": stats.elite_mean,
                         "mu_score": float(scores[-1]), "sigma": stats.sigma,
                         "seconds": round(time.perf_counter() - start, 4)})
            state = cem.state_dict()  # before the log shows the generation: a Ctrl-C from now on keeps it
            rerun_log.log(rows[-1])
            csv_log.append(rows[-1])
            csv_log.write()
            bar.update(1)
            bar.set_postfix(best=f"{stats.best:.0f}", mean=f"{stats.mean:.0f}", mu=f"{scores[-1]:.0f}")
            if cem.generation % args.checkpoint_every == 0:
                save_checkpoint(checkpoint_path, args, state, rows)
    except KeyboardInterrupt:
        save_checkpoint(checkpoint_path, args, state, rows)
        scorer.close()
        print(f"interrupted: checkpoint at generation {state['generation']} in {checkpoint_path}", file=sys.stderr)
        raise
    finally:
        bar.close()
        rerun_log.close()
    save_checkpoint(checkpoint_path, args, cem.state_dict(), rows)
    validation = scorer.evaluator.score_seeded(cem.mu[None], [args.seed, 3], [args.seed, 4],
                                               args.validation_episodes)
    scorer.close()
    policy = NeckPolicy(args.holding, hl, rl, cem.mu, args.activation, seed=args.seed, score=float(validation[0]),
                        training_args=policy_args(args))
    policy.save(args.out / f"{args.holding}.safetensors")
    return policy


def main(argv: list[str] | None = None) -> int:
    start = time.perf_counter()

    def job() -> tuple[Args, NeckPolicy]:
        args, given = parse_args(argv)
        return args, train(args, given)

    def report(args: Args, policy: NeckPolicy) -> str:
        return (f"wrote {args.out / (policy.holding + '.safetensors')}: validation score {policy.score:.1f} "
                f"in {time.perf_counter() - start:.1f} s")

    # SIGTERM as Ctrl-C: checkpoint saved, workers stopped
    return arguments.run_and_report("train.cem_neck", job, report)


if __name__ == "__main__":
    interrupt.exit_now(main())
