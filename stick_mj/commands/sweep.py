"""Sweeps: a grid of runs (configurations x routes x grip options x motor noise x controller
overrides x move budgets x backends x seeds), its append-only ``runs.csv``, resume and report.

A sweep is a JSON file (``stick-mj experiment --sweep FILE``, read by :func:`load_sweep`) or the
command's flags (:func:`report_sweep`, the report's grid); the grid is the product of its lists.
A run is named by its key (:attr:`~stick_mj.commands.experiment.Job.key`) and seeded by its own
seed, never by its place in a queue; its row is appended to ``DIR/runs.csv`` as it ends, so
``--resume`` goes on where an interrupted sweep stopped, and the tables and the figure are made
from ``runs.csv`` alone (``--report DIR``). The file's fields, resume, failures and the engines:
docs/experiments.md, "Sweeps: grids, resume, Ray".
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from stick_mj.commands.experiment import (
    BACKENDS,
    CONFIGS,
    RUN_FIELDS,
    Config,
    Job,
    Settings,
    format_row,
    parse_overrides,
    parse_row,
    write_tables,
)
from stick_mj.infra.atomic import write_text
from stick_mj.infra.exceptions import PlannerError, StickMjError, SweepError, field_error, one_line
from stick_mj.infra.io_policy import (
    SEED_RANGE,
    SEEDS_RANGE,
    TICKS_RANGE,
    check_name,
    check_number,
    check_output,
    make_output_dir,
)
from stick_mj.infra.jsonfile import read_json
from stick_mj.world.grips import GRIPS_OF_LIMIT, limit_problem

GRID_FIELDS = ("configs", "route", "backend", "seeds", "grip", "grip_torque", "grip_force", "motor_noise",
               "overrides", "move_budget")
INFO_FIELDS = ("command", "notes")
"""Keys of a sweep file besides the grid: ``sweep.json`` keeps the command that wrote it and
its notes (configurations left out)."""
NOISE_RANGE = (0.0, 1e3)
MAX_RUNS = 100_000
"""Most runs of a grid (with the command's flags too): checked on the axes' lengths, before any
run is made (a grid of 10^8 grew memory at 60 MB/s); 10^5 climbs are a day on 100 cores."""
MAX_VALUES = 1000
"""Longest list of a sweep file's field (``seeds``: at most 100,000 seeds)."""
MAX_NOTE_CHARS = 10_000
"""Longest ``command`` or note of a sweep file (``sweep.json`` keeps them)."""
MAX_RUNS_BYTES = 2**28
"""Largest ``runs.csv`` read (``--resume``, ``--report``): 256 MiB, some 500 bytes a row of :data:`MAX_RUNS`."""


@dataclass(frozen=True)
class Sweep:
    """The axes of a grid of runs; :meth:`jobs` is their product."""

    configs: tuple[Config, ...]
    routes: tuple[str, ...] = ("standard",)
    backends: tuple[str, ...] = BACKENDS
    seeds: tuple[int, ...] = tuple(range(20))
    grips: tuple[str, ...] = ("weld",)
    grip_torques: tuple[float | None, ...] = (None,)
    grip_forces: tuple[float | None, ...] = (None,)
    motor_noises: tuple[float, ...] = (0.0,)
    overrides: tuple[tuple[tuple[str, object], ...], ...] = ((),)
    move_budgets: tuple[int, ...] = (1000,)

    def jobs(self) -> list[Job]:
        """Every run, configuration-major (then route, grip options, noise, overrides, budget,
        backend, seed): the order of the tables."""
        settings = [Settings(g, t, f, n, o, m) for g, t, f, n, o, m in itertools.product(
            self.grips, self.grip_torques, self.grip_forces, self.motor_noises, self.overrides, self.move_budgets)]
        return [Job(c, b, s, r, st) for c in self.configs for r in self.routes for st in settings
                for b in self.backends for s in self.seeds]

    def to_json(self) -> dict:
        """The description in the file format; :func:`sweep_from_dict` of it is this sweep."""
        configs = [{"agent": c.agent, "controller": c.controller, "note": c.note,
                    "neck_offset": list(c.neck_offset) if c.neck_offset is not None else None} for c in self.configs]
        n = len(self.seeds)
        return {"configs": configs, "route": list(self.routes), "backend": list(self.backends),
                "seeds": n if self.seeds == tuple(range(n)) else list(self.seeds), "grip": list(self.grips),
                "grip_torque": list(self.grip_torques), "grip_force": list(self.grip_forces),
                "motor_noise": list(self.motor_noises),
                "overrides": [[f"{k}={v!r}" for k, v in o] for o in self.overrides],
                "move_budget": list(self.move_budgets)}

    def describe(self) -> str:
        """Route(s) and seeds in a few words, for the table's header."""
        s = self.seeds
        seeds = f"{s[0]}-{s[-1]}" if s == tuple(range(s[0], s[0] + len(s))) else ", ".join(map(str, s[:10])) + \
            (", ..." if len(s) > 10 else "")
        return f"route {', '.join(self.routes)}, seeds {seeds}"


def _values(data: dict, field: str, source: str, default: tuple) -> list[tuple[str, object]]:
    """``data[field]`` as a list of (field path, value): one value or a list of them."""
    if field not in data:
        return [(field, v) for v in default]
    value = data[field]
    if isinstance(value, list):
        if not 0 < len(value) <= MAX_VALUES:
            raise field_error(SweepError, source, field, f"[{len(value)} values]",
                              f"must be a list of 1 to {MAX_VALUES} values")
        return [(f"{field}[{i}]", v) for i, v in enumerate(value)]
    return [(field, value)]


def _report_configs(names: Sequence[str], source: str, field: str) -> list[Config]:
    known = {c.controller for c in CONFIGS} | {c.label for c in CONFIGS}
    for name in names:
        if name not in known:
            raise field_error(PlannerError if source.startswith("--") else SweepError, source, field, name,
                              f"not in the experiment (known: {', '.join(sorted(known))})")
    return [c for c in CONFIGS if c.controller in names or c.label in names]


def _config_objects(item: dict, source: str, field: str) -> list[Config]:
    extra = set(item) - {"agent", "controller", "note", "neck_offset"}
    if extra:
        raise field_error(SweepError, source, f"{field}.{sorted(extra)[0]}", item[sorted(extra)[0]],
                          "unknown key (known: agent, controller, note, neck_offset)")
    axes = {}
    for key in ("agent", "controller"):
        if key not in item:
            raise field_error(SweepError, source, field, item, f"needs {key!r}")
        axes[key] = [check_name(v, SweepError, source, path) for path, v in _values(item, key, source, ())]
    if len(axes["agent"]) * len(axes["controller"]) > MAX_RUNS:
        raise field_error(SweepError, source, field, f"{len(axes['agent'])} x {len(axes['controller'])}",
                          f"more than {MAX_RUNS} configurations")
    note = check_name(item["note"], SweepError, source, f"{field}.note") if item.get("note") else ""
    offset = item.get("neck_offset")
    if offset is not None:
        if not isinstance(offset, list) or len(offset) != 2:
            raise field_error(SweepError, source, f"{field}.neck_offset", offset, "must be [x, z] in m or null")
        offset = tuple(check_number(v, SweepError, source=source, field=f"{field}.neck_offset", bounds=(-10.0, 10.0),
                                    unit="m") for v in offset)
    return [Config(a, c, note, offset) for a in axes["agent"] for c in axes["controller"]]


def _grip_limit(value: object, source: str, field: str, name: str) -> float | None:
    problem = None if value is None else limit_problem(name, value)
    if problem:
        raise field_error(SweepError, source, field, value, problem)
    return None if value is None else float(value)


def _whole(value: object, source: str, field: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise field_error(SweepError, source, field, value, f"must be a whole number from {lo} to {hi}")
    return value


def _overrides(value: object, source: str, field: str) -> tuple[tuple[str, object], ...]:
    if isinstance(value, dict):
        return tuple((check_name(k, SweepError, source, f"{field}.key"), v) for k, v in value.items())
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        try:
            return parse_overrides(value)
        except PlannerError:
            raise field_error(SweepError, source, field, value, "items must be KEY=VALUE") from None
    raise field_error(SweepError, source, field, value, "must be an object of controller options or KEY=VALUE items")


def sweep_from_dict(data: object, source: str) -> Sweep:
    """A :class:`Sweep` from a decoded sweep file, every field checked (one-line
    :class:`SweepError` naming ``source``, the field and the value)."""
    if not isinstance(data, dict):
        raise field_error(SweepError, source, "file", type(data).__name__, "must be a JSON object")
    for key in data:
        if key not in GRID_FIELDS + INFO_FIELDS:
            raise field_error(SweepError, source, key, data[key], f"unknown field (known: {', '.join(GRID_FIELDS)})")
    _check_info(data, source)
    configs: list[Config] = []
    raw = data.get("configs", [c.label for c in CONFIGS])
    if not isinstance(raw, list) or not raw:
        raise field_error(SweepError, source, "configs", raw, "must be a non-empty list")
    if len(raw) > MAX_VALUES:
        raise field_error(SweepError, source, "configs", f"[{len(raw)} values]", f"must be at most {MAX_VALUES}")
    for i, item in enumerate(raw):
        if isinstance(item, str):
            configs += _report_configs([item], source, f"configs[{i}]")
        elif isinstance(item, dict):
            configs += _config_objects(item, source, f"configs[{i}]")
        else:
            raise field_error(SweepError, source, f"configs[{i}]", item, "must be a configuration label or an object")
    seeds_raw = data.get("seeds", 20)
    if isinstance(seeds_raw, list):
        if len(seeds_raw) > SEEDS_RANGE[1]:
            raise field_error(SweepError, source, "seeds", f"[{len(seeds_raw)} seeds]",
                              f"must be at most {SEEDS_RANGE[1]} seeds")
        seeds = tuple(_whole(v, source, f"seeds[{i}]", *SEED_RANGE) for i, v in enumerate(seeds_raw))
        if not seeds or len(set(seeds)) != len(seeds):
            raise field_error(SweepError, source, "seeds", seeds_raw, "must be distinct seeds, at least one")
    else:
        seeds = tuple(range(_whole(seeds_raw, source, "seeds", *SEEDS_RANGE)))
    backends = []
    for path, b in _values(data, "backend", source, BACKENDS):
        if b not in BACKENDS:
            raise field_error(SweepError, source, path, b, f"must be one of {', '.join(BACKENDS)}")
        backends.append(b)
    one_set = isinstance(data.get("overrides"), dict)  # one set of options, or a list of sets
    override_sets = [("overrides", data["overrides"])] if one_set else _values(data, "overrides", source, ({},))
    sweep = Sweep(
        configs=tuple(configs),
        routes=tuple(check_name(v, SweepError, source, p) for p, v in _values(data, "route", source, ("standard",))),
        backends=tuple(backends), seeds=seeds,
        grips=tuple(check_name(v, SweepError, source, p) for p, v in _values(data, "grip", source, ("weld",))),
        grip_torques=tuple(_grip_limit(v, source, p, "grip_torque")
                           for p, v in _values(data, "grip_torque", source, (None,))),
        grip_forces=tuple(_grip_limit(v, source, p, "grip_force")
                          for p, v in _values(data, "grip_force", source, (None,))),
        motor_noises=tuple(check_number(v, SweepError, source=source, field=p, bounds=NOISE_RANGE, unit="N m")
                           for p, v in _values(data, "motor_noise", source, (0.0,))),
        overrides=tuple(_overrides(v, source, p) for p, v in override_sets),
        move_budgets=tuple(_whole(v, source, p, *TICKS_RANGE)
                           for p, v in _values(data, "move_budget", source, (1000,))),
    )
    for field, values in (("backend", sweep.backends), ("route", sweep.routes), ("grip", sweep.grips),
                          ("grip_torque", sweep.grip_torques), ("grip_force", sweep.grip_forces),
                          ("motor_noise", sweep.motor_noises), ("overrides", sweep.overrides),
                          ("move_budget", sweep.move_budgets)):
        if len({repr(v) for v in values}) != len(values):
            raise field_error(SweepError, source, field, data.get(field), "lists a value twice")
    check_sweep(sweep, source)
    return sweep


def _check_info(data: dict, source: str) -> None:
    """``command`` a line of text, ``notes`` a list of them (``sweep.json``'s information)."""
    command, notes = data.get("command", ""), data.get("notes", [])
    for field, text in [("command", command)] + [(f"notes[{i}]", n) for i, n in
                                                  enumerate(notes if isinstance(notes, list) else [])]:
        if not isinstance(text, str) or not text.isprintable() or len(text) > MAX_NOTE_CHARS:
            raise field_error(SweepError, source, field, text,
                              f"must be printable text of at most {MAX_NOTE_CHARS} characters")
    if not isinstance(notes, list) or len(notes) > MAX_VALUES:
        raise field_error(SweepError, source, "notes", notes, f"must be a list of at most {MAX_VALUES} notes")


def check_size(sweep: Sweep, source: str) -> None:
    """At most :data:`MAX_RUNS` runs, counted on the axes (no run is made to count them)."""
    axes = {"configs": sweep.configs, "route": sweep.routes, "backend": sweep.backends, "seeds": sweep.seeds,
            "grip": sweep.grips, "grip_torque": sweep.grip_torques, "grip_force": sweep.grip_forces,
            "motor_noise": sweep.motor_noises, "overrides": sweep.overrides, "move_budget": sweep.move_budgets}
    runs = math.prod(len(v) for v in axes.values())
    if runs > MAX_RUNS:
        sizes = " x ".join(f"{len(v)} {k}" for k, v in axes.items() if len(v) > 1)
        raise field_error(SweepError, source, "grid", sizes, f"is {runs} runs, more than the {MAX_RUNS} allowed")


def load_sweep(path: str | Path) -> Sweep:
    """The sweep of the JSON file ``path`` (:func:`sweep_from_dict`)."""
    return sweep_from_dict(read_json(path, SweepError, str(path)), str(path))


def check_sweep(sweep: Sweep, source: str) -> None:
    """Every route, agent, controller, grip option and override of ``sweep`` is valid, and no
    run is in it twice; else a one-line :class:`SweepError`, before any run starts."""
    from stick_mj.climbers.registry import check_climber, climber_options, climbs_stances
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import check_followable, load_route

    check_size(sweep, source)

    def named(field: str, call):
        try:
            return call()
        except SweepError:
            raise
        except StickMjError as exc:
            raise SweepError(one_line(f"{source}: {field}: {exc}")) from None

    routes = [named(f"route[{i}]", lambda r=route: load_route(r)) for i, route in enumerate(sweep.routes)]
    for g, t, f in itertools.product(sweep.grips, sweep.grip_torques, sweep.grip_forces):
        named("grip", lambda g=g, t=t, f=f: Settings(g, t, f).scene_options())
        for name, value in (("grip_torque", t), ("grip_force", f)):
            if value is not None and g not in GRIPS_OF_LIMIT[name]:
                raise field_error(SweepError, source, name, value, f"applies to grip "
                                  f"{' or '.join(GRIPS_OF_LIMIT[name])} only (the grid pairs it with grip {g})")
    agents = {}
    for i, c in enumerate(sweep.configs):
        agent = agents.get(c.agent) or named(f"configs[{i}].agent", lambda c=c: load_agent(c.agent))
        agents[c.agent] = agent
        # what a run would refuse before its first tick (the registry's checks)
        named(f"configs[{i}].controller", lambda c=c, a=agent: climber_options(c.controller, a))
        for j, route in enumerate(routes):
            named(f"configs[{i}] on route[{j}]", lambda c=c, a=agent, r=route: check_climber(c.controller, a, r))
            if not climbs_stances(agent, route):
                named(f"configs[{i}] on route[{j}]", lambda a=agent, r=route: check_followable(a, r))
        for k, o in enumerate(sweep.overrides):
            named(f"overrides[{k}] for {c.label}",
                  lambda c=c, a=agent, o=o: climber_options(c.controller, a, dict(o)))
    keys: dict[str, Job] = {}
    for job in sweep.jobs():
        if job.key in keys:
            raise field_error(SweepError, source, "configs", job.config.label, "the same run is in the grid twice")
        keys[job.key] = job


def report_sweep(seeds: int, route: str, controllers: Sequence[str] | None = None,
                 backends: Sequence[str] | None = None, settings: Settings | None = None) -> tuple[Sweep, list[str]]:
    """The report's grid from ``stick-mj experiment``'s flags, and notes on configurations
    left out. ``controllers`` filters by controller name or configuration label; without it a
    configuration whose controller cannot be made (no shipped networks) is left out with a
    note, with it that is an error."""
    from stick_mj.world.agents import load_agent

    if seeds < 1:
        raise field_error(PlannerError, "--seeds", "seeds", seeds, "must be at least 1")
    settings = settings or Settings()
    settings.scene_options()  # bad grip values fail here, not in every worker
    if isinstance(settings.move_budget, bool) or not isinstance(settings.move_budget, int) \
            or settings.move_budget < 1:
        raise field_error(PlannerError, "--move-budget", "move_budget", settings.move_budget, "must be at least 1")
    backends = list(backends or BACKENDS)
    for b in backends:
        if b not in BACKENDS:
            raise field_error(PlannerError, "--backends", "backend", b, f"must be one of {', '.join(BACKENDS)}")
    configs = _report_configs(controllers, "--controllers", "controller") if controllers else list(CONFIGS)
    from stick_mj.climbers.registry import check_climber, climber_options
    from stick_mj.world.routes import load_route

    route_file = load_route(route)
    notes, chosen = [], []
    for c in configs:
        try:
            agent = load_agent(c.agent)
            check_climber(c.controller, agent, route_file)
        except StickMjError as exc:
            if controllers and c.label in controllers:
                raise
            notes.append(f"left out {c.label}: {exc}")
            continue
        try:
            climber_options(c.controller, agent)  # cem: the shipped networks must load
        except StickMjError as exc:
            if controllers:
                raise
            notes.append(f"left out {c.label}: {exc}")
            continue
        climber_options(c.controller, agent, dict(settings.overrides))  # a bad --set fails here, for any config
        chosen.append(c)
    s = settings
    sweep = Sweep(tuple(chosen), (route,), tuple(dict.fromkeys(backends)), tuple(range(seeds)), (s.grip,),
                  (s.grip_torque,), (s.grip_force,), (s.motor_noise,), (s.overrides,), (s.move_budget,))
    check_size(sweep, "--seeds")
    return sweep, notes


# --- runs.csv -------------------------------------------------------------------------------


def _header() -> bytes:
    return (",".join(RUN_FIELDS) + "\n").encode()


def read_runs(data: bytes, source: str, keys: frozenset[str] | None = None) -> tuple[list[dict], int]:
    """The rows of a ``runs.csv``'s bytes and the length of its whole lines (a last line
    without its line break is a write cut short by a crash: not a row). A wrong header, a
    malformed line or (given the grid's ``keys``) a run of another grid is a one-line
    :class:`SweepError` naming the file and the line."""
    whole = data.rfind(b"\n") + 1
    if not data:
        return [], 0
    if not data.startswith(_header()):
        first = data.split(b"\n", 1)[0].decode("utf-8", "replace")
        raise field_error(SweepError, source, "header", first,
                          "is not the header of this version's runs.csv (written by another version?)")
    try:
        text = data[len(_header()):whole].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise field_error(SweepError, source, "file", source, f"not UTF-8: {exc}") from None
    rows = []
    for n, cells in enumerate(csv.reader(io.StringIO(text)), start=2):
        if len(cells) != len(RUN_FIELDS):
            raise field_error(SweepError, f"{source}:{n}", "cells", len(cells), f"must be {len(RUN_FIELDS)}")
        rows.append(parse_row(dict(zip(RUN_FIELDS, cells, strict=True)), f"{source}:{n}"))
        if keys is not None and rows[-1]["key"] not in keys:
            raise field_error(SweepError, f"{source}:{n}", "key", rows[-1]["key"],
                              "is not a run of this sweep (runs.csv of another grid?)")
    return rows, whole


class RunsLog:
    """``runs.csv`` open for appending, locked against a second sweep into the same folder.

    New (or empty): its header is written. Existing with runs: only with ``resume``, which
    cuts a partial last line off; :attr:`rows` are the runs already there."""

    def __init__(self, path: Path, resume: bool, keys: frozenset[str] | None = None):
        self.path = check_output(path)
        source = str(path)
        try:
            self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o666)
        except OSError as exc:
            raise field_error(SweepError, source, "path", source, f"cannot open: {exc.strerror or exc}") from None
        try:
            try:
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise field_error(SweepError, source, "path", source, "is in use by another sweep") from None
            size = os.fstat(self.fd).st_size
            if size > MAX_RUNS_BYTES:
                raise field_error(SweepError, source, "file", source,
                                  f"is {size} bytes, more than the {MAX_RUNS_BYTES} allowed")
            data = b""
            while len(data) < size and (chunk := os.pread(self.fd, size - len(data), len(data))):
                data += chunk  # (one read returns at most 2 GiB; the rest was cut as a broken last line)
            self.rows, whole = read_runs(data, source, keys)
            if self.rows and not resume:
                raise field_error(SweepError, source, "runs", len(self.rows), "runs.csv has runs already: "
                                  "pass --resume to go on with them, or choose another --out")
            self.cut = size - whole
            if not self.rows:
                os.ftruncate(self.fd, 0)
                os.pwrite(self.fd, _header(), 0)
            elif self.cut:
                os.ftruncate(self.fd, whole)  # a line cut short by a crash: that run is run again
            os.fsync(self.fd)
        except BaseException:
            os.close(self.fd)
            raise

    def append(self, row: dict) -> None:
        """One row, written whole at the end of the file and flushed to disk."""
        buffer = io.StringIO()
        csv.DictWriter(buffer, fieldnames=RUN_FIELDS, lineterminator="\n").writerow(format_row(row))
        data = buffer.getvalue().encode()
        end = os.lseek(self.fd, 0, os.SEEK_END)
        written = 0
        while written < len(data):
            written += os.pwrite(self.fd, data[written:], end + written)
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)


