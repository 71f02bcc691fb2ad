"""The one physics step of every simulated body: substeps, motor noise, the grips' rule, breaks, effort.

Every path that simulates a climb (the physics backend, the stance climber, the plausibility
replay, the suite's ``Physics.step``) advances MuJoCo through :meth:`PhysicsStep.run`: ``n``
physics steps, each after its actuator targets (a row of ``ctrl``, e.g. a ramp over the tick)
and a fresh draw of motor noise (a Gaussian torque on every actuated joint from the run's
seed); after each step the grips' loads and their breaking rule (:class:`~stick_mj.simulation.grip_monitor.
GripMonitor`); a grip that breaks lets go (:meth:`Scene.release`) before the next step, and
the caller hears of it (``on_break``); the actuators' effort (``work``: the sum of
``|force * velocity| dt``, ``torque_sq``: of ``force . force dt``) is summed when asked for.

The loop runs in C (:mod:`stick_mj.simulation.native`): one call per tick instead of one Python round trip
per physics step, the same floating-point operations in the same order (docs/physics.md, Speed).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

import mujoco
import numpy as np

from stick_mj.simulation import native
from stick_mj.simulation.grip_monitor import GripMonitor
from stick_mj.simulation.scene import Scene


class PhysicsStep:
    """Physics steps of ``data`` under ``model`` (a scene's, or a copy of it), see the module docstring.

    ``monitor`` None: no grip is measured (an unlimited weld whose loads nobody reads); the
    motor noise is drawn from ``rng`` (the run's generator, seeded by its seed);
    ``on_break(effector)`` is called after a broken grip has let go; ``effort``: sum the work
    and squared torque of the actuators.
    """

    def __init__(self, scene: Scene, model: mujoco.MjModel, data: mujoco.MjData, *, monitor: GripMonitor | None,
                 motor_noise: float = 0.0, rng: np.random.Generator | None = None, effort: bool = False,
                 on_break: Callable[[str], None] | None = None):
        if motor_noise and rng is None:
            raise ValueError("motor noise needs the run's random generator")
        self.scene, self.model, self.data, self.monitor = scene, model, data, monitor
        self.motor_noise = motor_noise
        self.rng = rng
        self.on_break = on_break
        self.work = 0.0
        """Mechanical work of the actuators, sum of ``|force * velocity| dt``, J."""
        self.torque_sq = 0.0
        """Sum of squared actuator forces times dt, N^2 m^2 s."""
        self._effort = effort
        self._dt = float(model.opt.timestep)
        self._noise_dof = np.ascontiguousarray(model.jnt_dofadr[model.actuator_trnid[:, 0]], dtype=np.intc)
        self._steps = native.library().stick_steps
        self._address = (model._address, data._address)
        self._grips = None if monitor is None else ctypes.byref(monitor.grips)
        self._record: tuple[np.ndarray, np.ndarray] | None = None
        self._plain = not motor_noise and not effort

    def run(self, n: int, ctrl: np.ndarray | None = None, *, split: bool = False) -> None:
        """``n`` physics steps; ``ctrl`` ``(n, nu)``: the actuator targets of each (None: as they are);
        ``split``: the first step is ``mj_step2`` (the rest of a step ``mj_step1`` began)."""
        if ctrl is None and self._plain:  # the suite's step: nothing to prepare, usually nothing breaks
            done = self._steps(*self._address, self._grips, n, int(split), None, None, None, 0, None, None)
            if self._let_go_broken() and done < n:
                self.run(n - done)
            return
        nu = self.model.nu
        if ctrl is not None:
            ctrl = np.ascontiguousarray(ctrl, dtype=np.float64)
            if ctrl.shape != (n, nu):
                raise ValueError(f"ctrl of shape {ctrl.shape}, not {(n, nu)}")
        # the draws of n single steps, in their order: the generator fills row after row
        noise = self.motor_noise * self.rng.standard_normal((n, nu)) if self.motor_noise else None
        if self._effort:
            if self._record is None or len(self._record[0]) < n:
                self._record = (np.empty((n, nu)), np.empty((n, nu)))
            force, velocity = self._record
        done = 0
        while done < n:
            k = self._steps(*self._address, self._grips, n - done, int(split and not done),
                            None if ctrl is None else ctrl[done:].ctypes.data,
                            None if noise is None else noise[done:].ctypes.data, self._noise_dof.ctypes.data,
                            len(self._noise_dof) if noise is not None else 0,
                            force.ctypes.data if self._effort else None,
                            velocity.ctypes.data if self._effort else None)
            if self._effort:
                self._sum_effort(force[:k], velocity[:k])
            done += k
            self._let_go_broken()

    def _let_go_broken(self) -> bool:
        """Let go of the grips that broke at the last step the C loop measured; whether any did."""
        if self._grips is None or not self.monitor.grips.nbroken:
            return False
        for e in self.monitor.broken():
            effector = self.scene.effectors[e]
            self.scene.release(self.data, effector, self.model)
            if self.on_break is not None:
                self.on_break(effector)
        return True

    def resume(self, done: int, n: int) -> None:
        """After :func:`run_batch` did ``done`` of this simulation's ``n`` steps (fewer: a grip broke):
        let go of what broke, do the rest, and finish the step with ``mj_step1`` if the batch did not."""
        broke = self._let_go_broken()
        if done < n:
            self.run(n - done)
        if done < n or broke:
            mujoco.mj_step1(self.model, self.data)

    def batch_entry(self) -> tuple[int, int, int]:
        """The (model, data, grips) addresses :func:`run_batch` passes to C (grips 0: none)."""
        return (*self._address, 0 if self.monitor is None else ctypes.addressof(self.monitor.grips))

    def _sum_effort(self, force: np.ndarray, velocity: np.ndarray) -> None:
        # summed step by step into the totals, as they always were (the same rounding): a row's
        # sum of |f v| is the same reduction per row as on its own; f . f stays BLAS's dot
        dt = self._dt
        for w, f in zip(np.abs(force * velocity).sum(axis=1).tolist(), force, strict=True):
            self.work += w * dt  # joint transmissions, gear 1: qdot
            self.torque_sq += float(f @ f) * dt


def run_batch(steppers: list[PhysicsStep], n: int, *, threads: int,
              meanwhile: Callable[[], None] | None = None, then: Callable[[int], None] | None = None) -> None:
    """dm_control's legacy step (``mj_step2``, ``n - 1`` ``mj_step`` s, ``mj_step1``) of every
    simulation of ``steppers`` in one call, on ``threads`` threads (in C, without Python's lock):
    their actuator targets as they are, no motor noise and no effort; the grips' rule inside as in
    :meth:`PhysicsStep.run`, a break let go of (and the rest of that simulation's steps done) here.

    ``meanwhile``: called on this thread while the pool's threads step them (all ``threads`` of
    them in the pool, Python's lock free for it): work on other simulations only; ``then(i)``:
    called for each simulation ``i`` in order as soon as it has ended (its break let go of), while
    the pool still steps the later ones (a pipeline: Python takes up one simulation's results while
    C steps the next). The batch is waited for even when either raises."""
    if any(s.motor_noise or s._effort for s in steppers):
        raise ValueError("run_batch steps without motor noise or effort")
    k = len(steppers)
    if not k:
        if meanwhile is not None:
            meanwhile()
        return
    entries = np.array([s.batch_entry() for s in steppers], dtype=np.uintp).T.copy()
    done = np.full(k, -1, dtype=np.intc)
    lib = native.library()
    args = (k, entries[0].ctypes.data, entries[1].ctypes.data, entries[2].ctypes.data, n, 1, 1, done.ctypes.data,
            threads)
    if meanwhile is None and then is None:
        lib.stick_steps_batch(*args)
        for stepper, steps in zip(steppers, done.tolist(), strict=True):
            stepper.resume(steps, n)
        return
    started = lib.stick_steps_batch_start(*args)
    try:
        if meanwhile is not None:
            meanwhile()
        for i, stepper in enumerate(steppers):
            if started:
                lib.stick_steps_batch_wait_one(done.ctypes.data, i)
            stepper.resume(int(done[i]), n)
            if then is not None:
                then(i)
    finally:
        if started:
            lib.stick_steps_batch_wait()
