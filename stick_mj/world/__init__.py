"""The world: agents, routes, kinematics, grips, stances and the climbing rules."""
