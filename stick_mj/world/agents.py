"""Agent descriptions: trees of NR chains (report sections 1.1 and 1.2).

An agent is a set of *nodes* (named points: end effectors such as ``left_hand`` and
junctions such as ``neck``) joined by *chains*. A chain of N links runs from its ``start``
node to its ``end`` node through N - 1 interior vertices and has N joints:

- joint 0 sits at the start node and measures the first link's **absolute** angle from the
  world +x axis (counter-clockwise positive). It is always unbounded: after a pivot switch
  it becomes ``sum(q) - pi`` of the reversed chain, so no range could be kept (report 3.7).
  This also makes a child chain's first angle independent of its parent chain, which is the
  report's hierarchical 2x2R design (the neck is a free joint).
- joint i >= 1 measures link i relative to link i - 1 and has a range ``(lo, hi)`` in
  radians (``-inf``/``inf`` for unbounded).

Every joint has a rate limit in rad/s; with the agent's control timestep ``control_dt`` it
gives the report's per-tick dq clamp ``rate * control_dt``. Link masses default to
``LINEAR_DENSITY * length`` (mass proportional to length, as the original), and every
effector carries a small point mass ``hand_mass`` (the hand body the grip attaches to).

Chains are listed root first: ``chains[0].start`` is the *canonical root* effector and
every later chain starts at a node an earlier chain reached, so the list is a tree rooted
there. The canonical rooting is the MuJoCo model's kinematic tree; the planner re-roots at
whichever effector is the pivot (see :mod:`stick_mj.world.kinematics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from stick_mj.infra.exceptions import AgentError, field_error
from stick_mj.infra.io_policy import (
    ANGLE_LIMIT,
    CONTROL_DT_RANGE,
    LENGTH_RANGE,
    MASS_RANGE,
    MAX_LINKS,
    RATE_RANGE,
    check_name,
    check_number,
    path_exists,
)
from stick_mj.infra.jsonfile import read_json

LINEAR_DENSITY = 2.0
"""Default link mass per metre of length, kg/m."""

DEFAULT_HAND_MASS = 0.05
"""Default point mass of each effector's hand, kg."""

DEFAULT_CONTROL_DT = 0.02
"""Default control timestep, s (50 Hz)."""

DEFAULT_RATE = 2.0
"""Default joint rate limit, rad/s: 0.04 rad per 20 ms tick, the original's MAX_DELTA_Q."""

UNBOUNDED = (-math.inf, math.inf)


@dataclass(frozen=True)
class Chain:
    """One NR chain of a tree, in its declared direction ``start -> end``."""

    name: str
    start: str
    end: str
    lengths: tuple[float, ...]
    ranges: tuple[tuple[float, float], ...]
    rates: tuple[float, ...]
    masses: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.lengths)


@dataclass(frozen=True)
class AngleLimit:
    """A range on the relative angle ``theta_b - theta_a`` of two links (absolute angles in
    the canonical rooting), for joints the tree has no hinge of their own for (a shoulder
    measured against the torso when the arm hangs off the other arm)."""

    name: str
    a: tuple[str, int]
    """``(chain name, link index)`` of the reference link."""
    b: tuple[str, int]
    lo: float
    hi: float


