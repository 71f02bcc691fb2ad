"""The MJCF a user opens on its own (``stick-mj model``): the scene plus the climb's start.

:meth:`Scene.to_xml` alone gives a model whose grips are all inactive, so in MuJoCo's
``simulate`` the agent free-falls. :func:`start_mjcf` adds what the climb's start has:

- for a figure with feet (the humanoid), the contacts of the footholds it stands on (their
  ledges' ``conaffinity``), the start placed by the stance climber;
- the start grip *active* (``active="true"``), with the relative pose it has in the start
  pose: a weld's ``relpose`` (hold frame in the hand frame, as
  :meth:`~stick_mj.simulation.scene.Scene.grab` writes it), or a pin's two anchors as the effector and
  hold sites (``site1`` / ``site2``; they coincide at the start);
- a keyframe ``start``: the start pose (``qpos``) and the position actuators' targets that
  hold it (``ctrl``), as the physics backend has them after placing the agent at the route's
  start (:func:`stick_mj.climbers.registry.make_climber`, the hanging pose of
  :func:`~stick_mj.planning.planner.initial_pose`).

``mj_resetDataKeyframe(model, data, model.key("start").id)`` (``simulate``: Simulation >
Key, then Load key) starts the agent hanging on its start hold. Numbers are written at full
precision (``repr``), as the rest of the file.
"""

from __future__ import annotations

from xml.etree import ElementTree

from stick_mj.simulation.scene import SceneOptions
from stick_mj.world.agents import Agent
from stick_mj.world.routes import Route

START_KEY = "start"


def _numbers(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def start_mjcf(agent: Agent, route: Route, options: SceneOptions | None = None) -> str:
    """The scene's MJCF with the start grip active and the start pose as keyframe ``start``."""
    from stick_mj.climbers.registry import climbs_stances, make_body, make_climber

    if climbs_stances(agent, route):  # several limbs on holds: the stance climber's start
        from stick_mj.climbers.stance import StanceFollower
        from stick_mj.simulation.stance_bodies import PhysicsStanceBody
        from stick_mj.world.stances import StancePoser

        backend = PhysicsStanceBody(agent, route, StancePoser(agent), scene_options=options)
        StanceFollower(backend, route, seed=0)  # places the figure: pose, grips, footholds, targets
    else:
        backend = make_body("physics", agent, route, scene_options=options)
        make_climber("nprs-gd", backend, route, seed=0)  # places the agent at the start: pose, grip, targets
    scene, model, data = backend.scene, backend.model, backend.data
    root = ElementTree.fromstring(scene.to_xml())
    for element in root.iter("geom"):  # the footholds the start stance stands on touch their feet
        name = element.get("name", "")
        if name.startswith("foothold/"):
            element.set("conaffinity", str(int(model.geom_conaffinity[model.geom(name).id])))
    for element in root.find("equality"):
        i = model.equality(element.get("name")).id
        if not data.eq_active[i]:
            continue
        element.set("active", "true")
        if element.tag == "weld":
            element.set("relpose", _numbers(model.eq_data[i, 3:10]))
        else:
            effector, hold = element.get("name").split("/")[1:]
            for attribute in ("body1", "body2", "anchor"):
                element.attrib.pop(attribute, None)
            element.set("site1", effector)
            element.set("site2", f"hold/{hold}")
    keyframe = ElementTree.SubElement(root, "keyframe")
    key = ElementTree.SubElement(keyframe, "key", name=START_KEY, qpos=_numbers(data.qpos), ctrl=_numbers(data.ctrl))
    root[-2].tail, keyframe.text, key.tail, keyframe.tail = "\n\n  ", "\n    ", "\n  ", "\n"
    return ElementTree.tostring(root, encoding="unicode") + "\n"
