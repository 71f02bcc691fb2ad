"""Physical plausibility of a kinematic plan: replay it in MuJoCo and measure (report, Limitations).

:func:`check_plan` replays a plan move by move (each from its planned pose, the actuators given the
planned poses as targets, grabs that miss by more than ``grab_tolerance`` left free, a fall or
divergence ending the move), measures the tracking error, actuator saturation and each held hand's
drift on its hold, and computes by inverse dynamics what a perfect tracker would need: with ``U``
the unactuated planar-root dofs, ``A`` the actuated ones and ``J_g`` the held hands' rows,
``f = lstsq(J_g[:, U]^T, tau_U)``, ``tau_A* = tau_A - J_g[:, A]^T f`` (the ideal torque) and
``r = tau_U - J_g[:, U]^T f`` (what nothing can supply). The verdict is ``implausible`` when any
metric passes its threshold (:class:`Thresholds`) or a grab is missed, the body falls or the
simulation diverges. The steps, the thresholds and why they are what they are: docs/plausibility.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from stick_mj.analysis.plan_files import Move, Plan
from stick_mj.infra.exceptions import CheckError, field_error
from stick_mj.simulation.physics_step import PhysicsStep
from stick_mj.simulation.scene import ROOT_JOINTS, Scene, SceneOptions, build_scene, mj_name
from stick_mj.world.rules import divergence, fallen, slip, wrap

SATURATED = 0.99
"""An actuator counts as saturated at this fraction of its forcerange."""


@dataclass(frozen=True)
class Thresholds:
    """Limits of a plausible plan (units in field order: rad, rad, fraction, x forcerange, fraction, m, m)."""

    max_error: float = 0.2
    max_rms_error: float = 0.08
    max_saturated_fraction: float = 0.1
    max_ideal_torque_ratio: float = 1.0
    max_unsupported: float = 0.05
    max_hold_drift: float = 0.02
    grab_tolerance: float = 0.05

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise field_error(CheckError, "check options", name, value, "must be a positive finite number")


@dataclass
class Replay:
    """Per-tick measurements; row ``t`` is tick ``t`` (rows after a fall or divergence are NaN)."""

    tracking_error: np.ndarray  # (T + 1, n) rad
    position_error: np.ndarray  # (T + 1,) m
    force_ratio: np.ndarray  # (T + 1, nu)
    hold_drift: np.ndarray  # (T + 1,) m, max over active grips (0 without any)
    ideal_ratio: np.ndarray  # (T + 1, nu) perfect-tracker torque / forcerange
    unsupported: np.ndarray  # (T + 1,) relative to the body weight (and weight * length)
    grip_moment: np.ndarray  # (T + 1, n_effectors) perfect-tracker moment on each held hand, N m
    replayed: int  # ticks simulated
    falls: list[int] = field(default_factory=list)  # ticks of the falls (stick_mj.world.rules.fallen)
    missed_grabs: list[tuple[int, str, str, float]] = field(default_factory=list)  # tick, effector, hold, distance
    diverged: int | None = None  # tick at which the simulation diverged
    grip_breaks: list[tuple[int, str]] = field(default_factory=list)  # tick, effector
    motor_noise: float = 0.0


def check_plan(plan: Plan, options: SceneOptions | None = None, *, thresholds: Thresholds | None = None,
               continuous: bool = False, motor_noise: float = 0.0, seed: int = 0) -> dict:
    """Replay ``plan`` in physics and return the summary (the ``check`` command's JSON).

    ``continuous``: one replay of the whole plan instead of one per move (:func:`replay_plan`);
    ``motor_noise``: std of a Gaussian torque on every actuated joint (N m), drawn from ``seed``.
    """
    if isinstance(motor_noise, bool) or not isinstance(motor_noise, (int, float)) or not 0 <= motor_noise < math.inf:
        raise field_error(CheckError, "check options", "motor_noise", motor_noise, "must be >= 0 and finite")
    started = time.perf_counter()
    options = options or SceneOptions()
    thresholds = thresholds or Thresholds()
    substeps = max(1, round(plan.control_dt / options.timestep))
    options = SceneOptions(**{**asdict(options), "timestep": plan.control_dt / substeps})
    scene = build_scene(plan.agent, plan.route, options)
    replay = replay_plan(plan, scene, substeps=substeps, thresholds=thresholds, continuous=continuous,
                         motor_noise=motor_noise, seed=seed)
    summary = summarise(plan, scene, replay, thresholds)
    summary["mode"] = "continuous" if continuous else "moves"
    summary["wall_time_s"] = time.perf_counter() - started
    return summary


def planned_trajectory(plan: Plan, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The plan's canonical ``q`` (absolute angles unwrapped) and its qpos ``(T + 1, nq)``.

    Free hands are level with their links (wrist 0, as :meth:`Scene.ctrl_for` drives them);
    a held hand keeps the absolute angle it had when it grabbed.
    """
    canonical = scene.canonical
    q = plan.q.copy()
    q[:, canonical.first_joint] = np.unwrap(q[:, canonical.first_joint], axis=0)
    theta = canonical.link_angles(q)
    link_of = {}
    for e in scene.effectors:
        v = canonical.effector_vertex[e]
        link_of[e] = 0 if v == 0 else int(np.flatnonzero(canonical.link_end == v)[0])
    phi = np.stack([theta[:, link_of[e]] for e in scene.effectors], axis=1)
    column = {e: k for k, e in enumerate(scene.effectors)}
    held_from: dict[str, int] = {}
    for t in range(plan.ticks + 1):
        for e in plan.events_at(t):
            if e.type == "grab":
                held_from[e.effector] = t
            else:
                held_from.pop(e.effector, None)
        for effector, t0 in held_from.items():
            phi[t, column[effector]] = phi[t0, column[effector]]
    return q, scene.qpos_from(canonical, q, plan.root, phi)


def replay_plan(plan: Plan, scene: Scene, *, substeps: int, thresholds: Thresholds, continuous: bool = False,
                motor_noise: float = 0.0, seed: int = 0) -> Replay:
    """Track the plan with the position actuators (docs/plausibility.md, *What the check does*, steps 1-2).

    By default every move starts afresh from its planned pose and velocity with its planned
    grips, so each move is judged on its own; ``continuous`` replays the plan in one go, and
    the tracking error at each grab then carries over into where the next pivot is.
    """
    replay = _Replayer(plan, scene, substeps=substeps, thresholds=thresholds, motor_noise=motor_noise, seed=seed)
    for move in plan.moves():
        if (move.index == 0 or not continuous) and not replay.start(move.start_tick):
            if continuous:
                break
            continue
        end = replay.track(move)
        if end == "diverged" or (end == "fell" and continuous):
            break
    return replay.out


class _Replayer:
    """One replay of a plan in ``scene``: the simulation, its grips and the measurements."""

    def __init__(self, plan: Plan, scene: Scene, *, substeps: int, thresholds: Thresholds, motor_noise: float,
                 seed: int):
        self.plan, self.scene, self.substeps, self.thresholds = plan, scene, substeps, thresholds
        self.model, self.canonical = model, canonical = scene.model, scene.canonical
        self.data = mujoco.MjData(model)
        self.q_plan, self.qpos_plan = planned_trajectory(plan, scene)
        self.qvel_plan = np.gradient(self.qpos_plan, plan.control_dt, axis=0)
        T, n, nu = plan.ticks, canonical.n, model.nu
        self.out = Replay(np.full((T + 1, n), np.nan), np.full(T + 1, np.nan), np.full((T + 1, nu), np.nan),
                          np.full(T + 1, np.nan), *ideal_torques(plan, scene, self.qpos_plan), replayed=0,
                          motor_noise=motor_noise)
        self.forcerange = model.actuator_forcerange[:, 1]
        self.planned_vertices = canonical.vertices(self.q_plan, plan.root)
        self.offsets: dict[str, np.ndarray] = {}  # effector -> (effector - hold) when it grabbed
        self.monitor = scene.grip_monitor()
        self.motor_noise = motor_noise
        self.stepper = PhysicsStep(scene, model, self.data, monitor=self.monitor, motor_noise=motor_noise,
                                   rng=np.random.default_rng(seed), on_break=self.broke)
        self.tick = 0
        """The tick being replayed (what a grip's break is reported at)."""

    def start(self, t: int) -> bool:
        """The planned state of tick ``t`` with the grips the plan holds after its events;
        False (a fall at ``t``) when none of them could be grabbed."""
        model, data, out = self.model, self.data, self.out
        mujoco.mj_resetData(model, data)
        self.scene.release_all(data, model)
        data.qpos[:], data.qvel[:] = self.qpos_plan[t], self.qvel_plan[t]
        mujoco.mj_forward(model, data)
        self.offsets.clear()
        for effector, hold in self.plan.grips(t):
            self.grab(t, effector, hold)
        out.tracking_error[t], out.position_error[t], out.force_ratio[t], out.hold_drift[t] = 0.0, 0.0, 0.0, 0.0
        if self.scene.active_grips(data):
            return True
        if t not in out.falls:
            out.falls.append(t)
        return False

    def track(self, move: Move) -> str | None:
        """Replay the ticks of ``move``; ``"diverged"`` or ``"fell"`` when it ended early."""
        scene, data, out = self.scene, self.data, self.out
        for t in range(move.start_tick + 1, move.end_tick + 1):
            data.ctrl[:] = scene.ctrl_for(data, self.canonical, self.q_plan[t])
            self.tick = t
            self.stepper.run(self.substeps)
            if divergence(data):
                out.diverged = t
                return "diverged"
            self.measure(t)
            out.replayed += 1
            self.apply_events(t)
            if fallen(len(scene.active_grips(data)), out.hold_drift[t]):
                out.falls.append(t)
                return "fell"
        return None

    def broke(self, effector: str) -> None:
        """``effector``'s grip broke (and let go) during the tick being replayed."""
        self.offsets.pop(effector, None)
        self.out.grip_breaks.append((self.tick, effector))

    def measure(self, t: int) -> None:
        """Tick ``t``'s tracking and position errors, actuator load and hold drift."""
        scene, data, out, canonical = self.scene, self.data, self.out, self.canonical
        mujoco.mj_kinematics(self.model, data)
        q_actual, root_actual = scene.pose(data, canonical)
        out.tracking_error[t] = np.abs(wrap(q_actual - self.q_plan[t]))
        out.position_error[t] = np.linalg.norm(canonical.vertices(q_actual, root_actual) - self.planned_vertices[t],
                                               axis=-1).max()
        # (an actuator of no force, a wrist under a grip_torque of 0, has no ratio: 0, not NaN)
        out.force_ratio[t] = np.divide(np.abs(data.actuator_force), self.forcerange,
                                       out=np.zeros(self.model.nu), where=self.forcerange > 0)
        grips = scene.active_grips(data).items()
        out.hold_drift[t] = slip([scene.effector_position(data, e) - scene.hold_position(h) for e, h in grips],
                                 [self.offsets[e] for e, _ in grips])

    def grab(self, t: int, effector: str, hold: str) -> None:
        """Grab ``hold`` if the effector is within ``grab_tolerance`` of it, else a missed grab."""
        scene, data, out = self.scene, self.data, self.out
        gap = scene.effector_position(data, effector) - scene.hold_position(hold)
        if np.linalg.norm(gap) > self.thresholds.grab_tolerance:
            if not any(m[:3] == (t, effector, hold) for m in out.missed_grabs):  # not again as the next move starts
                out.missed_grabs.append((t, effector, hold, float(np.linalg.norm(gap))))
            return
        scene.grab(self.model, data, effector, hold)
        self.offsets[effector] = gap

    def apply_events(self, t: int) -> None:
        """The plan's grabs and releases of tick ``t``."""
        scene, data = self.scene, self.data
        mujoco.mj_kinematics(self.model, data)
        for e in self.plan.events_at(t):
            if e.type == "grab":
                self.grab(t, e.effector, e.hold)
            elif scene.active_grips(data).get(e.effector) == e.hold:
                scene.release(data, e.effector)
                self.offsets.pop(e.effector)


def ideal_torques(plan: Plan, scene: Scene, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Perfect-tracker torque / forcerange ``(T + 1, nu)``, unsupported force ``(T + 1,)`` and the
    moment each held hand must put on its hold ``(T + 1, n_effectors)``, N m (0 where it is free).

    A ``hand`` grip is solved like a weld (force and moment rows), so the moment it would
    have to transmit is known and can be held to ``grip_torque``.

    The inverse dynamics of docs/plausibility.md (*What the check does*, step 3) on the planned qpos.
    """
    model = scene.model
    data = mujoco.MjData(model)
    dt = plan.control_dt
    qvel = np.gradient(qpos, dt, axis=0)
    qacc = np.zeros_like(qpos)
    qacc[1:-1] = (qpos[2:] - 2 * qpos[1:-1] + qpos[:-2]) / dt**2
    root = np.array([model.jnt_dofadr[model.joint(name).id] for name in ROOT_JOINTS])
    act = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    gear = model.actuator_gear[:, 0]
    forcerange = model.actuator_forcerange[:, 1]
    weight = scene.canonical.total_mass * float(np.linalg.norm(model.opt.gravity))
    scale = np.array([weight, weight, weight * plan.agent.total_length])
    rows = [0, 2] if scene.options.grip == "pin" else [0, 2, 4]  # x, z; rotation about y (weld, hand)
    jac = np.zeros((6, model.nv))
    data.eq_active[:] = 0
    ratio = np.zeros((plan.ticks + 1, model.nu))
    unsupported = np.zeros(plan.ticks + 1)
    moment = np.zeros((plan.ticks + 1, len(scene.effectors)))
    index = {e: k for k, e in enumerate(scene.effectors)}
    for t in range(plan.ticks + 1):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[t], qvel[t], qacc[t]
        mujoco.mj_inverse(model, data)
        tau = data.qfrc_inverse.copy()
        grips = plan.grips(max(t - 1, 0))  # the grips held while moving into pose t
        if grips:
            blocks = []
            for effector, _ in grips:
                mujoco.mj_jacBody(model, data, jac[:3], jac[3:], model.body(mj_name("hand", effector)).id)
                blocks.append(jac[rows].copy())
            J = np.vstack(blocks)
            f = np.linalg.lstsq(J[:, root].T, tau[root], rcond=None)[0]
            tau = tau - J.T @ f
            if len(rows) == 3:
                for k, (effector, _) in enumerate(grips):
                    moment[t, index[effector]] = abs(f[3 * k + 2])
        ratio[t] = np.abs(tau[act] / gear) / forcerange
        unsupported[t] = np.max(np.abs(tau[root]) / scale)
    return ratio, unsupported, moment


def summarise(plan: Plan, scene: Scene, replay: Replay, thresholds: Thresholds) -> dict:
    """Per-move and overall metrics, and the verdict with its reasons."""
    moves = []
    for move in plan.moves():
        ticks = slice(move.start_tick + 1, move.end_tick + 1)
        moves.append({"index": move.index, "effector": move.effector, "hold": move.hold,
                      "start_tick": move.start_tick, "end_tick": move.end_tick,
                      **_metrics(replay, ticks, move.start_tick, move.end_tick,
                                   thresholds.max_ideal_torque_ratio)})
    overall = _metrics(replay, slice(1, plan.ticks + 1), 0, plan.ticks, thresholds.max_ideal_torque_ratio)
    reasons = []
    if replay.diverged is not None:
        reasons.append(f"the simulation diverged at tick {replay.diverged}")
    for t in replay.falls:
        reasons.append(f"fell at tick {t}: no grip held")
    for t, effector in replay.grip_breaks:
        reasons.append(f"grip broke at tick {t}: {effector} loaded above grip_force {scene.grip_limits.force:.2f} N")
    if scene.options.grip == "hand":
        over = np.argwhere(replay.grip_moment > scene.grip_limits.torque)
        if over.size:
            t, k = over[0]
            reasons.append(f"grip moment {replay.grip_moment[t, k]:.3g} N m on {scene.effectors[k]} at tick {t} "
                           f"exceeds grip_torque {scene.grip_limits.torque:.3g} N m "
                           f"({len(np.unique(over[:, 0]))} ticks over)")
    for t, effector, hold, gap in replay.missed_grabs:
        reasons.append(f"missed grab at tick {t}: {effector} was {gap:.3f} m from {hold} "
                       f"(grab_tolerance {thresholds.grab_tolerance} m)")
    limits = [
        ("max_error_rad", "max_error", "max tracking error {:.3f} rad exceeds {} rad"),
        ("rms_error_rad", "max_rms_error", "RMS tracking error {:.3f} rad exceeds {} rad"),
        ("saturated_fraction", "max_saturated_fraction", "actuators saturated in {:.1%} of ticks (limit {:.0%})"),
        ("ideal_over_fraction", "max_saturated_fraction",
         "a perfect tracker needs more than " + f"{thresholds.max_ideal_torque_ratio:g}"
         + " x forcerange in {:.1%} of ticks (limit {:.0%})"),
        ("unsupported_ratio", "max_unsupported", "{:.2f} of the body weight is unsupported by any grip (limit {})"),
        ("max_hold_drift_m", "max_hold_drift", "a held effector drifted {:.3f} m on its hold (limit {} m)"),
    ]
    for key, limit, text in limits:
        value = overall[key]
        if value is not None and value > getattr(thresholds, limit):
            reasons.append(text.format(value, getattr(thresholds, limit)))
    return {
        "plan": plan.source,
        "agent": plan.agent.name,
        "route": plan.route.name,
        "ticks": plan.ticks,
        "control_dt": plan.control_dt,
        "sim_time_s": replay.replayed * plan.control_dt,
        "replayed_ticks": replay.replayed,
        "scene": {k: getattr(scene.options, k) for k in ("grip", "kp", "kv", "forcerange", "timestep")},
        "motor_noise": replay.motor_noise,
        "thresholds": asdict(thresholds),
        "overall": overall | {"falls": len(replay.falls), "missed_grabs": len(replay.missed_grabs),
                              "diverged": replay.diverged is not None, "grip_breaks": len(replay.grip_breaks),
                              "peak_grip_moment": float(replay.grip_moment.max(initial=0.0))},
        "grip_limits": None if scene.grip_limits is None else asdict(scene.grip_limits),
        "moves": moves,
        "verdict": "implausible" if reasons else "plausible",
        "reasons": reasons,
    }


def _metrics(replay: Replay, ticks: slice, start: int, end: int, over: float) -> dict:
    err = replay.tracking_error[ticks]
    done = np.isfinite(err).all(axis=1)
    measured = err[done]

    def peak(x: np.ndarray) -> float | None:
        return float(np.max(x)) if x.size else None

    return {
        "replayed": bool(done.all()),
        "max_error_rad": peak(measured),
        "rms_error_rad": float(np.sqrt(np.mean(measured**2))) if measured.size else None,
        "max_position_error_m": peak(replay.position_error[ticks][done]),
        "peak_force_ratio": peak(replay.force_ratio[ticks][done]),
        "saturated_fraction": float(np.mean(np.any(replay.force_ratio[ticks][done] >= SATURATED, axis=1)))
        if measured.size else None,
        "ideal_torque_ratio": peak(replay.ideal_ratio[ticks]),
        "ideal_over_fraction": float(np.mean(np.any(replay.ideal_ratio[ticks] > over, axis=1)))
        if replay.ideal_ratio[ticks].size else None,
        "unsupported_ratio": peak(replay.unsupported[ticks]),
        "max_hold_drift_m": peak(replay.hold_drift[ticks][done]),
        "falls": sum(start < t <= end for t in replay.falls),
        "missed_grabs": sum(start < t <= end for t, *_ in replay.missed_grabs),
    }


def format_report(summary: dict, verbose: bool = True) -> str:
    """The ``check`` command's screen: a table of moves, the overall line and the verdict."""
    verdict = f"verdict: {summary['verdict']}" + "".join(f"\n  - {r}" for r in summary["reasons"])
    if not verbose:
        return verdict
    s = summary["scene"]
    lines = [f"{summary['plan']}: {summary['agent']} on {summary['route']}, {summary['ticks']} ticks "
             f"({summary['ticks'] * summary['control_dt']:.2f} s), grip {s['grip']}, kp {s['kp']:g} N m/rad, "
             f"kv {s['kv']:g} N m s/rad, forcerange {s['forcerange']:g} N m",
             f"{'move':>5} {'hold':<12} {'ticks':>11} {'max err':>8} {'rms err':>8} {'F/Fmax':>7} "
             f"{'ideal':>6} {'drift mm':>8} {'falls':>5}"]

    def row(label: str, hold: str, ticks: str, m: dict) -> str:
        def num(key: str, fmt: str, scale: float = 1.0) -> str:
            return format("-", f">{fmt.split('.')[0]}") if m[key] is None else format(m[key] * scale, fmt)

        return (f"{label:>5} {hold:<12} {ticks:>11} {num('max_error_rad', '8.3f')} {num('rms_error_rad', '8.3f')} "
                f"{num('peak_force_ratio', '7.2f')} {num('ideal_torque_ratio', '6.2f')} "
                f"{num('max_hold_drift_m', '8.1f', 1e3)} {m['falls']:>5}")

    for m in summary["moves"]:
        lines.append(row(str(m["index"]), m["hold"] or "(unfinished)", f"{m['start_tick']}-{m['end_tick']}", m))
    lines.append(row("all", "", f"0-{summary['ticks']}", summary["overall"]))
    return "\n".join(lines + [verdict])