@dataclass(frozen=True)
class Agent:
    """A tree of NR chains with named end effectors.

    ``feet`` are effectors that *stand* on holds (MuJoCo contacts: they push and rub, never
    pull); the others grip. ``angle_limits`` bound relative link angles (hips, shoulders).
    """

    name: str
    chains: tuple[Chain, ...]
    control_dt: float = DEFAULT_CONTROL_DT
    hand_mass: float = DEFAULT_HAND_MASS
    feet: tuple[str, ...] = ()
    angle_limits: tuple[AngleLimit, ...] = ()

    @property
    def hands(self) -> tuple[str, ...]:
        """The effectors that grip (every effector but the feet)."""
        return tuple(e for e in self.effectors if e not in self.feet)

    @property
    def root(self) -> str:
        """The canonical root effector (start of the first chain)."""
        return self.chains[0].start

    @property
    def nodes(self) -> tuple[str, ...]:
        """Every node, root first, in the order the chains reach them."""
        out = [self.root]
        out.extend(c.end for c in self.chains)
        return tuple(out)

    @property
    def effectors(self) -> tuple[str, ...]:
        """Nodes touched by exactly one chain (the ends that can grab holds), root first."""
        degree = {node: 0 for node in self.nodes}
        for c in self.chains:
            degree[c.start] += 1
            degree[c.end] += 1
        return tuple(node for node in self.nodes if degree[node] == 1)

    @property
    def n_links(self) -> int:
        return sum(c.n for c in self.chains)

    @property
    def total_length(self) -> float:
        return sum(sum(c.lengths) for c in self.chains)

    @property
    def total_mass(self) -> float:
        return sum(sum(c.masses) for c in self.chains) + self.hand_mass * len(self.effectors)

    def to_dict(self) -> dict:
        """The JSON agent-file form of this agent (``load_agent`` reads it back)."""

        def bound(x: float) -> float | None:
            return None if math.isinf(x) else x

        optional = {}
        if self.feet:
            optional["feet"] = list(self.feet)
        if self.angle_limits:
            optional["angle_limits"] = [{"name": a.name, "a": list(a.a), "b": list(a.b), "range": [a.lo, a.hi]}
                                        for a in self.angle_limits]
        return {
            "name": self.name,
            "control_dt": self.control_dt,
            "hand_mass": self.hand_mass,
            "chains": [
                {
                    "name": c.name,
                    "start": c.start,
                    "end": c.end,
                    "lengths": list(c.lengths),
                    "ranges": [[bound(lo), bound(hi)] for lo, hi in c.ranges],
                    "rates": list(c.rates),
                    "masses": list(c.masses),
                }
                for c in self.chains
            ],
            **optional,
        }


def make_chain(
    name: str,
    *,
    start: str,
    end: str,
    lengths: list[float],
    ranges: list[tuple[float, float]] | None = None,
    rates: list[float] | None = None,
    masses: list[float] | None = None,
    source: str = "<agent>",
) -> Chain:
    """Build and validate a chain; missing ranges are unbounded, rates and masses default."""
    where = f"chain {name!r}"
    if not isinstance(lengths, (list, tuple)):
        raise field_error(AgentError, source, f"{where}.lengths", lengths, "must be a list")
    n = len(lengths)
    if n == 0:
        raise field_error(AgentError, source, f"{where}.lengths", lengths, "a chain needs at least one link")
    if n > MAX_LINKS:
        raise field_error(AgentError, source, f"{where}.lengths", f"{n} links", f"an agent has at most {MAX_LINKS}")
    lengths = [check_number(x, AgentError, source=source, field=f"{where}.lengths[{i}]", bounds=LENGTH_RANGE, unit="m")
               for i, x in enumerate(lengths)]
    if ranges is None:
        ranges = [UNBOUNDED] * n
    if len(ranges) != n:
        raise field_error(AgentError, source, f"{where}.ranges", ranges, f"needs {n} entries, one per joint")
    checked_ranges = []
    for i, r in enumerate(ranges):
        if r is None:
            r = UNBOUNDED
        if not isinstance(r, (list, tuple)) or len(r) != 2:
            raise field_error(AgentError, source, f"{where}.ranges[{i}]", r, "must be [lo, hi] or null")
        lo, hi = (
            bound if bound is None or (isinstance(bound, float) and math.isinf(bound))
            else check_number(bound, AgentError, source=source, field=f"{where}.ranges[{i}][{k}]",
                              bounds=(-ANGLE_LIMIT, ANGLE_LIMIT), unit="rad (or null: unbounded)")
            for k, bound in enumerate(r)
        )
        lo = -math.inf if lo is None else lo
        hi = math.inf if hi is None else hi
        if not lo < hi:
            raise field_error(AgentError, source, f"{where}.ranges[{i}]", [lo, hi], "lo must be below hi")
        if i == 0 and (lo, hi) != UNBOUNDED:
            raise field_error(
                AgentError, source, f"{where}.ranges[0]", [lo, hi],
                "the first joint is an absolute angle and must be unbounded (null) for pivot switching",
            )
        checked_ranges.append((lo, hi))
    if rates is None:
        rates = [DEFAULT_RATE] * n
    if len(rates) != n:
        raise field_error(AgentError, source, f"{where}.rates", rates, f"needs {n} entries, one per joint")
    rates = [check_number(x, AgentError, source=source, field=f"{where}.rates[{i}]", bounds=RATE_RANGE, unit="rad/s")
             for i, x in enumerate(rates)]
    if masses is None:
        masses = [LINEAR_DENSITY * length for length in lengths]
    if len(masses) != n:
        raise field_error(AgentError, source, f"{where}.masses", masses, f"needs {n} entries, one per link")
    masses = [check_number(x, AgentError, source=source, field=f"{where}.masses[{i}]", bounds=MASS_RANGE, unit="kg")
              for i, x in enumerate(masses)]
    return Chain(name, start, end, tuple(lengths), tuple(checked_ranges), tuple(rates), tuple(masses))


