"""Render the scene picture of docs/scene.md: two_arm on the standard route, `route` camera.

    MUJOCO_GL=egl .venv/bin/python scripts/render_scene.py [-o docs/img/scene.png]

Prints the render time per frame (software EGL on CPU machines; noisy under load).
"""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np

from stick_mj.infra.atomic import write_bytes
from stick_mj.simulation.scene import build_scene
from stick_mj.world.agents import load_agent
from stick_mj.world.kinematics import Rooting
from stick_mj.world.routes import load_route


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", type=Path, default=Path("docs/img/scene.png"))
    parser.add_argument("--camera", default="route", help="camera name (route or track)")
    args = parser.parse_args()

    agent, route = load_agent("two_arm"), load_route("standard")
    scene = build_scene(agent, route)
    model, data = scene.model, mujoco.MjData(scene.model)
    pivot = next(iter(route.start))
    rooting = Rooting(agent, pivot)
    # a reaching pose from the start hold: arm up and right, elbows bent
    scene.set_pose(data, rooting, np.array([1.2, 0.6, -0.5, 0.9]), scene.hold_position(route.start[pivot]))
    scene.grab(model, data, pivot, route.start[pivot])
    mujoco.mj_forward(model, data)

    width, height = model.vis.global_.offwidth, model.vis.global_.offheight
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=args.camera)
        renderer.render()  # warm-up: the first frame uploads textures
        t0 = time.perf_counter()
        frames = 5
        for _ in range(frames):
            renderer.update_scene(data, camera=args.camera)
            pixels = renderer.render()
        per_frame = (time.perf_counter() - t0) / frames
    buffer = io.BytesIO()
    iio.imwrite(buffer, pixels, extension=".png")
    write_bytes(args.out, buffer.getvalue())
    print(f"wrote {args.out} ({width}x{height}, camera {args.camera}): {per_frame * 1000:.1f} ms per frame")


if __name__ == "__main__":
    main()
