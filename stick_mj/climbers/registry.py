"""The one selection of climbers and bodies: what a name means, its options, and what it climbs.

Every command that picks a climber (``climb``, ``view``, ``experiment``, sweeps, ``model``) asks
here: :func:`default_climber` (the climber when none is named), :func:`check_climber` (a name that
does not fit the agent, route or body is a one-line :class:`~stick_mj.infra.exceptions.PlannerError`),
:func:`climber_options` (its options with ``--set`` overrides put in) and :func:`make_climber`. A
figure climbs its route's stances (:func:`climbs_stances`) with the stance climber; an agent of two
effectors climbs a route's hold sequence with the report's controllers, the hanging climber or the
model-predictive climber.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

from stick_mj.climbers.base import Climber
from stick_mj.climbers.follower import FollowOptions, RouteFollower
from stick_mj.infra.exceptions import PlannerError, field_error
from stick_mj.planning.planner import CONTROLLERS, Controller, check_option, make_controller
from stick_mj.simulation.bodies import KinematicBody
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route

BODIES = ("physics", "kinematic")
"""The bodies a climb runs on: MuJoCo physics, or the report's exact kinematics."""

OPTION_LIMIT = 1e6
"""A climber's option (a speed, share, distance, weight or count) lies in [0, 10^6]."""


@dataclass(frozen=True)
class ClimberSpec:
    """A climber of the registry."""

    name: str
    help: str
    """One line for ``--help``."""
    stances: bool
    """Whether it climbs a route's stances (a figure with feet), else a route's hold sequence."""
    bodies: tuple[str, ...]
    """The bodies it climbs with."""
    options: Callable[[], type]
    """Its options' dataclass (imported on use: a climber's module is loaded when it is asked for)."""
    stance_options: Callable[[], type] | None = None
    """A climber of hold sequences that also climbs stances (a figure with feet): its options there."""

    def climbs(self, agent: Agent, route: Route) -> bool:
        """Whether it climbs ``route``'s stances with ``agent`` (else its hold sequence)."""
        return self.stances or (self.stance_options is not None and climbs_stances(agent, route))


def _hang_options() -> type:
    from stick_mj.climbers.hanging import HangOptions

    return HangOptions


def _mpc_options() -> type:
    from stick_mj.climbers.mpc import MpcOptions

    return MpcOptions


def _mpc_stance_options() -> type:
    from stick_mj.climbers.mpc_stance import MpcStanceOptions

    return MpcStanceOptions


def _stance_options() -> type:
    from stick_mj.planning.stance_planner import StanceOptions

    return StanceOptions


CLIMBERS: dict[str, ClimberSpec] = {
    **{name: ClimberSpec(name, f"the report's {name} controller (route follower)", False, BODIES, lambda: Controller)
       for name in CONTROLLERS},
    "hang": ClimberSpec("hang", "the hanging climber: poses below the holding hand, swings, mantles", False, BODIES,
                        _hang_options),
    "mpc": ClimberSpec("mpc", "the model-predictive climber: predictive sampling over MuJoCo rollouts (a figure "
                       "with feet: around the stance climber's moves)", False, ("physics",), _mpc_options,
                       _mpc_stance_options),
    "stance": ClimberSpec("stance", "the stance climber: several limbs on holds, one moves at a time", True, BODIES,
                          _stance_options),
}
"""Every climber by name."""


def climbs_stances(agent: Agent, route: Route) -> bool:
    """Whether ``agent`` climbs ``route``'s stances (several limbs on holds at once: a figure with
    feet, or a route that lists stances) rather than its hold sequence hand over hand."""
    return bool(agent.feet or route.stances)


def default_climber(agent: Agent, route: Route, grip: str = "weld") -> str:
    """The climber when none is named: the stance climber for stances; under a ``pin`` or ``hand``
    grip the hanging climber (the report's controllers command the body's absolute angle, which a
    grip of bounded moment cannot hold); else ``cem`` for an agent of two chains (the report's neck
    policy), ``nprs-gd`` otherwise."""
    if climbs_stances(agent, route):
        return "stance"
    if grip in ("pin", "hand"):
        return "hang"
    return "cem" if len(agent.chains) == 2 else "nprs-gd"


def check_climber(name: str, agent: Agent, route: Route, body: str = "physics") -> ClimberSpec:
    """The registry's entry for ``name`` if it climbs ``route`` with ``agent`` on ``body``; else a
    one-line :class:`PlannerError` naming the flag and the value."""
    spec = CLIMBERS.get(name)
    if spec is None:
        raise field_error(PlannerError, "--controller", "controller", name,
                          f"unknown (known: {', '.join(CLIMBERS)}, ppo)")
    if body not in BODIES:
        raise field_error(PlannerError, "--backend", "backend", body, f"must be one of {', '.join(BODIES)}")
    if body not in spec.bodies:
        raise field_error(PlannerError, "--controller", "controller", name,
                          f"climbs with the {' or '.join(spec.bodies)} body, not {body}")
    if spec.climbs(agent, route) and not route.stances:
        raise field_error(PlannerError, "--controller", "controller", name,
                          f"climbs stances: {route.source} has no stances for {agent.name} to climb")
    if not spec.climbs(agent, route) and climbs_stances(agent, route):
        raise field_error(PlannerError, "--controller", "controller", name,
                          f"climbs a hold sequence; {agent.name} on {route.name} climbs stances: use stance")
    return spec


