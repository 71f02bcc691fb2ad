"""scripts/compare_trajectories.py: the byte-for-byte trajectory check against another revision."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import compare_trajectories  # noqa: E402


def test_first_difference_names_the_field_and_the_step():
    ours = {"a/reward": np.arange(5.0), "a/obs/com": np.zeros((5, 2))}
    assert compare_trajectories.first_difference(ours, {k: v.copy() for k, v in ours.items()}) is None
    theirs = {k: v.copy() for k, v in ours.items()}
    theirs["a/obs/com"][3, 1] = 1e-300
    assert compare_trajectories.first_difference(ours, theirs).startswith("a/obs/com: step 3:")
    theirs["a/obs/com"] = np.full((5, 2), -0.0)  # equal values, other bytes
    assert compare_trajectories.first_difference(ours, theirs).startswith("a/obs/com: step 0:")
    assert "shape/dtype" in compare_trajectories.first_difference(ours, {**ours, "a/reward": np.arange(4.0)})
    assert "different fields" in compare_trajectories.first_difference(ours, {"a/reward": ours["a/reward"]})


def test_recording_is_deterministic_and_covers_every_field():
    first = compare_trajectories.record([("chain4", "reach")], 12, scripted=False)
    second = compare_trajectories.record([("chain4", "reach")], 12, scripted=False)
    assert compare_trajectories.first_difference(first, second) is None
    assert {"chain4/reach/reward", "chain4/reach/qpos", "chain4/reach/obs/joint_angles",
            "chain4/reach/flat/obs/observations"} <= set(first)
    assert all(len(values) == 12 for values in first.values())


@pytest.mark.parametrize("argv, message", [(["--steps", "0"], "--steps"), (["--tasks", "chain4/fly"], "--tasks"),
                                           (["--against", "no-such-revision"], "--against")])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert compare_trajectories.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.skipif(not (ROOT / ".git").exists(), reason="needs a git checkout")
def test_the_tree_against_its_own_commit():
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "tasks", "stick_mj"],
                           capture_output=True, text=True, check=True).stdout
    if dirty:
        pytest.skip("tasks/ or stick_mj/ has uncommitted changes")
    result = subprocess.run([sys.executable, str(ROOT / "scripts" / "compare_trajectories.py"), "--against", "HEAD",
                             "--tasks", "chain4/reach", "--steps", "20", "--no-scripted"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith("identical to HEAD") and "2 cases x 20 time steps" in result.stdout
