"""Print the plausibility check of synthetic swings (docs/plausibility.md, "Measured").

chain4 hangs from its left hand on the start hold of the standard route and swings its first
link by A rad with a raised-cosine profile over D s, then holds still; each plan is replayed
with the default scene and thresholds.

    .venv/bin/python scripts/plausibility_swings.py
"""

import math

import numpy as np

from stick_mj.analysis.plan_files import Plan, PlanEvent
from stick_mj.analysis.plausibility import check_plan
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import load_route

HANG = [-math.pi / 2, 0.3, 0.4, 0.3]
SWINGS = [(0.5, 3.0), (1.0, 1.5), (2.0, 0.6), (2.0, 0.3), (3.0, 0.18)]  # (amplitude rad, duration s)


def main() -> None:
    agent, route = load_agent("chain4"), load_route("standard")
    print("| swing | verdict | max err rad | RMS rad | peak F/Fmax | saturated | ideal torque ratio |")
    print("|---|---|---|---|---|---|---|")
    for amplitude, duration in SWINGS:
        swing = round(duration / agent.control_dt)
        ticks = swing + swing // 3
        s = 0.5 - 0.5 * np.cos(np.pi * np.clip(np.arange(ticks + 1) / swing, 0, 1))
        q = np.tile(HANG, (ticks + 1, 1))
        q[:, 0] += amplitude * s
        root = np.tile(route.holds["start"], (ticks + 1, 1))
        plan = Plan(agent, route, agent.control_dt, q, root, (PlanEvent(0, "grab", "left_hand", "start"),))
        summary = check_plan(plan)
        o, verdict = summary["overall"], summary["verdict"]
        print(f"| {amplitude} rad in {duration} s | {verdict} | {o['max_error_rad']:.3f} | {o['rms_error_rad']:.3f} "
              f"| {o['peak_force_ratio']:.2f} | {o['saturated_fraction']:.0%} | {o['ideal_torque_ratio']:.2f} |")


if __name__ == "__main__":
    main()