def climber_options(name: str, agent: Agent, overrides: dict | None = None, *, stances: bool = False):
    """``name``'s options with ``overrides`` (``--set key=value``) put in: a
    :class:`~stick_mj.planning.planner.Controller` for the report's controllers, else the
    climber's options dataclass (``stances``: its options for climbing stances, where it has
    them); an unknown name or option, or a value unlike its default, is a one-line :class:`PlannerError`."""
    spec = CLIMBERS.get(name)
    if spec is None:
        raise field_error(PlannerError, "--controller", "controller", name,
                          f"unknown (known: {', '.join(CLIMBERS)}, ppo)")
    if name in CONTROLLERS:
        return make_controller(name, agent, **(overrides or {}))
    options = spec.stance_options() if stances and spec.stance_options is not None else spec.options()
    defaults = options()
    known = {f.name for f in fields(options)}
    for key, value in (overrides or {}).items():
        if key not in known:
            raise field_error(PlannerError, "--set", key, value,
                              f"not an option of the {name} controller (known: {', '.join(sorted(known))})")
        default = getattr(defaults, key)
        if default is None:  # (an optional number: the options' own check)
            continue
        check_option(f"controller {name}", key, value, default)
        if not isinstance(value, (bool, str)) and not 0 <= value <= OPTION_LIMIT:
            raise field_error(PlannerError, f"controller {name}", key, value, f"must be in [0, {OPTION_LIMIT:g}]")
    return options(**(overrides or {}))


def make_body(name: str, agent: Agent, route: Route, *, scene_options=None, physics_options=None, seed: int = 0):
    """The body ``name`` (:data:`BODIES`) of ``agent`` at ``route``'s wall, not yet placed."""
    if name == "physics":
        from stick_mj.simulation.physics_body import PhysicsBody

        return PhysicsBody(agent, route, scene_options, physics_options, seed)
    if name == "kinematic":
        return KinematicBody(agent, route, scene_options=scene_options)
    raise field_error(PlannerError, "--backend", "backend", name, f"must be one of {', '.join(BODIES)}")


def make_climber(name: str, body, route: Route, *, seed: int, follow_options: FollowOptions | None = None,
                 overrides: dict | None = None) -> Climber:
    """The climber ``name`` on ``body``, placed at ``route``'s start (the body is reset: calling it
    again on the same body starts the climb over). ``overrides`` are its options (``--set``)."""
    spec = check_climber(name, body.agent, route, body.name)
    stances = spec.climbs(body.agent, route)
    options = climber_options(name, body.agent, overrides, stances=stances)
    if name == "mpc" and stances:
        from stick_mj.climbers.mpc_stance import MpcStanceFollower

        return MpcStanceFollower(body, route, seed=seed, mpc=options)
    if name == "stance":
        from stick_mj.climbers.stance import StanceFollower

        return StanceFollower(body, route, seed=seed, options=options)
    follow = follow_options or FollowOptions()
    if name == "hang":
        from stick_mj.climbers.hanging import HangingFollower

        return HangingFollower(body, route, seed, follow, options)
    if name == "mpc":
        from stick_mj.climbers.mpc import MpcFollower

        return MpcFollower(body, route, seed, follow, options)
    return RouteFollower(body, route, options, seed, follow)


def make_climb(name: str, agent: Agent, route: Route, *, backend: str = "physics", seed: int = 0,
               scene_options=None, physics_options=None, follow_options: FollowOptions | None = None,
               overrides: dict | None = None) -> Climber:
    """The climber ``name`` on a new body of the kind it climbs with (a stance body for the stance
    climber, :func:`make_body` else), placed at ``route``'s start: what ``climb`` and ``experiment`` run."""
    spec = check_climber(name, agent, route, backend)
    if spec.climbs(agent, route):
        from stick_mj.climbers.stance import make_stance_body

        motor_noise = 0.0 if physics_options is None else physics_options.motor_noise
        if spec.stances:
            body = make_stance_body(agent, route, backend=backend, seed=seed, scene_options=scene_options,
                                    motor_noise=motor_noise, options=climber_options(name, agent, overrides))
        else:  # the MPC's body: the stance climber's own settings, its plans played around them
            from stick_mj.climbers.mpc_stance import MpcStanceBody

            body = make_stance_body(agent, route, backend=backend, seed=seed, scene_options=scene_options,
                                    motor_noise=motor_noise, body=MpcStanceBody)
    else:
        body = make_body(backend, agent, route, scene_options=scene_options, physics_options=physics_options,
                         seed=seed)
    return make_climber(name, body, route, seed=seed, follow_options=follow_options, overrides=overrides)