# --- a sweep from start to report -----------------------------------------------------------


class Progress:
    """Runs done of the total, failures, mean wall time per run and the time left, to stderr
    (a line at most every ``every`` s, and the last)."""

    def __init__(self, total: int, done: int, show: bool, every: float = 2.0):
        self.total, self.done, self.failed, self.show, self.every = total, done, 0, show, every
        self.first, self.last, self.new = 0.0, 0.0, 0

    def update(self, row: dict) -> None:
        self.done += 1
        self.new += 1
        self.failed += row["status"] == "failed"
        now = time.monotonic()
        if self.new == 1:
            self.first = now  # the rate is counted from the first run's end: start-up is not a run
        if self.show and (now - self.last >= self.every or self.done == self.total):
            self.last = now
            rate = f"{(now - self.first) / (self.new - 1):.2f} s/run" if self.new > 1 else "? s/run"
            left = _duration((self.total - self.done) * (now - self.first) / (self.new - 1)) if self.new > 1 else "?"
            print(f"experiment: {self.done}/{self.total} runs, {self.failed} failed, {rate}, ETA {left}",
                  file=sys.stderr, flush=True)

    def note(self, text: str) -> None:
        if self.show:
            print(f"experiment: {text}", file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds // 60 % 60:02d}m" if seconds >= 3600 else \
        f"{seconds // 60}m{seconds % 60:02d}s"


def run_sweep(sweep: Sweep, out: Path, *, engine: str = "local", workers: int | None = None,
              address: str | None = None, max_retries: int = 3, resume: bool = False, progress: bool = True,
              command: str = "", notes: Sequence[str] = ()) -> tuple[list[dict], list[Path]]:
    """Run the runs of ``sweep`` that ``out/runs.csv`` does not have yet (all, unless
    ``resume``) on ``engine``, appending each row as it ends, then write the tables from
    ``runs.csv``. Returns the rows (grid order) and the files written."""
    from stick_mj.commands import engines

    if engine not in engines.ENGINES:
        raise field_error(SweepError, "--engine", "engine", engine, f"must be one of {', '.join(engines.ENGINES)}")
    if address is not None and engine != "ray":
        raise field_error(SweepError, "--address", "address", address, "needs --engine ray")
    engines.check_retries(max_retries)
    jobs = sweep.jobs()
    with contextlib.ExitStack() as stack:
        # Ray first: a cluster that cannot be joined leaves the output folder as it was
        ray = stack.enter_context(engines.ray_cluster(address, workers)) if engine == "ray" else None
        out = make_output_dir(out)
        log = RunsLog(out / "runs.csv", resume, frozenset(j.key for j in jobs))
        stack.callback(log.close)
        description = {"command": command, "notes": list(notes), **sweep.to_json()}
        write_text(out / "sweep.json", json.dumps(description, indent=1) + "\n")
        done = {r["key"] for r in log.rows}
        todo = [j for j in jobs if j.key not in done]
        meter = Progress(len(jobs), len(jobs) - len(todo), progress)
        if log.cut:
            meter.note(f"{log.path}: cut off a partial last line ({log.cut} bytes) left by a crash")
        if resume:
            meter.note(f"{len(jobs) - len(todo)} of {len(jobs)} runs are in {log.path} already; {len(todo)} to run")

        def on_row(i: int, row: dict) -> None:
            log.append(row)
            meter.update(row)

        if ray is None:
            engines.run_local(todo, on_row, workers, max_retries,
                              on_retry=lambda i, n: meter.note(f"worker died on run {todo[i].key} "
                                                               f"({todo[i].config.label}, {todo[i].backend}, "
                                                               f"seed {todo[i].seed}): attempt {n}"))
        else:
            engines.run_ray(todo, on_row, ray, max_retries)
    return report(out)


def report(out: Path) -> tuple[list[dict], list[Path]]:
    """table.csv, table.md and experiments.png from ``out/runs.csv`` (rows in the grid order
    of ``out/sweep.json``, which must have them all) and the rows."""
    from stick_mj.infra.io_policy import read_input

    source = str(out / "runs.csv")
    description = read_json(out / "sweep.json", SweepError)
    sweep = sweep_from_dict(description, str(out / "sweep.json"))
    order = {j.key: n for n, j in enumerate(sweep.jobs())}
    rows, _ = read_runs(read_input(out / "runs.csv", SweepError, source, limit=MAX_RUNS_BYTES), source,
                        frozenset(order))
    first: dict[str, dict] = {}
    for r in rows:
        first.setdefault(r["key"], r)  # a key twice (files joined by hand): its first row
    unique = sorted(first.values(), key=lambda r: order[r["key"]])
    command = description.get("command") or "stick-mj experiment"
    runs = f"{len(unique)} runs" if len(unique) == len(order) else f"{len(unique)} of {len(order)} runs"
    notes = description.get("notes") or []
    header = f"`{command}`: {runs}, {sweep.describe()}" + "".join(f"\n\n{n}" for n in notes)
    return unique, write_tables(unique, out, header)
