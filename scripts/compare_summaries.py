"""Same commands, same summaries: climbs and plausibility checks run by this tree's code and another revision's.

    nice -n 10 .venv/bin/python scripts/compare_summaries.py [--against main] [--cases two_arm-cem check ...]

Each case is a ``stick-mj`` command line (below) run in a fresh interpreter per tree (the other
revision extracted with ``git archive`` into a temporary directory and put first on
``PYTHONPATH``); its ``--summary`` JSON files are compared field by field, every field but the
wall-clock ones (``wall_time_s`` and any field whose name says ``wall``), and the plan file of
the ``two_arm-cem`` case byte for byte. ``check`` cases replay the plan their own tree's
``two_arm-cem`` case wrote. The cases cover the physics body's paths: the report's climbers under
the weld (the docs' standard-route tables), the hanging climber under the hand grip with and
without motor noise (its routes), a climb whose grips break, the stance climber on the ladder
(weld, and hand grips with a break and noise), and the plausibility replay (weld, and a hand
grip that breaks), the other report controllers on the standard route, the hanging climber on
every route of its table and the model-predictive climber's first moves. Sequential, one core.

Exit status 0 when every case is identical, 1 when one differs (every difference is printed),
2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLAN = "two_arm-cem.plan.json"
CASES: dict[str, list[str]] = {
    "two_arm-cem": ["climb", "--plan", PLAN],
    "chain4-nprs-gd": ["climb", "--agent", "chain4", "--controller", "nprs-gd"],
    "two_arm-hang-staircase-noise": ["climb", "--grip", "hand", "--route", "staircase", "--motor-noise", "0.02"],
    "chain4-hang-swing": ["climb", "--grip", "hand", "--agent", "chain4", "--route", "swing"],
    "two_arm-hang-traverse-19N": ["climb", "--grip", "hand", "--grip-force", "19", "--route", "traverse"],
    "two_arm-cem-hand": ["climb", "--grip", "hand", "--controller", "cem", "--max-ticks", "1500"],
    "humanoid-ladder": ["climb", "--agent", "humanoid", "--route", "ladder", "--max-ticks", "1500"],
    "humanoid-ladder-hand-noise": ["climb", "--agent", "humanoid", "--route", "ladder", "--grip", "hand",
                                   "--grip-force", "30", "--max-ticks", "800", "--motor-noise", "0.05"],
    **{f"{agent}-{controller}-standard": ["climb", "--agent", agent, "--controller", controller]
       for agent in ("two_arm", "chain4") for controller in ("gd", "relax-gd", "csrs-gd")},
    **{f"two_arm-hang-{route}": ["climb", "--grip", "hand", "--route", route]
       for route in ("staircase", "traverse", "mantle", "short", "edge", "descent")},
    "chain4-hang-staircase": ["climb", "--grip", "hand", "--agent", "chain4", "--route", "staircase"],
    "two_arm-mpc-staircase": ["climb", "--grip", "hand", "--controller", "mpc", "--route", "staircase",
                              "--max-ticks", "400"],
    "check": ["check", PLAN],
    "check-hand-noise": ["check", PLAN, "--grip", "hand", "--grip-force", "20", "--motor-noise", "0.01"],
}
"""Each case's ``stick-mj`` arguments (``--quiet --summary`` added); ``PLAN`` is written by the first."""


def run_cases(root: Path, names: list[str], out: Path) -> dict[str, str]:
    """Run ``names`` with the code of ``root`` in the folder ``out``; each case's error ("" when it ran)."""
    env = dict(os.environ, PYTHONPATH=str(root), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    errors = {}
    for name in names:
        command = [sys.executable, "-m", "stick_mj", *CASES[name], "--quiet", "--summary", f"{name}.json"]
        run = subprocess.run(command, cwd=out, env=env, capture_output=True, text=True)
        errors[name] = "" if (out / f"{name}.json").is_file() else \
            f"exit {run.returncode}: {' '.join(run.stderr.split())[-300:]}"
    return errors


def differences(ours: dict, theirs: dict, prefix: str = "") -> list[str]:
    """Every field (``a/b`` for nested ones) whose values differ, wall-clock fields left out."""
    out = []
    for key in sorted(set(ours) | set(theirs), key=str):
        if "wall" in str(key):
            continue
        name = f"{prefix}{key}"
        if key not in ours or key not in theirs:
            out.append(f"{name}: only in {'ours' if key in ours else 'theirs'}")
        elif isinstance(ours[key], dict) and isinstance(theirs[key], dict):
            out.extend(differences(ours[key], theirs[key], f"{name}/"))
        elif ours[key] != theirs[key]:
            a, b = json.dumps(ours[key]), json.dumps(theirs[key])
            out.append(f"{name}: {a[:80]} against {b[:80]}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", default="main", help="git revision to compare with")
    parser.add_argument("--cases", nargs="+", default=list(CASES), help=f"cases (default: all): {', '.join(CASES)}")
    args = parser.parse_args(argv)
    unknown = [name for name in args.cases if name not in CASES]
    if unknown:
        print(f"compare_summaries: error: --cases: {unknown[0]!r} is not a case ({', '.join(CASES)})", file=sys.stderr)
        return 2
    names = [name for name in CASES if name in args.cases]
    if any(CASES[name][0] == "check" for name in names) and "two_arm-cem" not in names:
        names.insert(0, "two_arm-cem")  # the plan the checks replay
    revision = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet",
                               f"{args.against}^{{commit}}"], capture_output=True, text=True)
    if revision.returncode != 0:
        print(f"compare_summaries: error: --against: {args.against!r} is not a git revision", file=sys.stderr)
        return 2
    found = []
    with tempfile.TemporaryDirectory(prefix="compare_summaries.") as tmp:
        other, ours_dir, theirs_dir = (Path(tmp) / name for name in ("tree", "ours", "theirs"))
        for folder in (other, ours_dir, theirs_dir):
            folder.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision.stdout.strip()], capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(other)], input=archive, check=True)
        errors = (run_cases(ROOT, names, ours_dir), run_cases(other, names, theirs_dir))
        for name in names:
            if errors[0][name] or errors[1][name]:
                why = f"ours: {errors[0][name] or 'ran'}; theirs: {errors[1][name] or 'ran'}"
                found.append(f"{name}: did not run ({why})")
                continue
            ours = json.loads((ours_dir / f"{name}.json").read_text())
            theirs = json.loads((theirs_dir / f"{name}.json").read_text())
            found.extend(f"{name}: {line}" for line in differences(ours, theirs))
        if "two_arm-cem" in names and (ours_dir / PLAN).is_file() and (theirs_dir / PLAN).is_file() \
                and (ours_dir / PLAN).read_bytes() != (theirs_dir / PLAN).read_bytes():
            found.append("two_arm-cem: the plan files differ")
    if found:
        print(f"different from {args.against} ({revision.stdout.strip()[:10]}):")
        print("\n".join(f"  {line}" for line in found))
        return 1
    print(f"identical to {args.against} ({revision.stdout.strip()[:10]}): {len(names)} cases, every summary field "
          f"but the wall-clock ones" + (" and the plan" if "two_arm-cem" in names else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
