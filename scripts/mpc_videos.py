"""docs/img/mpc_swing.mp4 and docs/img/mpc_descent.mp4: the model-predictive climber's dynamic moves, small MP4s.

    MUJOCO_GL=egl .venv/bin/python scripts/mpc_videos.py --out docs/img

One physics climb each (two_arm, ``--controller mpc --grip hand``, seed 0, the project's MP4 writer
at 400x300 and 15 frames per second, the camera on the whole route): ``mpc_swing.mp4`` the
``swing`` route's first ``--swing-ticks`` control ticks (its first swing move: the pump, the catch
at a turning point with the old hold let go in the same tick, as the strip
docs/img/mpc_swing.png shows, and the swing about the new hold after it; the script fails if no
catch falls within them), and ``mpc_descent.mp4`` the ``descent`` route climbed down to its end.
Prints each clip's size and its climb's summary.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from stick_mj.climbers.loop import Callback  # noqa: E402
from stick_mj.commands.climb import ClimbOutputs, climb  # noqa: E402
from stick_mj.simulation.scene import SceneOptions  # noqa: E402
from stick_mj.visual.video import VideoOptions  # noqa: E402
from stick_mj.world.agents import two_arm  # noqa: E402
from stick_mj.world.routes import load_route  # noqa: E402

OPTIONS = VideoOptions(width=400, height=300, fps=15, camera="route")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/img"))
    parser.add_argument("--swing-ticks", type=int, default=480, help="control ticks of the swing clip")
    args = parser.parse_args()
    for name in ("swing", "descent"):
        path = args.out / f"mpc_{name}.mp4"
        caught: dict[str, float] = {}

        def first_catch(f, caught=caught) -> None:
            if sum(getattr(f, "catches", {}).values()) and "at" not in caught:
                caught["at"] = f.body.time

        s = climb(two_arm(), load_route(name), "mpc", scene_options=SceneOptions(grip="hand"),
                  outputs=ClimbOutputs(video=path, video_options=OPTIONS), observers=[Callback(first_catch)],
                  max_ticks=args.swing_ticks if name == "swing" else None)
        if name == "swing" and not caught:
            raise SystemExit(f"mpc_videos: no swing caught in the swing route's first {args.swing_ticks} ticks")
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KB, {s['video_frames']} frames): "
              f"{s['holds_reached']}/{s['holds_total']} holds, {s['grip_breaks']} breaks, {s['falls']} falls, "
              f"peak {s['peak_grip_force']:.2f} / {s['grip_force']:.2f} N, {s['sim_time_s']:.1f} s simulated"
              + (f", caught at {caught['at']:.2f} s" if caught else ""))


if __name__ == "__main__":
    main()
