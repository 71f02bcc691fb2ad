"""The live viewer's keys and speed steps: plain data, so ``stick-mj --help`` need not import MuJoCo."""

from __future__ import annotations

GOAL_STEP = 0.02
"""How far one WASD / IJKL press moves a goal, m."""
SPEEDS = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0, 2.0, 4.0, 8.0)
"""Speed factors (simulated seconds per wall second) the slower / faster keys step through."""
KEYS: dict[str, str] = {
    "Space": "pause / resume",
    ".": "one control tick (pauses)",
    "- / =": "slower / faster",
    "Backspace": "reset the climb",
    "C": "camera: track / route",
    "G": "free-goal mode on / off",
    "W A S D": "free hand's goal up / left / down / right",
    "I J K L": "neck goal up / left / down / right",
    "double-click wall": "free hand's goal there",
    "Ctrl + right drag": "pull the selected body",
}
"""The key table (shown in the viewer and in ``stick-mj view --help``)."""


def keys_help() -> str:
    """The key table as text lines (for ``--help``)."""
    width = max(len(k) for k in KEYS)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in KEYS.items())