def make_agent(
    name: str,
    chains: list[Chain],
    *,
    control_dt: float = DEFAULT_CONTROL_DT,
    hand_mass: float = DEFAULT_HAND_MASS,
    source: str = "<agent>",
    feet: tuple[str, ...] | list[str] = (),
    angle_limits: tuple[AngleLimit, ...] | list[AngleLimit] = (),
) -> Agent:
    """Build and validate an agent: the chains must form a tree listed root first."""
    if not chains:
        raise field_error(AgentError, source, "chains", [], "an agent needs at least one chain")
    check_name(name, AgentError, source, "name")
    control_dt = check_number(control_dt, AgentError, source=source, field="control_dt", bounds=CONTROL_DT_RANGE,
                              unit="s")
    hand_mass = check_number(hand_mass, AgentError, source=source, field="hand_mass", bounds=MASS_RANGE, unit="kg")
    links = sum(c.n for c in chains)
    if links > MAX_LINKS:
        raise field_error(AgentError, source, "chains", f"{links} links", f"an agent has at most {MAX_LINKS}")
    names = set()
    reached = {chains[0].start}
    for i, c in enumerate(chains):
        if c.name in names:
            raise field_error(AgentError, source, f"chains[{i}].name", c.name, "duplicate chain name")
        names.add(c.name)
        if c.start not in reached:
            raise field_error(
                AgentError, source, f"chains[{i}].start", c.start,
                "must be the root or a node an earlier chain ends at (chains are listed root first)",
            )
        if c.end in reached:
            raise field_error(
                AgentError, source, f"chains[{i}].end", c.end,
                "duplicate node name (a node may end only one chain, and chains must form a tree)",
            )
        reached.add(c.end)
    agent = Agent(name, tuple(chains), control_dt, hand_mass)
    if len(agent.effectors) < 1:
        raise field_error(AgentError, source, "chains", [c.name for c in chains], "the agent has no end effector")
    if not isinstance(feet, (list, tuple)):
        raise field_error(AgentError, source, "feet", feet, "must be a list of effector names")
    for i, foot in enumerate(feet):
        if foot not in agent.effectors or foot == agent.root:
            raise field_error(AgentError, source, f"feet[{i}]", foot,
                              f"must be an effector other than the root {agent.root} (effectors: "
                              f"{', '.join(agent.effectors)})")
    if len(set(feet)) != len(feet):
        raise field_error(AgentError, source, "feet", list(feet), "duplicate foot")
    links = {c.name: c.n for c in chains}
    for i, limit in enumerate(angle_limits):
        for side in ("a", "b"):
            chain, link = getattr(limit, side)
            if chain not in links or not (isinstance(link, int) and 0 <= link < links[chain]):
                raise field_error(AgentError, source, f"angle_limits[{i}].{side}", [chain, link],
                                  "must be [chain name, link index] of a link of the agent")
        for key in ("lo", "hi"):
            check_number(getattr(limit, key), AgentError, source=source, field=f"angle_limits[{i}].range",
                         bounds=(-ANGLE_LIMIT, ANGLE_LIMIT), unit="rad")
        if not limit.lo < limit.hi:
            raise field_error(AgentError, source, f"angle_limits[{i}].range", [limit.lo, limit.hi],
                              "lo must be below hi")
    return Agent(name, tuple(chains), control_dt, hand_mass, tuple(feet), tuple(angle_limits))


