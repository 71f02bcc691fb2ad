"""The report's experiments (report section 4) as one command: controllers x backends x seeds.

``stick-mj experiment --seeds 20 --out DIR`` climbs a route with every configuration of
:data:`CONFIGS` in every backend for seeds ``0 .. S-1`` (a grid of :mod:`stick_mj.commands.sweep`,
run by an engine of :mod:`stick_mj.commands.engines`). This module is one run and its row
(:func:`run_job`, :func:`run_or_fail`, a per-tick observer for the metrics), the row's text form in
``runs.csv`` (:func:`format_row`, :func:`parse_row`) and the tables made from rows. The files it
writes and what each metric of a row means (success, ticks per move, stuck moves, falls,
cartwheels, COM below the pivot, plausible plans, wall time): docs/experiments.md.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stick_mj.infra.atomic import atomic_path, write_text
from stick_mj.infra.exceptions import PlannerError, SweepError, field_error, one_line
from stick_mj.infra.io_policy import make_output_dir

BACKENDS = ("kinematic", "physics")
TABLE_NAMES = ("table.csv", "table.md", "experiments.png")
"""The files made from ``runs.csv`` (``stick-mj experiment --report DIR`` redoes them)."""
OUTPUT_NAMES = ("runs.csv", "sweep.json", *TABLE_NAMES)
"""The files an experiment writes into its output folder."""


FIXED_NECK_OFFSET = (0.3, -0.1)
"""The fixed-offset neck-goal baseline, m from the pivot (left hand holding; mirrored in x for
the right), as in ``stick-mj eval-policy --physics``."""


@dataclass(frozen=True)
class Config:
    """One experimental configuration: an agent preset with a controller (and, for a tree
    agent, a fixed neck offset instead of the follower's default neck goal)."""

    agent: str
    controller: str
    note: str = ""
    neck_offset: tuple[float, float] | None = None

    @property
    def label(self) -> str:
        return f"{self.agent} {self.controller}" + (f" ({self.note})" if self.note else "")


CONFIGS = (
    Config("chain4", "gd"),
    Config("chain4", "relax-gd"),
    Config("chain4", "nprs-gd"),
    Config("chain4", "csrs-gd"),
    Config("two_arm", "cem"),
    Config("two_arm", "nprs-gd", "neck heuristic"),
    Config("two_arm", "nprs-gd", "fixed neck offset", FIXED_NECK_OFFSET),
    Config("humanoid", "stance", "stances"),
)
"""The report's section 4: the 4R chain with its four controllers, the 2x2R couple with the
CEM neck policy; as baselines the couple with NPRS-GD and the planner's geometric neck-goal
heuristic (:func:`stick_mj.planning.neck_goals.offset_neck_goal`, the follower's default) and with a
fixed neck offset (:func:`stick_mj.planning.neck_policy.fixed_offset_source`). The humanoid climbs a route's
stances (:mod:`stick_mj.climbers.stance`); on a route without stances it is left out."""


@dataclass(frozen=True)
class Job:
    """One run of a sweep. Its only random input is ``seed``, so a run is the same wherever,
    whenever and in whichever order it runs; :attr:`key` names it in ``runs.csv``."""

    config: Config
    backend: str
    seed: int
    route: str
    settings: Settings = None  # type: ignore[assignment]  # default set in __post_init__

    def __post_init__(self) -> None:
        if self.settings is None:
            object.__setattr__(self, "settings", Settings())

    def identity(self) -> dict:
        """Everything that makes this run what it is: the ``runs.csv`` columns of its key."""
        s = self.settings
        return {"label": self.config.label, "agent": self.config.agent, "controller": self.config.controller,
                "neck_offset": list(self.config.neck_offset) if self.config.neck_offset is not None else None,
                "route": self.route, "backend": self.backend, "seed": self.seed, "grip": s.grip,
                "grip_torque": s.grip_torque, "grip_force": s.grip_force, "motor_noise": s.motor_noise,
                "overrides": s.overrides_text, "move_budget": s.move_budget}

    @property
    def key(self) -> str:
        """The first 16 hex digits of the SHA-256 of :meth:`identity` as canonical JSON."""
        text = json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Settings:
    """What every run of an experiment shares besides its configuration, backend and seed: the
    grip model and motor noise (stick_mj.world.grips; None = the agent's default limit), controller
    options set for every configuration (``--set KEY=VALUE``) and the per-move tick budget."""

    grip: str = "weld"
    grip_torque: float | None = None
    grip_force: float | None = None
    motor_noise: float = 0.0
    overrides: tuple[tuple[str, object], ...] = ()
    move_budget: int = 1000

    def scene_options(self):
        from stick_mj.simulation.scene import SceneOptions

        return SceneOptions(grip=self.grip, grip_torque=self.grip_torque, grip_force=self.grip_force)

    @property
    def overrides_text(self) -> str:
        """The overrides as ``--set`` items (``KEY=repr(VALUE)`` separated by spaces):
        :func:`parse_overrides` reads them back."""
        return " ".join(f"{k}={v!r}" for k, v in self.overrides)


IDENTITY_FIELDS = ("route", "grip_torque", "grip_force", "motor_noise", "overrides", "move_budget")
"""What a run is besides label, agent, controller, backend, seed and grip (see :meth:`Job.identity`)."""
RUN_FIELDS = ("key", "status", "label", "agent", "controller", "backend", "seed", "reached_finish", "holds_reached",
              "holds_total", "ticks", "moves_reached", "mean_ticks_per_move", "stuck_moves", "falls",
              "joint_limit_violations", "cartwheels", "com_below_pivot_m", "plausible", "wall_time_s", "reason", "grip",
              "grip_breaks", "peak_grip_moment", "peak_grip_force", "peak_force_ratio", "saturated_ticks",
              "max_tracking_error_rad", *IDENTITY_FIELDS, "move_ticks", "error")
"""The columns of ``runs.csv``: ``status`` is ``ok`` or ``failed`` (then ``error`` says why and
the metrics are empty); ``move_ticks`` lists the ticks of every reached move."""
_INT_FIELDS = frozenset({"seed", "holds_reached", "holds_total", "ticks", "moves_reached", "stuck_moves", "falls",
                         "joint_limit_violations", "cartwheels", "grip_breaks", "saturated_ticks", "move_budget"})
_FLOAT_FIELDS = frozenset({"mean_ticks_per_move", "com_below_pivot_m", "wall_time_s", "peak_grip_moment",
                           "peak_grip_force", "peak_force_ratio", "max_tracking_error_rad", "grip_torque", "grip_force",
                           "motor_noise"})
_BOOL_FIELDS = frozenset({"reached_finish", "plausible"})
_IDENTITY_CELLS = ("key", "label", "agent", "controller", "backend", "seed", "grip", "route", "motor_noise",
                   "move_budget")
"""Cells every row has (a failed run's too)."""
_OK_CELLS = ("reached_finish", "holds_reached", "holds_total", "ticks", "moves_reached", "stuck_moves", "falls",
             "joint_limit_violations", "cartwheels", "com_below_pivot_m", "wall_time_s")
"""Cells a finished run's row has besides those (the tables are made of them)."""
MAX_CELL_CHARS = 1000
"""Longest text cell of ``runs.csv`` (a failed run's ``error`` is cut at 300 characters)."""
_SIGNED_FLOATS = frozenset({"com_below_pivot_m"})
TABLE_FIELDS = ("label", "backend", "runs", "success_rate", "holds_reached", "holds_total", "mean_ticks_per_move",
                "p95_ticks_per_move", "stuck_moves", "falls", "joint_limit_violations", "cartwheels",
                "com_below_pivot_m", "plausible_rate", "wall_time_s")


class RunObserver:
    """Per-tick metrics of one climb (an ``observer`` of :func:`stick_mj.commands.climb.climb`)."""

    def __init__(self, recorder=None):
        self.recorder = recorder  # a PlanRecorder for the plausibility check, or None
        self.below: list[float] = []
        self.cartwheels = 0
        self._tick = -1
        self._move: tuple[int, str] | None = None
        self._angle = self._lo = self._hi = 0.0
        self._last = 0.0

    def __call__(self, follower) -> None:
        """At the start, after every tick and after every event (a :class:`~stick_mj.climbers.loop.Callback`)."""
        from stick_mj.world.rules import wrap  # (mujoco: not imported by the command line's parser, which imports this)

        body = follower.body
        q, pivot = body.reference_pose()
        if self.recorder is not None:
            self.recorder.observe(follower.record.ticks, follower.pivot, q, pivot, body.grips())
        if follower.record.ticks != self._tick:
            self._tick = follower.record.ticks
            self.below.append(float(pivot[1] - body.com()[1]))
        move = (len(follower.record.moves), follower.pivot)
        first = float(q[0])  # the pivot's first joint: its first link's absolute angle
        if move != self._move:
            self._finish_move()
            self._move, self._angle, self._lo, self._hi = move, 0.0, 0.0, 0.0
        else:
            self._angle += float(wrap(first - self._last))
            self._lo, self._hi = min(self._lo, self._angle), max(self._hi, self._angle)
        self._last = first

    def _finish_move(self) -> None:
        if self._hi - self._lo > 2 * math.pi:
            self.cartwheels += 1

    def close(self) -> None:
        self._finish_move()
        self._move = None


def run_job(job: Job) -> dict:
    """One climb and its metrics row (runs in a worker process)."""
    from stick_mj.analysis.plan_files import PlanRecorder
    from stick_mj.analysis.plausibility import check_plan
    from stick_mj.climbers.follower import FollowOptions
    from stick_mj.climbers.loop import Callback
    from stick_mj.climbers.registry import climbs_stances
    from stick_mj.commands.climb import climb
    from stick_mj.planning.neck_policy import fixed_offset_source
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    agent, route = load_agent(job.config.agent), load_route(job.route)
    if climbs_stances(agent, route):
        return _stance_job(job, agent, route)
    kinematic = job.backend == "kinematic"
    observer = RunObserver(PlanRecorder(agent, route) if kinematic else None)
    from stick_mj.simulation.servo import PhysicsOptions

    settings = job.settings
    follow = FollowOptions(move_budget=settings.move_budget)
    if job.config.neck_offset is not None:
        follow = FollowOptions(move_budget=settings.move_budget, neck_goal=fixed_offset_source(job.config.neck_offset))
    scene_options = settings.scene_options()
    summary = climb(agent, route, job.config.controller, backend=job.backend, seed=job.seed, follow_options=follow,
                    observers=[Callback(observer)], scene_options=scene_options,
                    physics_options=PhysicsOptions(motor_noise=settings.motor_noise),
                    controller_overrides=dict(settings.overrides))
    observer.close()
    plausible = ""
    if kinematic:
        plausible = check_plan(observer.recorder.plan(), scene_options)["verdict"] == "plausible"
    move_ticks = [m["ticks"] for m in summary["moves"] if m["reached"]]
    return {
        **_identity_row(job),
        "status": "ok",
        "reached_finish": summary["reached_finish"],
        "holds_reached": summary["holds_reached"],
        "holds_total": summary["holds_total"],
        "ticks": summary["ticks"],
        "moves_reached": len(move_ticks),
        "mean_ticks_per_move": float(np.mean(move_ticks)) if move_ticks else "",
        "stuck_moves": summary["stuck_moves"],
        "falls": summary.get("falls", 0),
        "joint_limit_violations": summary["joint_limit_violations"],
        "cartwheels": observer.cartwheels,
        "com_below_pivot_m": float(np.mean(observer.below)),
        "plausible": plausible,
        "wall_time_s": summary["wall_time_s"],
        "reason": summary.get("reason") or "",
        "peak_force_ratio": summary.get("peak_force_ratio", ""),
        "saturated_ticks": summary.get("saturated_ticks", ""),
        "max_tracking_error_rad": summary.get("max_tracking_error_rad", ""),
        "grip_breaks": summary.get("grip_breaks", ""),
        "peak_grip_moment": summary.get("peak_grip_moment", ""),
        "peak_grip_force": summary.get("peak_grip_force", ""),
        "move_ticks": move_ticks,
    }


def _identity_row(job: Job) -> dict:
    row = job.identity()
    del row["neck_offset"]  # part of the label
    return {"key": job.key, **row}


def _stance_job(job: Job, agent, route) -> dict:
    """A figure with feet climbs the route's stances: the row of :func:`run_job` (no cartwheel,
    COM-below-pivot or plausibility metrics: they are the two-effector follower's)."""
    from stick_mj.climbers.loop import run_climb
    from stick_mj.climbers.registry import make_climb
    from stick_mj.simulation.servo import PhysicsOptions

    settings = job.settings
    climber = make_climb(job.config.controller, agent, route, backend=job.backend, seed=job.seed,
                         scene_options=settings.scene_options(),
                         physics_options=PhysicsOptions(motor_noise=settings.motor_noise),
                         overrides=dict(settings.overrides))
    summary = run_climb(climber, agent=agent.name, route=route.name, controller=job.config.controller,
                        backend=job.backend, seed=job.seed)
    move_ticks = [m["ticks"] for m in summary["moves"] if m["reached"]]
    row = {f: summary.get(f, "") for f in RUN_FIELDS}
    row.update(_identity_row(job))
    row.update(status="ok", moves_reached=len(move_ticks),
               mean_ticks_per_move=float(np.mean(move_ticks)) if move_ticks else "", falls=summary.get("falls", 0),
               cartwheels=0, com_below_pivot_m=0.0, plausible="", reason=summary.get("reason") or "",
               move_ticks=move_ticks)
    return row


def failure_row(job: Job, error: str) -> dict:
    """The row of a run that did not finish: its identity, ``status`` failed and why."""
    return {**_identity_row(job), "status": "failed", "error": error}


def run_or_fail(job: Job) -> dict:
    """:func:`run_job`, or its :func:`failure_row` if the run raised: one bad run (bad input
    only this run meets, a solver failure, a bug) is recorded and the sweep goes on."""
    try:
        return run_job(job)
    except Exception as exc:  # noqa: BLE001 - any error of one run is that run's result
        text = one_line(f"{type(exc).__name__}: {exc}")
        return failure_row(job, text if len(text) <= 300 else text[:297] + "...")


def format_row(row: dict) -> dict[str, str]:
    """A row as the text of its ``runs.csv`` cells (None: empty; floats as ``repr``, which
    reads back exactly; ``move_ticks`` space-separated)."""
    out = {}
    for k in RUN_FIELDS:
        v = row.get(k)
        if v is None:
            out[k] = ""
        elif k == "move_ticks":
            out[k] = " ".join(str(int(t)) for t in v)
        else:
            out[k] = str(v)
    return out


def parse_row(cells: dict[str, str], source: str) -> dict:
    """A ``runs.csv`` row read back into the values :func:`run_job` made (empty: None); a cell
    that is not of its column's type (an ASCII decimal, non-negative but for
    ``com_below_pivot_m``; printable text), a cell missing that the row's status needs or
    holds reached past the route's holds is a one-line :class:`SweepError`."""
    row: dict = {}
    for k in RUN_FIELDS:
        text = cells[k]
        try:
            row[k] = _cell(k, text)
        except ValueError:
            raise field_error(SweepError, source, k, text, "is not a value of this column") from None
    if row["status"] not in ("ok", "failed"):
        raise field_error(SweepError, source, "status", row["status"], "must be ok or failed")
    if row["backend"] not in BACKENDS:
        raise field_error(SweepError, source, "backend", row["backend"], f"must be one of {', '.join(BACKENDS)}")
    for k in _IDENTITY_CELLS + (_OK_CELLS if row["status"] == "ok" else ()):
        if row[k] is None:
            raise field_error(SweepError, source, k, "", f"is empty in a row of status {row['status']}")
    if row["holds_total"] == 0 or (row["status"] == "ok" and not row["holds_reached"] <= row["holds_total"]):
        raise field_error(SweepError, source, "holds_reached", f"{row['holds_reached']}/{row['holds_total']}",
                          "must be from 0 to holds_total, which is at least 1")
    return row


def _cell(k: str, text: str) -> object:
    """One cell's value (ValueError: not of its column)."""
    from stick_mj.infra.io_policy import parse_number

    if k == "move_ticks":
        return [_count(t) for t in text.split(" ")] if text else []
    if text == "":
        return None
    if k in _INT_FIELDS:
        return _count(text)
    if k in _FLOAT_FIELDS:
        value = parse_number(text)
        if value is None or (value < 0 and k not in _SIGNED_FLOATS):
            raise ValueError(text)
        return value
    if k in _BOOL_FIELDS:
        if text not in ("True", "False"):
            raise ValueError(text)
        return text == "True"
    if not text.isprintable() or len(text) > MAX_CELL_CHARS:
        raise ValueError(text)
    return text


def _count(text: str) -> int:
    if not (text.isascii() and text.isdigit() and len(text) <= 19):
        raise ValueError(text)
    return int(text)


def parse_overrides(items: Sequence[str]) -> tuple[tuple[str, object], ...]:
    """``--set KEY=VALUE`` items as controller overrides; VALUE is a Python literal (``0.5``,
    ``None``, ``False``, ``'pivot'``) or else a plain string."""
    import ast

    out = []
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise field_error(PlannerError, "--set", "item", item, "must be KEY=VALUE")
        try:
            parsed = ast.literal_eval(value)
        except (ValueError, SyntaxError, MemoryError, RecursionError):
            parsed = value
        out.append((key, parsed))
    return tuple(out)


VARIANT_FIELDS = ("grip", *IDENTITY_FIELDS)
"""Run options that, where a sweep varies them, split the table's rows (and name them)."""


def variant(row: dict, varied: Sequence[str]) -> str:
    """``row``'s values of the ``varied`` fields as ``field=value`` (empty value: default)."""
    return " ".join(f"{k}={'default' if row.get(k) in (None, '') else row[k]}" for k in varied)


def aggregate(rows: Sequence[dict]) -> list[dict]:
    """One row per configuration and backend (and value of every :data:`VARIANT_FIELDS`
    that differs between ``rows``, put in brackets after the label), in the order they
    first appear. Failed runs are left out (:func:`failures` lists them)."""
    varied = [k for k in VARIANT_FIELDS if len({r.get(k) for r in rows}) > 1]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        if r.get("status", "ok") != "ok":
            continue
        label = r["label"] + (f" [{variant(r, varied)}]" if varied else "")
        groups.setdefault((label, r["backend"]), []).append(r)
    out = []
    for (label, backend), rs in groups.items():
        ticks = [t for r in rs for t in r["move_ticks"]]
        kinematic = backend == "kinematic"
        out.append({
            "label": label,
            "backend": backend,
            "runs": len(rs),
            "success_rate": float(np.mean([r["reached_finish"] for r in rs])),
            "holds_reached": float(np.mean([r["holds_reached"] for r in rs])),
            "holds_total": rs[0]["holds_total"],
            "mean_ticks_per_move": float(np.mean(ticks)) if ticks else None,
            "p95_ticks_per_move": float(np.percentile(ticks, 95)) if ticks else None,
            "stuck_moves": sum(r["stuck_moves"] for r in rs),
            "falls": sum(r["falls"] for r in rs),
            "joint_limit_violations": sum(r["joint_limit_violations"] for r in rs),
            "cartwheels": sum(r["cartwheels"] for r in rs),
            "com_below_pivot_m": float(np.mean([r["com_below_pivot_m"] for r in rs])),
            # stance climbs are not judged
            "plausible_rate": float(np.mean(judged)) if kinematic and (judged := [
                r["plausible"] for r in rs if r["plausible"] not in ("", None)]) else None,
            "wall_time_s": float(np.mean([r["wall_time_s"] for r in rs])),
        })
    return out


def markdown_table(table: Sequence[dict]) -> str:
    """The aggregate table in markdown (counts are totals over the seeds)."""

    def num(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    lines = ["| configuration | backend | runs | success | holds reached | ticks/move mean | p95 | stuck moves "
             "| falls | joint-limit viol. | cartwheels | COM below pivot m | plausible plans | wall s/run |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for t in table:
        lines.append(
            f"| {t['label']} | {t['backend']} | {t['runs']} | {t['success_rate']:.0%} "
            f"| {t['holds_reached']:.1f}/{t['holds_total']} | {num(t['mean_ticks_per_move'], '.0f')} "
            f"| {num(t['p95_ticks_per_move'], '.0f')} | {t['stuck_moves']} | {t['falls']} "
            f"| {t['joint_limit_violations']} | {t['cartwheels']} | {t['com_below_pivot_m']:.3f} "
            f"| {num(t['plausible_rate'], '.0%')} | {t['wall_time_s']:.1f} |")
    return "\n".join(lines) + "\n"


def plot(table: Sequence[dict], path: Path) -> None:
    """Route progress (mean holds reached / holds total, labelled with the success rate) and
    ticks per move (mean, with the p95 as a whisker) per configuration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(t["label"] for t in table))
    backends = list(dict.fromkeys(t["backend"] for t in table))
    by = {(t["label"], t["backend"]): t for t in table}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    width = 0.8 / len(backends)
    x = np.arange(len(labels))
    for k, b in enumerate(backends):
        rows = [by.get((label, b)) for label in labels]
        offset = x + (k - (len(backends) - 1) / 2) * width
        progress = [r["holds_reached"] / r["holds_total"] if r else 0.0 for r in rows]
        axes[0].bar(offset, progress, width, label=b)
        for xi, yi, r in zip(offset, progress, rows, strict=True):
            if r:
                axes[0].text(xi, yi + 0.02, f"{r['success_rate']:.0%}", ha="center", fontsize=7)
        mean = [(r["mean_ticks_per_move"] or 0.0) if r else 0.0 for r in rows]
        p95 = [(r["p95_ticks_per_move"] or 0.0) if r else 0.0 for r in rows]
        axes[1].bar(offset, mean, width, label=b)
        axes[1].errorbar(offset, mean, yerr=[np.zeros(len(mean)), np.subtract(p95, mean)], fmt="none",
                         ecolor="black", capsize=3)
    axes[0].set_ylabel("holds reached / route length (label: success rate)")
    axes[0].set_ylim(0, 1.25)
    axes[1].set_ylabel("ticks per reached move (mean, whisker: p95)")
    for ax in axes:
        ax.set_xticks(x, labels, rotation=20, ha="right", fontsize=8)
        ax.legend(loc="upper center", ncol=len(backends))
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def _csv(rows: Sequence[dict], fields: Sequence[str]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(fields), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})
    return buffer.getvalue()


def failures(rows: Sequence[dict], most: int = 20) -> str:
    """Markdown lines naming the failed runs (the first ``most``) and why, or ''."""
    failed = [r for r in rows if r.get("status") == "failed"]
    if not failed:
        return ""
    lines = [f"{len(failed)} run(s) failed and are not in the table:"]
    lines += [f"- `{r['key']}` {r['label']}, {r['backend']}, seed {r['seed']}: {r['error']}" for r in failed[:most]]
    if len(failed) > most:
        lines.append(f"- ... and {len(failed) - most} more (runs.csv, status failed)")
    return "\n".join(lines)


def write_tables(rows: Sequence[dict], out: Path, header: str) -> list[Path]:
    """table.csv, table.md (``header``, the failed runs, the table) and experiments.png, from
    the rows of ``runs.csv``."""
    table = aggregate(rows)
    out = make_output_dir(out)
    paths = [out / name for name in TABLE_NAMES]
    write_text(paths[0], _csv(table, TABLE_FIELDS))
    notes = failures(rows)
    write_text(paths[1], header + "\n\n" + (notes + "\n\n" if notes else "") + markdown_table(table))
    if table:
        plot(table, paths[2])
    else:
        paths[2].unlink(missing_ok=True)  # no finished run: no figure (a stale one would mislead)
        paths.pop()
    return paths
