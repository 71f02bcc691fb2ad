"""Shipped assets stay valid: example agents climb, exported MJCF is what build_scene makes."""

from pathlib import Path

import mujoco
import pytest

from stick_mj.commands.climb import climb
from stick_mj.commands.export import start_mjcf
from stick_mj.simulation.scene import SceneOptions, build_scene
from stick_mj.world.agents import load_agent
from stick_mj.world.routes import builtin_routes, load_route

ASSETS = Path(__file__).resolve().parent.parent / "assets"


@pytest.mark.parametrize("path", sorted((ASSETS / "agents").glob("*.json")), ids=lambda p: p.stem)
def test_example_agent_climbs_the_short_route(path):
    agent = load_agent(str(path))
    summary = climb(agent, load_route("short"), controller="nprs-gd", backend="kinematic", seed=0)
    assert summary["reached_finish"] and summary["joint_limit_violations"] == 0


@pytest.mark.parametrize("name", builtin_routes())
def test_builtin_routes_load(name):
    route = load_route(name)
    assert route.name == name and route.sequence and route.extra["description"]
    assert set(route.start.values()) | set(route.sequence) <= set(route.holds)
    route.check_agent(load_agent("humanoid" if route.stances else "two_arm"))


@pytest.mark.parametrize("path", sorted((ASSETS / "mjcf").glob("*.xml")), ids=lambda p: p.stem)
def test_exported_mjcf_is_up_to_date(path):
    """Regenerate with: stick-mj model --agent AGENT --route ROUTE -o assets/mjcf/AGENT_ROUTE.xml"""
    agent_name, route_name = path.stem.rsplit("_", 1)
    agent, route = load_agent(agent_name), load_route(route_name)
    scene = build_scene(agent, route, SceneOptions())
    assert path.read_text() == start_mjcf(agent, route, SceneOptions())
    model = mujoco.MjModel.from_xml_path(str(path))
    assert (model.nbody, model.njnt, model.nu, model.neq) == (
        scene.model.nbody, scene.model.njnt, scene.model.nu, scene.model.neq)


def test_atomic_outputs_have_ordinary_permissions(tmp_path):
    import os

    from stick_mj.infra.atomic import write_text

    umask = os.umask(0o022)
    try:
        write_text(tmp_path / "out.json", "{}")
    finally:
        os.umask(umask)
    assert (tmp_path / "out.json").stat().st_mode & 0o777 == 0o644
