"""The loads a grip transmits, measured after every physics step, and its breaking rule applied.

After every physics step, from the active grips' rows of
``efc_force``: the force is the norm of the translational rows (connect: 3, weld: first 3);
the moment is the friction row of the hand's tendon (zero for a pin), or for a weld what its
rotational rows put on the hand: MuJoCo writes those rows as ``0.5 torquescale`` times the
orientation error's rate, so the moment is ``0.5 torquescale |e0|`` times their norm (``e0``
the scalar part of the error quaternion, 1 when the weld holds exactly), half the rows' norm.
These are what the grip constraint itself transmits, not what a wrist actuator asks for.

The breaking rule and the default limits are :mod:`stick_mj.world.grips`'s; the loads and the rule
are computed in C (:mod:`stick_mj.simulation.native`).
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

from stick_mj.simulation import native
from stick_mj.world.grips import GripLimits


class GripMonitor:
    """Per-step loads of the active grips, their peaks, and the breaking rule.

    ``effector_of_eq[i]`` is the effector index of equality ``i``; ``tendon_effector[j]`` the
    effector index of moment tendon ``j`` (or -1). ``limits`` None: loads are only measured.
    The loads and the rule are computed in C (:mod:`stick_mj.simulation.native`), by :meth:`measure` or
    inside the substeps of :class:`stick_mj.simulation.physics_step.PhysicsStep`.
    """

    def __init__(self, effectors: tuple[str, ...], *, effector_of_eq: np.ndarray, tendon_effector: np.ndarray,
                 weld: bool, limits: GripLimits | None, timestep: float):
        self.effectors = effectors
        self.limits = limits
        k = len(effectors)
        self._state = np.zeros((6, k))  # overload time, breaks, peak force, peak moment, force, moment
        self._eq_effector = np.ascontiguousarray(effector_of_eq, dtype=np.intc)
        self._tendon_effector = np.ascontiguousarray(tendon_effector, dtype=np.intc)
        self._broken = np.zeros(max(k, 1), dtype=np.intc)
        pointer = ctypes.POINTER
        self.grips = native.Grips(
            k, int(weld), self._eq_effector.ctypes.data_as(pointer(ctypes.c_int)),
            self._tendon_effector.ctypes.data_as(pointer(ctypes.c_int)), int(limits is not None),
            limits.force if limits is not None else 0.0,
            *(limits.break_rule(timestep) if limits is not None else (0.0, 0.0, 0.0)),
            self._state.ctypes.data_as(pointer(ctypes.c_double)), self._broken.ctypes.data_as(pointer(ctypes.c_int)), 0)
        """The C view of the rule's layout and state (its arrays are this monitor's)."""

    peak_force = property(lambda self: self._state[2].copy())
    peak_moment = property(lambda self: self._state[3].copy())
    force = property(lambda self: self._state[4].copy())
    """Each hand's grip force at the last step, N."""
    moment = property(lambda self: self._state[5].copy())
    """Each hand's grip moment at the last step, N m."""
    breaks = property(lambda self: self._state[1].astype(int))

    def get_state(self) -> np.ndarray:
        """``(4, n_effectors)``: each hand's overload ``o`` (the breaking rule's), breaks, peak force and moment
        (what :meth:`set_state` needs to continue the breaking rule and the peaks exactly)."""
        return self._state[:4].copy()

    def set_state(self, state: np.ndarray) -> None:
        self._state[:4] = np.asarray(state, dtype=float)

    def clear(self) -> None:
        """Start afresh: no overload, no break, no peak, no load."""
        self._state[:] = 0.0
        self.grips.nbroken = 0

    def broken(self) -> list[int]:
        """The effectors (indices) whose grips broke at the last step measured."""
        return self._broken[:self.grips.nbroken].tolist()

    def measure(self, data: mujoco.MjData, model: mujoco.MjModel) -> list[int]:
        """Loads of the constraint rows of ``data``'s last step; returns the effectors (indices) to break.

        MuJoCo orders the rows equality first (``data.ne`` of them, one block per active
        grip), then friction (``data.nf``: the hands' moment tendons).
        """
        native.library().stick_measure(model._address, data._address, ctypes.byref(self.grips))
        return self.broken()

    def first_breaks(self, force: np.ndarray, overload: np.ndarray | None = None) -> np.ndarray:
        """The breaking rule over recorded forces (rollouts): ``force`` ``(n, steps, n_effectors)``, N, of
        ``n`` simulations that each start from ``overload`` (each hand's, :meth:`get_state`'s first row;
        None: none); ``(n, n_effectors)``: the step at which each grip first breaks, -1 never (always
        for unlimited grips). The rule of the physics steps, in C."""
        force = np.ascontiguousarray(force, dtype=np.float64)
        n, steps, k = force.shape
        if k != len(self.effectors):
            raise ValueError(f"forces of {k} effectors for a monitor of {len(self.effectors)}")
        start = np.zeros(k) if overload is None else np.ascontiguousarray(overload, dtype=np.float64)
        if start.shape != (k,):
            raise ValueError(f"overload of shape {start.shape}, not {(k,)}")
        first = np.empty((n, k), dtype=np.intc)
        native.library().stick_first_breaks(ctypes.byref(self.grips), n, steps, force.ctypes.data, start.ctypes.data,
                                            first.ctypes.data)
        return first

    def summary(self) -> dict:
        """``peak_grip_moment`` / ``peak_grip_force`` (also per hand, and over the limits), breaks."""
        out: dict = {
            "grip_breaks": int(self.breaks.sum()),
            "peak_grip_moment": round(float(self.peak_moment.max(initial=0.0)), 6),
            "peak_grip_force": round(float(self.peak_force.max(initial=0.0)), 6),
            "grip_per_hand": {
                e: {"peak_moment": round(float(self.peak_moment[i]), 6),
                    "peak_force": round(float(self.peak_force[i]), 6), "breaks": int(self.breaks[i])}
                for i, e in enumerate(self.effectors)},
        }
        if self.limits is not None:
            out["grip_torque"] = self.limits.torque
            out["grip_force"] = self.limits.force
            out["peak_grip_moment_ratio"] = round(out["peak_grip_moment"] / self.limits.torque, 6) \
                if self.limits.torque > 0 else 0.0
            out["peak_grip_force_ratio"] = round(out["peak_grip_force"] / self.limits.force, 6)
        return out
