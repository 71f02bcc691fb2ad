"""How long the hanging climber takes to refuse a hold beyond the body's reach (docs/speed.md).

    .venv/bin/python scripts/bench_refusal.py [--repeats 5]

two_arm on the kinematic body, the route of ``tests/test_hanging.py``'s refusal (the standard start,
``o`` at the origin, then a hold 70.7 m away): the climber refuses the far hold from its distance
alone, without a pose search. Prints the wall time of each climb (``climb`` as the CLI runs it,
imports excluded) and their median and best, and the refusal's reason; exit 1 if a climb does not
end with that refusal.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from stick_mj.commands.climb import climb  # noqa: E402
from stick_mj.world.agents import two_arm  # noqa: E402
from stick_mj.world.routes import route_from_dict  # noqa: E402

FAR = (50.0, 50.0)
REFUSAL = "beyond the body's reach"


def far_route():
    """The standard start, ``o`` at the origin, then a hold at :data:`FAR` (m)."""
    return route_from_dict({"name": "far", "holds": {"start": [0.0, -0.1], "o": [0.0, 0.0], "far": list(FAR)},
                            "start": {"left_hand": "start"}, "sequence": ["o", "far"]})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="climbs to time (at least 1)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        print("bench_refusal: --repeats must be at least 1", file=sys.stderr)
        return 2
    agent, route = two_arm(), far_route()
    times = []
    for k in range(args.repeats):
        start = time.perf_counter()
        summary = climb(agent, route, "hang", backend="kinematic", max_ticks=2000)
        times.append(time.perf_counter() - start)
        print(f"climb {k}: {times[-1]:.2f} s, {summary['ticks']} ticks, holds {summary['holds_reached']}")
        if summary["holds_reached"] != 1 or REFUSAL not in (summary.get("reason") or ""):
            print(f"bench_refusal: not refused as expected: {summary.get('reason')}", file=sys.stderr)
            return 1
    print(f"reason: {summary['reason']}")
    print(f"refusal of a hold beyond reach: median {statistics.median(times):.2f} s, best {min(times):.2f} s "
          f"over {args.repeats} climbs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
