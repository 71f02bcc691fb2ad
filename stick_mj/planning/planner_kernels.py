"""The planner's hot loops in C (``planner_kernels.c``) for the CEM's neck episodes: NPRS's
shared-sample ranking and whole episodes of nprs-gd ticks with their reward.

Built on first use like the physics step (:func:`stick_mj.simulation.native.build`: the user's
cache, the system's ``cc``). The numpy planner (:mod:`stick_mj.planning.planner`) stays the
reference: tests/test_train.py holds these kernels to it; docs/policy.md (Speed) has why and the figures.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

from stick_mj.planning.loss import LIMIT_TOLERANCE, Loss
from stick_mj.simulation import native

SOURCE = Path(__file__).with_name("planner_kernels.c")
MAX_N = 128
"""Links of one rooting the kernels take (``MAX_N`` of the C source)."""
TARGETS = 2
"""Targets of the episodes' task: the neck, then the hand (``MAX_T``)."""

_f32 = np.float32
_float_p = ctypes.POINTER(ctypes.c_float)


class Kinematics(ctypes.Structure):
    """``kinematics`` of ``planner_kernels.c``: one rooting, one task's rows, the update law's gains."""

    _fields_ = [("n", ctypes.c_int), ("t", ctypes.c_int), ("c", _float_p), ("lengths", _float_p),
                ("rows", _float_p), ("own", _float_p), ("lo_in", _float_p), ("hi_in", _float_p),
                ("lo", _float_p), ("hi", _float_p), ("max_step", _float_p), ("blend_power", ctypes.c_float),
                ("end_step", ctypes.c_float), ("com_x_gain", ctypes.c_float), ("com_y_gain", ctypes.c_float)]


class RewardTerms(ctypes.Structure):
    """``reward_terms`` of ``planner_kernels.c``."""

    _fields_ = [("neck_weight", ctypes.c_double), ("hand_weight", ctypes.c_double),
                ("com_y_weight", ctypes.c_double), ("com_x_weight", ctypes.c_double), ("slack", ctypes.c_double)]


def _has_avx2() -> bool:
    """Whether this machine's CPU has AVX2 (Linux's ``/proc/cpuinfo``; elsewhere assumed not)."""
    try:
        with open("/proc/cpuinfo") as f:
            return any(line.startswith("flags") and " avx2" in line for line in f)
    except OSError:
        return False


@functools.cache
def library() -> ctypes.CDLL:
    """The compiled kernels: with ``-mavx2`` where the CPU has it (the source's vectors of 8
    floats in one register; without, in two SSE ones at ~3x the time), ``-fno-math-errno`` (a
    square root one instruction). Neither changes a float: no operation is fused or reordered."""
    flags = ("-O3", "-fno-math-errno", *(("-mavx2",) if _has_avx2() else ()))
    lib = native.build(SOURCE, mujoco_linked=False, flags=flags)
    p = ctypes.c_void_p
    lib.stick_neck_episodes.argtypes = [ctypes.POINTER(Kinematics), ctypes.POINTER(RewardTerms), ctypes.c_int,
                                        ctypes.c_int, p, p, p, p, p, p, p, p, p, p]
    lib.stick_neck_episodes.restype = None
    lib.stick_rank_shared.argtypes = [ctypes.c_int, ctypes.c_int, p, p, p, p, ctypes.c_int, p, p, p,
                                      ctypes.c_float, p]
    lib.stick_rank_shared.restype = None
    return lib


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def rank_shared(X: np.ndarray, Y: np.ndarray, *, wcx: np.ndarray, wcy: np.ndarray, goals: np.ndarray,
                cb: np.ndarray, w_end: float) -> np.ndarray:
    """The index of each agent's least-cost shared sample, ``(b,)``: samples' target points
    ``X, Y (K, T)`` from the stage's base and their weighted COM terms ``wcx, wcy (K,)``; each
    agent's goals from its base ``goals (b, T, 2)`` and COM-x offset ``cb (b,)``
    (:meth:`stick_mj.planning.sampling.Sampler._rank_shared`'s cost, with each distance as
    ``|r - g|`` rather than its expanded square)."""
    x, y = (np.ascontiguousarray(v.T, dtype=_f32) for v in (X, Y))
    wcx, wcy, cb = (np.ascontiguousarray(v, dtype=_f32) for v in (wcx, wcy, cb))
    gx, gy = (np.ascontiguousarray(goals[..., i], dtype=_f32) for i in (0, 1))
    best = np.empty(len(cb), dtype=np.int64)
    library().stick_rank_shared(x.shape[1], x.shape[0], _ptr(x), _ptr(y), _ptr(wcx), _ptr(wcy), len(cb), _ptr(gx),
                                _ptr(gy), _ptr(cb), float(w_end), _ptr(best))
    return best


