"""Rollouts as a service against MuJoCo's own open-loop rollouts: steps per second, one run.

    nice -n 10 .venv/bin/python scripts/bench_rollouts.py [--agent two_arm] [--grip hand] [--samples 24]
        [--horizon 0.6] [--offset 3.0] [--threads 2] [--rounds 7]

From a body hanging from its start hold (``--grip``, the route's start, 10 still ticks), the same
actuator targets (``--samples`` rollouts of ``--horizon`` s at the body's timestep, each a ramp to
a random offset of ``--offset`` rad standard deviation, seed 0) are rolled out, alternated round
by round (the median of ``--rounds`` is printed, and the best):

- *service*: :meth:`stick_mj.simulation.rollouts.Rollouts.run`, everything the climbers read
  (effectors, speeds, COM, grip forces, qpos, energy) and the grips' breaking rule on the forces,
  from the body's overloads;
- *raw*: ``mujoco.rollout.rollout`` of the same planning model, initial state and targets with
  ``--threads`` MjData (its persistent pool), the held grips carried as ``eq_active`` in the
  control (``mjSTATE_CTRL | mjSTATE_EQ_ACTIVE``: ``mujoco.rollout`` resets the rest of the state to
  the model's defaults), the full physics state recorded and nothing computed from it.

The target: the service at >= 80% of the raw rate on 2 threads with the rule on. The load average is
printed (the machine is shared: the figures move with it, their ratio less).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import mujoco
import mujoco.rollout
import numpy as np

from stick_mj.planning.planner import initial_pose
from stick_mj.simulation.body import JointStep
from stick_mj.simulation.physics_body import PhysicsBody
from stick_mj.simulation.rollouts import Rollouts
from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import load_agent
from stick_mj.world.grips import GRIPS
from stick_mj.world.routes import load_route

_RAW_CONTROL = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_EQ_ACTIVE)
_START = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="two_arm")
    parser.add_argument("--route", default="standard")
    parser.add_argument("--grip", choices=GRIPS, default="hand")
    parser.add_argument("--samples", type=int, default=24)
    parser.add_argument("--horizon", type=float, default=0.6, help="s")
    parser.add_argument("--offset", type=float, default=3.0, help="the targets' random offsets, rad (std)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args(argv)
    for name in ("samples", "threads", "rounds"):
        if getattr(args, name) < 1:
            print(f"bench_rollouts: error: --{name}: {getattr(args, name)} must be positive", file=sys.stderr)
            return 2
    if not 0 <= args.offset < 10:
        print(f"bench_rollouts: error: --offset: {args.offset} must be in [0, 10) rad", file=sys.stderr)
        return 2
    if not 0 < args.horizon < 10:
        print(f"bench_rollouts: error: --horizon: {args.horizon} must be in (0, 10) s", file=sys.stderr)
        return 2
    route = load_route(args.route)
    body = PhysicsBody(load_agent(args.agent), route, SceneOptions(grip=args.grip))
    pivot = next(iter(route.start))
    body.reset(pivot, initial_pose(body.rooting_at(pivot)), dict(route.start))
    for _ in range(10):
        body.apply(JointStep(np.zeros(body.rooting.n)))
    model, data = body.model, body.data
    service = Rollouts(body.scene, samples=args.samples, threads=args.threads)
    service.sync(model)
    steps = max(1, round(args.horizon / service.model.opt.timestep))
    # each rollout ramps the targets to a random offset over the horizon (as a planner's candidates)
    ramp = np.linspace(0.0, 1.0, steps)[None, :, None]
    ctrl = data.ctrl + args.offset * np.random.default_rng(0).standard_normal((args.samples, 1, model.nu)) * ramp
    overload = body.monitor.get_state()[0]
    # mujoco.rollout: the same planning model and start; the grips' eq_active travel with the targets
    start = np.empty(mujoco.mj_stateSize(service.model, _START))
    mujoco.mj_getState(model, data, start, _START)
    raw_control = np.concatenate([ctrl, np.broadcast_to(data.eq_active.astype(float), (*ctrl.shape[:2], model.neq))],
                                 axis=-1)
    thread_data = [mujoco.MjData(service.model) for _ in range(args.threads)]
    warm = np.repeat(data.qacc_warmstart[None], args.samples, axis=0)

    def raw() -> np.ndarray:
        state, _ = mujoco.rollout.rollout(service.model, thread_data, np.repeat(start[None], args.samples, axis=0),
                                          raw_control, control_spec=_RAW_CONTROL, initial_warmstart=warm,
                                          persistent_pool=True)
        return state

    # the same physics both ways (the qpos of the last step), before anything is timed
    qpos = raw()[:, -1, 1:1 + model.nq]
    result = service.run(data, ctrl, overload)
    np.testing.assert_allclose(result.qpos[:, -1], qpos, atol=1e-9, err_msg="the two rollouts differ")
    load = os.getloadavg()[0]
    times: dict[str, list[float]] = {"service": [], "raw": []}
    clock = time.perf_counter
    for _ in range(args.rounds):
        for name, call in (("service", lambda: service.run(data, ctrl, overload)), ("raw", raw)):
            begin = clock()
            call()
            times[name].append(clock() - begin)
    rate = {name: args.samples * steps / np.array(t) for name, t in times.items()}
    med = {name: float(np.median(r)) for name, r in rate.items()}
    best = {name: float(r.max()) for name, r in rate.items()}
    broke = int((result.breaks >= 0).any(axis=1).sum())
    print(f"{args.agent} under the {args.grip} grip, {args.samples} rollouts x {steps} steps "
          f"({args.horizon} s at {service.model.opt.timestep} s), {args.threads} threads, {args.rounds} rounds "
          f"alternated; {broke} of the rollouts break a grip")
    print(f"service (breaking rule on) {med['service']:.0f} steps/s (best {best['service']:.0f}); "
          f"mujoco.rollout raw {med['raw']:.0f} steps/s (best {best['raw']:.0f}): "
          f"{med['service'] / med['raw']:.0%} of the raw rate (best to best {best['service'] / best['raw']:.0%})")
    print(f"(load average {load:.1f} before, {os.getloadavg()[0]:.1f} after, on {os.cpu_count()} cores, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")
    mujoco.rollout.shutdown_persistent_pool()
    return 0


if __name__ == "__main__":
    sys.exit(main())
