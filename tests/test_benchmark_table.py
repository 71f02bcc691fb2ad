"""scripts/benchmark_table.py: the quasi-static bound of the reach levels, and its bad input."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import benchmark_table  # noqa: E402


def test_the_reach_bound_names_each_levels_verdict():
    """Test level 0 of two_arm reach hangs at rest (least moment ~0 N m); level 1 needs 0.71 N m at
    rest against the 0.55 N m limit, but a rigid swing's 17 N is within the 24.3 N force limit."""
    assert benchmark_table.reach_bound("two_arm", 2, "hand", None) == {"rest": 1, "swing": 1}


def test_the_reach_bound_refuses_a_weld_in_one_line(capsys):
    assert benchmark_table.main(["two_arm/reach", "--grip", "weld", "--reach-bound"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--grip: 'weld'" in err, err
