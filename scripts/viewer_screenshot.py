"""A screenshot of `stick-mj view` mid-climb, and the viewer's measured pace, on a virtual X display.

    python scripts/viewer_screenshot.py --out docs/img/viewer.png

Starts Xvfb (Debian's xvfb and xdotool, as the tests), runs ``stick-mj view`` on the
standard route (two_arm, the CEM neck policy), lets it climb ``--seconds`` of wall time at
speed 1, pauses it with Space (the screenshot is taken paused), and prints how long the
viewer took to open and how much simulated time passed per wall second (the real-time
factor), then quits through the viewer's own Ctrl+Q.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from xvfb import Lines, VirtualDisplay  # noqa: E402

from stick_mj.visual.video import save_png  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("docs/img/viewer.png"))
    ap.add_argument("--seconds", type=float, default=12.0, help="wall seconds of climbing before the screenshot")
    ap.add_argument("--width", type=int, default=1500)
    ap.add_argument("--height", type=int, default=950)
    args = ap.parse_args()
    with VirtualDisplay(args.width, args.height) as xd:
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "stick_mj", "view", "--paused"], env=xd.env(),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            lines = Lines(proc)
            lines.wait(r"ready t=0\.000", timeout=300)
            opened = time.perf_counter() - start
            xd.key("space")
            lines.wait(r"resumed")
            wall0 = time.perf_counter()
            time.sleep(args.seconds)
            xd.key("space")
            paused = float(lines.wait(r"paused t=(\d+\.\d+)")[1])
            wall = time.perf_counter() - wall0
            time.sleep(2.0)  # the paused frame drawn
            window = xd.screenshot()[: args.height * 2 // 3, : args.width * 2 // 3]  # GLFW's default window
            save_png(args.out, window)
            xd.key("ctrl+q")
            lines.wait(r"closed t=")
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
    print(f"wrote {args.out} ({window.shape[1]}x{window.shape[0]})")
    print(f"viewer open after {opened:.1f} s; {paused:.2f} s simulated in {wall:.1f} s wall at speed 1: "
          f"{paused / wall:.2f}x real time")


if __name__ == "__main__":
    main()
