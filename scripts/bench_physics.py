"""Benchmark: how much faster than simulated real time a physics climb runs.

    .venv/bin/python scripts/bench_physics.py                  # two_arm cem and nprs-gd, chain4 nprs-gd; seed 0
    .venv/bin/python scripts/bench_physics.py --cases two_arm:nprs-gd --repeat 3
    .venv/bin/python scripts/bench_physics.py --grip hand --headless   # the honest grip's loop, no video
    .venv/bin/python scripts/bench_physics.py --cases two_arm:hang --route staircase --grip hand --headless
    .venv/bin/python scripts/bench_physics.py --headless --phases   # where a tick's time goes

For each case it climbs the route (default: standard) twice: headless, and with the MP4 video
(640x480, 30 fps, track camera). It prints simulated time, wall time, the real-time factor
``sim / wall`` and the same factor from the process's own CPU time (``sim / cpu``: less
sensitive to other load on a shared machine; the video's encoder runs in a separate ffmpeg
process and is not in it). BLAS and llvmpipe are pinned to one thread, so the headless run
uses one core. Each case first climbs the short route once (imports, policy weights, GL
context: start-up, not climbing); the best of ``--repeat`` runs is reported. ``--phases``
also times the parts of a tick in the headless run (ms per tick, wall): the mink local phase,
the physics steps (``mj_step`` with the grip loads and the effort of every step), the checks
after a tick, and the rest (planner, follower, servo). ``bare mj_step``: the bound, bare
``mj_step`` s on the same scene per wall second (``share``: ``sim / wall`` over it); ``cpu share``:
``sim / cpu`` over the bare steps' rate per CPU second (under load a 10-second climb waits for the
core more than a 0.1-second bound does, which lowers ``share`` but not ``cpu share``). ``in
rollouts``: the model-predictive climber's (``mpc``) share of the wall time in its rollouts.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import collections  # noqa: E402
import contextlib  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402


def run(agent_name: str, controller: str, video: bool, route_name: str = "standard", grip: str = "weld") -> dict:
    from stick_mj.commands.climb import ClimbOutputs, climb
    from stick_mj.simulation.scene import SceneOptions
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    agent, route = load_agent(agent_name), load_route(route_name)
    with tempfile.TemporaryDirectory() as tmp:
        outputs = ClimbOutputs(video=Path(tmp) / "bench.mp4" if video else None)
        wall, cpu = time.perf_counter(), time.process_time()
        s = climb(agent, route, controller, outputs=outputs, scene_options=SceneOptions(grip=grip))
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"sim": s["sim_time_s"], "wall": wall, "cpu": cpu, "ticks": s["ticks"], "finished": s["reached_finish"],
            "frames": s.get("video_frames", 0), "rollouts": s.get("mpc_rollout_wall_s")}


PHASES = {"mink local phase": ("simulation.physics_body", "PhysicsBody", "local_step"),
          "physics steps": ("simulation.physics_step", "PhysicsStep", "run"),
          "checks": ("simulation.physics_body", "PhysicsBody", "_check")}
"""Timed parts of a tick: (module of stick_mj, class, method)."""


@contextlib.contextmanager
def timed_phases(totals: collections.Counter):
    """Time the :data:`PHASES` while inside (wall seconds into ``totals``)."""
    import importlib

    owners = {label: getattr(importlib.import_module(f"stick_mj.{module}"), cls)
              for label, (module, cls, _) in PHASES.items()}
    originals = {label: getattr(owners[label], name) for label, (_, _, name) in PHASES.items()}

    def timer(label: str, method):
        def call(*args, **kwargs):
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                totals[label] += time.perf_counter() - start
        return call

    for label, (_, _, name) in PHASES.items():
        setattr(owners[label], name, timer(label, originals[label]))
    try:
        yield
    finally:
        for label, (_, _, name) in PHASES.items():
            setattr(owners[label], name, originals[label])


def bare_rate(agent_name: str, route_name: str, grip: str, steps: int = 5000) -> tuple[float, float]:
    """The bound: simulated seconds per wall second and per CPU second of bare ``mj_step`` s on the
    climb's own scene, from the start pose hanging by the start grips with the actuators holding it
    (no controller); the best of 3 runs each."""
    import mujoco
    import numpy as np

    from stick_mj.planning.planner import initial_pose
    from stick_mj.simulation.physics_body import PhysicsBody
    from stick_mj.simulation.scene import SceneOptions
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    agent, route = load_agent(agent_name), load_route(route_name)
    backend = PhysicsBody(agent, route, SceneOptions(grip=grip))
    pivot = next(iter(route.start))
    backend.reset(pivot, initial_pose(backend.rooting_at(pivot)), dict(route.start))
    m, d = backend.model, backend.data
    wall = cpu = np.inf
    for _ in range(3):
        state = mujoco.MjData(m)
        mujoco.mj_copyData(state, m, d)
        start, start_cpu = time.perf_counter(), time.process_time()
        mujoco.mj_step(m, state, steps)
        wall, cpu = min(wall, time.perf_counter() - start), min(cpu, time.process_time() - start_cpu)
    return steps * m.opt.timestep / wall, steps * m.opt.timestep / cpu


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", default=["two_arm:cem", "two_arm:nprs-gd", "chain4:nprs-gd"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--grip", default="weld", choices=["weld", "pin", "hand"], help="grip kind (default limits)")
    ap.add_argument("--headless", action="store_true", help="skip the video runs")
    ap.add_argument("--route", default="standard", help="the route climbed (built-in name or file)")
    ap.add_argument("--phases", action="store_true", help="also time the parts of a tick (headless)")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores shared: figures are noisy under load)")
    print("| case | mode | ticks | sim s | wall s | sim/wall | sim/cpu | ms/tick (wall) | frames | bare mj_step "
          "| share | cpu share | in rollouts |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for case in args.cases:
        agent, controller = case.split(":", 1)
        run(agent, controller, not args.headless, "short", args.grip)  # warm-up: imports, weights, GL context
        for video in (False,) if args.headless else (False, True):
            best = min((run(agent, controller, video, args.route, args.grip) for _ in range(args.repeat)),
                       key=lambda r: r["wall"])
            mode = "video 640x480@30" if video else "headless"
            if not best["ticks"]:  # refused at its first move (e.g. chain4 on the mantle route): nothing to time
                print(f"| {agent} {controller} {args.grip} {args.route} | {mode} | 0 | - | {best['wall']:.2f} "
                      f"| - | - | - | {best['frames']} | | | | | (refused before its first tick)", flush=True)
                continue
            bare, bare_cpu = bare_rate(agent, args.route, args.grip)  # the bound, timed right after the climb
            print(f"| {agent} {controller} {args.grip} {args.route} | {mode} | {best['ticks']} | {best['sim']:.1f} | "
                  f"{best['wall']:.2f} | "
                  f"{best['sim'] / best['wall']:.1f}x | {best['sim'] / best['cpu']:.1f}x | "
                  f"{1e3 * best['wall'] / best['ticks']:.2f} | {best['frames']} | {bare:.0f}x | "
                  f"{best['sim'] / best['wall'] / bare:.2f} | {best['sim'] / best['cpu'] / bare_cpu:.2f} | "
                  f"{'-' if best['rollouts'] is None else format(best['rollouts'] / best['wall'], '.0%')} |"
                  + ("" if best["finished"] else " (did not finish)"), flush=True)
        if args.phases:
            totals: collections.Counter = collections.Counter()
            with timed_phases(totals):
                r = run(agent, controller, False, args.route, args.grip)
            rest = r["wall"] - sum(totals.values())
            parts = ", ".join(f"{label} {1e3 * totals[label] / r['ticks']:.2f}" for label in PHASES)
            print(f"|   {agent} {controller} ms per tick: {parts}, rest {1e3 * rest / r['ticks']:.2f} "
                  f"(of {1e3 * r['wall'] / r['ticks']:.2f}) | | | | | | | | | | | | |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
