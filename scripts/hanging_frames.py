"""docs/img/hanging_staircase.png, hanging_swing.png, hanging_mantle.png: the hanging climber under the hand grip.

    MUJOCO_GL=egl .venv/bin/python scripts/hanging_frames.py [--agent two_arm]
    MUJOCO_GL=egl .venv/bin/python scripts/hanging_frames.py --swing --out docs/img/hanging_swing.png
    MUJOCO_GL=egl .venv/bin/python scripts/hanging_frames.py --mantle --out docs/img/hanging_mantle.png
    MUJOCO_GL=egl .venv/bin/python scripts/hanging_frames.py --transfer --out docs/img/hanging_transfer.png
    MUJOCO_GL=egl .venv/bin/python scripts/hanging_frames.py --controller mpc --route descent \
        --out docs/img/mpc_descent.png
    MUJOCO_GL=egl .venv/bin/python scripts/hanging_frames.py --controller mpc --swing --out docs/img/mpc_swing.png

One physics climb (``--controller hang --grip hand``, seed 0; ``--controller mpc``: the model-
predictive climber), frames side by side, one camera on the whole route. Default: the staircase
(``--route``), a frame at the start and after the grasp of every third hold. ``--swing``: the
``swing`` route's first swing move, a frame at the pump's start, at every turning point of the
swing, and at the catch (``--controller mpc``: the model-predictive climber's pumped swing, at
its start, its last two turning points, the catch, and 0.4 s after it). ``--mantle``: the
``mantle`` route's first move, a frame at its start, folded over the hold, turned over the top,
half-way up, and after the grasp of the hold above. ``--transfer``: random wall 4's mantle (0.25
m right and 0.35 m up from ``o``), a frame standing over ``o``, at the grasp of the new hold
with both hands on, half-way through the transfer, and after letting go of ``o``. Red: the COM,
blue: the holds held. Printed per frame: the time, the holds reached and the peak grip force and
moment so far against the grip's limits.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from stick_mj.climbers.loop import Callback
from stick_mj.commands.climb import climb  # noqa: E402
from stick_mj.simulation.scene import AGENT_Y, SceneOptions  # noqa: E402
from stick_mj.visual.video import Overlay, decorate  # noqa: E402
from stick_mj.world.agents import load_agent  # noqa: E402
from stick_mj.world.routes import load_route, route_from_dict  # noqa: E402

HEIGHT, WIDTH = 330, 440
TRANSFER = route_from_dict({"name": "transfer", "holds": {"start": [0.0, -0.1], "o": [0.0, 0.0], "m": [0.25, 0.345]},
                            "start": {"left_hand": "start"}, "sequence": ["o", "m"]})
EVERY = 3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="two_arm")
    parser.add_argument("--swing", action="store_true", help="the swing route's first swing move")
    parser.add_argument("--mantle", action="store_true", help="the mantle route's first move")
    parser.add_argument("--transfer", action="store_true", help="a mantle off to the side: the two-hand transfer")
    parser.add_argument("--route", default="staircase", help="the default strip's route")
    parser.add_argument("--controller", default="hang", choices=["hang", "mpc"],
                        help="the climber (the mantle and transfer strips are the hanging climber's)")
    parser.add_argument("--out", default="docs/img/hanging_staircase.png")
    args = parser.parse_args()
    name = "swing" if args.swing else "mantle" if args.mantle else args.route
    route = TRANSFER if args.transfer else load_route(name)
    # the camera: the whole staircase, or the move's two holds up close
    focus, distance, shift = (("o", "w1"), 1.15, -0.05) if args.swing else (("h0", "h1"), 1.6, 0.0) \
        if args.mantle else (("o", "m"), 1.3, 0.0) if args.transfer else (tuple(route.holds), 1.8, 0.1)
    frames: list[np.ndarray] = []
    captions: list[str] = []
    state: dict = {"shown": set(), "turns": 0, "omega": 0.0, "done": False}

    def render(f, label: str) -> None:
        be = f.body
        if "renderer" not in state:
            state["renderer"] = mujoco.Renderer(be.model, HEIGHT, WIDTH)
        renderer = state["renderer"]
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        points = np.array([route.holds[h] for h in focus])
        middle = (points.min(axis=0) + points.max(axis=0)) / 2
        below = 0.3 if args.mantle else 0.1 if args.transfer else 0.12
        camera.lookat[:] = [middle[0] + shift, AGENT_Y, middle[1] - below]
        camera.distance, camera.azimuth, camera.elevation = distance, 90.0, 0.0
        renderer.update_scene(be.data, camera)
        grips = be.grips()
        limits = be.scene.grip_limits
        decorate(renderer.scene, np.array([route.holds[h] for h in route.sequence]),
                 Overlay(goal=None, com=tuple(be.com()), reached=[route.holds[h] for h in grips.values()]), AGENT_Y)
        frames.append(renderer.render().copy())
        captions.append(f"{label}t {be.time:4.1f} s  peak F {be.monitor.peak_force.max():.1f}/{limits.force:.1f} N  "
                        f"M {be.monitor.peak_moment.max():.2f}/{limits.torque:.2f} N m")

    def every_third_hold(f) -> None:
        reached = sum(m.reached and not m.matching for m in f.record.moves)
        last = f.record.moves[-1] if f.record.moves else None
        just_grasped = f.move is None and last is not None and last.reached and not last.matching
        if reached in state["shown"] or (reached and not just_grasped) or reached % EVERY:
            return
        state["shown"].add(reached)
        render(f, f"{reached}/{len(route.sequence)}  ")

    def first_swing(f) -> None:
        swing = getattr(f, "swing", None)
        if state["done"]:
            return
        if swing is None or not swing.pumping:
            if state["turns"]:  # the swing move ended: the hand has caught its hold
                render(f, "caught  ")
                state["done"] = True
            return
        if not state["turns"]:
            render(f, "pump starts  ")
            state["turns"] = 1
        elif swing.omega * state["omega"] < 0:  # a turning point
            state["turns"] += 1
            render(f, f"turn {state['turns'] - 1}  ")
        state["omega"] = swing.omega or state["omega"]

    def mpc_swing(f) -> None:
        """The model-predictive climber's first pumped swing: its turning points are where the COM's
        angle about the pivot turns back; the catch is the follower's count of catches."""
        if state["done"]:
            return
        caught = sum(f.catches.values())
        if caught:
            if not state.get("after"):
                render(f, "caught, let go  " if f.catches["let go"] else "caught  ")
                state["after"] = f.body.time
            elif f.body.time - state["after"] >= 0.4:
                render(f, "swinging on  ")
                state["done"] = True
            return
        if not f._swinging():
            return
        rel = f.body.com() - f.body.effector_position(f.pivot)
        theta = float(np.arctan2(rel[0], -rel[1]))
        omega = theta - state.get("theta", theta)
        state["theta"] = theta
        if not state["turns"]:
            render(f, "pump starts  ")
            state["turns"] = 1
        elif omega * state["omega"] < 0:  # a turning point
            state["turns"] += 1
            render(f, f"turn {state['turns'] - 1}  ")
        state["omega"] = omega or state["omega"]

    def first_mantle(f) -> None:
        if state["done"]:
            return
        if not getattr(f, "mantle", False):
            if state["shown"]:  # the mantle move ended: the hand has taken the hold above
                render(f, "grasped  ")
                state["done"] = True
            return
        leg, tick = f._leg, f._tick
        marks = {(0, 1): "hanging  ", (1, 1): "folded  ", (2, 1): "turned over  ",
                 (2, f._path[2].ticks // 2): "standing up  "}
        if (leg, tick) in marks and (leg, tick) not in state["shown"]:
            state["shown"].add((leg, tick))
            render(f, marks[leg, tick])

    def transfer(f) -> None:
        tr = getattr(f, "_transfer", None)
        if state["done"]:
            return
        if tr is None:
            if state["shown"]:  # the transfer ended: the old hold let go
                render(f, "let go  ")
                state["done"] = True
            elif getattr(f, "mantle", False) and (f._leg, f._tick) == (0, 1) and not state["turns"]:
                state["turns"] = 1
                render(f, "hanging  ")
            return
        if not state["shown"]:
            state["start"] = f.body.time
        since = int((f.body.time - state["start"]) / 0.5 + 1e-9)
        if since not in state["shown"] and since <= 2:
            state["shown"].add(since)
            render(f, "both hands on  " if not since else f"+{0.5 * since:.1f} s  ")

    swing_observer = mpc_swing if args.controller == "mpc" else first_swing
    observer = swing_observer if args.swing else first_mantle if args.mantle else transfer if args.transfer \
        else every_third_hold
    controller = "hang" if args.mantle or args.transfer else args.controller
    # the MPC's first swing is caught within ~350 ticks of the start: the strip needs no more
    ticks = 1500 if args.mantle or args.transfer else 700 if args.swing and controller == "mpc" else None
    summary = climb(load_agent(args.agent), route, controller, scene_options=SceneOptions(grip="hand"),
                    observers=[Callback(observer)], max_ticks=ticks)
    if args.swing and controller == "mpc":  # the pump's start, its last two turning points, the catch, after it
        frames, captions = frames[:1] + frames[-4:], captions[:1] + captions[-4:]
    strip = np.concatenate(frames, axis=1)
    imageio.imwrite(args.out, strip)
    for c in captions:
        print(c)
    print(f"wrote {args.out}: {len(frames)} frames; {summary['holds_reached']}/{summary['holds_total']} holds, "
          f"{summary['grip_breaks']} breaks, {summary['falls']} falls")


if __name__ == "__main__":
    main()
