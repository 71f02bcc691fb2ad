"""Train a neck policy with the cross-entropy method (report 3.9, Table 1; the original's CEM).

    python -m train.cem_neck --holding left --out runs/left      # Table 1, all cores
    python -m train.cem_neck --holding left --out runs/left --resume

One generation: the optimiser proposes ``batch_size`` parameter vectors; every candidate (and
the current mean, logged as ``mu_score``) plays the **same** ``episodes`` seeded episodes
(paired evaluation; the original drew fresh unseeded episodes); all candidates x episodes run
in lockstep through the batched kinematic planner (:mod:`stick_mj.neck_episodes`), split by candidate over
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

# one BLAS thread per process: the parallelism is the worker processes
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import csv  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from multiprocessing.connection import Connection  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from stick_mj import interrupt  # noqa: E402
from stick_mj.agents import load_agent  # noqa: E402
from stick_mj.atomic import write_text  # noqa: E402
from stick_mj.cem import CEM  # noqa: E402
from stick_mj.exceptions import PolicyError, StickMjError, field_error, one_line  # noqa: E402
from stick_mj.interrupt import worker_signals  # noqa: E402
from stick_mj.io_policy import SEED_RANGE, WORKERS_RANGE, make_output_dir  # noqa: E402
from stick_mj.jsonfile import read_json  # noqa: E402
from stick_mj.neck_episodes import EpisodeConfig, NeckEvaluator  # noqa: E402
from stick_mj.policy import ACTIVATIONS, HOLDING_SIDES, NeckPolicy, arm_lengths, n_params  # noqa: E402
from train import arguments  # noqa: E402

CHECKPOINT_FORMAT = "stick_mj.cem_checkpoint/1"
INITS = ("uniform", "zeros")
LOG_FIELDS = ("generation", "best", "mean", "elite_mean", "mu_score", "sigma", "seconds")


@dataclass
class Args:
    """Training arguments. Defaults: report Table 1 and the original's episode (``examples/reach_ohc_nn_ceo.rs``)."""

    holding: str = field(default="left", metadata={"help": "which hand holds the pivot: left or right"})
    generations: int = field(default=500, metadata={"help": "CEM generations"})
    batch_size: int = field(default=50, metadata={"help": "candidates per generation"})
    episodes: int = field(default=20, metadata={"help": "episodes per candidate per generation (shared goals)"})
    ticks: int = field(default=200, metadata={"help": "planner ticks per episode"})
    elite_frac: float = field(default=0.25, metadata={"help": "fraction of the batch kept as elites"})
    initial_std: float = field(default=1.0, metadata={"help": "initial sigma of every parameter"})
    noise_factor: float = field(default=1.0, metadata={"help": "extra sigma noise_factor / (generation + 1)"})
    samples: int = field(default=10_000, metadata={"help": "NPRS samples per arm (shared by the batch)"})
    activation: str = field(default="leaky_relu", metadata={"help": "leaky_relu (0.1, the original) or relu"})
    init: str = field(default="uniform", metadata={"help": "initial mean: uniform (the original's U[0, 1)) or zeros"})
    agent: str = field(default="two_arm", metadata={"help": "agent preset or JSON file (a two-arm couple)"})
    workers: int = field(default=os.cpu_count() or 1, metadata={"help": "worker processes (default: all cores)"})
    seed: int = field(default=0, metadata={"help": "seed of the optimiser, the goals and the planner"})
    out: Path = field(default=Path("runs/cem_neck"), metadata={"help": "directory for weights, logs, checkpoints"})
    resume: bool = field(default=False, metadata={"help": "continue from OUT/checkpoint.json"})
    checkpoint_every: int = field(default=25, metadata={"help": "generations between checkpoints"})
    validation_episodes: int = field(default=200, metadata={"help": "held-out episodes scoring the final mean"})
    progress: bool = field(default=True, metadata={"help": "show a progress bar (--no-progress to hide)"})


INT_RANGES = {"generations": (1, 1_000_000), "batch_size": (2, 10_000), "episodes": (1, 10_000),
              "ticks": (1, 100_000), "samples": (1, 1_000_000), "workers": WORKERS_RANGE,
              "seed": SEED_RANGE, "checkpoint_every": (1, 1_000_000), "validation_episodes": (1, 100_000)}
"""Ranges of the whole-number arguments (closed)."""
FLOAT_RANGES = {"elite_frac": (0.0, 1.0, True), "initial_std": (0.0, 1e3, True), "noise_factor": (0.0, 1e3, False)}
"""Ranges of the real arguments: (lo, hi, whether lo is excluded)."""

# arguments a resumed run may change; every other one must match the checkpoint
RESUMABLE = {"generations", "workers", "out", "resume", "checkpoint_every", "progress"}


def parse_args(argv: list[str] | None = None) -> tuple[Args, set[str]]:
    """The dataclass from the command line, and the names of the flags that were given."""
    return arguments.parse(Args, "python -m train.cem_neck", __doc__.split("\n\n")[0], argv)


def check_args(args: Args) -> None:
    def bad(name: str, why: str) -> StickMjError:
        return field_error(PolicyError, "train.cem_neck", "--" + name.replace("_", "-"), getattr(args, name), why)

    if args.holding not in HOLDING_SIDES:
        raise bad("holding", "must be left or right")
    if args.init not in INITS:
        raise bad("init", f"must be one of {', '.join(INITS)}")
    if args.activation not in ACTIVATIONS:
        raise bad("activation", f"must be one of {', '.join(ACTIVATIONS)}")
    for name, (lo, hi) in INT_RANGES.items():
        value = getattr(args, name)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise bad(name, f"must be a whole number from {lo} to {hi}")
    for name, (lo, hi, lo_open) in FLOAT_RANGES.items():
        value = getattr(args, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value <= hi \
                or not (lo < value if lo_open else lo <= value):
            raise bad(name, f"must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    if not isinstance(args.agent, str):
        raise bad("agent", "must be a preset name or a file")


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
    return CEM(mu0, args.initial_std, args.elite_frac, args.noise_factor, args.batch_size, args.seed)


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
        return _run(args, cem, rows, scorer, checkpoint_path, hl, rl)
    finally:
        scorer.close()  # also on an error or an interrupt: no worker is left running


def _run(args: Args, cem: CEM, rows: list[dict], scorer: Scorer, checkpoint_path: Path,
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
    with interrupt.handled():  # SIGTERM as Ctrl-C: checkpoint saved, workers stopped
        try:
            args, given = parse_args(argv)
            start = time.perf_counter()
            policy = train(args, given)
        except StickMjError as exc:
            print(f"train.cem_neck: error: {one_line(str(exc))}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:
            return interrupt.exit_code(exc)
    print(f"wrote {args.out / (policy.holding + '.safetensors')}: validation score {policy.score:.1f} "
          f"in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    interrupt.exit_now(main())
