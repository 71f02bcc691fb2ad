"""Simulation: the MuJoCo scene, the bodies, the one physics step and rollouts."""
