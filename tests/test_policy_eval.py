"""`stick-mj eval-policy`: the shipped networks against the baselines, kinematic and physics, through the CLI."""

from __future__ import annotations

import os
import re
import subprocess
import sys

ENV = {**os.environ, "MUJOCO_GL": "egl"}
CLI = [sys.executable, "-m", "stick_mj", "eval-policy"]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], env=ENV, capture_output=True, text=True, timeout=300)


def _rates(text: str) -> dict[str, float]:
    return {m[0].strip(): float(m[1]) for m in re.findall(r"^  (\S.*?)\s+reached\s+([\d.]+)%", text, re.M)}


def test_kinematic_evaluation_beats_the_fixed_offset():
    run = _run("--episodes", "200", "--ticks", "200")
    assert run.returncode == 0, run.stderr
    assert run.stdout.count("held-out goals (seed 2026)") == 2  # both shipped networks
    rates = _rates(run.stdout)
    assert set(rates) >= {"trained policy", "planner heuristic"}
    policy = [float(m) for m in re.findall(r"trained policy\s+reached\s+([\d.]+)%", run.stdout)]
    offset = [float(m) for m in re.findall(r"fixed offset \(.*?\) m\s+reached\s+([\d.]+)%", run.stdout)]
    assert len(policy) == len(offset) == 2
    assert all(p > o for p, o in zip(policy, offset, strict=True))  # docs/policy.md: 95.5/96.2% vs 53/61%


def test_physics_evaluation_climbs_each_goal():
    run = _run("--physics", "--goals", "3", "--budget", "200", "--sources", "heuristic")
    assert run.returncode == 0, run.stderr
    assert "left-holding:" in run.stdout and "right-holding:" in run.stdout
    moves = [int(m) for m in re.findall(r"of (\d+) moves", run.stdout)]
    assert len(moves) == 2 and all(1 <= m <= 3 for m in moves)


def test_bad_counts_are_one_line_errors():
    run = _run("--episodes", "0")
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "episodes" in run.stderr and "0" in run.stderr
