"""Rollouts as a service: roll a climbing scene forward from one state, many control sequences at once.

A :class:`Rollouts` owns a *planning model*: a copy of the scene's model with one sensor added
(an accelerometer on the root hand, which makes MuJoCo run ``mj_rnePostConstraint`` after every
step, so ``cfrc_ext`` holds each hand's grip force), stepped by :class:`mujoco.batch.Batch` on
every core. The grips a body holds live partly in its model (a grip's anchor ``eq_data``, a hand
grip's moment friction and its wrist's torque limit, the footholds' contact bits): :meth:`sync`
copies them from the body's model, and :meth:`run` starts every rollout from the body's state
*including* ``eq_active`` (which ``mujoco.rollout`` would reset to ``eq_active0``), so the held
grips are carried. :meth:`grabbed` and :meth:`released` give the state (and planning model) of the
body just after a grasp or a let-go, to roll out what would follow one.

What a rollout reports per physics step (:class:`RolloutResult`): the effectors' planar
positions and speeds, the COM, each hand's grip force (the norm of the force part of its hand
body's ``cfrc_ext``: the connect or weld constraint's force on that hand, the same figure as the
grip monitor's), and qpos; per rollout, where the grips' breaking rule (the grip monitor's, in C,
from the body's overloads) first breaks each grip on those forces. A rollout goes on past such a
step with the grip held: what follows a break is not the body's future, and a planner discards it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from stick_mj.simulation.scene import Scene

_CTRL = int(mujoco.mjtState.mjSTATE_CTRL)
_SYNCED = ("eq_data", "tendon_frictionloss", "actuator_forcerange", "geom_conaffinity", "body_conaffinity")
"""Model fields a grip or foothold changes at run time (:meth:`Scene.grab`, :meth:`Scene.set_foothold`)."""
_POSITIONAL = ("site_xpos", "subtree_com", "energy")
_AFTER = ("cfrc_ext", "qpos")
_RECORDED = _POSITIONAL + _AFTER


@dataclass(frozen=True)
class _ClosedState:
    """The live state a closed-loop policy reads (:meth:`Rollouts.run_closed`), ``(samples, ...)`` each."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    site_xpos: np.ndarray
    subtree_com: np.ndarray
    energy: np.ndarray


Policy = Callable[[int, _ClosedState], np.ndarray]
"""A feedback law: ``policy(k, state)`` the targets ``(samples, nu)`` of physics step ``k``."""


@dataclass(frozen=True)
class RolloutResult:
    """Per rollout ``i`` and physics step ``s`` (after the step): ``effector[i, s, k]`` the planar
    position of effector ``k`` (the scene's order), ``effector_speed[i, s, k]`` its speed (m/s, from
    the positions), ``com[i, s]``, ``grip_force[i, s, k]`` (N; 0 for a free hand), ``qpos[i, s]``,
    ``kinetic[i, s]``."""

    effector: np.ndarray
    effector_speed: np.ndarray
    com: np.ndarray
    grip_force: np.ndarray
    qpos: np.ndarray
    kinetic: np.ndarray
    """The body's kinetic energy, J (samples, steps)."""
    breaks: np.ndarray
    """``breaks[i, k]``: the step after which the breaking rule breaks effector ``k``'s grip in rollout
    ``i``, -1 never (samples, effectors)."""


def planning_model(scene: Scene, timestep: float | None = None) -> mujoco.MjModel:
    """``scene``'s model with an accelerometer on the root hand (module docstring), stepped at
    ``timestep`` (None: the scene's)."""
    spec = scene.spec.copy()
    if timestep is not None:
        spec.option.timestep = timestep
    spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)  # the kinetic energy, per step
    spec.add_sensor(name="rollouts/accelerometer", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=scene.agent.root)
    return spec.compile()


