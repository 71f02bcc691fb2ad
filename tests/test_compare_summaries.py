"""scripts/compare_summaries.py: the field-by-field summary check against another revision."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import compare_summaries  # noqa: E402


def test_differences_name_nested_fields_and_leave_out_wall_clock_ones():
    ours = {"ticks": 10, "wall_time_s": 1.0, "grip_per_hand": {"left_hand": {"breaks": 0, "peak_force": 1.5}}}
    theirs = {"ticks": 10, "wall_time_s": 2.0, "grip_per_hand": {"left_hand": {"breaks": 1, "peak_force": 1.5}}}
    assert compare_summaries.differences(ours, dict(ours, wall_time_s=9.0)) == []
    assert compare_summaries.differences(ours, theirs) == ["grip_per_hand/left_hand/breaks: 0 against 1"]
    assert compare_summaries.differences(ours, {"ticks": 11}) == [
        "grip_per_hand: only in ours", "ticks: 10 against 11"]


def test_bad_cases_and_revisions_are_one_line_errors(capsys):
    assert compare_summaries.main(["--cases", "nope"]) == 2
    assert "--cases: 'nope' is not a case" in capsys.readouterr().err
    assert compare_summaries.main(["--against", "no-such-revision-xyz"]) == 2
    assert "not a git revision" in capsys.readouterr().err