# --- presets -------------------------------------------------------------------------------

HALF_PI = math.pi / 2


def chain4() -> Agent:
    """The report's 4R chain modelling two arms: 0.2 m links, clamps of the original (``src/act/switchable_nr.rs``)."""
    return make_agent(
        "chain4",
        [
            make_chain(
                "body", start="left_hand", end="right_hand", lengths=[0.2] * 4,
                ranges=[UNBOUNDED, (0.0, HALF_PI), (-HALF_PI, math.pi), (0.0, HALF_PI)],
            )
        ],
    )


def two_arm() -> Agent:
    """The report's 2x2R tree: two 2R arms of 0.2 m links joined at a free neck.

    Elbow ranges are the original's, (-pi, 0) in each arm's hold-to-neck-to-hand direction,
    which is (0, pi) in the canonical left-hand-to-right-hand direction for both elbows.
    """
    return make_agent(
        "two_arm",
        [
            make_chain("left_arm", start="left_hand", end="neck", lengths=[0.2, 0.2],
                       ranges=[UNBOUNDED, (0.0, math.pi)]),
            make_chain("right_arm", start="neck", end="right_hand", lengths=[0.2, 0.2],
                       ranges=[UNBOUNDED, (0.0, math.pi)]),
        ],
    )


def chain_n(n: int) -> Agent:
    """An NR chain of total length 0.8 m with interior joints in (-pi/2, pi/2)."""
    return make_agent(
        f"chain:{n}",
        [
            make_chain(
                "body", start="left_hand", end="right_hand", lengths=[0.8 / n] * n,
                ranges=[UNBOUNDED] + [(-HALF_PI, HALF_PI)] * (n - 1),
            )
        ],
    )


def four_limb() -> Agent:
    """A human-like stick figure: two 2R arms and a torso meeting at the neck, two 2R legs at the hip.

    A tree with a three-way junction at each end of the torso (report 1.2, Future work). Knees
    bend forward (canonical direction from the hip), elbows as in :func:`two_arm`.
    """
    return make_agent(
        "four_limb",
        [
            make_chain("left_arm", start="left_hand", end="neck", lengths=[0.2, 0.2],
                       ranges=[UNBOUNDED, (0.0, math.pi)]),
            make_chain("right_arm", start="neck", end="right_hand", lengths=[0.2, 0.2],
                       ranges=[UNBOUNDED, (0.0, math.pi)]),
            make_chain("torso", start="neck", end="hip", lengths=[0.25, 0.25], ranges=[UNBOUNDED, (-0.5, 0.5)]),
            make_chain("left_leg", start="hip", end="left_foot", lengths=[0.25, 0.25], ranges=[UNBOUNDED, (0.0, 2.5)]),
            make_chain("right_leg", start="hip", end="right_foot", lengths=[0.25, 0.25],
                       ranges=[UNBOUNDED, (-2.5, 0.0)]),
        ],
    )