class NeckEpisodes:
    """Whole episodes of the nprs-gd blend for one rooting and the task ``(neck, hand)``
    (:class:`stick_mj.analysis.neck_episodes.NeckEvaluator`'s rollout), the pivot at the origin."""

    def __init__(self, loss: Loss, *, blend_power: float, end_step: float, com_x_gain: float, com_y_gain: float,
                 own_chain: bool, reward: RewardTerms):
        r = loss.rooting
        if r.n > MAX_N or len(loss.vertices) != TARGETS:
            raise ValueError(f"the kernels take at most {MAX_N} links and {TARGETS} targets (neck, hand)")
        self.reward = reward
        lo, hi = r.lo.astype(_f32), r.hi.astype(_f32)
        # the planner's own float32 arrays: the same clamps, rows and tolerances
        self._arrays = [np.ascontiguousarray(a, dtype=_f32) for a in (
            r.C, r.lengths, loss.rows, loss.own_rows if own_chain else loss.target_rows,
            lo + _f32(LIMIT_TOLERANCE), hi - _f32(LIMIT_TOLERANCE), lo, hi, r.max_step.astype(_f32))]
        self.n = r.n
        self.t = len(loss.vertices)
        ptrs = [a.ctypes.data_as(_float_p) for a in self._arrays]
        self.kinematics = Kinematics(self.n, self.t, *ptrs, blend_power, end_step, com_x_gain, com_y_gain)

    def run(self, q0: np.ndarray, q_star: np.ndarray, *, goals: np.ndarray, com_target_x: np.ndarray,
            neck_goals: np.ndarray, hand_goals: np.ndarray, ticks: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(penalty, first_reach, neck_distance, hand_distance)`` of ``B`` episodes from ``q0``
        towards ``q_star`` (B, n); ``goals (B, T, 2)`` and ``com_target_x (B,)`` the planner's task
        in float32, ``neck_goals, hand_goals (B, 2)`` the reward's."""
        B = len(q0)
        q = np.array(q0, dtype=_f32, order="C")
        q_star, goals, ctx = (np.ascontiguousarray(v, dtype=_f32) for v in (q_star, goals, com_target_x))
        ng, hg = (np.ascontiguousarray(v, dtype=np.float64) for v in (neck_goals, hand_goals))
        if q.shape != (B, self.n) or q_star.shape != q.shape or goals.shape != (B, self.t, 2):
            raise ValueError("shapes of q0, q_star and goals do not match the kernels' rooting and task")
        penalty, nd, hd = (np.empty(B) for _ in range(3))
        first = np.empty(B, dtype=np.int32)
        library().stick_neck_episodes(ctypes.byref(self.kinematics), ctypes.byref(self.reward), B, int(ticks),
                                      _ptr(q), _ptr(q_star), _ptr(goals), _ptr(ctx), _ptr(ng), _ptr(hg),
                                      _ptr(penalty), _ptr(first), _ptr(nd), _ptr(hd))
        return penalty, first.astype(np.int64), nd, hd