class Rollouts:
    """Batched rollouts of ``scene`` (module docstring) on ``threads`` threads."""

    def __init__(self, scene: Scene, *, samples: int, threads: int = 2, timestep: float | None = None):
        self.scene = scene
        self.samples = samples
        self.model = planning_model(scene, timestep)
        self.batch = mujoco.batch.Batch(self.model, samples, nthread=threads, persistent=True)
        self._qpos, self._qvel, self._act, self._eq = (self.batch.bind(k) for k in ("qpos", "qvel", "act", "eq_active"))
        self._warm, self._ctrl = self.batch.bind("qacc_warmstart"), self.batch.bind("ctrl")
        m = self.model
        self._sites = np.array([m.site(e).id for e in scene.effectors])
        self._hands = np.array([m.body(f"hand/{e}").id for e in scene.effectors])
        self.monitor = scene.grip_monitor(float(m.opt.timestep))
        """The breaking rule at the planning model's timestep (its parameters; no state of its own)."""
        self.steps = 0
        """Physics steps rolled out so far (every rollout's)."""
        self.seconds = 0.0
        """Wall time spent in :meth:`run`, s."""

    def sync(self, model: mujoco.MjModel) -> None:
        """Copy the grip and foothold fields of the body's ``model`` into the planning model."""
        for name in _SYNCED:
            getattr(self.model, name)[...] = getattr(model, name)
        self.batch.set_models(self.model)

    def grabbed(self, data: mujoco.MjData, effector: str, hold: str) -> mujoco.MjData:
        """The state of ``data`` with ``effector`` gripping ``hold`` where it is now, for :meth:`run`
        (the grip's anchor, moment friction and wrist limit go into the planning model, as
        :meth:`Scene.grab` puts them into the body's; the next :meth:`sync` takes them back)."""
        scratch = self._scratch(data)
        self.scene.grab(self.model, scratch, effector, hold)
        self.batch.set_models(self.model)
        return scratch

    def released(self, data: mujoco.MjData, effector: str) -> mujoco.MjData:
        """The state of ``data`` with ``effector`` let go (its moment friction and wrist limit freed
        in the planning model, as :meth:`Scene.release` does in the body's), for :meth:`run`."""
        scratch = self._scratch(data)
        self.scene.release(scratch, effector, self.model)
        self.batch.set_models(self.model)
        return scratch

    def _scratch(self, data: mujoco.MjData) -> mujoco.MjData:
        scratch = mujoco.MjData(self.model)
        scratch.qpos[:], scratch.qvel[:], scratch.act[:] = data.qpos, data.qvel, data.act
        scratch.ctrl[:], scratch.qacc_warmstart[:] = data.ctrl, data.qacc_warmstart
        scratch.eq_active[:] = data.eq_active
        return scratch

    def run(self, data: mujoco.MjData, ctrl: np.ndarray, overload: np.ndarray | None = None) -> RolloutResult:
        """Roll ``ctrl`` (samples, steps, nu) out from ``data``'s state (its grips included); ``overload``:
        each hand's overload of the body's breaking rule now (its monitor's ``get_state()[0]``; None: 0)."""
        start = time.perf_counter()
        ctrl = np.asarray(ctrl, dtype=float)
        n, steps = ctrl.shape[:2]
        if n != self.samples:
            raise ValueError(f"rollouts: {n} control sequences for a batch of {self.samples}")
        self._load(data)
        out = self.batch.rollout(steps, control=ctrl, control_spec=_CTRL, record=_RECORDED)
        self.steps += n * steps
        result = self._result(out, overload)  # derived fields: of each step's start state (mj_step's forward pass)
        self.seconds += time.perf_counter() - start
        return result

    def run_closed(self, data: mujoco.MjData, steps: int, policy: Policy,
                   overload: np.ndarray | None = None) -> tuple[RolloutResult, np.ndarray]:
        """Roll out ``steps`` physics steps from ``data``'s state, each step's targets ``(samples, nu)``
        given by ``policy(k, state)`` from the state it starts from (a feedback law inside the
        rollout: ``state`` has the live ``qpos``, ``qvel``, ``ctrl``, ``site_xpos``, ``subtree_com``
        and ``energy`` of every rollout, the derived fields current); the result and the targets
        played ``(samples, steps, nu)``. Played open loop by :meth:`run` (or by the body) from the
        same state, those targets give the same trajectory to the last bit (the persistent batch's
        ``mj_step`` continues from the velocity stage computed here, which it would compute itself);
        ``overload`` as :meth:`run`'s."""
        start = time.perf_counter()
        self._load(data)
        b = self.batch
        state = _ClosedState(*(b.bind(k) for k in ("qpos", "qvel", "ctrl", "site_xpos", "subtree_com", "energy")))
        velocity = int(mujoco.mjtStage.mjSTAGE_VEL)
        b.forward(stage=velocity)
        records = {k: b.bind(k) for k in _RECORDED}
        out = {k: np.empty((self.samples, steps, *v.shape[1:]), dtype=v.dtype) for k, v in records.items()}
        played = np.empty((self.samples, steps, self.model.nu))
        for k in range(steps):
            played[:, k] = state.ctrl[:] = policy(k, state)
            for name in _POSITIONAL:  # as :meth:`run` records them: of the step's start state
                out[name][:, k] = records[name]
            b.step(stage=velocity)
            for name in _AFTER:  # the state after the step, and the constraint forces of its start
                out[name][:, k] = records[name]
        self.steps += self.samples * steps
        result = self._result(out, overload)
        self.seconds += time.perf_counter() - start
        return result, played

    def _load(self, data: mujoco.MjData) -> None:
        """Every rollout starts from ``data``'s state, its grips (``eq_active``) included."""
        self._qpos[:] = data.qpos
        self._qvel[:] = data.qvel
        self._act[:] = data.act
        self._warm[:] = data.qacc_warmstart
        self._ctrl[:] = data.ctrl
        self._eq[:] = data.eq_active

    def _result(self, out: dict, overload: np.ndarray | None) -> RolloutResult:
        effector = out["site_xpos"][:, :, self._sites][..., [0, 2]]
        steps = effector.shape[1]
        moved = np.linalg.norm(np.diff(effector, axis=1), axis=-1) / self.model.opt.timestep
        speed = np.concatenate([moved[:, :1], moved], axis=1) if steps > 1 else np.zeros(effector.shape[:-1])
        force = np.linalg.norm(out["cfrc_ext"][:, :, self._hands, 3:], axis=-1)
        breaks = self.monitor.first_breaks(force, overload)
        return RolloutResult(effector=effector, effector_speed=speed, com=out["subtree_com"][:, :, 1][..., [0, 2]],
                             grip_force=force, qpos=out["qpos"], kinetic=out["energy"][:, :, 1], breaks=breaks)