HUMANOID_HEIGHT = 1.0
"""Default standing height of the humanoid, m: its arm (shoulder to grip, 0.386 H) is then the
0.4 m arm of two_arm and chain4, so it climbs routes drawn for them."""
_DEG = math.pi / 180.0


def humanoid(height: float = HUMANOID_HEIGHT) -> Agent:
    """A human-like stick figure in the wall plane, seen from behind (docs/humanoid.md).

    Segment lengths are Winter's (Biomechanics and Motor Control of Human Movement, 2009,
    Table 4.1) fractions of the height ``H``: upper arm 0.186 H, forearm to the middle of the
    grip 0.146 H + 0.054 H, trunk (shoulder to hip) 0.288 H, thigh 0.245 H, shank to the sole
    0.246 H + 0.039 H. The arms meet at the neck (the shoulder point of a 2D figure), the
    legs at the hip. Mass: 2 kg per metre of link as every preset (4.2 kg at H = 1 m, so the
    scene's actuators fit), split by Winter's segment fractions (each arm 0.05, trunk and
    head 0.578, each leg 0.161). Joint ranges (in the wall plane): elbows flex 0-150 degrees
    with the elbow below the hand-shoulder line, knees 0-150 degrees pointing out (a
    climber's turned-out "frog" knee), shoulders abduct -10..190 degrees from the arm hanging
    down, hips abduct -20..110 degrees (turned out), all as angles between links.
    """
    h = check_number(height, AgentError, source="humanoid", field="height", bounds=(0.2, 5.0), unit="m")
    forearm, upper, trunk, thigh, shank = 0.2 * h, 0.186 * h, 0.288 * h, 0.245 * h, 0.285 * h
    links = 2 * (forearm + upper) + trunk + 2 * (thigh + shank)
    mass = LINEAR_DENSITY * links
    elbow, knee = (0.0, 150 * _DEG), (0.0, 150 * _DEG)
    chains = [
        make_chain("left_arm", start="left_hand", end="neck", lengths=[forearm, upper], ranges=[UNBOUNDED, elbow],
                   masses=[0.022 * mass, 0.028 * mass]),
        make_chain("right_arm", start="neck", end="right_hand", lengths=[upper, forearm], ranges=[UNBOUNDED, elbow],
                   masses=[0.028 * mass, 0.022 * mass]),
        make_chain("torso", start="neck", end="hip", lengths=[trunk], masses=[0.578 * mass]),
        make_chain("left_leg", start="hip", end="left_foot", lengths=[thigh, shank], ranges=[UNBOUNDED, knee],
                   masses=[0.100 * mass, 0.061 * mass]),
        make_chain("right_leg", start="hip", end="right_foot", lengths=[thigh, shank],
                   ranges=[UNBOUNDED, (-knee[1], 0.0)],
                   masses=[0.100 * mass, 0.061 * mass]),
    ]
    # relative angles theta_b - theta_a in the canonical rooting (links as declared above): the
    # left upper arm runs elbow -> neck and the trunk neck -> hip, so the left shoulder's
    # abduction a is theta_trunk - theta_upper + pi; the right one's is theta_upper - theta_trunk
    limits = [
        AngleLimit("left_shoulder", ("left_arm", 1), ("torso", 0), -190 * _DEG, 10 * _DEG),
        AngleLimit("right_shoulder", ("torso", 0), ("right_arm", 0), -10 * _DEG, 190 * _DEG),
        AngleLimit("left_hip", ("torso", 0), ("left_leg", 0), -110 * _DEG, 20 * _DEG),
        AngleLimit("right_hip", ("torso", 0), ("right_leg", 0), -20 * _DEG, 110 * _DEG),
    ]
    return make_agent("humanoid", chains, feet=("left_foot", "right_foot"), angle_limits=limits)


PRESETS = {"chain4": chain4, "two_arm": two_arm, "four_limb": four_limb, "humanoid": humanoid}


