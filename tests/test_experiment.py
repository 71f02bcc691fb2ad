"""The experiment harness: job selection, per-tick metrics, aggregation, determinism, the CLI."""

import csv
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from stick_mj.commands.experiment import Job, RunObserver, aggregate, markdown_table, run_job
from stick_mj.commands.sweep import report_sweep
from stick_mj.infra.exceptions import PlannerError


def jobs_for(*args, **kwargs):
    sweep, notes = report_sweep(*args, **kwargs)
    return sweep.jobs(), notes


def test_jobs_filter_by_controller_and_backend():
    jobs, _ = jobs_for(3, "short", ["nprs-gd"], ["kinematic"])
    assert {(j.config.agent, j.backend) for j in jobs} == {("chain4", "kinematic"), ("two_arm", "kinematic")}
    assert sorted(j.seed for j in jobs if j.config.agent == "chain4") == [0, 1, 2]
    jobs, _ = jobs_for(1, "short", ["chain4 gd"])
    assert [(j.config.controller, j.backend) for j in jobs] == [("gd", "kinematic"), ("gd", "physics")]


@pytest.mark.parametrize("kwargs, field", [
    ({"controllers": ["sgd"]}, "controller='sgd'"),
    ({"backends": ["ode"]}, "backend='ode'"),
    ({"seeds": 0}, "seeds=0"),
])
def test_bad_selections_are_one_line_errors(kwargs, field):
    args = {"seeds": 1, "route": "short"} | kwargs
    with pytest.raises(PlannerError, match=field):
        jobs_for(**args)


def _follower(tick: int, moves: int, *, pivot: str, q0: float, pivot_z: float = 0.0, com_z: float = -0.3):
    backend = SimpleNamespace(reference_pose=lambda: (np.array([q0, 0.0]), np.array([0.0, pivot_z])),
                              com=lambda: np.array([0.0, com_z]), grips=lambda: {pivot: "h"})
    return SimpleNamespace(body=backend, pivot=pivot, record=SimpleNamespace(ticks=tick, moves=[None] * moves))


@pytest.mark.parametrize("turn, cartwheels", [(1.9 * math.pi, 0), (2.1 * math.pi, 1), (-2.1 * math.pi, 1)])
def test_a_cartwheel_is_a_move_whose_first_link_turns_more_than_two_pi(turn, cartwheels):
    observer = RunObserver()
    angles = np.linspace(0.0, turn, 50)
    for t, a in enumerate(angles):
        observer(_follower(t, 1, pivot="left_hand", q0=float((a + math.pi) % (2 * math.pi) - math.pi)))
    for t in range(50, 60):  # the next move, from the other hand: no turning
        observer(_follower(t, 2, pivot="right_hand", q0=0.5))
    observer.close()
    assert observer.cartwheels == cartwheels
    assert np.mean(observer.below) == pytest.approx(0.3)


def test_aggregate_pools_move_ticks_over_seeds():
    rows = [{"label": "x", "backend": "physics", "reached_finish": ok, "holds_reached": h, "holds_total": 3,
             "move_ticks": ticks, "stuck_moves": int(not ok), "falls": 0, "joint_limit_violations": 0,
             "cartwheels": 0, "com_below_pivot_m": 0.2, "plausible": "", "wall_time_s": 1.0}
            for ok, h, ticks in [(True, 3, [10, 20, 30]), (False, 1, [100])]]
    (t,) = aggregate(rows)
    assert t["success_rate"] == 0.5 and t["holds_reached"] == 2.0 and t["stuck_moves"] == 1
    assert t["mean_ticks_per_move"] == 40.0
    assert t["p95_ticks_per_move"] == pytest.approx(np.percentile([10, 20, 30, 100], 95))
    assert t["plausible_rate"] is None and "| x | physics | 2 | 50% | 2.0/3 | 40 |" in markdown_table([t])


def test_same_seed_same_row():
    jobs, _ = jobs_for(1, "short", ["chain4 nprs-gd"], ["kinematic"])
    a, b = run_job(jobs[0]), run_job(jobs[0])
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b and a["reached_finish"] and a["plausible"] is True
    other = run_job(Job(jobs[0].config, "kinematic", 1, "short"))
    assert other["ticks"] != a["ticks"]  # the seed matters


@pytest.mark.slow
def test_experiment_cli_tiny_config(tmp_path):
    out = subprocess.run([sys.executable, "-m", "stick_mj", "experiment", "--seeds", "2", "--route", "short",
                          "--controllers", "chain4 nprs-gd", "two_arm nprs-gd (fixed neck offset)", "--workers", "2",
                          "--out", str(tmp_path), "--quiet"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "runs.csv") as f:
        runs = list(csv.DictReader(f))
    assert len(runs) == 2 * 2 * 2  # two configurations, both backends, two seeds
    assert {r["backend"] for r in runs} == {"kinematic", "physics"}
    table = (tmp_path / "table.md").read_text()
    assert table.startswith("`stick-mj experiment --seeds 2") and table.count("\n| ") == 1 + 4
    assert (tmp_path / "experiments.png").read_bytes()[:4] == b"\x89PNG"
    bad = subprocess.run([sys.executable, "-m", "stick_mj", "experiment", "--seeds", "2", "--out", str(tmp_path),
                          "--controllers", "nope"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_workers_must_be_positive():
    from stick_mj.commands.engines import ray_cluster, run_local
    from stick_mj.infra.exceptions import SweepError

    with pytest.raises(SweepError, match="workers=0"):
        run_local([], print, workers=0)
    with pytest.raises(SweepError, match="workers=0"), ray_cluster(workers=0):
        pass


def test_settings_reach_every_run_and_bad_ones_fail_before_any_run():
    from stick_mj.commands.experiment import Settings, parse_overrides

    assert parse_overrides(["blend_power=0.5", "end_step=None", "com_target=pivot"]) == (
        ("blend_power", 0.5), ("end_step", None), ("com_target", "pivot"))
    with pytest.raises(PlannerError, match="--set"):
        parse_overrides(["blend_power"])
    with pytest.raises(PlannerError, match="n_samples"):
        jobs_for(1, "short", ["chain4 nprs-gd"], ["kinematic"], Settings(overrides=(("n_samples", 0),)))
    with pytest.raises(PlannerError, match="move_budget"):
        jobs_for(1, "short", ["chain4 nprs-gd"], ["kinematic"], Settings(move_budget=0))
    jobs, _ = jobs_for(1, "short", ["chain4 nprs-gd"], ["kinematic"], Settings(move_budget=3, grip="hand"))
    row = run_job(jobs[0])
    assert row["stuck_moves"] == 1 and row["ticks"] == 3 and row["grip"] == "hand"  # the budget ended the first move
    row = run_job(jobs_for(1, "short", ["chain4 nprs-gd"], ["physics"])[0][0])
    assert row["reached_finish"] and row["peak_force_ratio"] > 0 and row["max_tracking_error_rad"] > 0