def load_agent(name_or_path: str | Path) -> Agent:
    """A preset (``chain4``, ``two_arm``, ``chain:N``) or a JSON agent file."""
    text = str(name_or_path)
    if text in PRESETS:
        return PRESETS[text]()
    if text.startswith("chain:"):
        tail = text.split(":", 1)[1]
        if not (tail.isascii() and tail.isdigit() and len(tail) <= 6) or not 1 <= int(tail) <= MAX_LINKS:
            raise field_error(AgentError, "--agent", "agent", text,
                              f"chain:N needs a whole number N from 1 to {MAX_LINKS}")
        return chain_n(int(tail))
    path = Path(text)
    if path.suffix != ".json" and not path_exists(path):
        known = ", ".join([*PRESETS, "chain:N"])
        raise field_error(AgentError, "--agent", "agent", text, f"unknown preset (known: {known}) and no such file")
    return agent_from_file(path)


def agent_from_file(path: Path) -> Agent:
    """Read a JSON agent file (the form :meth:`Agent.to_dict` writes)."""
    source = str(path)
    data = read_json(path, AgentError, source)
    return agent_from_dict(data, source)


def agent_from_dict(data: object, source: str = "<agent>") -> Agent:
    if not isinstance(data, dict):
        raise field_error(AgentError, source, "(top level)", type(data).__name__, "must be a JSON object")
    chains_data = data.get("chains")
    if not isinstance(chains_data, list):
        raise field_error(AgentError, source, "chains", chains_data, "must be a list of chain objects")
    if len(chains_data) > MAX_LINKS:
        raise field_error(AgentError, source, "chains", f"{len(chains_data)} chains",
                          f"an agent has at most {MAX_LINKS} links")
    chains = []
    for i, c in enumerate(chains_data):
        if not isinstance(c, dict):
            raise field_error(AgentError, source, f"chains[{i}]", c, "must be an object")
        for key in ("name", "start", "end"):
            check_name(c.get(key), AgentError, source, f"chains[{i}].{key}")
        for key in ("lengths", "ranges", "rates", "masses"):
            if key in c and not isinstance(c[key], list):
                raise field_error(AgentError, source, f"chains[{i}].{key}", c[key], "must be a list")
        if "lengths" not in c:
            raise field_error(AgentError, source, f"chains[{i}].lengths", None, "is required")
        chains.append(
            make_chain(c["name"], start=c["start"], end=c["end"], lengths=c["lengths"], ranges=c.get("ranges"),
                       rates=c.get("rates"), masses=c.get("masses"), source=source)
        )
    name = data.get("name", Path(source).stem)
    limits_data = data.get("angle_limits", [])
    if not isinstance(limits_data, list):
        raise field_error(AgentError, source, "angle_limits", limits_data, "must be a list")
    limits = []
    for i, a in enumerate(limits_data):
        where = f"angle_limits[{i}]"
        if not isinstance(a, dict):
            raise field_error(AgentError, source, where, a, "must be an object {name, a, b, range}")
        check_name(a.get("name"), AgentError, source, f"{where}.name")
        for key in ("a", "b", "range"):
            if not isinstance(a.get(key), list) or len(a[key]) != 2:
                raise field_error(AgentError, source, f"{where}.{key}", a.get(key), "must be a list of two")
        lo, hi = (check_number(x, AgentError, source=source, field=f"{where}.range", bounds=(-ANGLE_LIMIT, ANGLE_LIMIT),
                               unit="rad")
                  for x in a["range"])
        limits.append(AngleLimit(a["name"], tuple(a["a"]), tuple(a["b"]), lo, hi))
    return make_agent(
        name, chains, control_dt=data.get("control_dt", DEFAULT_CONTROL_DT),
        hand_mass=data.get("hand_mass", DEFAULT_HAND_MASS), source=source,
        feet=data.get("feet", ()), angle_limits=limits,
    )
